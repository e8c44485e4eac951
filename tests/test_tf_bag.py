"""TF and the robot model of a real graph run (sim, two cameras, recorder), read from the bag with rosbags:
``/tf_static`` places every observer camera where its ``camera_pose`` says, ``/tf`` carries the gripper where
``/af/gripper_pose`` says at every tick, ``/robot_description`` is the robot's URDF, TFMessage has Jazzy's
type hash, and with ``use_sim_time`` on every node the log times are on the clock of the header stamps."""

from __future__ import annotations

import signal
import xml.etree.ElementTree as ET
from collections import defaultdict

import numpy as np
import pytest
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore
from scipy.spatial.transform import Rotation

from af_bag import qos, reader
from af_core import stamps, topics
from af_core.processes import wait_until
from af_frame.observers import to_observer_frame
from af_perception.scene import viewpoint_pivot
from af_sim import robot
from helpers import PYTHON

STUDY = "single"
FIXED_OBSERVER = 90
TF_TYPE = "tf2_msgs/msg/TFMessage"
SIM_TIME = ["-p", "use_sim_time:=true"]


def matrix(translation, quaternion) -> np.ndarray:
    """A homogeneous transform (4, 4) from a translation (3,) and an x, y, z, w quaternion (4,)."""
    out = np.eye(4)
    out[:3, :3] = Rotation.from_quat(quaternion).as_matrix()
    out[:3, 3] = translation
    return out


def transform_matrix(msg) -> np.ndarray:
    t, q = msg.transform.translation, msg.transform.rotation
    return matrix([t.x, t.y, t.z], [q.x, q.y, q.z, q.w])


def pose_matrix(pose) -> np.ndarray:
    p, q = pose.position, pose.orientation
    return matrix([p.x, p.y, p.z], [q.x, q.y, q.z, q.w])


def lookup(parents: dict[str, tuple[str, np.ndarray]], target: str, frame: str) -> np.ndarray:
    """``frame``'s pose in ``target`` through the tree ``{child: (parent, child in parent)}``, as tf2 composes it."""
    out = np.eye(4)
    while frame != target:
        assert frame in parents, f"no path from {frame} to {target}"
        frame, step = parents[frame]
        out = step @ out
    return out


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    """One push trial recorded with the default topics, every node with ``use_sim_time`` as ``af up`` starts them,
    read with rosbags: (bag, messages by topic, their log times by topic)."""
    from af_core import ros_env
    from af_core.processes import ProcessGroup

    tmp = tmp_path_factory.mktemp("tf")
    bag = tmp / "run"
    with ros_env.reserve_domain() as domain, ProcessGroup(tmp / "logs", env=_env(domain), grace=5.0) as group:
        recorder = group.start(
            "recorder", [PYTHON, "-m", "af_bag.recorder_node", "--ros-args", "-p", f"output:={bag}", *SIM_TIME]
        )
        for viewpoint in (topics.ACTOR_VIEWPOINT, FIXED_OBSERVER):
            group.start(
                f"camera_{viewpoint}",
                [PYTHON, "-m", "af_perception.camera_node", "--ros-args", "-p", f"viewpoint_deg:={viewpoint}",
                 "-p", f"study:={STUDY}", *SIM_TIME],
            )  # fmt: skip
        # The cameras' topics must be recorded before the first tick (camera_pose goes out with every frame).
        wanted = [f"recording {t}" for t in (topics.TF_STATIC, topics.TF, *_pose_topics())]
        assert wait_until(lambda: all(w in recorder.log_tail(200) for w in wanted), 60), recorder.log_tail(200)
        sim = group.start(
            "sim_node",
            [PYTHON, "-m", "af_sim.sim_node", "--ros-args", "-p", f"study:={STUDY}", "-p", "actions:=[push]",
             "-p", "objects:=[vertical_cylinder]", "-p", "realtime_factor:=1.0", "-p", "on_done:=exit",
             "-p", "wait_for_topics:=[/af/world_state, /af/gripper_pose, /tf]", "-p", "wait_for_counts:=[3, 1, 1]",
             "-p", "start_delay:=2.0", *SIM_TIME],
        )  # fmt: skip
        assert sim.popen.wait(timeout=120) == 0, sim.log_tail()
        wait_until(lambda: False, 3.0)  # the cameras render the last tick after the sim ended
        recorder.popen.send_signal(signal.SIGINT)
        assert recorder.popen.wait(timeout=30) == 0, recorder.log_tail()
    messages: dict[str, list] = defaultdict(list)
    log_times: dict[str, list[int]] = defaultdict(list)
    with AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as bag_reader:
        for connection, timestamp, data in bag_reader.messages():
            messages[connection.topic].append(bag_reader.deserialize(data, connection.msgtype))
            log_times[connection.topic].append(timestamp)
    return bag, messages, log_times


