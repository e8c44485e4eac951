"""Start-up, spin and clean shut-down of one rclpy node, shared by every node executable."""

from __future__ import annotations

import array
import sys
from collections.abc import Callable, Sequence
from typing import Any

from af_core import lifeline, ros_env
from af_core.declaration import NodeKind, ParameterError

MATCH_SETTLE_S = 1.0
"""Seconds a publisher waits after its subscriptions matched before it publishes what nobody may miss: a match is
seen by the two sides at different times, and a volatile subscription drops what was published before its own
side matched (measured: a sim that published at once lost its first ticks, or all of a fast trial)."""


def declare_parameters(node: Any, kind: NodeKind) -> dict[str, Any]:
    """Declare every parameter of ``kind``'s table on ``node`` (type, description, read-only) and return their
    values, checked against the table.

    Overrides of another type, or values outside their checks, raise one ``ValueError`` naming every such
    parameter, which :func:`run` turns into exit code 2.
    """
    from rcl_interfaces.msg import ParameterDescriptor
    from rclpy.exceptions import ParameterException
    from rclpy.parameter import Parameter

    arrays = {bool: Parameter.Type.BOOL_ARRAY, int: Parameter.Type.INTEGER_ARRAY}
    arrays.update({float: Parameter.Type.DOUBLE_ARRAY, str: Parameter.Type.STRING_ARRAY})
    values: dict[str, Any] = {}
    problems: list[str] = []
    for parameter in kind.parameters:
        default = parameter.default_for(values)
        descriptor = ParameterDescriptor(description=parameter.description, read_only=parameter.read_only)
        # An empty list says nothing of its elements (rclpy takes it for bytes): such a parameter is declared by
        # its type alone, then set to the empty list, which rclpy allows only for one that is not read-only.
        empty = default == [] and parameter.element is not None
        initial = arrays[parameter.element] if empty else default
        values[parameter.name] = default  # what later defaults derive from, should this one be bad
        try:
            value = node.declare_parameter(parameter.name, initial, descriptor).value
            if value is None:
                node.set_parameters([Parameter(parameter.name, initial, [])])
                value = []
            if isinstance(value, (tuple, array.array)):
                value = list(value)  # ROS arrays come back as tuples or array.array
            values[parameter.name] = parameter.value(value)
        except ParameterException as error:
            problems.append(f"bad parameter {parameter.name!r}: {error}")
        except ParameterError as error:
            problems.append(str(error))
    if problems:
        raise ValueError("; ".join(problems))
    return values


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
    return run_nodes([node_factory], args)


def run_nodes(node_factories: Sequence[Callable[[], Any]], args: Sequence[str] | None = None) -> int:
    """:func:`run` for several nodes in one process (a container): made in turn, spun by one executor, one
    heartbeat for all, destroyed newest first; the exit code is the largest of theirs."""
    held = lifeline.hold()  # first: a launcher gone during start-up stops us too
    ros_env.configure()
    import rclpy
    from rclpy.exceptions import ParameterException
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor

    rclpy.init(args=list(sys.argv if args is None else args))
    nodes: list[Any] = []
    executor = None
    try:
        for factory in node_factories:
            nodes.append(factory())
        if held is not None:  # beats from the executor: a stopped or stuck executor stops beating (sim time or not)
            steady_timer(nodes[0], lifeline.HEARTBEAT_PERIOD_S, held.beat)
        executor = SingleThreadedExecutor()
        for node in nodes:
            executor.add_node(node)
        executor.spin()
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
        if executor is not None:
            executor.shutdown()
        for node in reversed(nodes):
            node.destroy_node()
        rclpy.try_shutdown()
    # A node whose work failed (a recording) says so after its clean-up.
    return max((int(getattr(node, "exit_code", 0)) for node in nodes), default=0)
