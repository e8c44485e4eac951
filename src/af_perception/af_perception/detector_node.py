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
from af_core import stamps
from af_core.sync import StampSynchroniser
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


def parse_bands(values: list[int]) -> tuple:
    """HSV bands from a flat parameter ``[h, s, v, h, s, v, ...]`` (6 numbers per band, low then high; checked by
    the declaration)."""
    return tuple((tuple(values[i : i + 3]), tuple(values[i + 3 : i + 6])) for i in range(0, len(values), 6))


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
        red, green = parse_bands(values["red_hsv"]), parse_bands(values["green_hsv"])
        self.shape = values["object_shape"]
        radius, length = values["object_radius"], values["object_length"]
        hand_offset, hand_model = values["hand_offset"], values["hand_model"]
        wrist, use_wrist = parse_bands(values["wrist_hsv"]), values["hand_wrist"]
        self.study, setting = values["study"], values["setting"]
        settings_min = values["min_blob_pixels"]
        self.geometry = None
        if self.source == "sim" or not pose_text.strip():
            with SimScene(self.study, setting) as scene:
                self.geometry = scene.geometry
            self.camera_pose = self.geometry.optical_in_observer()
        if pose_text.strip():
            try:
                self.camera_pose = Pose.from_xyz_quaternion([float(v) for v in pose_text.split()])
            except ValueError as error:
                raise ValueError(f"camera_pose: {error}") from None
        self.detector = None
        if self.source == "depth":  # OpenCV, numba and the gripper model: the depth detector's alone
            from af_perception import kernels
            from af_perception.detector import DetectorSettings
            from af_perception.observer_detector import ObserverDetector, hand_target
            from af_perception.shapes import ShapePrior

            shapes = {"auto": None, "none": ShapePrior()}
            self.detector = ObserverDetector(
                self.study,
                self.perception,
                hand_target(green, model=hand_model, wrist=use_wrist, wrist_bands=wrist, offset=hand_offset),
                red,
                shapes[self.shape] if self.shape in shapes else ShapePrior(self.shape, radius, length),
                DetectorSettings(min_blob_pixels=settings_min),
                values["object_memory"],
            )
            if self.perception == "model":
                kernels.warm_up()  # compiled (or loaded) now, not on the first image of a lockstep tick
        self.drops: Counter[str] = Counter()
        self._last_log: dict[str, float] = {}
        self.published = 0
        self.camera = None
        self.frames = StampSynchroniser(
            ("color", "depth", "pose") if self.pose_topic else ("color", "depth"), self.tolerance_ns, PENDING
        )
        self.world: OrderedDict[int, WorldState] = OrderedDict()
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

    # -- callbacks ------------------------------------------------------------------------------------------
    def on_world_state(self, msg: WorldState) -> None:
        if self.source == "sim":
            self.publish_ground_truth(msg)
            return
        self.world[stamps.to_ns(msg.header.stamp)] = msg
        while len(self.world) > PENDING:
            self.world.popitem(last=False)

    def on_color(self, msg: Image) -> None:
        if self.frames.add("color", stamps.to_ns(msg.header.stamp), msg):
            self.drop("unmatched", "colour image without a depth image of the same stamp")
        self.process()

    def on_depth(self, msg: Image) -> None:
        if self.frames.add("depth", stamps.to_ns(msg.header.stamp), msg):
            self.drop("unmatched", "depth image without a colour image of the same stamp")
        self.process()

    def on_pose(self, msg: PoseStamped) -> None:
        try:
            pose = pose_from_message(msg)
        except ValueError as error:
            self.drop("bad_camera_pose", str(error))
            return
        if self.frames.add("pose", stamps.to_ns(msg.header.stamp), pose):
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
    def process(self) -> None:
        while self.camera is not None and (frame := self.frames.pop()) is not None:
            camera_pose = frame["pose"][1] if "pose" in frame else self.camera_pose
            self.detect_pair(frame["color"][1], frame["depth"][1], camera_pose)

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
        world = self.world.get(stamps.to_ns(color_msg.header.stamp))
        tick, trial, object_type = (
            (world.tick, world.trial_id, world.object_type) if world is not None else (0, 0, None)
        )
        try:
            self.detector.targets(object_type)
        except ValueError as error:
            self.drop("unknown_object", str(error))
            object_type = None
        found = self.detector.detect(
            rgb, depth, self.camera, camera_pose, stamps.to_seconds(color_msg.header.stamp), trial, object_type
        )
        self.publish(color_msg.header.stamp, found["hand"], found["object"], tick, trial)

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
