"""One observer's detector: ``af_msgs/Detection`` of the green gripper and the red object on
``/af/observer_<k>/detections``, in the observer frame ``observer_<k>`` (levelled, z up, metres).

``source:=depth`` detects colour blobs in the observer camera's RGB-D images (colour and depth paired by stamp,
intrinsics from ``camera_info``); ``source:=sim`` turns the simulator's ground truth (``/af/world_state``
gripper and object poses) into the same messages through the same observer transform, so later stages switch
between the two with one parameter. ``perception`` picks the depth detector: ``model`` (shape priors, the hand
model) or ``thesis`` (the closest point of each colour blob, :mod:`af_perception.thesis_detector`). Bad input is
logged (throttled per reason), counted and dropped.
"""

from __future__ import annotations

import math
import time
from collections import Counter, OrderedDict

import numpy as np
from geometry_msgs.msg import PoseStamped
from rclpy.node import Node
from rclpy.qos import QoSProfile, qos_profile_sensor_data
from sensor_msgs.msg import CameraInfo, Image

from af_core import node as af_node
from af_msgs.msg import Detection, WorldState
from af_perception.detector_declaration import DETECTOR
from af_perception.geometry import Pose
from af_perception.ground_truth import ground_truth
from af_perception.messages import (
    camera_from_info,
    detection_message,
    image_to_numpy,
    pose_from_message,
    pose_tuple,
)
from af_perception.scene import SimScene

PENDING = 10
"""Colour or depth images waiting for their partner (by stamp); older ones are dropped as unmatched."""
LOG_PERIOD = 5.0


def stamp_ns(stamp) -> int:
    return stamp.sec * 1_000_000_000 + stamp.nanosec


