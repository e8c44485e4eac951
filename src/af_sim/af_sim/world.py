"""The pybullet world: floor, table, robot and the red objects, in one DIRECT client that is reset, not rebuilt.

Geometry (world frame REP 103, metres): the robot's pedestal stands at the origin; the table top is at
:data:`TABLE_TOP_Z` = 1.015 m, chosen so that the 13 cm vertical cylinder standing on it has its centre at the
thesis's z = 1.08 m. Every object rests on the table, so the sphere's and the horizontal cylinder's centres are
at 1.015 + 0.0289 = 1.0439 m (the thesis quotes 1.08 for all objects; we keep the table, not the number).

Objects are solid wood-like bodies (density 400 kg/m^3) with lateral friction 0.5 against a table of friction
0.5, rolling friction 2e-3 and spinning (1e-3) friction and no restitution. Their body frame has z up at rest; the
horizontal cylinder's axis is its body x axis (so with yaw 0 the round end faces the robot, axis along world x).
"""

from __future__ import annotations

import math
import tempfile
from dataclasses import dataclass

import numpy as np

from af_core.study import OBJECT_TYPES, STUDIES
from af_sim import bullet, robot
from af_sim.bullet import pybullet

PHYSICS_RATE = 240.0
"""Physics steps per simulated second."""
GRAVITY = 9.81

TABLE_TOP_Z = 1.015
TABLE_X_RANGE = (0.25, 1.05)
TABLE_Y_RANGE = (-0.60, 0.60)
TABLE_THICKNESS = 0.04
TABLE_RGBA = (0.93, 0.93, 0.93, 1.0)
FLOOR_RGBA = (0.55, 0.55, 0.55, 1.0)
OBJECT_RGBA = (0.85, 0.0, 0.0, 1.0)

OBJECT_DENSITY = 400.0
"""kg/m^3, a light wood."""
OBJECT_FRICTION = 0.5
TABLE_FRICTION = 0.5
FINGER_FRICTION = 1.0
ROLLING_FRICTION = 2e-3
SPINNING_FRICTION = 1e-3


@dataclass(frozen=True)
class ObjectSpec:
    """One object's shape: ``radius`` and ``length`` in metres (length 0 for the sphere)."""

    name: str
    radius: float
    length: float

    @property
    def half_height(self) -> float:
        """Height of the centre above the table when the object rests, m."""
        return self.length / 2 if self.name == "vertical_cylinder" else self.radius

    @property
    def volume(self) -> float:
        if self.name == "sphere":
            return 4.0 / 3.0 * math.pi * self.radius**3
        return math.pi * self.radius**2 * self.length

    @property
    def mass(self) -> float:
        return OBJECT_DENSITY * self.volume


def object_spec(name: str, study: str) -> ObjectSpec:
    """The object ``name`` as used in ``study`` (the vertical cylinder is 3 cm wide in the single study, 2.89 cm
    in the multi study); raises ``ValueError`` naming the accepted values."""
    if study not in STUDIES:
        raise ValueError(f"unknown study {study!r}: expected one of {', '.join(STUDIES)}")
    if name == "vertical_cylinder":
        return ObjectSpec(name, 0.03 if study == "single" else 0.0289, 0.13)
    if name == "sphere":
        return ObjectSpec(name, 0.0289, 0.0)
    if name == "horizontal_cylinder":
        return ObjectSpec(name, 0.0289, 0.13)
    raise ValueError(f"unknown object {name!r}: expected one of {', '.join(OBJECT_TYPES)}")


def resting_height(spec: ObjectSpec) -> float:
    """World z of the object's centre when it rests upright on the table, m."""
    return TABLE_TOP_Z + spec.half_height


