"""The simulated robot, its actions and the trial runner: physics outcomes, IK accuracy, determinism."""

from __future__ import annotations

import itertools
import math
import tempfile
import xml.etree.ElementTree as ET

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from af_frame.frames import vicinity_entry
from af_sim import actions, robot, trial, world


@pytest.fixture(scope="module")
def runner():
    with trial.TrialRunner() as shared:
        yield shared


def run(runner, action, object_type, angle, study="single", **kwargs) -> trial.TrialResult:
    return runner.run(trial.make_trial_spec(action, object_type, study=study, angle_deg=angle, **kwargs))


def test_urdf_is_primitives_with_green_gripper_only():
    root = ET.fromstring(robot.urdf())
    shapes = {child.tag for geometry in root.iter("geometry") for child in geometry}
    assert shapes <= {"box", "cylinder", "sphere"}
    for link in root.iter("link"):
        for color in link.iter("color"):
            r, g, b, _ = (float(v) for v in color.get("rgba").split())
            greenish = g > 0.5 and r < 0.2 and b < 0.2
            assert greenish == (link.get("name").startswith(("left_palm", "left_finger", "right_palm", "right_finger")))
            assert not (r > 0.5 and g < 0.2 and b < 0.2), f"{link.get('name')} is red: only objects may be red"
    names = {link.get("name") for link in root.iter("link")}
    assert {robot.HEAD_CAMERA_LINK, robot.HEAD_CAMERA_OPTICAL_LINK, actions.TOOL_LINK} <= names


def test_a_world_leaves_no_files_behind(tmp_path, monkeypatch):
    # Every trial runner, renderer and sim node builds a World; each used to leave its URDF folder in /tmp.
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    with world.World(robot.START_JOINTS) as built:
        assert built.joint_names
    assert list(tmp_path.iterdir()) == []


def test_head_camera_looks_at_the_table(runner):
    runner.world.reset("vertical_cylinder", "single", (0.47, 0.0, 1.08))
    position, orientation = runner.world.link_pose(robot.HEAD_CAMERA_LINK)
    forward = Rotation.from_quat(orientation).apply([1.0, 0.0, 0.0])
    to_object = np.array([0.47, 0.0, world.TABLE_TOP_Z]) - position
    angle = math.degrees(math.acos(forward @ to_object / np.linalg.norm(to_object)))
    assert angle < 10.0


def test_push_at_minus_90_moves_the_cylinder_away_upright(runner):
    result = run(runner, "push", "vertical_cylinder", -90.0)
    assert result.effect[0] > 0.03
    assert abs(result.effect[1]) < 0.01
    assert result.object_tilt_deg < 10.0
    assert not result.grasped


def test_push_at_minus_90_rolls_the_horizontal_cylinder_out_sideways(runner):
    # P1, on the 6 cm circle, lies over the near end of the 13 cm cylinder lying along x: the closed fingers come
    # down on its rim at the 6.5 cm push height and squeeze it out sideways, turning it about its own axis.
    result = run(runner, "push", "horizontal_cylinder", -90.0, study="multi")
    start = Rotation.from_quat(result.object_orientations[0])
    end = Rotation.from_quat(result.object_final_orientation)
    axis_before, axis_after = start.apply([1.0, 0.0, 0.0]), end.apply([1.0, 0.0, 0.0])
    assert result.effect[0] > 0.03  # away from the robot
    assert abs(result.effect[1]) > 0.02  # and across its axis
    turn = math.degrees((end * start.inv()).as_rotvec() @ axis_before)
    assert abs(turn) > 30.0, turn
    assert math.degrees(math.acos(min(1.0, axis_before @ axis_after))) < 15.0  # still lying along x
    assert abs(result.effect[2]) < 0.005


def test_push_direction_follows_the_angle(runner):
    directions = []
    for angle in (-105.0, -97.5, -90.0, -82.5, -75.0):
        effect = run(runner, "push", "vertical_cylinder", angle).effect
        assert np.linalg.norm(effect[:2]) > 0.03
        directions.append(math.degrees(math.atan2(effect[1], effect[0])))
        # The push goes from P1 through the object: azimuth -(angle + 90) degrees.
        assert abs(directions[-1] + (angle + 90.0)) < 8.0, (angle, directions[-1])
    assert directions == sorted(directions, reverse=True)


