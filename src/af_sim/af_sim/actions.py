"""The six parameterised actions: Cartesian via-points, inverse kinematics, joint-space cubic splines.

Angle convention (world frame REP 103, seen from above; x forward from the robot, y to its left)::

                 +x (away from the robot)
                  ^
                  |      P3 of a push at -90 (P1 mirrored through the object)
                  |
      +y <--------O  object        a = 0: P1 at the object's left (+y side)
      (left)      |
                  |      P1 at a = -90 (between robot and object)
                  |
               robot

The action angle ``a`` is the direction from the object to P1, measured from the +y axis and increasing
towards +x (clockwise seen from above): ``P1 = object + r * (sin a, cos a, 0)`` with r = 6 cm. So -90 puts P1
between robot and object and a push at -90 moves the object straight away from the robot (+x); -75 pushes
15 degrees to the robot's right, -105 15 degrees to its left. The approach direction (P1 to the object) is
``u = -(sin a, cos a, 0)``.

Via-points (the gripper centre point, :func:`af_sim.robot.gripper_link`): P0 the start configuration's
gripper position, P1 on the 6 cm circle (raised 5 cm for top-down grasps, see :data:`TOP_DOWN_P1_LIFT`),
P2 the object centre, P3 the point opposite P1 (push, poke) or the action's goal (grasp actions). Push and
poke run at fixed heights above the table (:data:`CONTACT_HEIGHT`: 6.5 cm and 11.5 cm, for every object, so P2
lies above the centre of the 5.8 cm sphere and horizontal cylinder) with the closed gripper pointing down,
leaning 30 degrees forward, the side of the closed fingers leading. (The lying cylinder's 6.5 cm half-length
reaches past the circle, so P1 lies over its near end: the fingers come down on its rim and squeeze it out
sideways.) Grasp actions approach with the gripper pitched 90 degrees (horizontal, the vertical cylinder) or
160 degrees (70 degrees below the horizontal: sphere and horizontal cylinder), with the fingers closing across
the approach direction.

Inverse kinematics: damped least squares over the torso (2 joints, down-weighted) and the left arm (7 joints)
at every via-point, position and orientation, each started from the previous via-point's solution. The
via-point joint angles are joined by cubic splines with zero velocity at their ends (``scipy CubicSpline``,
clamped), sampled at 20 equal intervals. Grasp actions follow one spline through all four via-points (knots at
samples 0, 10, 14, 20), as in the thesis, up to P1, so the approach to the object already depends on the goal
P3; from P1 a cubic that leaves with that spline's joint velocities brings the hand to rest at P2 (caught while
the hand swept past P2, objects ended up off-centre in the grasp), and a clamped spline carries it on to P3.
The fingers are commanded closed on the interval that ends at P2 (:data:`GRASP_CLOSE_LEAD`).
Push and poke split the spline at P1, where the hand stops (pieces P0-P1 and P1-P2-P3, so the push starts
along P1-P3 and not sideways).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.interpolate import CubicHermiteSpline, CubicSpline
from scipy.spatial.transform import Rotation

from af_core.study import SAMPLE_INTERVALS
from af_sim import robot
from af_sim.bullet import pybullet
from af_sim.robot import START_JOINTS
from af_sim.world import TABLE_TOP_Z, World

APPROACH_RADIUS = 0.06
"""Radius of the via-point circle around the object, m."""
CONTACT_HEIGHT = {"push": 0.065, "poke": 0.115}
"""Height of P1, P2 and P3 above the table top for push and poke, m (thesis 4.2: 6.5 cm and 11.5 cm, whatever the
object: half way up the 13 cm cylinder and near its top)."""
CARRY_HEIGHT = 0.10
"""Object centre above the table top at the goals of move-away, bring-left and bring-right, m."""

ARM = "left"
IK_JOINTS = robot.TORSO_JOINTS + robot.arm_joints(ARM)
TOOL_LINK = robot.gripper_link(ARM)
IK_POSITION_TOLERANCE = 1e-3
"""IK position residual above which the IK is retried with a lower orientation weight, m."""
MAX_IK_STEP = 0.15
"""Largest joint change per IK iteration, rad."""
TORSO_IK_WEIGHT = 0.3
"""Relative step size of the torso joints in the IK, so that the arm does most of the work."""


@dataclass(frozen=True)
class ActionSpec:
    """One action: angle range (degrees), command rate (Hz), whether it grasps, knot sample indices of the
    via-points P0..P3 on the 0..20 sample grid, the via-point ``stop`` where the hand halts (the spline is
    split there; ``None``: the grasp spline, through all four via-points up to P1, coming to rest at P2), and
    the goal of a grasp action (world, m) or ``None``."""

    name: str
    angle_range_deg: tuple[float, float]
    command_rate: float
    grasp: bool
    knots: tuple[int, int, int, int]
    stop: int | None
    goal: tuple[float, float, float] | None = None

    @property
    def sample_period(self) -> float:
        return 1.0 / self.command_rate


_PUSH_RANGE = (-105.0, -75.0)
_GRASP_RANGE = (-110.0, -35.0)
_CARRY_Z = TABLE_TOP_Z + CARRY_HEIGHT
_GRASP_KNOTS = (0, 10, 14, 20)
# Grasps: the spline through P0..P3 up to P1, so the approach already bends towards the goal; P1-P2 gets 4 samples
# (a slow final approach that comes to rest at P2, where the fingers close) and the carry 6. The 5-sample window
# after the 20 cm vicinity entry (samples 5-11 with these knots) is mostly the goal-shaped part before P1.
ACTIONS: dict[str, ActionSpec] = {
    spec.name: spec
    for spec in (
        ActionSpec("push", _PUSH_RANGE, 16.0, False, (0, 8, 13, 20), 1),
        ActionSpec("poke", _PUSH_RANGE, 16.0, False, (0, 8, 13, 20), 1),
        ActionSpec("move_away", _GRASP_RANGE, 10.0, True, _GRASP_KNOTS, None, (0.64, 0.0, _CARRY_Z)),
        ActionSpec("bring_to_mouth", _GRASP_RANGE, 10.0, True, _GRASP_KNOTS, None, (0.24, 0.03, 1.40)),
        ActionSpec("bring_left", _GRASP_RANGE, 10.0, True, _GRASP_KNOTS, None, (0.40, 0.28, _CARRY_Z)),
        ActionSpec("bring_right", _GRASP_RANGE, 10.0, True, _GRASP_KNOTS, None, (0.40, -0.22, _CARRY_Z)),
    )
}

PUSH_TILT_DEG = 30.0
"""Push and poke: forward lean of the downward-pointing closed gripper, degrees (the palm stays behind the
fingers, clear of the object's top)."""
TOP_DOWN_P1_LIFT = 0.05
"""Top-down grasps: P1 lies on the 6 cm circle raised by this, m, so the open fingers pass over the object's
top (the horizontal cylinder, 6.5 cm long along the approach, reaches past P1) before closing round it."""
GRASP_CLOSE_LEAD = 1
"""Grasps: the fingers are commanded closed this many samples before the P2 knot, so that they close as the hand
comes to rest at P2 (it leaves again at once, towards P3, and fingers commanded only at P2 would still be
closing when it moves on)."""
GRIPPER_ANGLE_DEG = {"vertical_cylinder": 90.0, "sphere": 160.0, "horizontal_cylinder": 160.0}
"""Gripper angle of grasp actions per object, degrees: 90 approaches horizontally, 180 would point down."""


def p1_direction(angle_deg: float) -> np.ndarray:
    """(3,) unit vector from the object to P1 for action angle ``angle_deg`` (see the module docstring)."""
    a = math.radians(angle_deg)
    return np.array([math.sin(a), math.cos(a), 0.0])


def gripper_rotation(action: str, object_type: str, angle_deg: float) -> np.ndarray:
    """(3, 3) rotation matrix of the gripper frame (columns x, y, z) at P1 and P2.

    z is the approach axis (palm to fingertips), y the finger closing axis, horizontal and across the approach
    direction in every action. Push and poke point the closed gripper down, fingertips leaning
    :data:`PUSH_TILT_DEG` forward, so that the side of the closed fingers leads and the palm trails; grasps
    pitch z below the horizontal approach direction by the gripper angle minus 90 degrees.
    """
    u = -p1_direction(angle_deg)
    down = np.array([0.0, 0.0, -1.0])
    y = np.cross([0.0, 0.0, 1.0], u)
    y /= np.linalg.norm(y)
    if not ACTIONS[action].grasp:
        tilt = math.radians(PUSH_TILT_DEG)
        z = math.cos(tilt) * down + math.sin(tilt) * u
    else:
        pitch = math.radians(GRIPPER_ANGLE_DEG[object_type] - 90.0)
        z = math.cos(pitch) * u + math.sin(pitch) * down
    return np.column_stack([np.cross(y, z), y, z])


def via_points(action: str, object_type: str, angle_deg: float, object_position, p0) -> np.ndarray:
    """Via-points P0..P3 (4, 3) of the gripper centre: ``object_position`` (3,) is the object's centre,
    ``p0`` (3,) the start gripper position."""
    spec = ACTIONS[action]
    centre = np.asarray(object_position, dtype=float)
    height = TABLE_TOP_Z + CONTACT_HEIGHT[action] if action in CONTACT_HEIGHT else centre[2]
    contact = np.array([centre[0], centre[1], height])
    p1 = contact + APPROACH_RADIUS * p1_direction(angle_deg)
    if spec.grasp and GRIPPER_ANGLE_DEG[object_type] > 90.0:
        p1[2] += TOP_DOWN_P1_LIFT
    p3 = 2.0 * contact - p1 if not spec.grasp else np.asarray(spec.goal)
    return np.stack([np.asarray(p0, dtype=float), p1, contact, p3])


@dataclass(frozen=True)
class IkSolution:
    """Joint positions (N,) of :data:`IK_JOINTS` and the residual position (m) and orientation (rad) errors."""

    joints: np.ndarray
    position_error: float
    orientation_error: float


def solve_ik(
    world: World,
    target_position,
    target_rotation: np.ndarray | None,
    seed_joints: np.ndarray,
    *,
    orientation_weight: float = 0.5,
    iterations: int = 300,
    damping: float = 0.02,
) -> IkSolution:
    """Damped least-squares IK of the gripper centre on ``world``'s robot (teleports its joints; reset the
    world afterwards). ``target_rotation`` (3, 3) or ``None`` for position only; ``seed_joints`` (N,)."""
    names = world.joint_names
    columns = [names.index(n) for n in IK_JOINTS]
    lower = np.array([world.joint_limits[n][0] for n in IK_JOINTS])
    upper = np.array([world.joint_limits[n][1] for n in IK_JOINTS])
    step_weight = np.array([TORSO_IK_WEIGHT if n in robot.TORSO_JOINTS else 1.0 for n in IK_JOINTS])
    target_position = np.asarray(target_position, dtype=float)
    q = np.clip(np.asarray(seed_joints, dtype=float), lower, upper)
    tool = world.link_index[TOOL_LINK]
    rows = 6 if target_rotation is not None else 3
    for _ in range(iterations):
        world.set_joints(dict(zip(IK_JOINTS, q, strict=True)))
        position, orientation = world.link_pose(TOOL_LINK)
        error = np.zeros(rows)
        error[:3] = target_position - position
        if target_rotation is not None:
            current = Rotation.from_quat(orientation)
            error[3:] = orientation_weight * (Rotation.from_matrix(target_rotation) * current.inv()).as_rotvec()
        if np.linalg.norm(error[:3]) < 1e-5 and (rows == 3 or np.linalg.norm(error[3:]) < 1e-4):
            break
        all_q = world.joint_positions().tolist()
        linear, angular = pybullet.calculateJacobian(
            world.robot, tool, [0, 0, 0], all_q, [0.0] * len(all_q), [0.0] * len(all_q),
            physicsClientId=world.client,
        )  # fmt: skip
        jacobian = np.array(linear)[:, columns]
        if target_rotation is not None:
            jacobian = np.vstack([jacobian, orientation_weight * np.array(angular)[:, columns]])
        weighted = jacobian * step_weight
        step = step_weight * (weighted.T @ np.linalg.solve(weighted @ weighted.T + damping**2 * np.eye(rows), error))
        # Small steps keep the linearisation valid far from the target.
        step *= min(1.0, MAX_IK_STEP / max(np.abs(step).max(), 1e-12))
        q = np.clip(q + step, lower, upper)
    world.set_joints(dict(zip(IK_JOINTS, q, strict=True)))
    position, orientation = world.link_pose(TOOL_LINK)
    angle_error = 0.0
    if target_rotation is not None:
        angle_error = float(
            np.linalg.norm((Rotation.from_matrix(target_rotation) * Rotation.from_quat(orientation).inv()).as_rotvec())
        )
    return IkSolution(q, float(np.linalg.norm(target_position - position)), angle_error)


@dataclass(frozen=True)
class Plan:
    """An action's joint trajectory: via-points (4, 3), their IK solutions, and the commanded samples
    ``joint_samples`` (21, N) of :data:`IK_JOINTS`; ``close_index`` is the sample from which the fingers are
    commanded closed (they close on the way to the next sample; 0 for push and poke: closed throughout)."""

    via_points: np.ndarray
    ik: tuple[IkSolution, ...]
    joint_samples: np.ndarray
    close_index: int


def plan_action(world: World, action: str, object_type: str, angle_deg: float, object_position) -> Plan:
    """IK at the via-points and the sampled joint spline; leaves ``world``'s robot teleported (reset it)."""
    spec = ACTIONS[action]
    start = np.array([START_JOINTS[n] for n in IK_JOINTS])
    world.set_joints(START_JOINTS)
    p0, _ = world.link_pose(TOOL_LINK)
    points = via_points(action, object_type, angle_deg, object_position, p0)
    rotation = gripper_rotation(action, object_type, angle_deg)
    solutions = [IkSolution(start, 0.0, 0.0)]
    for point in points[1:]:
        solution = solve_ik(world, point, rotation, solutions[-1].joints)
        if solution.position_error > IK_POSITION_TOLERANCE:
            # Where position and orientation conflict (near the reach limit) the position matters more.
            solution = solve_ik(world, point, rotation, solutions[-1].joints, orientation_weight=0.1)
        if solution.position_error > IK_POSITION_TOLERANCE:
            solution = solve_ik(world, point, None, solution.joints)
        solutions.append(solution)
    knots = np.array(spec.knots, dtype=float)
    q = np.stack([s.joints for s in solutions])
    grid = np.arange(SAMPLE_INTERVALS + 1, dtype=float)
    if spec.stop is None:
        # Grasp: the spline through all four via-points up to P1 (so the approach depends on P3), then a cubic
        # leaving P1 with that spline's joint velocities and coming to rest at P2, then P2-P3 from rest to rest.
        whole = CubicSpline(knots, q, bc_type="clamped")
        rest = np.zeros_like(q[0])
        approach = CubicHermiteSpline(knots[1:3], q[1:3], np.stack([whole(knots[1], 1), rest]))
        carry = CubicSpline(knots[2:], q[2:], bc_type="clamped")
        segment = np.searchsorted(knots[1:3], grid)  # 0: up to P1, 1: P1-P2, 2: after P2
        samples = np.choose(segment[:, None], [whole(grid), approach(grid), carry(grid)])
    else:
        first = CubicSpline(knots[: spec.stop + 1], q[: spec.stop + 1], bc_type="clamped")
        second = CubicSpline(knots[spec.stop :], q[spec.stop :], bc_type="clamped")
        samples = np.where((grid <= knots[spec.stop])[:, None], first(grid), second(grid))
    close_index = spec.knots[2] - GRASP_CLOSE_LEAD if spec.grasp else 0
    lower = np.array([world.joint_limits[n][0] for n in IK_JOINTS])
    upper = np.array([world.joint_limits[n][1] for n in IK_JOINTS])
    return Plan(points, tuple(solutions), np.clip(samples, lower, upper), close_index)
