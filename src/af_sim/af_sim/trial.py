"""One trial: validate and complete its inputs, plan the action, execute it sample by sample, report.

A :class:`TrialRunner` owns one :class:`~af_sim.world.World` (one pybullet client) and reuses it for every
trial by restoring the saved start state, so many trials run fast and the same inputs always give the same
numbers. :meth:`TrialRunner.start` returns a :class:`TrialExecution` whose :meth:`~TrialExecution.step`
advances the physics to the next command tick and returns that tick's :class:`Sample` (the sim node
publishes each one, and in lockstep mode waits for the cameras in between); :meth:`TrialRunner.run` does a
whole trial at once.

Timing: the 21 spline samples (20 intervals) are commanded at the action's rate (16 Hz push and poke, 10 Hz
otherwise); between two commands the joint controller tracks the straight line between them (like a joint
trajectory controller) while physics steps at 240 Hz. A sample is recorded at every command tick, the first
at the start configuration. After the last one the robot holds its pose until the object has come to rest
(:func:`at_rest` over :data:`REST_WINDOW`), at most :data:`SETTLE_TIME`, and the final object pose is read.

Grasp assistance: from the tick before P2 on (:data:`af_sim.actions.GRASP_CLOSE_LEAD`), the fingers are
commanded closed, so that they close as the hand comes to rest at P2. Once both fingers touch the
object, a fixed constraint holds it relative to the gripper, limited to :data:`GRASP_FORCE` (the friction two
fingers squeezing with their 20 N motors and friction 1.0 could supply). Without contact on both fingers there
is no constraint, so a missed grasp stays a miss. It is never released during an action.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial.transform import Rotation

from af_core.study import SETTINGS, STUDY_ACTIONS, STUDY_OBJECTS
from af_sim import actions, robot
from af_sim.placement import DISC_CENTRE, FIXED_POSITION, TrialInputError, check_choice
from af_sim.world import PHYSICS_RATE, World, object_spec, resting_height

DISC_RADIUS = 0.07
"""The variable setting samples the object position uniformly in this horizontal disc, m."""
WORKSPACE_RADIUS = 0.10
"""An explicit object position must lie within this distance of :data:`DISC_CENTRE`, m."""
HEIGHT_TOLERANCE = 0.01
"""An explicit z may differ from the object's resting height by at most this, m."""
SETTLE_TIME = 1.0
"""Most seconds of holding still after the last sample before the final object pose is read."""
REST_WINDOW = 0.1
"""The object is at rest when it moved less than :data:`REST_DISTANCE` and turned less than :data:`REST_ANGLE`
over this many seconds, s."""
REST_DISTANCE = 2e-4
"""m (a mean speed of 2 mm/s; a held object jitters by well under that in the grasp)."""
REST_ANGLE = 0.01
"""rad."""
GRASP_FORCE = 40.0
"""Largest force the grasp constraint applies, N."""


@dataclass(frozen=True)
class TrialSpec:
    """Everything that determines a trial. Angle in degrees, position (3,) world metres of the object centre."""

    study: str
    setting: str
    action: str
    object_type: str
    angle_deg: float
    object_position: tuple[float, float, float]
    seed: int

    @property
    def sample_period(self) -> float:
        return actions.ACTIONS[self.action].sample_period


def default_setting(study: str, action: str) -> str:
    """The single-object study fixes the position of push and poke and varies it for the grasp actions
    (thesis 4.3.1); the multi-object study runs both settings, "fixed" unless asked otherwise."""
    if study == "single":
        return "variable" if actions.ACTIONS[action].grasp else "fixed"
    return "fixed"


