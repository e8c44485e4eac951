"""use_sim_time in a node of the project: its timers keep running while the sim's clock stands still (they are on
the steady clock), and its diagnostics are stamped with the sim time of /clock."""

from __future__ import annotations

import time
from collections import Counter

from rclpy.parameter import Parameter

SIM_TIME_NS = 42_250_000_000


def _spin_until(executor, predicate, timeout: float = 20.0) -> bool:
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            return False
        executor.spin_once(timeout_sec=0.05)
    return True


def _node(context, name: str):
    import rclpy

    return rclpy.create_node(name, context=context, parameter_overrides=[Parameter("use_sim_time", value=True)])


def test_a_steady_timer_runs_before_the_sim_clock_moves(rclpy_context):
    from rclpy.executors import SingleThreadedExecutor

    from af_core.node import steady_timer

    node = _node(rclpy_context, "clock_test_timers")
    executor = SingleThreadedExecutor(context=rclpy_context)
    executor.add_node(node)
    fired = Counter()
    steady_timer(node, 0.05, lambda: fired.update(["steady"]))
    node.create_timer(0.05, lambda: fired.update(["ros"]))  # on the node's clock: sim time, which stands at 0
    try:
        assert _spin_until(executor, lambda: fired["steady"] >= 5)
        assert fired["ros"] == 0, "a timer on the node's clock waits for /clock (why the project's timers are steady)"
    finally:
        executor.shutdown()
        node.destroy_node()


def test_diagnostics_are_stamped_in_the_sim_time_of_clock(rclpy_context):
    from builtin_interfaces.msg import Time
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.executors import SingleThreadedExecutor
    from rosgraph_msgs.msg import Clock

    from af_core.diagnostics import CountReport
    from af_core.node import reliable_qos
    from af_core.topics import CLOCK, DIAGNOSTICS

    node = _node(rclpy_context, "clock_test_counts")
    sim = _node(rclpy_context, "clock_test_sim")
    executor = SingleThreadedExecutor(context=rclpy_context)
    executor.add_node(node)
    executor.add_node(sim)
    clock = sim.create_publisher(Clock, CLOCK, reliable_qos(10))
    stamps: list[int] = []
    sim.create_subscription(
        DiagnosticArray,
        DIAGNOSTICS,
        lambda msg: stamps.append(msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec),
        reliable_qos(10),
    )
    report = CountReport(node, Counter(used=1), name="test", what="inputs", information=frozenset({"used"}), period=0.1)
    try:
        sec, nanosec = divmod(SIM_TIME_NS, 10**9)
        # Publish /clock until the node's clock has taken it (discovery first), then report.
        assert _spin_until(
            executor,
            lambda: (
                clock.publish(Clock(clock=Time(sec=sec, nanosec=nanosec)))
                or node.get_clock().now().nanoseconds == SIM_TIME_NS
            ),
        )
        report.report()
        assert _spin_until(executor, lambda: SIM_TIME_NS in stamps), stamps
        assert all(stamp < 10**6 * 10**9 for stamp in stamps), "no wall-clock stamp"
    finally:
        executor.shutdown()
        node.destroy_node()
        sim.destroy_node()
