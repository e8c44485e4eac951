"""The detector node drops bad input with a counted, logged reason and keeps detecting good input."""

from functools import partial

import numpy as np
from builtin_interfaces.msg import Time
from rclpy.qos import QoSProfile, qos_profile_sensor_data
from sensor_msgs.msg import CameraInfo, Image

from af_core.processes import wait_until
from af_msgs.msg import Detection
from af_perception.camera import kinect
from af_perception.messages import camera_info, numpy_to_image
from helpers import PYTHON, probe_node, spin_until

LEVEL_CAMERA = "0 0 1 -0.5 0.5 -0.5 0.5"
"""Optical frame 1 m above the origin looking along +x, not pitched (a real camera's static transform)."""


def start_detector(processes, viewpoint: int, *parameters: str):
    """The detector node of ``viewpoint`` with ``parameters`` (``name:=value`` each)."""
    options = [v for parameter in (f"viewpoint_deg:={viewpoint}", *parameters) for v in ("-p", parameter)]
    return processes.start("detector", [PYTHON, "-m", "af_perception.detector_node", "--ros-args", *options])


def _frames(camera, stamp):
    """A red square at 0.8 m in grey, as rgb8 and 32FC1."""
    rgb = np.full((camera.height, camera.width, 3), 200, np.uint8)
    depth = np.full((camera.height, camera.width), np.inf, np.float32)
    rgb[50:60, 70:80] = (220, 10, 10)
    depth[50:60, 70:80] = 0.8
    return rgb, depth


def test_bad_input_is_logged_counted_and_survived(processes, rclpy_context):
    detector = start_detector(processes, -90, "object_shape:=none", f"camera_pose:={LEVEL_CAMERA}")
    node, executor = probe_node(rclpy_context, "bad_input_test")
    color = node.create_publisher(Image, "/af/observer_m90/color/image_raw", qos_profile_sensor_data)
    depth = node.create_publisher(Image, "/af/observer_m90/depth/image_raw", qos_profile_sensor_data)
    info = node.create_publisher(CameraInfo, "/af/observer_m90/camera_info", qos_profile_sensor_data)
    received = []
    node.create_subscription(Detection, "/af/observer_m90/detections", received.append, QoSProfile(depth=50))

    spin = partial(spin_until, executor)

    matched = [color, depth, info]
    assert spin(lambda: all(p.get_subscription_count() for p in matched), 60), detector.log_tail()
    camera = kinect(4)
    counter = [0]

    def send(rgb, depth_image, color_encoding="rgb8"):
        counter[0] += 1
        stamp = Time(sec=counter[0])
        color.publish(numpy_to_image(rgb, color_encoding, stamp, "observer_m90_optical"))
        depth.publish(numpy_to_image(depth_image, "32FC1", stamp, "observer_m90_optical"))
        info.publish(camera_info(camera, stamp, "observer_m90_optical"))
        spin(lambda: False, 0.1)

    rgb, depth_image = _frames(camera, 0)
    send(rgb, depth_image, "bgr8")  # legal: swapped channels, the red square turns blue and is not seen
    grey = np.full((camera.height, camera.width, 3), 7, np.uint8)
    wrong = numpy_to_image(grey, "rgb8", Time(sec=100), "f")
    wrong.encoding, wrong.step, wrong.data = "mono8", camera.width, grey[:, :, 0].tobytes()
    for _ in range(2):
        color.publish(wrong)
        depth.publish(numpy_to_image(depth_image, "32FC1", Time(sec=100), "f"))
        info.publish(camera_info(camera, Time(sec=100), "f"))
        spin(lambda: False, 0.1)
    send(rgb, depth_image[:-1])  # depth one row short
    nan_depth = depth_image.copy()
    nan_depth[:10] = np.nan
    send(rgb, nan_depth)
    assert wait_until(
        lambda: all(word in detector.log_tail(50) for word in ("wrong_encoding", "size_mismatch", "invalid_depth")),
        timeout=20,
    ), detector.log_tail(50)
    assert detector.running(), detector.log_tail()

    def good_detection():
        return any(m.object_visible and abs(m.object.x - 0.8) < 0.01 for m in received)

    for _ in range(20):
        send(rgb, depth_image)
        if spin(good_detection, 1.0):
            break
    assert good_detection(), (received, detector.log_tail())
    message = next(m for m in received if m.object_visible)
    assert message.header.frame_id == "observer_m90" and message.source == "depth" and message.viewpoint_deg == -90
    assert not message.hand_visible and np.isnan(message.hand.x) and message.hand_pixels == 0
    assert detector.running(), detector.log_tail()
    node.destroy_node()


