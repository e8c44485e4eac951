"""Looking at a running graph the way ``ros2 topic`` and ``ros2 node`` do: topics, nodes, messages, rates.

Everything runs in one short-lived rclpy node (``af_introspect``) in the caller's ``ROS_DOMAIN_ID`` with the
project's loopback DDS profile (``af_core.ros_env.configure``), so it sees the graph ``af up`` started in the
same domain. Discovery takes a moment: the lists wait ``spin_time`` seconds before they answer.
"""

from __future__ import annotations

import math
import time
from collections import deque
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any

import yaml

from af_bag import qos
from af_bag.errors import BagError
from af_bag.schema import message_class
from af_core.messages import to_dict

NODE_NAME = "af_introspect"
DEPTH = 100
"""Subscription history of echo and hz."""


@contextmanager
def graph_node() -> Iterator[Any]:
    """An rclpy node of its own context in the project's environment; shut down on exit."""
    from af_core import ros_env

    ros_env.configure()
    import rclpy

    context = rclpy.Context()
    rclpy.init(context=context)
    node = rclpy.create_node(NODE_NAME, context=context, start_parameter_services=False)
    try:
        yield node
    finally:
        node.destroy_node()
        context.try_shutdown()


def spin_for(node: Any, seconds: float) -> None:
    """Let discovery (and callbacks) run for ``seconds``."""
    from rclpy.executors import SingleThreadedExecutor

    executor = SingleThreadedExecutor(context=node.context)
    executor.add_node(node)
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        executor.spin_once(timeout_sec=min(0.1, max(deadline - time.monotonic(), 0)))
    executor.remove_node(node)


def topic_list(node: Any, spin_time: float) -> list[tuple[str, list[str]]]:
    """``(topic, types)`` of the graph, sorted by name (the ROS-internal ``/rosout`` and ``/parameter_events``
    included, as ``ros2 topic list`` shows them)."""
    spin_for(node, spin_time)
    return sorted(node.get_topic_names_and_types())


def node_list(node: Any, spin_time: float) -> list[str]:
    """The fully qualified names of the graph's nodes, sorted, this one left out."""
    spin_for(node, spin_time)
    names = {(ns.rstrip("/") + "/" + name) for name, ns in node.get_node_names_and_namespaces()}
    return sorted(names - {f"/{NODE_NAME}"})


def wait_for_type(node: Any, topic: str, timeout: float | None, on_wait: Callable[[], None]) -> str:
    """The type of ``topic`` once it has a publisher; ``on_wait`` is called once if it has none yet. Raises
    :class:`BagError` when it has several types, ``TimeoutError`` after ``timeout`` seconds (None: never)."""
    deadline = None if timeout is None else time.monotonic() + timeout
    warned = False
    while True:
        types = dict(node.get_topic_names_and_types()).get(topic)
        if types and node.count_publishers(topic):
            if len(types) != 1:
                raise BagError(f"topic {topic} has several types {types}: give --type")
            return types[0]
        if not warned:
            on_wait()
            warned = True
        if deadline is not None and time.monotonic() > deadline:
            raise TimeoutError(topic)
        spin_for(node, 0.2)


def subscribe(node: Any, topic: str, type_name: str, callback: Callable[..., None], raw: bool) -> Any:
    """Subscribe with the QoS the publishers offer (reliable and transient local where all of them are), so that
    best-effort camera images and latched topics arrive as they would to a node."""
    offered = [p.qos_profile for p in node.get_publishers_info_by_topic(topic)]
    return node.create_subscription(
        message_class(type_name), topic, callback, qos.recording_profile(offered, DEPTH), raw=raw
    )


def echo_text(msg: Any, no_arrays: bool = False) -> str:
    """A message as ``ros2 topic echo`` prints it: YAML, then ``---``."""
    data = to_dict(msg)
    if no_arrays:
        data = _without_arrays(data)
    return yaml.safe_dump(data, sort_keys=False, default_flow_style=False, allow_unicode=True) + "---"


def _without_arrays(data: Any) -> Any:
    if isinstance(data, dict):
        return {key: _without_arrays(value) for key, value in data.items()}
    if isinstance(data, list):
        return f"<array of length {len(data)}>"
    return data


class RateWindow:
    """Arrival times of the last ``window`` messages and the statistics ``ros2 topic hz`` prints."""

    def __init__(self, window: int):
        self.times: deque[float] = deque(maxlen=window + 1)

    def add(self, arrival_s: float) -> None:
        self.times.append(arrival_s)

    def text(self) -> str | None:
        """``average rate: ...`` and its second line, or None before two messages arrived."""
        if len(self.times) < 2:
            return None
        times = list(self.times)
        gaps = [b - a for a, b in zip(times, times[1:], strict=False)]
        mean = sum(gaps) / len(gaps)
        std = math.sqrt(sum((g - mean) ** 2 for g in gaps) / len(gaps))
        rate = 1.0 / mean if mean > 0 else math.inf
        return (
            f"average rate: {rate:.3f}\n"
            f"\tmin: {min(gaps):.3f}s max: {max(gaps):.3f}s std dev: {std:.5f}s window: {len(gaps) + 1}"
        )