@pytest.mark.parametrize(
    "action, object_type, study",
    [
        ("push", "vertical_cylinder", "single"),
        ("poke", "vertical_cylinder", "single"),
        ("move_away", "vertical_cylinder", "single"),
        ("bring_to_mouth", "sphere", "multi"),
        ("bring_left", "horizontal_cylinder", "multi"),
        ("bring_right", "vertical_cylinder", "multi"),
    ],
)
def test_via_point_ik_error_under_1cm(runner, action, object_type, study):
    for seed in range(3):
        spec = trial.make_trial_spec(action, object_type, study=study, setting="variable" if study == "multi" else None,
                                     seed=seed)  # fmt: skip
        plan = actions.plan_action(runner.world, action, object_type, spec.angle_deg, spec.object_position)
        errors = [solution.position_error for solution in plan.ik]
        assert max(errors) < 0.01, (spec, errors)
        assert np.allclose(plan.via_points[2, :2], spec.object_position[:2])


GRASP_ACTIONS = [a for a in trial.STUDY_ACTIONS["multi"] if actions.ACTIONS[a].grasp]


@pytest.mark.parametrize("object_type, angle", [("vertical_cylinder", -90.0), ("sphere", -60.0)])
def test_grasp_approach_depends_on_the_goal(runner, object_type, angle):
    # One spline through P0..P3 (thesis 4.2): the five hand samples after the 20 cm vicinity entry already bend
    # towards P3, so grasp actions with the same angle and position are told apart by the approach alone.
    windows = {}
    for action in GRASP_ACTIONS:
        result = run(runner, action, object_type, angle, study="multi", setting="fixed")
        entry = vicinity_entry(result.hand, result.object_initial, 0.20)
        assert entry + 5 <= len(result.hand)
        windows[action] = result.hand[entry : entry + 5]
        assert np.linalg.norm(result.object_final - result.goal) < 0.05, action
    for first, second in itertools.combinations(GRASP_ACTIONS, 2):
        difference = np.abs(windows[first] - windows[second]).max()
        assert difference > 0.005, (first, second, difference)


def test_grasp_spline_comes_to_rest_at_p2(runner):
    plan = actions.plan_action(runner.world, "bring_to_mouth", "sphere", -60.0, (0.516, 0.0, 1.0439))
    knots = actions.ACTIONS["bring_to_mouth"].knots
    # The commanded samples pass through the via-point joint angles, the hand moves on through P1 (no stop there)
    # and slows to rest at P2, where the fingers close, before it carries the object to P3.
    for k, solution in zip(knots, plan.ik, strict=True):
        assert np.allclose(plan.joint_samples[k], solution.joints, atol=1e-9)
    p1, p2 = knots[1], knots[2]
    assert np.abs(plan.joint_samples[p1 + 1] - plan.joint_samples[p1 - 1]).max() > 0.05
    into_p2 = np.abs(plan.joint_samples[p2] - plan.joint_samples[p2 - 1]).max()
    assert into_p2 < 0.5 * np.abs(plan.joint_samples[p2 - 2] - plan.joint_samples[p2 - 3]).max()
    assert plan.close_index == p2 - actions.GRASP_CLOSE_LEAD


def test_same_seed_gives_identical_numbers(runner):
    spec = trial.make_trial_spec("bring_left", "sphere", study="multi", setting="variable", seed=11)
    first = runner.run(spec).to_json()
    runner.run(trial.make_trial_spec("push", "horizontal_cylinder", study="multi", seed=3))
    again = runner.run(trial.make_trial_spec("bring_left", "sphere", study="multi", setting="variable", seed=11))
    assert again.to_json() == first


def test_stepping_yields_the_recorded_samples(runner):
    spec = trial.make_trial_spec("poke", "vertical_cylinder", angle_deg=-90.0)
    execution = runner.start(spec)
    samples = list(execution)
    result = execution.finish()
    assert len(samples) == actions.SAMPLE_INTERVALS + 1
    assert np.allclose(result.stamps, np.arange(21) / 16.0)
    assert np.array_equal(result.hand, np.stack([s.hand_position for s in samples]))
    assert result.joints.shape == (21, len(result.joint_names))
    assert execution.step() is None