def make_trial_spec(
    action: str,
    object_type: str,
    *,
    study: str = "single",
    setting: str | None = None,
    angle_deg: float | None = None,
    position=None,
    seed: int = 0,
) -> TrialSpec:
    """Validate the inputs and fill in what is not given (angle uniform in the action's range, position from
    the setting) from ``seed``; raises :class:`TrialInputError` naming the bad input and the accepted values.

    ``position`` is (x, y) or (x, y, z) in metres; z defaults to the object's resting height.
    """
    check_choice("study", study, tuple(STUDY_ACTIONS))
    check_choice("action", action, STUDY_ACTIONS[study], f" in the {study}-object study")
    check_choice("object", object_type, STUDY_OBJECTS[study], f" in the {study}-object study")
    derived = default_setting(study, action)
    if setting is None:
        setting = derived
    check_choice("setting", setting, SETTINGS)
    if study == "single" and setting != derived:
        raise TrialInputError(
            f"setting {setting!r} does not exist for {action} in the single-object study: push and poke use the "
            f"fixed position, move_away and bring_to_mouth a variable one (expected {derived!r})"
        )
    spec = object_spec(object_type, study)
    # Both draws always happen, so a given angle does not change the drawn position and vice versa.
    rng = np.random.default_rng(seed)
    low, high = actions.ACTIONS[action].angle_range_deg
    drawn_angle = float(rng.uniform(low, high))
    radius, theta = DISC_RADIUS * math.sqrt(rng.uniform()), rng.uniform(0.0, 2.0 * math.pi)
    if angle_deg is None:
        angle_deg = drawn_angle
    elif not low <= angle_deg <= high:
        raise TrialInputError(f"angle {angle_deg:g} deg is outside the {action} range: expected {low:g} to {high:g}")
    z = resting_height(spec)
    if position is None:
        if setting == "fixed":
            x, y = FIXED_POSITION[study]
        else:
            x, y = DISC_CENTRE[0] + radius * math.cos(theta), DISC_CENTRE[1] + radius * math.sin(theta)
    else:
        values = [float(v) for v in position]
        if len(values) not in (2, 3):
            raise TrialInputError(f"position {position!r}: expected x,y or x,y,z in metres")
        x, y = values[:2]
        offset = math.hypot(x - DISC_CENTRE[0], y - DISC_CENTRE[1])
        if offset > WORKSPACE_RADIUS:
            raise TrialInputError(
                f"position ({x:g}, {y:g}) is outside the workspace: expected within {WORKSPACE_RADIUS:g} m of "
                f"({DISC_CENTRE[0]:g}, {DISC_CENTRE[1]:g}) on the table"
            )
        if len(values) == 3 and abs(values[2] - z) > HEIGHT_TOLERANCE:
            raise TrialInputError(
                f"position z {values[2]:g} m does not put the {object_type} on the table: expected {z:.4f} "
                f"(give x,y to use it)"
            )
    return TrialSpec(study, setting, action, object_type, float(angle_deg), (float(x), float(y), z), int(seed))


@dataclass(frozen=True)
class Sample:
    """One recorded tick: ``time`` since the trial started (s), gripper centre and object poses (position (3,)
    m, quaternion (4,) x y z w, world frame), all joint positions (J,) and the world pose of every robot link
    (link name -> position, quaternion), from which the sim node publishes TF."""

    index: int
    time: float
    hand_position: np.ndarray
    hand_orientation: np.ndarray
    object_position: np.ndarray
    object_orientation: np.ndarray
    joint_positions: np.ndarray
    link_poses: dict[str, tuple[np.ndarray, np.ndarray]] = field(default_factory=dict)


