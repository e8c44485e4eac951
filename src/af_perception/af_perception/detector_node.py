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
from af_core import stamps, topics
from af_core.sync import StampSynchroniser
from af_msgs.msg import Detection, WorldState
from af_perception import kernels
from af_perception.detector import GREEN_BANDS, RED_BANDS, WRIST_BANDS, DetectorSettings
from af_perception.geometry import Pose
from af_perception.ground_truth import ground_truth
from af_perception.messages import (
    camera_from_info,
    detection_message,
    image_to_numpy,
    pose_from_message,
    pose_tuple,
)
from af_perception.observer_detector import OBJECT_MEMORY_S, ObserverDetector, check_perception, hand_target
from af_perception.scene import SimScene
from af_perception.shapes import KINDS, ShapePrior

SOURCES = ("depth", "sim")
PENDING = 10
"""Colour or depth images waiting for their partner (by stamp); older ones are dropped as unmatched."""
LOG_PERIOD = 5.0


def flatten_bands(bands) -> list[int]:
    return [int(v) for low, high in bands for v in (*low, *high)]


def parse_bands(name: str, values) -> tuple:
    """HSV bands from a flat parameter ``[h, s, v, h, s, v, ...]`` (6 numbers per band, low then high)."""
    values = list(values)
    if not values or len(values) % 6 or any(not 0 <= v <= 255 for v in values):
        raise ValueError(f"{name} must be 6 numbers per HSV band (h s v low, h s v high; 0..255), got {values}")
    return tuple((tuple(values[i : i + 3]), tuple(values[i + 3 : i + 6])) for i in range(0, len(values), 6))


class DetectorNode(Node):
    def __init__(self):
        super().__init__("detector_node")
        declare = af_node.declare
        vp = declare(self, "viewpoint_deg", 0, "Observer viewpoint, degrees (names the topics and the frame).")
        if topics.canonical_viewpoint(vp) != vp or vp % 30:
            raise ValueError(f"viewpoint_deg must be one of {sorted(topics.VIEWPOINTS_DEG)}, got {vp}")
        self.viewpoint = vp
        self.source = declare(self, "source", "depth", "depth: colour blobs in RGB-D images; sim: ground truth.")
        if self.source not in SOURCES:
            raise ValueError(f"source must be one of {', '.join(SOURCES)}, got {self.source!r}")
        self.perception = declare(
            self, "perception", "model", "Depth detector: model (shape priors, hand model) or thesis (closest points)."
        )
        check_perception(self.perception)
        color_topic = declare(self, "color_topic", topics.observer_topic(vp, "color/image_raw"), "rgb8/bgr8 input.")
        depth_topic = declare(
            self, "depth_topic", topics.observer_topic(vp, "depth/image_raw"), "32FC1 (m) or 16UC1 (mm) input."
        )
        info_topic = declare(self, "camera_info_topic", topics.observer_topic(vp, "camera_info"), "Intrinsics.")
        out_topic = declare(self, "detections_topic", topics.observer_topic(vp, "detections"), "Output topic.")
        world_topic = declare(self, "world_state_topic", topics.WORLD_STATE, "WorldState (sim source, auto shape).")
        self.frame_id = declare(self, "frame_id", topics.observer_name(vp), "Frame of the published positions.")
        pose_text = declare(
            self,
            "camera_pose",
            "",
            "Optical frame in the output frame (z up), 'x y z qx qy qz qw'; empty: the simulated viewpoint.",
        )
        self.pose_topic = declare(
            self,
            "camera_pose_topic",
            "",
            "PoseStamped of the optical frame in the output frame per image stamp (a moving camera); "
            "empty: the fixed camera_pose.",
        )
        red = parse_bands("red_hsv", declare(self, "red_hsv", flatten_bands(RED_BANDS), "Object HSV bands."))
        green = parse_bands("green_hsv", declare(self, "green_hsv", flatten_bands(GREEN_BANDS), "Hand HSV bands."))
        self.shape = declare(self, "object_shape", "auto", f"auto (from world state) or one of {', '.join(KINDS)}.")
        radius = declare(self, "object_radius", 0.0289, "Object radius, m (shapes other than auto).")
        length = declare(self, "object_length", 0.13, "Cylinder length, m (shapes other than auto).")
        hand_offset = declare(self, "hand_offset", 0.0, "Push the hand estimate back along the ray by this, m.")
        hand_model = declare(self, "hand_model", True, "Fit af_sim's palm-and-fingers model to the green points.")
        wrist = parse_bands(
            "wrist_hsv",
            declare(self, "wrist_hsv", flatten_bands(WRIST_BANDS), "Wrist HSV bands (the hand model's pivot)."),
        )
        use_wrist = declare(
            self, "hand_wrist", True, "With hand_model: turn the hand about its wrist sphere (no wrist: not placed)."
        )
        self.depth_scale = declare(self, "depth_scale", 0.001, "Metres per unit of 16UC1/mono16 depth.")
        self.tolerance_ns = int(declare(self, "sync_tolerance", 0.0, "Max colour/depth stamp difference, s.") * 1e9)
        self.study = declare(
            self, "study", "multi", "Study: simulated object set (auto shape) and viewpoint pivot, multi or single."
        )
        setting = declare(self, "setting", "", "fixed or variable: with study, the viewpoint pivot ('': fixed).")
        settings_min = declare(self, "min_blob_pixels", DetectorSettings.min_blob_pixels, "Smallest blob, pixels.")
        if self.shape != "auto" and self.shape not in KINDS:
            raise ValueError(f"object_shape must be auto or one of {', '.join(KINDS)}, got {self.shape!r}")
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
        memory_s = declare(
            self, "object_memory", OBJECT_MEMORY_S, "Seconds the object's last position picks the acting hand."
        )
        shapes = {"auto": None, "none": ShapePrior()}
        self.detector = ObserverDetector(
            self.study,
            self.perception,
            hand_target(green, model=hand_model, wrist=use_wrist, wrist_bands=wrist, offset=hand_offset),
            red,
            shapes[self.shape] if self.shape in shapes else ShapePrior(self.shape, radius, length),
            DetectorSettings(min_blob_pixels=settings_min),
            memory_s,
        )
        if self.source == "depth" and self.perception == "model":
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
