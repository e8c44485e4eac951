"""The transformer node: each observer's detections in, its AF and EF windows and the AF as markers out.

Subscribes ``/af/observer_<k>/detections`` (af_msgs/Detection) for the configured viewpoints and
``/af/trial_events`` (af_msgs/TrialEvent); publishes ``/af/observer_<k>/window`` (af_msgs/FrameWindow, one "af"
and one "ef" message per trial and source), ``/af/observer_<k>/action_frame_markers``
(visualization_msgs/MarkerArray, thesis figure 11) and ``/diagnostics`` (the drop counts). The logic lives in
:class:`af_frame.assembly.TrialAssembler`; this module converts messages. Run it with
``ros2 run af_frame transformer_node --ros-args -p viewpoints:="[0, 180]"``.
"""

from __future__ import annotations

import math
import time
from collections import Counter

import numpy as np
from geometry_msgs.msg import Point, Vector3
from rclpy.node import Node
from visualization_msgs.msg import Marker, MarkerArray

from af_core import node as af_node
from af_core import stamps, topics
from af_core.diagnostics import CountReport
from af_core.node import reliable_qos
from af_frame.assembly import TrackFailure, TrackKey, TrackWindows, TrialAssembler, TrialInfo
from af_frame.errors import FrameError
from af_frame.frames import Frame
from af_frame.settings import WindowSettings
from af_frame.transformer_declaration import TRANSFORMER
from af_frame.windows import Window
from af_msgs.msg import Detection, FrameWindow, TrialEvent

INFORMATION_COUNTS = frozenset(
    {"windows_published", "prefix_windows_published", "hand_occluded", "object_occluded", "out_of_order"}
)
"""Counts that describe normal data; every other count is a dropped or unusable input."""
AXIS_COLOURS = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))
"""Red x, green y, blue z, as in thesis figure 11 and RViz."""
EXPIRE_PERIOD_S = 0.1
THROTTLE_S = 5.0


def _point(xyz: np.ndarray) -> Point:
    return Point(x=float(xyz[0]), y=float(xyz[1]), z=float(xyz[2]))


def _vector(xyz: np.ndarray) -> Vector3:
    return Vector3(x=float(xyz[0]), y=float(xyz[1]), z=float(xyz[2]))


def window_message(result: TrackWindows, window: Window) -> FrameWindow:
    """The af_msgs/FrameWindow of one window of ``result``; origin and axes in the observer frame."""
    frame = window.frame
    msg = FrameWindow(
        trial_id=result.key.trial_id,
        viewpoint_deg=result.key.viewpoint_deg,
        frame_kind=frame.kind,
        source=result.key.source,
        object_type=result.info.object_type,
        hand=[_point(p) for p in window.points],
        origin=_point(frame.origin),
        x_axis=_vector(frame.x_axis),
        y_axis=_vector(frame.y_axis),
        z_axis=_vector(frame.z_axis),
        entry_index=window.entry_index,
        missing_samples=window.filled,
        sample_period=result.info.sample_period,
    )
    msg.header.stamp = stamps.from_ns(result.stamp_ns)
    msg.header.frame_id = topics.observer_name(result.key.viewpoint_deg)
    return msg


def frame_markers(frame: Frame, frame_id: str, stamp_ns: int, length: float) -> MarkerArray:
    """Three arrows of ``length`` metres along the frame's axes, from its origin (red x, green y, blue z)."""
    markers = MarkerArray()
    for index, (axis, colour) in enumerate(zip(frame.rotation, AXIS_COLOURS, strict=True)):
        marker = Marker(ns="action_frame", id=index, type=Marker.ARROW, action=Marker.ADD)
        marker.header.frame_id = frame_id
        marker.header.stamp = stamps.from_ns(stamp_ns)
        marker.points = [_point(frame.origin), _point(frame.origin + length * axis)]
        marker.scale = Vector3(x=0.08 * length, y=0.16 * length, z=0.25 * length)  # shaft, head diameter, head
        marker.color.r, marker.color.g, marker.color.b = colour
        marker.color.a = 1.0
        marker.pose.orientation.w = 1.0
        markers.markers.append(marker)
    return markers


