"""The simulated scene as the observer cameras see it: af_sim's world, in a pybullet client of its own.

One implementation of the scene: :class:`af_sim.world.World` builds it (robot, table, objects); this module only
poses it from a world state (joint positions and object pose) and reads the actor's head camera from it.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from af_core.topics import ACTOR_VIEWPOINT
from af_perception.geometry import ObserverGeometry, Pose, quaternion_to_matrix
from af_sim import robot
from af_sim.bullet import pybullet
from af_sim.placement import placement_centre
from af_sim.robot import START_JOINTS
from af_sim.world import TABLE_TOP_Z, World, object_spec

if TYPE_CHECKING:
    from af_perception.shapes import ShapePrior

HIDDEN_POSE = ((0.0, 0.0, -1.0), (0.0, 0.0, 0.0, 1.0))
"""Where objects not shown wait: under the floor. af_sim parks them on it behind the robot, where the far
observers see them (a red speck that the detector would take for the object when the real one hides)."""


def viewpoint_pivot(study: str = "multi", setting: str | None = None) -> np.ndarray:
    """The pivot of the viewpoints (3,), world m: on af_sim's table top where ``study`` sets its objects in
    ``setting`` (:func:`af_sim.placement.placement_centre`: multi fixed (0.516, 0), multi variable and single
    (0.47, 0)).

    The observers thus stand around the objects, and each sees them where the actor's head camera does. Turned
    about a point 4.6 cm behind them, the scene came 9 cm nearer the observer at 180 degrees, and the hand's
    first samples of a push left the top of six of the twelve images (no sample before the vicinity entry)."""
    return np.array([*placement_centre(study, setting), TABLE_TOP_Z])


def object_prior(object_type: str, study: str = "multi") -> ShapePrior:
    """The detector's shape prior for af_sim's object ``object_type`` (its kind, radius and length)."""
    from af_perception.shapes import ShapePrior  # the numba kernels: not for the scene's other readers

    spec = object_spec(object_type, study)
    return ShapePrior(spec.name, spec.radius, spec.length)


class SimScene:
    """af_sim's world in its own DIRECT pybullet client, posed by :meth:`apply`; use as a context manager.

    ``study`` picks the object bodies ("multi": the 2.89 cm vertical cylinder; "single": the 3 cm one); with
    ``setting`` (fixed|variable, None: the study's fixed position) it places the viewpoints
    (:func:`viewpoint_pivot`).
    """

    def __init__(self, study: str = "multi", setting: str | None = None):
        self.world = World(START_JOINTS)
        self.study = study
        object_spec("sphere", study)  # validates ``study`` with af_sim's own message
        self.geometry = ObserverGeometry(self.head_camera_pose(), viewpoint_pivot(study, setting))
        self._shown: int | None = None
        for body in self.world.objects.values():
            self._place(body, *HIDDEN_POSE)

    @property
    def client(self) -> int:
        return self.world.client

    def apply(self, joint_names: Sequence[str], joint_positions: Sequence[float], object_type: str, object_pose):
        """Pose the robot (joints by name) and show ``object_type`` at ``object_pose`` = (position (3,),
        quaternion (4,) x, y, z, w); other objects stay parked off the table. Unknown names raise ``ValueError``."""
        if len(joint_names) != len(joint_positions):
            raise ValueError(f"{len(joint_names)} joint names but {len(joint_positions)} joint positions")
        unknown = sorted(set(joint_names) - set(self.world.joint_index))
        if unknown:
            raise ValueError(f"unknown joints {unknown}; the robot has {', '.join(self.world.joint_names)}")
        key = (self.study, object_type)
        if key not in self.world.objects:
            raise ValueError(f"unknown object type {object_type!r} in study {self.study!r}")
        self.world.set_joints(dict(zip(joint_names, (float(v) for v in joint_positions), strict=True)))
        body = self.world.objects[key]
        if self._shown is not None and self._shown != body:
            self._place(self._shown, *HIDDEN_POSE)
        position, quaternion = object_pose
        self._place(body, position, quaternion)
        self._shown = body

    def head_camera_pose(self) -> Pose:
        """The head camera's optical frame as the robot stands now (see :meth:`apply`), in the world frame."""
        position, quaternion = self.world.link_pose(robot.HEAD_CAMERA_OPTICAL_LINK)
        return Pose(np.asarray(position, dtype=float), quaternion_to_matrix(quaternion))

    def camera_poses(self, viewpoint_deg: int, follow_head: bool = True) -> tuple[Pose, Pose]:
        """Viewpoint ``viewpoint_deg``'s optical frame now: (in the world frame, to render from; in the observer's
        frame, for the detector).

        Viewpoint 0 with ``follow_head`` is the actor's own head camera, which moves with the torso in every action
        (the observer frame of viewpoint 0 is the world frame). Every other viewpoint, and 0 without
        ``follow_head``, is fixed: the head camera's start pose turned about the pivot.
        """
        if follow_head and viewpoint_deg == ACTOR_VIEWPOINT:
            pose = self.head_camera_pose()
            return pose, pose
        return self.geometry.camera_pose(viewpoint_deg), self.geometry.optical_in_observer()

    def _place(self, body: int, position, quaternion) -> None:
        pybullet.resetBasePositionAndOrientation(
            body, [float(v) for v in position], [float(v) for v in quaternion], physicsClientId=self.client
        )

    def close(self) -> None:
        self.world.close()

    def __enter__(self) -> SimScene:
        return self

    def __exit__(self, *exc_info) -> None:
        self.close()