class DetectorNode(Node):
    def __init__(self, name: str = DETECTOR.node_name):
        super().__init__(name)
        values = af_node.declare_parameters(self, DETECTOR)
        vp = self.viewpoint = values["viewpoint_deg"]
        self.source, self.perception = values["source"], values["perception"]
        color_topic, depth_topic = values["color_topic"], values["depth_topic"]
        info_topic, out_topic = values["camera_info_topic"], values["detections_topic"]
        world_topic, self.frame_id = values["world_state_topic"], values["frame_id"]
        pose_text, self.pose_topic = values["camera_pose"], values["camera_pose_topic"]
        self.depth_scale = values["depth_scale"]
        self.tolerance_ns = int(values["sync_tolerance"] * 1e9)
        self.shape, setting = values["object_shape"], values["setting"]
        self.geometry = None
        if self.source == "sim" or not pose_text.strip():
            with SimScene(values["study"], setting) as scene:
                self.geometry = scene.geometry
            self.camera_pose = self.geometry.optical_in_observer()
        if pose_text.strip():
            try:
                self.camera_pose = Pose.from_xyz_quaternion([float(v) for v in pose_text.split()])
            except ValueError as error:
                raise ValueError(f"camera_pose: {error}") from None
        self.depth_source = None
        if self.source == "depth":
            from af_perception.depth_source import DepthSource  # OpenCV and numba: only the depth detector's

            self.depth_source = DepthSource(values)
        self.drops: Counter[str] = Counter()
        self._last_log: dict[str, float] = {}
        self.published = 0
        self.camera = None
        self.colors: OrderedDict[int, Image] = OrderedDict()
        self.depths: OrderedDict[int, Image] = OrderedDict()
        self.world: OrderedDict[int, WorldState] = OrderedDict()
        self.poses: OrderedDict[int, Pose] = OrderedDict()
        self.pub = self.create_publisher(Detection, out_topic, QoSProfile(depth=10))
        if self.source == "sim" or self.shape == "auto":
            self.create_subscription(WorldState, world_topic, self.on_world_state, QoSProfile(depth=10))
        if self.source == "depth":
            self.create_subscription(Image, color_topic, self.on_color, qos_profile_sensor_data)
            self.create_subscription(Image, depth_topic, self.on_depth, qos_profile_sensor_data)
            self.create_subscription(CameraInfo, info_topic, self.on_info, qos_profile_sensor_data)
            if self.pose_topic:
                self.create_subscription(PoseStamped, self.pose_topic, self.on_pose, qos_profile_sensor_data)
        inputs = world_topic if self.source == "sim" else f"{color_topic}, {depth_topic}, {info_topic}"
        if self.source == "depth" and self.pose_topic:
            inputs += f", {self.pose_topic}"
        mode = f" ({self.perception} detector)" if self.source == "depth" else ""
        self.get_logger().info(f"source {self.source}{mode}, viewpoint {vp}: {inputs} -> {out_topic} ({self.frame_id})")

    # -- bookkeeping ----------------------------------------------------------------------------------------
    def drop(self, reason: str, detail: str) -> None:
        """Count a dropped input and log it, at most once per ``LOG_PERIOD`` per reason."""
        self.drops[reason] += 1
        now = time.monotonic()
        if now - self._last_log.get(reason, -math.inf) >= LOG_PERIOD:
            self._last_log[reason] = now
            counts = ", ".join(f"{k}={v}" for k, v in sorted(self.drops.items()))
            self.get_logger().warning(f"dropped input ({reason}): {detail} [drops: {counts}]")

    @staticmethod
    def _remember(buffer: OrderedDict, key: int, value) -> int:
        """Store ``value`` under ``key``; returns how many old entries were evicted."""
        buffer[key] = value
        evicted = 0
        while len(buffer) > PENDING:
            buffer.popitem(last=False)
            evicted += 1
        return evicted

    # -- callbacks ------------------------------------------------------------------------------------------
    def on_world_state(self, msg: WorldState) -> None:
        if self.source == "sim":
            self.publish_ground_truth(msg)
        else:
            self._remember(self.world, stamp_ns(msg.header.stamp), msg)

    def on_color(self, msg: Image) -> None:
        if self._remember(self.colors, stamp_ns(msg.header.stamp), msg):
            self.drop("unmatched", "colour image without a depth image of the same stamp")
        self.process()

    def on_depth(self, msg: Image) -> None:
        if self._remember(self.depths, stamp_ns(msg.header.stamp), msg):
            self.drop("unmatched", "depth image without a colour image of the same stamp")
        self.process()

    def on_pose(self, msg: PoseStamped) -> None:
        try:
            pose = pose_from_message(msg)
        except ValueError as error:
            self.drop("bad_camera_pose", str(error))
            return
        if self._remember(self.poses, stamp_ns(msg.header.stamp), pose):
            self.drop("unmatched", "camera pose without images of the same stamp")
        self.process()

    def on_info(self, msg: CameraInfo) -> None:
        try:
            self.camera = camera_from_info(msg)
        except ValueError as error:
            self.drop("bad_camera_info", str(error))
            return
        self.process()

    # -- work -----------------------------------------------------------------------------------------------
    def _partner(self, buffer: OrderedDict, key: int) -> int | None:
        """The key in ``buffer`` of the same stamp as ``key``, or the nearest within ``sync_tolerance``."""
        if key in buffer:
            return key
        nearest = min(buffer, key=lambda k: abs(k - key), default=None) if self.tolerance_ns else None
        return nearest if nearest is not None and abs(nearest - key) <= self.tolerance_ns else None

    def _match(self) -> tuple[int, int, int | None] | None:
        for color_key in self.colors:
            depth_key = self._partner(self.depths, color_key)
            pose_key = self._partner(self.poses, color_key) if self.pose_topic else None
            if depth_key is not None and (pose_key is not None or not self.pose_topic):
                return color_key, depth_key, pose_key
        return None

    def process(self) -> None:
        while self.camera is not None and (keys := self._match()) is not None:
            color_msg, depth_msg = self.colors.pop(keys[0]), self.depths.pop(keys[1])
            camera_pose = self.poses.pop(keys[2]) if keys[2] is not None else self.camera_pose
            self.detect_pair(color_msg, depth_msg, camera_pose)

    def detect_pair(self, color_msg: Image, depth_msg: Image, camera_pose: Pose) -> None:
        if color_msg.encoding not in ("rgb8", "bgr8"):
            return self.drop("wrong_encoding", f"colour image is {color_msg.encoding!r}, expected rgb8 or bgr8")
        if depth_msg.encoding not in ("32FC1", "16UC1", "mono16"):
            return self.drop("wrong_encoding", f"depth image is {depth_msg.encoding!r}, expected 32FC1 or 16UC1")
        try:
            rgb = image_to_numpy(color_msg)
            depth = image_to_numpy(depth_msg)
        except ValueError as error:
            return self.drop("bad_image", str(error))
        if color_msg.encoding == "bgr8":
            rgb = np.ascontiguousarray(rgb[:, :, ::-1])
        if depth.dtype == np.uint16:
            # Real drivers mark "no return" with 0 in integer depth images.
            depth = np.where(depth == 0, np.nan, depth * self.depth_scale).astype(np.float32)
        if rgb.shape[:2] != depth.shape or depth.shape != (self.camera.height, self.camera.width):
            return self.drop(
                "size_mismatch",
                f"colour {rgb.shape[1]}x{rgb.shape[0]}, depth {depth.shape[1]}x{depth.shape[0]}, "
                f"camera_info {self.camera.width}x{self.camera.height}",
            )
        invalid = np.count_nonzero(np.isnan(depth) | np.isneginf(depth))
        if invalid:
            # Still usable: the detector ignores those pixels. A structured-light sensor (the cameras' kinect
            # profile) has holes in every frame: counted, and said once rather than warned every few seconds.
            self.drops["invalid_depth"] += 1
            if self.drops["invalid_depth"] == 1:
                self.get_logger().info(
                    f"depth image with {invalid} NaN or -inf pixels (sensor holes: ignored, the frame is used; "
                    "frames with holes are counted invalid_depth)"
                )
        world = self.world.get(stamp_ns(color_msg.header.stamp))
        tick, trial = (world.tick, world.trial_id) if world is not None else (0, 0)
        object_type = world.object_type if world is not None else None
        now_s = stamp_ns(color_msg.header.stamp) * 1e-9
        hand, obj = self.depth_source.detect(rgb, depth, self.camera, camera_pose, object_type, trial, now_s, self.drop)
        self.publish(color_msg.header.stamp, hand, obj, tick, trial)

    def publish_ground_truth(self, msg: WorldState) -> None:
        hand, _ = pose_tuple(msg.gripper_pose)
        obj, _ = pose_tuple(msg.object_pose)
        if not (np.isfinite(hand).all() and np.isfinite(obj).all()):
            return self.drop("bad_world_state", f"non-finite gripper {hand} or object {obj} position")
        truth = ground_truth(self.geometry, self.viewpoint, hand, obj)
        self.publish(msg.header.stamp, truth["hand"], truth["object"], msg.tick, msg.trial_id)

    def publish(self, stamp, hand, obj, tick: int, trial: int) -> None:
        self.pub.publish(detection_message(stamp, self.frame_id, self.viewpoint, self.source, hand, obj, tick, trial))
        self.published += 1


def main(args=None) -> int:
    return af_node.run(DetectorNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