def _pose_topics() -> list[str]:
    return [topics.observer_topic(k, "camera_pose") for k in (topics.ACTOR_VIEWPOINT, FIXED_OBSERVER)]


def _env(domain: int) -> dict[str, str]:
    import os

    return {**os.environ, "ROS_DOMAIN_ID": str(domain)}


def static_tree(messages) -> dict[str, tuple[str, np.ndarray]]:
    """Every ``/tf_static`` transform as ``{child: (parent, child in parent)}`` (each child has one parent)."""
    tree: dict[str, tuple[str, np.ndarray]] = {}
    for msg in messages[topics.TF_STATIC]:
        for t in msg.transforms:
            assert t.child_frame_id not in tree or tree[t.child_frame_id][0] == t.header.frame_id
            tree[t.child_frame_id] = (t.header.frame_id, transform_matrix(t))
    return tree


def test_default_recording_keeps_tf_robot_model_and_clock_with_their_qos(recorded):
    bag, _, _ = recorded
    info = {t.name: t for t in reader.open_bag(bag).topics}
    for name in (topics.TF, topics.TF_STATIC, topics.ROBOT_DESCRIPTION, topics.CLOCK):
        assert name in info and info[name].message_count > 0, sorted(info)
    for name in (topics.TF_STATIC, topics.ROBOT_DESCRIPTION):
        assert qos.all_transient_local(qos.parse_profiles(info[name].offered_qos_profiles)), name
    assert info[topics.TF].type == info[topics.TF_STATIC].type == TF_TYPE
    jazzy = get_typestore(Stores.ROS2_JAZZY).hash_rihs01(TF_TYPE)
    assert info[topics.TF].type_description_hash == info[topics.TF_STATIC].type_description_hash == jazzy


def test_tf_static_places_each_observer_camera_at_its_published_pose(recorded):
    _, messages, _ = recorded
    tree = static_tree(messages)
    observer = topics.observer_name(FIXED_OBSERVER)
    optical = f"{observer}_optical"
    assert tree[observer][0] == "world" and tree[optical][0] == observer
    poses = messages[topics.observer_topic(FIXED_OBSERVER, "camera_pose")]
    assert poses and all(p.header.frame_id == observer for p in poses)
    for pose in poses:
        np.testing.assert_allclose(tree[optical][1], pose_matrix(pose.pose), atol=1e-9)
    # world -> observer_<k> is the inverse of the observer frame the detections use (af_frame.observers).
    points = np.random.default_rng(0).uniform(-1.0, 1.0, (5, 3))
    in_world = points @ tree[observer][1][:3, :3].T + tree[observer][1][:3, 3]
    seen = to_observer_frame(in_world, FIXED_OBSERVER, viewpoint_pivot(STUDY, ""))
    np.testing.assert_allclose(seen, points, atol=1e-12)
    # The actor's camera rides on its head: world -> observer_0 is static, the optical frame moves on /tf.
    actor = topics.observer_name(topics.ACTOR_VIEWPOINT)
    np.testing.assert_allclose(tree[actor][1], np.eye(4), atol=1e-12)
    moving = [t for msg in messages[topics.TF] for t in msg.transforms if t.child_frame_id == f"{actor}_optical"]
    actor_topic = topics.observer_topic(topics.ACTOR_VIEWPOINT, "camera_pose")
    actor_poses = {stamps.to_ns(p.header.stamp): pose_matrix(p.pose) for p in messages[actor_topic]}
    compared = [t for t in moving if stamps.to_ns(t.header.stamp) in actor_poses]
    assert compared, "no /tf of the head camera at a camera_pose stamp"
    for t in compared:
        np.testing.assert_allclose(transform_matrix(t), actor_poses[stamps.to_ns(t.header.stamp)], atol=1e-9)


