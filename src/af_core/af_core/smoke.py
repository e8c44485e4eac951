"""Graph smoke path: a talker process publishes every ``af_msgs`` type, a listener process checks each
message arrives intact. Used by ``af smoke`` and by the cross-process tests.

Run the halves by hand with ``python -m af_core.smoke talker --count 20`` and
``python -m af_core.smoke listener --count 20 --out result.json``.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections import defaultdict
from typing import Any

from af_core import stamps, topics
from af_core.messages import same_data, to_dict, type_name
from af_core.node import MATCH_SETTLE_S

SMOKE_TOPIC_PREFIX = f"{topics.NAMESPACE}/smoke"


def sample_messages(index: int, stamp_ns: int) -> dict[str, Any]:
    """One message of each ``af_msgs`` type whose every field depends on ``index`` (so a mix-up shows)."""
    from geometry_msgs.msg import Point

    from af_msgs.msg import Detection, FrameWindow, Prediction, TrialEvent, WorldState

    def stamp(header):
        header.stamp = stamps.from_ns(stamp_ns)
        return header

    k = float(index)
    event = TrialEvent(
        event=TrialEvent.END,
        trial_id=index,
        study="multi",
        setting="fixed",
        action="push",
        object_type="sphere",
        action_angle_deg=-90.0 + k,
        seed=7 + index,
        sample_period=1 / 16,
        grasped=bool(index % 2),
    )
    stamp(event.header).frame_id = "world"
    event.object_initial_pose.position.x = 0.516
    event.object_final_pose.position.x = 0.516 + 0.001 * k
    event.effect.x = 0.001 * k
    event.end_stamp.sec = index

    state = WorldState(
        tick=10 + index,
        trial_id=index,
        object_type="vertical_cylinder",
        joint_names=[f"joint_{j}" for j in range(3)],
        joint_positions=[0.1 * k, -0.2 * k, math.pi],
    )
    stamp(state.header).frame_id = "world"
    state.gripper_pose.orientation.w = 1.0

    detection = Detection(
        tick=10 + index,
        trial_id=index,
        viewpoint_deg=-90,
        source="depth",
        hand=Point(x=k, y=-k, z=0.5),
        hand_visible=True,
        hand_pixels=100 + index,
        object=Point(x=float("nan"), y=float("nan"), z=float("nan")),
        object_visible=False,
    )
    stamp(detection.header).frame_id = topics.observer_name(-90)

    window = FrameWindow(
        trial_id=index,
        viewpoint_deg=180,
        frame_kind="af",
        source="sim",
        object_type="horizontal_cylinder",
        hand=[Point(x=0.01 * j, y=k, z=0.02) for j in range(5)],
        entry_index=3 + index,
        missing_samples=index % 3,
        sample_period=0.1,
    )
    stamp(window.header).frame_id = topics.observer_name(180)
    window.x_axis.x = window.y_axis.y = window.z_axis.z = 1.0

    prediction = Prediction(
        trial_id=index,
        viewpoint_deg=30,
        frame_kind="ef",
        object_type="sphere",
        samples_seen=1 + index % 5,
        action_names=["push", "move_away"],
        action_scores=[0.25, 0.75],
        action="move_away",
        confidence=0.5,
        angle_deg=-60.0 + k,
        angle_std_deg=1.5,
        out_of_range=False,
    )
    stamp(prediction.header).frame_id = topics.observer_name(30)
    prediction.effect.y = -k

    return {
        "trial_event": event,
        "world_state": state,
        "detection": detection,
        "window": window,
        "prediction": prediction,
    }


def _reliable_qos(depth: int):
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=depth,
        reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.VOLATILE,
    )


def talk(count: int, period: float, wait_timeout: float) -> int:
    """Publish ``count`` rounds of :func:`sample_messages` once a listener has matched every topic."""
    import rclpy
    from rclpy.duration import Duration

    node = rclpy.create_node("af_smoke_talker")
    names = list(sample_messages(0, 0))
    publishers = {
        name: node.create_publisher(type(msg), f"{SMOKE_TOPIC_PREFIX}/{name}", _reliable_qos(count))
        for name, msg in sample_messages(0, 0).items()
    }
    deadline = time.monotonic() + wait_timeout
    while any(p.get_subscription_count() == 0 for p in publishers.values()):
        if time.monotonic() > deadline:
            node.get_logger().error(f"no listener matched within {wait_timeout} s")
            return 1
        rclpy.spin_once(node, timeout_sec=0.05)
    settle = time.monotonic() + MATCH_SETTLE_S
    while time.monotonic() < settle:
        rclpy.spin_once(node, timeout_sec=0.05)
    for index in range(count):
        for name, msg in sample_messages(index, time.time_ns()).items():
            publishers[name].publish(msg)
        rclpy.spin_once(node, timeout_sec=period)
    # Let reliable delivery finish before the participant goes away.
    for publisher in publishers.values():
        publisher.wait_for_all_acked(Duration(seconds=5.0))
    node.get_logger().info(f"published {count} rounds of {len(names)} message types")
    node.destroy_node()
    return 0


def listen(count: int, timeout: float) -> dict[str, Any]:
    """Receive ``count`` messages of each type; return per-type counts, intact counts and latencies."""
    import rclpy

    node = rclpy.create_node("af_smoke_listener")
    received: dict[str, list[Any]] = defaultdict(list)
    latency_ms: dict[str, list[float]] = defaultdict(list)

    def callback_for(name):
        def callback(msg):
            sent_ns = stamps.to_ns(msg.header.stamp)
            latency_ms[name].append((time.time_ns() - sent_ns) / 1e6)
            received[name].append(msg)

        return callback

    subscriptions = [
        node.create_subscription(type(msg), f"{SMOKE_TOPIC_PREFIX}/{name}", callback_for(name), _reliable_qos(count))
        for name, msg in sample_messages(0, 0).items()
    ]
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and any(len(received[n]) < count for n in sample_messages(0, 0)):
        rclpy.spin_once(node, timeout_sec=0.05)
    result = {}
    for name, msg in sample_messages(0, 0).items():
        intact = 0
        for index, got in enumerate(received[name]):
            expected = to_dict(sample_messages(index, 0)[name])
            actual = to_dict(got)
            actual["header"]["stamp"] = expected["header"]["stamp"]
            intact += same_data(actual, expected)
        lat = sorted(latency_ms[name])
        result[name] = {
            "type": type_name(msg),
            "expected": count,
            "received": len(received[name]),
            "intact": intact,
            "latency_ms_p50": lat[len(lat) // 2] if lat else None,
        }
    del subscriptions
    node.destroy_node()
    return result


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m af_core.smoke", description=__doc__.split("\n\n")[0])
    parser.add_argument("role", choices=["talker", "listener"])
    parser.add_argument("--count", type=int, default=20, help="rounds of messages (default 20)")
    parser.add_argument("--period", type=float, default=0.01, help="talker: seconds between rounds")
    parser.add_argument("--timeout", type=float, default=30.0, help="seconds to wait for peers or messages")
    parser.add_argument("--out", help="listener: write the JSON result here (default: stdout)")
    args = parser.parse_args(argv)

    from af_core import ros_env

    ros_env.configure()
    import rclpy

    rclpy.init(args=[])
    try:
        if args.role == "talker":
            return talk(args.count, args.period, args.timeout)
        result = listen(args.count, args.timeout)
        text = json.dumps(result, indent=2)
        if args.out:
            with open(args.out, "w") as handle:
                handle.write(text)
        else:
            print(text)
        return 0 if all(r["intact"] == r["expected"] for r in result.values()) else 1
    finally:
        rclpy.try_shutdown()


if __name__ == "__main__":
    sys.exit(main())
