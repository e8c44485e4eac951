"""One observer's simulated RGB-D camera: mirrors each ``/af/world_state`` into its own pybullet client, renders
it and publishes ``/af/observer_<k>/color/image_raw`` (rgb8), ``depth/image_raw`` (32FC1, m) and
``camera_info``, and ``camera_pose`` (the optical frame in the observer frame, ``geometry_msgs/PoseStamped``), all
stamped with the world state's stamp. Viewpoint 0 is the actor's own head camera and moves with its torso
(``follow_head``); the other observers stand still. The depth image is what the ``sensor`` profile measures
(:mod:`af_perception.sensor`; ``kinect`` by default, ``ideal`` for the exact rendered depth), its noise seeded by
``sensor_seed``, the trial, the tick and the viewpoint.

TF: the camera knows where it stands, so it publishes its frames (REP 103; the optical frame z forward, x right,
y down): ``world`` -> ``observer_<k>`` (the levelled observer frame the detections use) and ``observer_<k>`` ->
``observer_<k>_optical`` (what ``camera_pose`` says) on ``/tf_static``, transient local. The actor's head camera
(viewpoint 0 with ``follow_head``) moves, so its ``observer_0`` -> ``observer_0_optical`` goes on ``/tf`` with every
rendered frame instead.

Lockstep contract with the sim node: ``camera_info`` is published last, after both images and the pose of a
tick, with exactly the world state's stamp; a sim node in lockstep mode waits for it before the next tick.
"""

from __future__ import annotations

import numpy as np
from geometry_msgs.msg import PoseStamped
from rclpy.node import Node
from rclpy.qos import QoSProfile, qos_profile_sensor_data
from scipy.spatial.transform import Rotation
from sensor_msgs.msg import CameraInfo, Image

from af_core import node as af_node
from af_core import topics
from af_core.tf import LATCHED_QOS, TF_QOS, transform_stamped
from af_msgs.msg import WorldState
from af_perception import camera as camera_model
from af_perception.camera_declaration import CAMERA
from af_perception.geometry import Pose
from af_perception.messages import camera_info, numpy_to_image, pose_message, pose_tuple
from af_perception.render import Renderer
from af_perception.scene import SimScene
from af_perception.sensor import measure, sensor_rng
from tf2_msgs.msg import TFMessage


class CameraNode(Node):
    def __init__(self, name: str = CAMERA.node_name):
        super().__init__(name)
        values = af_node.declare_parameters(self, CAMERA)
        viewpoint, downsample, study = values["viewpoint_deg"], values["downsample"], values["study"]
        setting, world_topic = values["setting"], values["world_state_topic"]
        self.follow_head, self.sensor, self.sensor_seed = values["follow_head"], values["sensor"], values["sensor_seed"]
        self.viewpoint = viewpoint
        self.camera = camera_model.kinect(downsample)
        self.scene = SimScene(study, setting)
        self.renderer = Renderer(self.scene.client, self.camera)
        self.frame_id = f"{topics.observer_name(viewpoint)}_optical"
        self.dropped = 0

        def own(leaf: str) -> str:  # relative: the node's namespace moves it (af_core.topics.relative)
            return topics.relative(topics.observer_topic(viewpoint, leaf))

        self.color_pub = self.create_publisher(Image, own("color/image_raw"), qos_profile_sensor_data)
        self.depth_pub = self.create_publisher(Image, own("depth/image_raw"), qos_profile_sensor_data)
        self.pose_pub = self.create_publisher(PoseStamped, own("camera_pose"), qos_profile_sensor_data)
        self.info_pub = self.create_publisher(CameraInfo, own("camera_info"), qos_profile_sensor_data)
        self.moving = self.follow_head and viewpoint == topics.ACTOR_VIEWPOINT
        self.tf_pub = self.create_publisher(TFMessage, topics.TF, TF_QOS) if self.moving else None
        self._publish_static_frames()
        self.create_subscription(WorldState, world_topic, self.on_world_state, QoSProfile(depth=10))
        moving = " (on the actor's head)" if self.moving else ""
        self.get_logger().info(
            f"viewpoint {viewpoint} deg{moving}, {self.camera.width}x{self.camera.height}, {self.sensor} sensor, "
            f"listening on {world_topic}"
        )

    def _transform(self, parent: str, child: str, pose: Pose, stamp):
        quaternion = Rotation.from_matrix(np.asarray(pose.rotation)).as_quat()
        return transform_stamped(parent, child, pose.position, quaternion, stamp)

    def _publish_static_frames(self) -> None:
        observer = topics.observer_name(self.viewpoint)
        now = self.get_clock().now().to_msg()
        frames = [self._transform("world", observer, self.scene.geometry.observer_pose(self.viewpoint), now)]
        if not self.moving:
            _, in_observer = self.scene.camera_poses(self.viewpoint, self.follow_head)
            frames.append(self._transform(observer, self.frame_id, in_observer, now))
        self.tf_static_pub = self.create_publisher(TFMessage, topics.TF_STATIC, LATCHED_QOS)
        self.tf_static_pub.publish(TFMessage(transforms=frames))

    def on_world_state(self, msg: WorldState) -> None:
        try:
            self.scene.apply(msg.joint_names, msg.joint_positions, msg.object_type, pose_tuple(msg.object_pose))
        except ValueError as error:
            self.dropped += 1
            self.get_logger().warning(
                f"dropped world state ({self.dropped} so far): {error}", throttle_duration_sec=5.0
            )
            return
        in_world, in_observer = self.scene.camera_poses(self.viewpoint, self.follow_head)
        image = self.renderer.render(in_world)
        rng = sensor_rng(self.sensor_seed, msg.trial_id, msg.tick, self.viewpoint)
        depth = measure(image.depth, self.camera, self.sensor, rng)
        stamp = msg.header.stamp
        self.color_pub.publish(numpy_to_image(image.rgb, "rgb8", stamp, self.frame_id))
        self.depth_pub.publish(numpy_to_image(depth, "32FC1", stamp, self.frame_id))
        self.pose_pub.publish(pose_message(in_observer, stamp, topics.observer_name(self.viewpoint)))
        if self.tf_pub is not None:
            observer = topics.observer_name(self.viewpoint)
            self.tf_pub.publish(TFMessage(transforms=[self._transform(observer, self.frame_id, in_observer, stamp)]))
        self.info_pub.publish(camera_info(self.camera, stamp, self.frame_id))

    def destroy_node(self):
        self.scene.close()
        return super().destroy_node()


def main(args=None) -> int:
    return af_node.run(CameraNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