@dataclass
class TrialResult:
    """A finished trial: its spec, the recorded samples as arrays (T = 21 rows) and the outcome."""

    spec: TrialSpec
    joint_names: tuple[str, ...]
    stamps: np.ndarray  # (T,) s
    hand: np.ndarray  # (T, 3) m
    hand_orientation: np.ndarray  # (T, 4)
    object_positions: np.ndarray  # (T, 3) m
    object_orientations: np.ndarray  # (T, 4)
    joints: np.ndarray  # (T, J)
    object_initial: np.ndarray  # (3,)
    object_final: np.ndarray  # (3,)
    object_final_orientation: np.ndarray  # (4,)
    object_tilt_deg: float
    grasped: bool
    via_points: np.ndarray  # (4, 3)
    ik_position_errors: np.ndarray  # (4,) m
    duration: float  # s of simulated time, settling included
    goal: np.ndarray | None = field(default=None)

    @property
    def effect(self) -> np.ndarray:
        """(3,) final minus initial object position, m."""
        return self.object_final - self.object_initial

    def to_json(self) -> dict:
        """Plain JSON data (lists, floats, strings); positions in metres, angles in degrees."""
        spec = self.spec
        return {
            "study": spec.study,
            "setting": spec.setting,
            "action": spec.action,
            "object": spec.object_type,
            "angle_deg": spec.angle_deg,
            "seed": spec.seed,
            "sample_period": spec.sample_period,
            "object_initial": self.object_initial.tolist(),
            "object_final": self.object_final.tolist(),
            "object_final_orientation": self.object_final_orientation.tolist(),
            "effect": self.effect.tolist(),
            "object_tilt_deg": self.object_tilt_deg,
            "grasped": self.grasped,
            "goal": None if self.goal is None else self.goal.tolist(),
            "via_points": self.via_points.tolist(),
            "ik_position_errors": self.ik_position_errors.tolist(),
            "duration": self.duration,
            "stamps": self.stamps.tolist(),
            "hand": self.hand.tolist(),
            "hand_orientation": self.hand_orientation.tolist(),
            "object_positions": self.object_positions.tolist(),
            "object_orientations": self.object_orientations.tolist(),
            "joint_names": list(self.joint_names),
            "joints": self.joints.tolist(),
        }


def tilt_deg(orientation) -> float:
    """Angle between an object's body z axis (vertical at rest) and world z, degrees."""
    axis = Rotation.from_quat(orientation).apply([0.0, 0.0, 1.0])
    return math.degrees(math.acos(float(np.clip(axis[2], -1.0, 1.0))))


def at_rest(before: tuple, after: tuple) -> bool:
    """Whether an object went from pose ``before`` to ``after`` (each ``(position (3,), quaternion (4,))``,
    :data:`REST_WINDOW` apart) by less than :data:`REST_DISTANCE` and :data:`REST_ANGLE`."""
    moved = float(np.linalg.norm(np.subtract(after[0], before[0])))
    turned = (Rotation.from_quat(after[1]) * Rotation.from_quat(before[1]).inv()).magnitude()
    return moved < REST_DISTANCE and turned < REST_ANGLE


def object_yaw(spec: TrialSpec) -> float:
    """Initial object yaw, rad: the horizontal cylinder lies along world x (round end towards the robot),
    except in grasp actions, where it turns with the action angle so that its axis is along the approach
    direction and the fingers close across it (thesis 4.2.2)."""
    if spec.object_type == "horizontal_cylinder" and actions.ACTIONS[spec.action].grasp:
        u = -actions.p1_direction(spec.angle_deg)
        return math.atan2(u[1], u[0])
    return 0.0


