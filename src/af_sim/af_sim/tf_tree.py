"""The TF tree of the simulated scene, as robot_state_publisher would give it: one transform per URDF joint.

No rclpy here: the sim node turns :class:`Transform` values into ``geometry_msgs/TransformStamped``.
Frames: ``world`` (REP 103, the simulator's frame) -> ``base_link`` (the robot's root, REP 105) -> every link
through its joint; the object is ``object``, a child of ``world``. Fixed joints never move, so they go on
``/tf_static`` once; revolute and prismatic joints and the object go on ``/tf`` every tick.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

WORLD_FRAME = "world"
OBJECT_FRAME = "object"


@dataclass(frozen=True)
class Joint:
    name: str
    kind: str
    parent: str
    child: str


@dataclass(frozen=True)
class Transform:
    """``child``'s pose in ``parent``: translation (3,) m, rotation quaternion (4,) x, y, z, w."""

    parent: str
    child: str
    translation: np.ndarray
    rotation: np.ndarray


def joints(urdf_text: str) -> list[Joint]:
    """The joints of a URDF in document order; raises ``ValueError`` for text that is not a robot."""
    root = ET.fromstring(urdf_text)
    if root.tag != "robot":
        raise ValueError(f"not a URDF: root element <{root.tag}>, expected <robot>")
    return [
        Joint(j.get("name"), j.get("type"), j.find("parent").get("link"), j.find("child").get("link"))
        for j in root.iter("joint")
    ]


def root_link(tree: list[Joint]) -> str:
    """The one link that is no joint's child."""
    children = {j.child for j in tree}
    roots = {j.parent for j in tree} - children
    if len(roots) != 1:
        raise ValueError(f"a URDF tree has one root link, found {sorted(roots)}")
    return roots.pop()


def joint_transforms(tree: list[Joint], link_poses: dict[str, tuple], moving: bool) -> list[Transform]:
    """Parent-to-child transforms of the moving (revolute, prismatic) or the fixed joints, from the world pose
    ``(position (3,), quaternion (4,) x, y, z, w)`` of every link; one batched rotation for all joints (a
    rotation object per joint cost 9 ms a tick)."""
    chosen = [j for j in tree if (j.kind != "fixed") == moving]
    parent_position = np.array([link_poses[j.parent][0] for j in chosen], dtype=float)  # (N, 3)
    child_position = np.array([link_poses[j.child][0] for j in chosen], dtype=float)  # (N, 3)
    inverse = Rotation.from_quat(np.array([link_poses[j.parent][1] for j in chosen], dtype=float)).inv()
    translation = inverse.apply(child_position - parent_position)  # (N, 3)
    rotation = (inverse * Rotation.from_quat(np.array([link_poses[j.child][1] for j in chosen]))).as_quat()
    return [Transform(j.parent, j.child, translation[k], rotation[k]) for k, j in enumerate(chosen)]