class TransformerNode(Node):
    """Thin adapter around :class:`TrialAssembler`; ``counts`` holds every count by reason."""

    def __init__(self) -> None:
        super().__init__(TRANSFORMER.node_name)
        values = af_node.declare_parameters(self, TRANSFORMER)
        self.viewpoints = [topics.canonical_viewpoint(k) for k in values["viewpoints"]]
        try:
            settings = WindowSettings(
                length=values["window_length"],
                vicinity=values["vicinity"],
                max_gap=values["max_gap"],
                max_filled=values["max_filled"],
                min_speed=values["min_speed"],
            )
            self.assembler = TrialAssembler(
                settings,
                Counter(),
                object_samples=values["object_samples"],
                end_grace_s=values["end_grace_s"],
                unknown_trial_timeout_s=values["unknown_trial_timeout_s"],
                max_open_trials=values["max_open_trials"],
                prefix_windows=values["prefix_windows"],
            )
        except FrameError as error:  # the library names the setting: same name as the parameter
            raise ValueError(f"bad parameter: {error}") from None
        depth, self.marker_length = values["queue_depth"], values["marker_length"]
        summary_period = values["summary_period_s"]
        self.counts = self.assembler.counts

        self._window_publishers = {
            k: self.create_publisher(FrameWindow, topics.relative(topics.observer_topic(k, "window")), reliable_qos(50))
            for k in self.viewpoints
        }
        self._marker_publishers = {
            k: self.create_publisher(
                MarkerArray, topics.relative(topics.observer_topic(k, "action_frame_markers")), reliable_qos(10)
            )
            for k in self.viewpoints
        }
        self._inputs = [
            self.create_subscription(
                Detection,
                topics.relative(topics.observer_topic(k, "detections")),
                lambda msg, k=k: self._on_detection(k, msg),
                reliable_qos(depth),
            )
            for k in self.viewpoints
        ]
        self._inputs.append(
            self.create_subscription(
                TrialEvent, topics.relative(topics.TRIAL_EVENTS), self._on_trial_event, reliable_qos(50)
            )
        )
        # Expiry runs on monotonic time: a timer on the node clock would stand still with /clock (use_sim_time).
        af_node.steady_timer(self, EXPIRE_PERIOD_S, lambda: self._publish(self.assembler.expire(time.monotonic())))
        self.report = CountReport(
            self,
            self.counts,
            name=TRANSFORMER.node_name,
            what="inputs",
            information=INFORMATION_COUNTS,
            period=summary_period,
            detail=lambda: f"open trials {self.assembler.open_trials}",
        )
        self.get_logger().info(
            f"transforming viewpoints {self.viewpoints}: {settings.length}-sample windows from the "
            f"{settings.vicinity * 100:.0f} cm vicinity entry"
        )

    def _position(self, point: Point, visible: bool, name: str, viewpoint: int) -> np.ndarray:
        xyz = np.array([point.x, point.y, point.z])
        if not visible:
            self.counts[f"{name}_occluded"] += 1
        elif not np.isfinite(xyz).all():
            self.counts["nan_position"] += 1
            self.get_logger().warning(
                f"{topics.observer_name(viewpoint)}: {name} marked visible but not finite {xyz.tolist()}; "
                "treated as missing",
                throttle_duration_sec=THROTTLE_S,
            )
        else:
            return xyz
        return np.full(3, np.nan)

    def _on_detection(self, viewpoint: int, msg: Detection) -> None:
        if topics.canonical_viewpoint(msg.viewpoint_deg) != viewpoint:
            self.counts["viewpoint_mismatch"] += 1
            self.get_logger().warning(
                f"dropped a detection with viewpoint_deg={msg.viewpoint_deg} on the topic of "
                f"{topics.observer_name(viewpoint)}",
                throttle_duration_sec=THROTTLE_S,
            )
            return
        hand = self._position(msg.hand, msg.hand_visible, "hand", viewpoint)
        obj = self._position(msg.object, msg.object_visible, "object", viewpoint)
        key = TrackKey(msg.trial_id, viewpoint, msg.source)
        self._publish(self.assembler.add(key, msg.tick, stamps.to_ns(msg.header.stamp), hand, obj, time.monotonic()))

    def _on_trial_event(self, msg: TrialEvent) -> None:
        if not (math.isfinite(msg.sample_period) and msg.sample_period > 0):
            self.counts["bad_trial_event"] += 1
            self.get_logger().warning(
                f"dropped trial event of trial {msg.trial_id}: sample_period {msg.sample_period} is not > 0",
                throttle_duration_sec=THROTTLE_S,
            )
            return
        info = TrialInfo(sample_period=msg.sample_period, object_type=msg.object_type)
        if msg.event == TrialEvent.START:
            self._publish(self.assembler.start(msg.trial_id, info, time.monotonic()))
        elif msg.event == TrialEvent.END:
            self._publish(self.assembler.end(msg.trial_id, info, time.monotonic()))
        else:
            self.counts["bad_trial_event"] += 1
            self.get_logger().warning(f"dropped trial event with unknown event code {msg.event}")

    def _publish(self, results: list[TrackWindows | TrackFailure]) -> None:
        for result in results:
            name = topics.observer_name(result.key.viewpoint_deg)
            if isinstance(result, TrackFailure):
                self.get_logger().warning(
                    f"trial {result.key.trial_id} {name} ({result.key.source}): no window ({result.reason}): "
                    f"{result.message}",
                    throttle_duration_sec=THROTTLE_S,
                )
                continue
            publisher = self._window_publishers[result.key.viewpoint_deg]
            publisher.publish(window_message(result, result.windows.af))
            publisher.publish(window_message(result, result.windows.ef))
            self._marker_publishers[result.key.viewpoint_deg].publish(
                frame_markers(result.windows.af.frame, name, result.stamp_ns, self.marker_length)
            )


def main(args: list[str] | None = None) -> int:
    return af_node.run(TransformerNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
