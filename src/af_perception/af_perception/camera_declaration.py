"""The camera node's parameters and topics (ROS-free; the ``camera`` node kind in ``af.nodes``)."""

from __future__ import annotations

from af_core import topics
from af_core.declaration import Check, NodeKind, Parameter, Topic, Topics, Values, one_of
from af_core.study import SETTINGS, STUDIES
from af_perception.names import DEFAULT_DOWNSAMPLE, DEFAULT_SENSOR, SENSORS

IMAGE = "sensor_msgs/msg/Image"
TF_TYPE = "tf2_msgs/msg/TFMessage"
VIEWPOINT = Check(
    lambda k: topics.canonical_viewpoint(k) == k and k in topics.VIEWPOINTS_DEG,
    f"one of {sorted(topics.VIEWPOINTS_DEG)}",
)
"""One observer's viewpoint in degrees, as its topics name it (-90, not 270)."""


def _topics(values: Values) -> Topics:
    k = values["viewpoint_deg"]
    publishes = [
        Topic(topics.relative(topics.observer_topic(k, "color/image_raw")), IMAGE),
        Topic(topics.relative(topics.observer_topic(k, "depth/image_raw")), IMAGE),
        Topic(topics.relative(topics.observer_topic(k, "camera_pose")), "geometry_msgs/msg/PoseStamped"),
        Topic(topics.relative(topics.observer_topic(k, "camera_info")), "sensor_msgs/msg/CameraInfo"),
        Topic(topics.TF_STATIC, TF_TYPE),
    ]
    if k == topics.ACTOR_VIEWPOINT and values["follow_head"]:
        publishes.append(Topic(topics.TF, TF_TYPE))  # the head camera moves with the head
    return Topics(tuple(publishes), (Topic(values["world_state_topic"], "af_msgs/msg/WorldState"),))


CAMERA = NodeKind(
    name="camera",
    package="af_perception",
    executable="camera_node",
    node_name="camera_node",
    node_class="af_perception.camera_node:CameraNode",
    parameters=(
        Parameter("viewpoint_deg", int, 0, "Observer viewpoint, degrees (multiple of 30).", VIEWPOINT),
        Parameter(
            "downsample",
            int,
            DEFAULT_DOWNSAMPLE,
            "Kinect image (640x480) down-sampling factor.",
            Check(lambda n: 1 <= n <= 32, "in 1..32"),
        ),
        Parameter(
            "study",
            str,
            "multi",
            "Study: its object set (multi: 2.89 cm cylinder; single: 3 cm) and the pivot of the viewpoints.",
            one_of(*STUDIES),
        ),
        Parameter(
            "setting",
            str,
            "",
            "fixed or variable: with study, the pivot of the viewpoints ('': fixed).",
            one_of("", *SETTINGS),
        ),
        Parameter("world_state_topic", str, topics.relative(topics.WORLD_STATE), "WorldState input topic."),
        Parameter(
            "follow_head", bool, True, "Viewpoint 0 only: render from the actor's head as it moves (false: fixed)."
        ),
        Parameter(
            "sensor",
            str,
            DEFAULT_SENSOR,
            "Depth sensor: kinect (noise, holes) or ideal (exact).",
            one_of(*SENSORS),
        ),
        Parameter("sensor_seed", int, 0, "Seed of the sensor noise (with trial, tick)."),
    ),
    topics_of=_topics,
)