def test_spec_draws_follow_the_studies():
    for seed in range(40):
        single = trial.make_trial_spec("move_away", "vertical_cylinder", seed=seed)
        low, high = actions.ACTIONS["move_away"].angle_range_deg
        assert low <= single.angle_deg <= high and single.setting == "variable"
        offset = np.hypot(single.object_position[0] - 0.47, single.object_position[1])
        assert offset <= trial.DISC_RADIUS
        push = trial.make_trial_spec("push", "vertical_cylinder", seed=seed)
        assert push.object_position[:2] == (0.47, 0.0) and -105 <= push.angle_deg <= -75
    fixed = trial.make_trial_spec("bring_right", "sphere", study="multi", setting="fixed", seed=1)
    assert fixed.object_position == (0.516, 0.0, pytest.approx(world.TABLE_TOP_Z + 0.0289))
    # The thesis's height for the 13 cm cylinder.
    assert trial.make_trial_spec("push", "vertical_cylinder").object_position[2] == pytest.approx(1.08)


def test_at_rest_needs_both_little_motion_and_little_turning():
    still = (np.array([0.5, 0.0, 1.08]), np.array([0.0, 0.0, 0.0, 1.0]))
    assert trial.at_rest(still, still)
    assert not trial.at_rest(still, (still[0] + [0.0, 0.001, 0.0], still[1]))  # 1 mm in 0.1 s
    turned = Rotation.from_rotvec([0.02, 0.0, 0.0]).as_quat()
    assert not trial.at_rest(still, (still[0], turned))


def test_settling_ends_once_the_object_is_at_rest(runner, monkeypatch):
    early = run(runner, "push", "vertical_cylinder", -90.0, seed=0)
    monkeypatch.setattr(trial, "REST_DISTANCE", 0.0)  # never at rest: the whole second
    full = run(runner, "push", "vertical_cylinder", -90.0, seed=0)
    assert math.isclose(full.duration, actions.SAMPLE_INTERVALS * full.spec.sample_period + trial.SETTLE_TIME)
    assert early.duration < full.duration - 0.3
    # What the rest of the second would have moved the pushed cylinder is below a millimetre and a degree.
    assert np.linalg.norm(early.object_final - full.object_final) < 1e-3
    assert abs(early.object_tilt_deg - full.object_tilt_deg) < 1.0


@pytest.mark.parametrize("object_type", ["vertical_cylinder", "sphere", "horizontal_cylinder"])
def test_the_push_is_the_thesis_s_at_its_via_points_and_its_window_ends_at_p1(runner, object_type):
    # docs/experiment.md, "EF push": P1-P3 at 6.5 cm above the table on the 6 cm circle (thesis 4.2.1.1); the
    # five window samples from the 20 cm vicinity entry are the descent onto P1 (the hand rests there), so the
    # window the EF network is given holds none of the push itself.
    spec = trial.make_trial_spec("push", object_type, study="multi", setting="fixed", angle_deg=-90.0)
    plan = actions.plan_action(runner.world, "push", object_type, -90.0, spec.object_position)
    p0, p1, p2, p3 = plan.via_points
    np.testing.assert_allclose(plan.via_points[1:, 2] - world.TABLE_TOP_Z, 0.065)
    assert math.isclose(np.linalg.norm(p1[:2] - p2[:2]), actions.APPROACH_RADIUS) and np.allclose(p3, 2 * p2 - p1)
    path = []
    for q in plan.joint_samples:
        runner.world.set_joints(dict(zip(actions.IK_JOINTS, q, strict=True)))
        path.append(runner.world.link_pose(actions.TOOL_LINK)[0])
    path = np.array(path)
    entry = vicinity_entry(path, np.asarray(spec.object_position))
    p1_knot = actions.ACTIONS["push"].knots[1]
    assert entry + 4 == p1_knot == 8, entry
    assert np.linalg.norm(path[p1_knot] - p1) < 0.002
    steps = np.linalg.norm(np.diff(path, axis=0), axis=1)
    assert steps[p1_knot - 1] < 0.2 * steps.max()  # coming to rest on P1 (1.1 cm against 7 at the fastest)