class TrialExecution:
    """A trial in progress: :meth:`step` returns the next recorded sample (``None`` after the last),
    :meth:`finish` settles the scene and returns the :class:`TrialResult`."""

    def __init__(self, world: World, spec: TrialSpec, plan: actions.Plan):
        self.world = world
        self.spec = spec
        self.plan = plan
        self.action = actions.ACTIONS[spec.action]
        self.body = world.reset(spec.object_type, spec.study, spec.object_position, object_yaw(spec))
        self.steps_per_sample = round(PHYSICS_RATE * self.action.sample_period)
        self.samples: list[Sample] = []
        self._fingers = robot.finger_joints(actions.ARM)
        # Everything the arm plan does not move holds its start position.
        self._hold = {n: robot.START_JOINTS.get(n, 0.0) for n in world.joint_names if n not in actions.IK_JOINTS}
        self._steps = 0

    @property
    def done(self) -> bool:
        return len(self.samples) > actions.SAMPLE_INTERVALS

    def _fingers_closed(self, tick: int) -> bool:
        """Whether the command issued at ``tick`` closes the fingers (from the plan's ``close_index`` on, the
        tick before P2; always for push and poke)."""
        return not self.action.grasp or tick >= self.plan.close_index

    def _physics_step(self, positions: dict[str, float], velocities: dict[str, float]) -> None:
        self.world.command(positions, velocities)
        self.world.step()
        self._steps += 1
        closing = self.action.grasp and self._fingers_closed(len(self.samples) - 1)
        if closing and self.world.grasp_constraint is None:
            if all(self.world.touching(self.body, f"{finger}_link") for finger in self._fingers):
                self.world.attach(self.body, actions.TOOL_LINK, GRASP_FORCE)

    def _targets(self, index: int) -> dict[str, float]:
        """Joint targets of sample ``index``, fingers as commanded at the tick before it."""
        targets = dict(self._hold)
        targets.update(zip(actions.IK_JOINTS, self.plan.joint_samples[index], strict=True))
        finger = 0.0 if self._fingers_closed(max(index - 1, 0)) else robot.FINGER_TRAVEL
        targets.update(dict.fromkeys(self._fingers, finger))
        return targets

    def step(self) -> Sample | None:
        """Advance to the next command tick and record it (the first call records the start state)."""
        if self.done:
            return None
        index = len(self.samples)
        if index > 0:
            previous = self.plan.joint_samples[index - 1]
            current = self.plan.joint_samples[index]
            velocity = dict(zip(actions.IK_JOINTS, (current - previous) / self.action.sample_period, strict=True))
            targets = self._targets(index)
            for k in range(1, self.steps_per_sample + 1):
                blend = previous + (current - previous) * (k / self.steps_per_sample)
                targets.update(zip(actions.IK_JOINTS, blend, strict=True))
                self._physics_step(targets, velocity)
        else:
            self.world.command(self._targets(0))
        sample = self._record(index)
        self.samples.append(sample)
        return sample

    def _record(self, index: int) -> Sample:
        hand_position, hand_orientation = self.world.link_pose(actions.TOOL_LINK)
        object_position, object_orientation = self.world.body_pose(self.body)
        return Sample(
            index,
            index * self.action.sample_period,
            hand_position,
            hand_orientation,
            object_position,
            object_orientation,
            self.world.joint_positions(),
            self.world.link_poses(),
        )

    def __iter__(self):
        while (sample := self.step()) is not None:
            yield sample

    def finish(self) -> TrialResult:
        """Run any remaining samples, hold still until the object is at rest (at most :data:`SETTLE_TIME`),
        and report."""
        for _ in self:
            pass
        targets = self._targets(actions.SAMPLE_INTERVALS)
        window = round(REST_WINDOW * PHYSICS_RATE)
        pose = self.world.body_pose(self.body)
        for _ in range(round(SETTLE_TIME / REST_WINDOW)):
            for _ in range(window):
                self._physics_step(targets, {})
            pose, before = self.world.body_pose(self.body), pose
            if at_rest(before, pose):
                break
        final_position, final_orientation = pose
        stack = np.stack
        return TrialResult(
            spec=self.spec,
            joint_names=self.world.joint_names,
            stamps=np.array([s.time for s in self.samples]),
            hand=stack([s.hand_position for s in self.samples]),
            hand_orientation=stack([s.hand_orientation for s in self.samples]),
            object_positions=stack([s.object_position for s in self.samples]),
            object_orientations=stack([s.object_orientation for s in self.samples]),
            joints=stack([s.joint_positions for s in self.samples]),
            object_initial=np.asarray(self.spec.object_position, dtype=float),
            object_final=final_position,
            object_final_orientation=final_orientation,
            object_tilt_deg=tilt_deg(final_orientation),
            grasped=self.action.grasp and self.world.grasp_constraint is not None,
            via_points=self.plan.via_points,
            ik_position_errors=np.array([s.position_error for s in self.plan.ik]),
            duration=self._steps / PHYSICS_RATE,
            goal=None if self.action.goal is None else np.asarray(self.action.goal),
        )


class TrialRunner:
    """Runs trials in one reusable pybullet world; close it (or use ``with``) to free the client."""

    def __init__(self):
        self.world = World(robot.START_JOINTS)

    def close(self) -> None:
        self.world.close()

    def __enter__(self) -> TrialRunner:
        return self

    def __exit__(self, *exc_info) -> None:
        self.close()

    def start(self, spec: TrialSpec) -> TrialExecution:
        """Plan ``spec``'s action and reset the world to its start state (object placed)."""
        plan = actions.plan_action(self.world, spec.action, spec.object_type, spec.angle_deg, spec.object_position)
        return TrialExecution(self.world, spec, plan)

    def run(self, spec: TrialSpec) -> TrialResult:
        return self.start(spec).finish()
