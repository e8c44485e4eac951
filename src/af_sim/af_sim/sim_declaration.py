"""The sim node's parameters and topics (ROS-free; registered as the ``sim`` node kind in ``af.nodes``)."""

from __future__ import annotations

from af_core import names, topics
from af_core.declaration import (
    Check,
    NodeKind,
    Parameter,
    Topic,
    Topics,
    Values,
    above,
    at_least,
    distinct_names,
    one_of,
    viewpoint_list,
)
from af_core.study import ACTIONS, OBJECT_TYPES, SETTINGS, STUDY_ACTIONS, STUDY_OBJECTS

GRIPPER_POSE = f"{topics.NAMESPACE}/gripper_pose"
OBJECT_POSE = f"{topics.NAMESPACE}/object_pose"
LOCKSTEP_ACKS = ("camera_info", "detections")
ACK_TYPES = {"camera_info": "sensor_msgs/msg/CameraInfo", "detections": "af_msgs/msg/Detection"}
TF_TYPE = "tf2_msgs/msg/TFMessage"

PUBLISHES = (
    Topic(topics.CLOCK, "rosgraph_msgs/msg/Clock"),
    Topic(topics.relative(topics.WORLD_STATE), "af_msgs/msg/WorldState"),
    Topic(topics.relative(topics.JOINT_STATES), "sensor_msgs/msg/JointState"),
    Topic(topics.relative(GRIPPER_POSE), "geometry_msgs/msg/PoseStamped"),
    Topic(topics.relative(OBJECT_POSE), "geometry_msgs/msg/PoseStamped"),
    Topic(topics.relative(topics.TRIAL_EVENTS), "af_msgs/msg/TrialEvent"),
    Topic(topics.ROBOT_DESCRIPTION, "std_msgs/msg/String"),
    Topic(topics.TF, TF_TYPE),
    Topic(topics.TF_STATIC, TF_TYPE),
)


def _topics(values: Values) -> Topics:
    ack = values["lockstep_ack"]
    acks = tuple(
        Topic(topics.relative(topics.observer_topic(k, ack)), ACK_TYPES[ack]) for k in values["lockstep_cameras"]
    )
    return Topics(PUBLISHES, acks)


SIM = NodeKind(
    name="sim",
    package="af_sim",
    executable="sim_node",
    node_name="sim_node",
    parameters=(
        Parameter("study", str, "single", "single or multi (object study)", one_of(*STUDY_ACTIONS)),
        Parameter(
            "setting",
            str,
            "",
            "fixed or variable; empty: the study's default for each action",
            one_of("", *SETTINGS),
        ),
        Parameter(
            "actions",
            list[str],
            lambda values: list(STUDY_ACTIONS[values["study"]]),
            "the actions to run, like [push, poke]; by default all of the study's",
            distinct_names(ACTIONS),
        ),
        Parameter(
            "objects",
            list[str],
            lambda values: list(STUDY_OBJECTS[values["study"]]),
            "the objects to use, like [sphere]; by default all of the study's",
            distinct_names(OBJECT_TYPES),
        ),
        Parameter("trials_per_combination", int, 1, "trials of every (action, object) pair", at_least(1)),
        Parameter("seed", int, 0, "trial k draws its angle and position from seed + k", at_least(0)),
        Parameter(
            "first_trial_id",
            int,
            1,
            "id of the first trial (a schedule run in parts keeps ids and draws unique)",
            at_least(1),
        ),
        Parameter("shuffle", bool, False, "run the schedule in a random order drawn from the seed"),
        Parameter("on_done", str, "idle", "after the schedule: idle (keep serving) or exit", one_of("idle", "exit")),
        Parameter(
            "lockstep_cameras",
            list[int],
            [],
            "viewpoints (degrees) whose acknowledgement each tick waits for, like [0, 30]; empty: free run",
            viewpoint_list(empty=True),
            read_only=False,
        ),
        Parameter(
            "lockstep_ack",
            str,
            "camera_info",
            "what acknowledges a tick: camera_info or detections",
            one_of(*LOCKSTEP_ACKS),
        ),
        Parameter("camera_timeout", float, 2.0, "seconds to wait for a camera before a missing frame", above(0.0)),
        Parameter("realtime_factor", float, 1.0, "free run: sim seconds per wall second (0: max)", at_least(0.0)),
        Parameter(
            "start_delay", float, 1.0, "wall seconds before the first trial (lets subscribers match)", at_least(0.0)
        ),
        Parameter(
            "wait_for_topics",
            list[str],
            [],
            "start only once each of these publishers has matched wait_for_counts subscriptions "
            "(names as the graph has them: in the node's namespace, remapped)",
            Check(
                lambda given: all(name.startswith("/") for name in given),
                f"fully qualified names of topics the sim publishes (in the root namespace "
                f"{', '.join(names.resolve(t.name) for t in PUBLISHES)})",
            ),
            read_only=False,
        ),
        Parameter(
            "wait_for_counts",
            list[int],
            [],
            "the subscriptions each of wait_for_topics waits for, in the same order",
            Check(lambda counts: all(n >= 0 for n in counts), "counts >= 0"),
            read_only=False,
        ),
    ),
    topics_of=_topics,
)
