"""The detector node's parameters and topics (ROS-free; the ``detector`` node kind in ``af.nodes``)."""

from __future__ import annotations

from af_core import topics
from af_core.declaration import Check, NodeKind, Parameter, Topic, Topics, Values, at_least, one_of
from af_core.study import SETTINGS, STUDIES
from af_perception.camera_declaration import IMAGE, VIEWPOINT
from af_perception.names import (
    GREEN_BANDS,
    MIN_BLOB_PIXELS,
    OBJECT_MEMORY_S,
    PERCEPTIONS,
    RED_BANDS,
    SHAPE_KINDS,
    SOURCES,
    WRIST_BANDS,
)

HSV_BANDS = Check(
    lambda values: bool(values) and len(values) % 6 == 0 and all(0 <= v <= 255 for v in values),
    "6 numbers per HSV band (h s v low, h s v high; 0..255)",
)


def flatten_bands(bands) -> list[int]:
    """HSV bands as the flat parameter ``[h, s, v, h, s, v, ...]`` (low then high of each band)."""
    return [int(v) for low, high in bands for v in (*low, *high)]


def _observer_topic(leaf: str):
    return lambda values: topics.relative(topics.observer_topic(values["viewpoint_deg"], leaf))


def _topics(values: Values) -> Topics:
    subscribes = []
    if values["source"] == "sim" or values["object_shape"] == "auto":
        subscribes.append(Topic(values["world_state_topic"], "af_msgs/msg/WorldState"))
    if values["source"] == "depth":
        subscribes += [
            Topic(values["color_topic"], IMAGE),
            Topic(values["depth_topic"], IMAGE),
            Topic(values["camera_info_topic"], "sensor_msgs/msg/CameraInfo"),
        ]
        if values["camera_pose_topic"]:
            subscribes.append(Topic(values["camera_pose_topic"], "geometry_msgs/msg/PoseStamped"))
    return Topics((Topic(values["detections_topic"], "af_msgs/msg/Detection"),), tuple(subscribes))


DETECTOR = NodeKind(
    name="detector",
    package="af_perception",
    executable="detector_node",
    node_name="detector_node",
    node_class="af_perception.detector_node:DetectorNode",
    parameters=(
        Parameter("viewpoint_deg", int, 0, "Observer viewpoint, degrees (names the topics and the frame).", VIEWPOINT),
        Parameter("source", str, "depth", "depth: colour blobs in RGB-D images; sim: ground truth.", one_of(*SOURCES)),
        Parameter(
            "perception",
            str,
            "model",
            "Depth detector: model (shape priors, hand model) or thesis (closest points).",
            one_of(*PERCEPTIONS),
        ),
        Parameter("color_topic", str, _observer_topic("color/image_raw"), "rgb8/bgr8 input."),
        Parameter("depth_topic", str, _observer_topic("depth/image_raw"), "32FC1 (m) or 16UC1 (mm) input."),
        Parameter("camera_info_topic", str, _observer_topic("camera_info"), "Intrinsics."),
        Parameter("detections_topic", str, _observer_topic("detections"), "Output topic."),
        Parameter(
            "world_state_topic", str, topics.relative(topics.WORLD_STATE), "WorldState (sim source, auto shape)."
        ),
        Parameter(
            "frame_id",
            str,
            lambda values: topics.observer_name(values["viewpoint_deg"]),
            "Frame of the published positions.",
        ),
        Parameter(
            "camera_pose",
            str,
            "",
            "Optical frame in the output frame (z up), 'x y z qx qy qz qw'; empty: the simulated viewpoint.",
        ),
        Parameter(
            "camera_pose_topic",
            str,
            "",
            "PoseStamped of the optical frame in the output frame per image stamp (a moving camera); "
            "empty: the fixed camera_pose.",
        ),
        Parameter("red_hsv", list[int], flatten_bands(RED_BANDS), "Object HSV bands.", HSV_BANDS),
        Parameter("green_hsv", list[int], flatten_bands(GREEN_BANDS), "Hand HSV bands.", HSV_BANDS),
        Parameter(
            "object_shape",
            str,
            "auto",
            f"auto (from world state) or one of {', '.join(SHAPE_KINDS)}.",
            one_of("auto", *SHAPE_KINDS),
        ),
        Parameter("object_radius", float, 0.0289, "Object radius, m (shapes other than auto)."),
        Parameter("object_length", float, 0.13, "Cylinder length, m (shapes other than auto)."),
        Parameter("hand_offset", float, 0.0, "Push the hand estimate back along the ray by this, m."),
        Parameter("hand_model", bool, True, "Fit af_sim's palm-and-fingers model to the green points."),
        Parameter(
            "wrist_hsv", list[int], flatten_bands(WRIST_BANDS), "Wrist HSV bands (the hand model's pivot).", HSV_BANDS
        ),
        Parameter(
            "hand_wrist", bool, True, "With hand_model: turn the hand about its wrist sphere (no wrist: not placed)."
        ),
        Parameter("depth_scale", float, 0.001, "Metres per unit of 16UC1/mono16 depth."),
        Parameter("sync_tolerance", float, 0.0, "Max colour/depth stamp difference, s."),
        Parameter(
            "study",
            str,
            "multi",
            "Study: simulated object set (auto shape) and viewpoint pivot, multi or single.",
            one_of(*STUDIES),
        ),
        Parameter(
            "setting", str, "", "fixed or variable: with study, the viewpoint pivot ('': fixed).", one_of("", *SETTINGS)
        ),
        Parameter("min_blob_pixels", int, MIN_BLOB_PIXELS, "Smallest blob, pixels."),
        Parameter(
            "object_memory",
            float,
            OBJECT_MEMORY_S,
            "Seconds the object's last position picks the acting hand.",
            at_least(0.0),
        ),
    ),
    topics_of=_topics,
)
