"""Start-up, spin and clean shut-down of one rclpy node, shared by every node executable."""

from __future__ import annotations

import sys
from collections.abc import Callable, Sequence
from typing import Any

from af_core import lifeline, ros_env

MATCH_SETTLE_S = 1.0
"""Seconds a publisher waits after its subscriptions matched before it publishes what nobody may miss: a match is
seen by the two sides at different times, and a volatile subscription drops what was published before its own
side matched (measured: a sim that published at once lost its first ticks, or all of a fast trial)."""


def declare(node: Any, name: str, default: Any, description: str, *, read_only: bool = False) -> Any:
    """Declare a typed parameter with a description and return its value.

    The parameter type is the type of ``default`` (bool, int, float, str or a list of one of them); an override
    of another type raises ``ValueError`` naming the parameter, which :func:`run` turns into exit code 2.
    """
    from rcl_interfaces.msg import ParameterDescriptor
    from rclpy.exceptions import ParameterException

    descriptor = ParameterDescriptor(description=description, read_only=read_only)
    try:
        return node.declare_parameter(name, default, descriptor).value
    except ParameterException as error:
        raise ValueError(f"bad parameter {name!r}: {error}") from None


def steady_timer(node: Any, period_s: float, callback: Callable[[], None]) -> Any:
    """A timer of ``node`` on the steady clock: it runs whatever ``use_sim_time`` says (a timer on the node's own
    clock follows ``/clock`` with sim time and stands still while the sim does, or before it starts)."""
    from rclpy.clock import Clock, ClockType

    return node.create_timer(period_s, callback, clock=Clock(clock_type=ClockType.STEADY_TIME))


def reliable_qos(depth: int) -> Any:
    """Reliable, volatile, keep-last ``depth``: matches volatile and transient-local publishers alike."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=depth,
        reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.VOLATILE,
    )


def run(node_factory: Callable[[], Any], args: Sequence[str] | None = None) -> int:
    """Configure the environment, init rclpy, spin the node made by ``node_factory`` until shut down.

    Ctrl-C and ``SIGTERM``-style external shut-down end the spin quietly; a ``ValueError`` or an rclpy
    ``ParameterException`` (bad parameters, including an override of the wrong type) is printed as one line
    and gives exit code 2. A node with an ``exit_code`` attribute sets the exit code after it was destroyed.
    Started by a launcher (``af_core.lifeline``), the node stops when the launcher is gone and beats every
    ``HEARTBEAT_PERIOD_S`` from its executor.
    """
    held = lifeline.hold()  # first: a launcher gone during start-up stops us too
    ros_env.configure()
    import rclpy
    from rclpy.exceptions import ParameterException
    from rclpy.executors import ExternalShutdownException

    rclpy.init(args=list(sys.argv if args is None else args))
    node = None
    try:
        node = node_factory()
        if held is not None:  # beats from the executor: a stopped or stuck executor stops beating (sim time or not)
            steady_timer(node, lifeline.HEARTBEAT_PERIOD_S, held.beat)
        rclpy.spin(node)
    except (ValueError, ParameterException) as error:
        # Bad parameters (a wrong value, or an override of the wrong type) end start-up with one line.
        print(f"error: {error}", file=sys.stderr)
        return 2
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except RuntimeError as error:
        # rclpy's SIGTERM handler can shut the context down while the executor builds its wait set; the RCLError
        # ("the given context is not valid") is then that shutdown, not a failure (seen in CI).
        if rclpy.ok() or "context is not valid" not in str(error):
            raise
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return int(getattr(node, "exit_code", 0))  # a node whose work failed (a recording) says so after its clean-up