class World:
    """A DIRECT pybullet client holding the floor, the table, the robot and one body per object shape.

    :meth:`reset` brings everything back to the state saved after construction (robot at ``start_joints``,
    objects parked away from the table) and puts one object on the table: trials do not depend on what ran
    before, so the same inputs give the same numbers.
    """

    def __init__(self, start_joints: dict[str, float]):
        self.client = bullet.connect(pybullet.DIRECT)
        p = self._p = _Bound(self.client)
        p.setGravity(0, 0, -GRAVITY)
        p.setTimeStep(1.0 / PHYSICS_RATE)
        p.setPhysicsEngineParameter(deterministicOverlappingPairs=1, numSolverIterations=50)
        # pybullet reads the file while loading it; keeping it would leave a folder in /tmp per world.
        with tempfile.TemporaryDirectory(prefix="af_sim_") as folder:
            self.robot = p.loadURDF(
                str(robot.write_urdf(folder)), useFixedBase=True, flags=pybullet.URDF_USE_INERTIA_FROM_FILE
            )
        self.joint_index: dict[str, int] = {}
        self.link_index: dict[str, int] = {}
        for j in range(p.getNumJoints(self.robot)):
            info = p.getJointInfo(self.robot, j)
            self.link_index[info[12].decode()] = j
            if info[2] in (pybullet.JOINT_REVOLUTE, pybullet.JOINT_PRISMATIC):
                self.joint_index[info[1].decode()] = j
        self.joint_names: tuple[str, ...] = tuple(self.joint_index)
        self.joint_limits = {
            name: p.getJointInfo(self.robot, j)[8:10] for name, j in self.joint_index.items()
        }  # fmt: skip
        self.joint_effort = {name: p.getJointInfo(self.robot, j)[10] for name, j in self.joint_index.items()}
        for finger in robot.finger_joints("left") + robot.finger_joints("right"):
            p.changeDynamics(self.robot, self.joint_index[finger], lateralFriction=FINGER_FRICTION)
        self.floor = self._box((4.0, 4.0, 0.02), (0.0, 0.0, -0.01), FLOOR_RGBA, TABLE_FRICTION)
        self.table = self._table()
        self.objects: dict[tuple[str, str], int] = {}
        self._parked: dict[int, tuple[float, float, float]] = {}
        for k, key in enumerate((s, o) for s in STUDIES for o in OBJECT_TYPES):
            spec = object_spec(key[1], key[0])
            parked = (-2.0, -1.5 + 0.5 * k, spec.half_height)
            self.objects[key] = self._object(spec, parked)
            self._parked[self.objects[key]] = parked
        self.set_joints(start_joints)
        self._snapshot = p.saveState()
        self.grasp_constraint: int | None = None

    def close(self) -> None:
        if pybullet.isConnected(self.client):
            pybullet.disconnect(self.client)

    def __enter__(self) -> World:
        return self

    def __exit__(self, *exc_info) -> None:
        self.close()

    # -- construction ---------------------------------------------------------------------------------------
    def _box(self, size, position, rgba, friction: float) -> int:
        p = self._p
        half = [s / 2 for s in size]
        body = p.createMultiBody(
            baseMass=0.0,
            baseCollisionShapeIndex=p.createCollisionShape(pybullet.GEOM_BOX, halfExtents=half),
            baseVisualShapeIndex=p.createVisualShape(pybullet.GEOM_BOX, halfExtents=half, rgbaColor=rgba),
            basePosition=position,
        )
        p.changeDynamics(body, -1, lateralFriction=friction)
        return body

    def _table(self) -> int:
        """Table top and four legs as one fixed multi-body of boxes."""
        p = self._p
        (x0, x1), (y0, y1) = TABLE_X_RANGE, TABLE_Y_RANGE
        top_half = [(x1 - x0) / 2, (y1 - y0) / 2, TABLE_THICKNESS / 2]
        leg_height = TABLE_TOP_Z - TABLE_THICKNESS
        leg_half = [0.025, 0.025, leg_height / 2]
        centre = [(x0 + x1) / 2, (y0 + y1) / 2, TABLE_TOP_Z - TABLE_THICKNESS / 2]
        legs = [
            [x - centre[0], y - centre[1], leg_height / 2 - centre[2]]
            for x in (x0 + 0.05, x1 - 0.05)
            for y in (y0 + 0.05, y1 - 0.05)
        ]
        leg_col = p.createCollisionShape(pybullet.GEOM_BOX, halfExtents=leg_half)
        leg_vis = p.createVisualShape(pybullet.GEOM_BOX, halfExtents=leg_half, rgbaColor=TABLE_RGBA)
        body = p.createMultiBody(
            baseMass=0.0,
            baseCollisionShapeIndex=p.createCollisionShape(pybullet.GEOM_BOX, halfExtents=top_half),
            baseVisualShapeIndex=p.createVisualShape(pybullet.GEOM_BOX, halfExtents=top_half, rgbaColor=TABLE_RGBA),
            basePosition=centre,
            linkMasses=[0.0] * 4,
            linkCollisionShapeIndices=[leg_col] * 4,
            linkVisualShapeIndices=[leg_vis] * 4,
            linkPositions=legs,
            linkOrientations=[[0, 0, 0, 1]] * 4,
            linkInertialFramePositions=[[0, 0, 0]] * 4,
            linkInertialFrameOrientations=[[0, 0, 0, 1]] * 4,
            linkParentIndices=[0] * 4,
            linkJointTypes=[pybullet.JOINT_FIXED] * 4,
            linkJointAxis=[[0, 0, 1]] * 4,
        )
        p.changeDynamics(body, -1, lateralFriction=TABLE_FRICTION)
        return body

    def _object(self, spec: ObjectSpec, position) -> int:
        p = self._p
        if spec.name == "sphere":
            col = p.createCollisionShape(pybullet.GEOM_SPHERE, radius=spec.radius)
            vis = p.createVisualShape(pybullet.GEOM_SPHERE, radius=spec.radius, rgbaColor=OBJECT_RGBA)
        else:
            # The horizontal cylinder's shape lies along the body x axis; the body frame keeps z up.
            frame = p.getQuaternionFromEuler((0, math.pi / 2, 0) if spec.name == "horizontal_cylinder" else (0, 0, 0))
            col = p.createCollisionShape(
                pybullet.GEOM_CYLINDER, radius=spec.radius, height=spec.length, collisionFrameOrientation=frame
            )
            vis = p.createVisualShape(
                pybullet.GEOM_CYLINDER,
                radius=spec.radius,
                length=spec.length,
                rgbaColor=OBJECT_RGBA,
                visualFrameOrientation=frame,
            )
        body = p.createMultiBody(
            baseMass=spec.mass, baseCollisionShapeIndex=col, baseVisualShapeIndex=vis, basePosition=position
        )
        p.changeDynamics(
            body,
            -1,
            lateralFriction=OBJECT_FRICTION,
            rollingFriction=ROLLING_FRICTION,
            spinningFriction=SPINNING_FRICTION,
            restitution=0.0,
        )
        return body

    # -- state ----------------------------------------------------------------------------------------------
    def reset(self, object_type: str, study: str, position, yaw: float = 0.0) -> int:
        """Restore the saved start state and put the object at ``position`` (3,) with ``yaw`` (rad about z);
        returns the object's body id."""
        self.release()
        self._p.restoreState(self._snapshot)
        body = self.objects[(study, object_type)]
        self._p.resetBasePositionAndOrientation(body, list(position), self._p.getQuaternionFromEuler((0, 0, yaw)))
        return body

    def step(self) -> None:
        self._p.stepSimulation()

    def set_joints(self, positions: dict[str, float]) -> None:
        """Teleport joints (no dynamics), for resets and kinematics."""
        for name, value in positions.items():
            self._p.resetJointState(self.robot, self.joint_index[name], value)

    def joint_positions(self) -> np.ndarray:
        """(J,) positions of :attr:`joint_names`, rad or m."""
        states = self._p.getJointStates(self.robot, list(self.joint_index.values()))
        return np.array([s[0] for s in states])

    def command(self, positions: dict[str, float], velocities: dict[str, float] | None = None) -> None:
        """Position-control targets for the named joints (velocity feed-forward optional), at each joint's
        effort limit."""
        names = list(positions)
        self._p.setJointMotorControlArray(
            self.robot,
            [self.joint_index[n] for n in names],
            pybullet.POSITION_CONTROL,
            targetPositions=[positions[n] for n in names],
            targetVelocities=[(velocities or {}).get(n, 0.0) for n in names],
            forces=[self.joint_effort[n] for n in names],
            positionGains=[0.6] * len(names),
            velocityGains=[1.0] * len(names),
        )

    def link_pose(self, link: str) -> tuple[np.ndarray, np.ndarray]:
        """World position (3,) and orientation quaternion (4,) x, y, z, w of a robot link."""
        state = self._p.getLinkState(self.robot, self.link_index[link], computeForwardKinematics=True)
        return np.array(state[4]), np.array(state[5])

    def link_poses(self) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """World pose (position (3,), quaternion (4,) x, y, z, w) of every robot link's URDF frame, the root
        ``base_link`` included (the robot stands at the world origin)."""
        poses = {robot.BASE_LINK: (np.zeros(3), np.array([0.0, 0.0, 0.0, 1.0]))}
        states = self._p.getLinkStates(self.robot, list(self.link_index.values()), computeForwardKinematics=True)
        for link, state in zip(self.link_index, states, strict=True):
            poses[link] = (np.array(state[4]), np.array(state[5]))
        return poses

    def body_pose(self, body: int) -> tuple[np.ndarray, np.ndarray]:
        """World position (3,) and orientation quaternion (4,) x, y, z, w of a body's base."""
        position, orientation = self._p.getBasePositionAndOrientation(body)
        return np.array(position), np.array(orientation)

    def touching(self, body: int, link: str) -> bool:
        return bool(self._p.getContactPoints(self.robot, body, self.link_index[link], -1))

    def attach(self, body: int, link: str, max_force: float) -> None:
        """Hold ``body`` rigidly at its current pose relative to ``link`` (force-limited fixed constraint)."""
        link_pos, link_orn = self._p.getLinkState(self.robot, self.link_index[link])[4:6]
        body_pos, body_orn = self._p.getBasePositionAndOrientation(body)
        inv_pos, inv_orn = self._p.invertTransform(link_pos, link_orn)
        rel_pos, rel_orn = self._p.multiplyTransforms(inv_pos, inv_orn, body_pos, body_orn)
        self.grasp_constraint = self._p.createConstraint(
            self.robot,
            self.link_index[link],
            body,
            -1,
            pybullet.JOINT_FIXED,
            [0, 0, 0],
            rel_pos,
            [0, 0, 0],
            parentFrameOrientation=rel_orn,
        )
        self._p.changeConstraint(self.grasp_constraint, maxForce=max_force)

    def release(self) -> None:
        if self.grasp_constraint is not None:
            self._p.removeConstraint(self.grasp_constraint)
            self.grasp_constraint = None


class _Bound:
    """pybullet's functions with ``physicsClientId`` filled in, so one process can hold several worlds."""

    def __init__(self, client: int):
        self._client = client

    def __getattr__(self, name: str):
        function = getattr(pybullet, name)

        def bound(*args, **kwargs):
            return function(*args, physicsClientId=self._client, **kwargs)

        return bound