def test_a_moving_camera_s_pose_arrives_with_each_image(processes, rclpy_context):
    # camera_pose_topic: the pose each image was taken from (viewpoint 0 rides on the actor's head); images wait
    # for their pose, and each detection is placed with the pose of its own stamp.
    from geometry_msgs.msg import PoseStamped

    from af_perception.geometry import Pose
    from af_perception.messages import pose_message

    # On the sim's clock as af up starts it (use_sim_time), with no /clock at all: its clock stands at 0, and it
    # still detects every frame (it stamps with the input's stamps, its heartbeat is on the steady clock).
    detector = start_detector(
        processes, 0, "object_shape:=none", "camera_pose_topic:=/af/observer_0/camera_pose", "use_sim_time:=true"
    )
    node, executor = probe_node(rclpy_context, "moving_camera_test")
    pubs = {
        leaf: node.create_publisher(kind, f"/af/observer_0/{leaf}", qos_profile_sensor_data)
        for leaf, kind in (("color/image_raw", Image), ("depth/image_raw", Image), ("camera_info", CameraInfo),
                           ("camera_pose", PoseStamped))
    }  # fmt: skip
    received = []
    node.create_subscription(Detection, "/af/observer_0/detections", received.append, QoSProfile(depth=50))

    spin = partial(spin_until, executor)

    assert spin(lambda: all(p.get_subscription_count() for p in pubs.values()), 60), detector.log_tail()
    camera = kinect(4)
    rgb, depth_image = _frames(camera, 0)
    level = Pose.from_xyz_quaternion([float(v) for v in LEVEL_CAMERA.split()])
    poses = {1: level, 2: Pose(level.position + [0.0, 0.5, 0.0], level.rotation)}  # moved 0.5 m to the left

    def send(second, pose_first):
        stamp = Time(sec=second)
        pose = pose_message(poses[second % 2 + 1], stamp, "observer_0")
        if pose_first:
            pubs["camera_pose"].publish(pose)
        pubs["color/image_raw"].publish(numpy_to_image(rgb, "rgb8", stamp, "observer_0_optical"))
        pubs["depth/image_raw"].publish(numpy_to_image(depth_image, "32FC1", stamp, "observer_0_optical"))
        pubs["camera_info"].publish(camera_info(camera, stamp, "observer_0_optical"))
        if not pose_first:  # images that came before their pose wait for it
            spin(lambda: False, 0.2)
            pubs["camera_pose"].publish(pose)
        spin(lambda: any(m.header.stamp.sec == second for m in received), 1.0)

    for second in range(1, 21):
        send(second, pose_first=second % 4 != 0)
        by_pose = {k: [m for m in received if m.header.stamp.sec % 2 + 1 == k] for k in poses}
        if all(len(v) >= 2 for v in by_pose.values()) and any(m.header.stamp.sec % 4 == 0 for m in received):
            break
    assert all(len(v) >= 2 for v in by_pose.values()), (received, detector.log_tail())
    assert all(m.object_visible and abs(m.object.x - 0.8) < 0.01 for m in received), received
    ys = {k: {round(m.object.y, 6) for m in messages} for k, messages in by_pose.items()}
    assert len(ys[1]) == len(ys[2]) == 1, ys  # every image placed with its own pose, late poses included
    assert abs(ys[2].pop() - ys[1].pop() - 0.5) < 1e-6
    node.destroy_node()


def test_the_thesis_detector_publishes_closest_points_and_its_placeholder(processes, rclpy_context):
    detector = start_detector(processes, 60, "perception:=thesis", f"camera_pose:={LEVEL_CAMERA}")
    node, executor = probe_node(rclpy_context, "thesis_mode_test")
    pubs = [
        node.create_publisher(kind, f"/af/observer_60/{leaf}", qos_profile_sensor_data)
        for leaf, kind in (("color/image_raw", Image), ("depth/image_raw", Image), ("camera_info", CameraInfo))
    ]
    received = []
    node.create_subscription(Detection, "/af/observer_60/detections", received.append, QoSProfile(depth=50))
    spin = partial(spin_until, executor)
    assert spin(lambda: all(p.get_subscription_count() for p in pubs), 60), detector.log_tail()
    camera = kinect(4)
    rgb, depth_image = _frames(camera, 0)
    for second in range(1, 21):
        stamp = Time(sec=second)
        pubs[0].publish(numpy_to_image(rgb, "rgb8", stamp, "observer_60_optical"))
        pubs[1].publish(numpy_to_image(depth_image, "32FC1", stamp, "observer_60_optical"))
        pubs[2].publish(camera_info(camera, stamp, "observer_60_optical"))
        if spin(lambda: received, 1.0):
            break
    assert received, detector.log_tail()
    message = received[0]
    # The red square's nearest point (it faces the camera 0.8 m ahead); the unseen gripper at the origin, usable.
    assert message.object_visible and abs(message.object.x - 0.8) < 1e-3 and message.object_pixels == 25
    assert message.hand_visible and (message.hand.x, message.hand.y, message.hand.z) == (0.0, 0.0, 0.0)
    assert "thesis detector" in detector.log_tail()
    node.destroy_node()