def test_tf_carries_the_gripper_at_every_tick(recorded):
    _, messages, _ = recorded
    static = static_tree(messages)
    by_stamp: dict[int, dict[str, tuple[str, np.ndarray]]] = defaultdict(dict)
    for msg in messages[topics.TF]:
        for t in msg.transforms:
            by_stamp[stamps.to_ns(t.header.stamp)][t.child_frame_id] = (t.header.frame_id, transform_matrix(t))
    grippers = messages["/af/gripper_pose"]
    objects = {stamps.to_ns(p.header.stamp): p for p in messages["/af/object_pose"]}
    assert len(grippers) == 21, len(grippers)  # one push trial: 21 ticks
    for pose in grippers:
        when = stamps.to_ns(pose.header.stamp)
        assert when in by_stamp, f"no /tf at {when}"
        tree = {**static, **by_stamp[when]}
        np.testing.assert_allclose(lookup(tree, "world", robot.gripper_link("left")), pose_matrix(pose.pose), atol=1e-6)
        np.testing.assert_allclose(lookup(tree, "world", "object"), pose_matrix(objects[when].pose), atol=1e-9)


def test_robot_description_is_the_urdf_whose_links_are_tf_frames(recorded):
    _, messages, _ = recorded
    (description,) = messages[topics.ROBOT_DESCRIPTION]
    urdf = ET.fromstring(description.data)
    assert urdf.tag == "robot"
    movable = {j.get("name") for j in urdf.iter("joint") if j.get("type") in ("revolute", "prismatic")}
    expected = {*robot.TORSO_JOINTS, *(j for side in ("left", "right") for j in robot.arm_joints(side))}
    expected |= {j for side in ("left", "right") for j in robot.finger_joints(side)}
    assert movable == expected
    frames = set(static_tree(messages)) | {t.child_frame_id for msg in messages[topics.TF] for t in msg.transforms}
    links = {link.get("name") for link in urdf.iter("link")}
    assert links <= frames, links - frames  # every link is a TF frame, base_link a child of world
    assert static_tree(messages)[robot.BASE_LINK][0] == "world"


def test_log_times_are_on_the_clock_of_the_header_stamps(recorded):
    """With use_sim_time the recorder logs each message at the sim time it arrived: the header stamp of a tick's
    message, or the next tick's while /clock moved on first; never the wall clock (1.8e9 s away)."""
    _, messages, log_times = recorded
    clock = [stamps.to_ns(msg.clock) for msg in messages[topics.CLOCK]]
    assert clock and max(clock) > 1_000_000_000, "a trial of several seconds of sim time"
    ticks = sorted(set(clock))
    period = max(b - a for a, b in zip(ticks, ticks[1:], strict=False))
    checked = 0
    # The sim's own topics arrive at their tick's time or a tick or two later; a camera publishes its pose after
    # rendering, up to a second of sim time later on a loaded machine (what a node's receive time means).
    sim_topics = (topics.WORLD_STATE, topics.JOINT_STATES, f"{topics.NAMESPACE}/gripper_pose")
    for topic, lag in [*((t, 3 * period) for t in sim_topics), *((t, 1_000_000_000) for t in _pose_topics())]:
        assert messages[topic], topic
        for msg, logged in zip(messages[topic], log_times[topic], strict=True):
            stamp = stamps.to_ns(msg.header.stamp)
            assert stamp - period <= logged <= stamp + lag, (topic, stamp, logged)
            checked += 1
    # /clock itself is logged at (about) the time it carries.
    for value, logged in zip(clock, log_times[topics.CLOCK], strict=True):
        assert value - period <= logged <= value + 3 * period, (value, logged)
    assert max(max(times) for times in log_times.values()) < 10**6 * 10**9, "no wall-clock log time"
    assert checked > 50
