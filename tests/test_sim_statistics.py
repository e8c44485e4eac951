"""Success rates over random trials (thesis ranges): poke knocks the cylinder over, grasps reach their goals, push
rolls the horizontal cylinder aside.

``AF_SIM_STATISTICS_TRIALS`` sets the trials per case (default 10 for grasps, poke always at least 50, the
horizontal cylinder's push at least 30); the figures in docs/simulation.md were measured with
``AF_SIM_STATISTICS_TRIALS=50`` (and with 10 per grasp case).
"""

from __future__ import annotations

import os

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from af_sim import trial

TRIALS = int(os.environ.get("AF_SIM_STATISTICS_TRIALS", "10"))
GOAL_TOLERANCE = 0.05


@pytest.fixture(scope="module")
def runner():
    with trial.TrialRunner() as shared:
        yield shared


def seeds(case: str, count: int) -> list[int]:
    """Distinct, reproducible seeds per case, so cases do not share their draws."""
    return np.random.default_rng(sum(map(ord, case))).integers(0, 2**31, size=count).tolist()


def test_poke_knocks_the_vertical_cylinder_over(runner):
    count = max(TRIALS, 50)
    tilts = [runner.run(trial.make_trial_spec("poke", "vertical_cylinder", seed=s)).object_tilt_deg
             for s in seeds("poke", count)]  # fmt: skip
    rate = np.mean(np.array(tilts) > 60.0)
    print(f"poke: {rate:.0%} of {count} trials tilt the cylinder over 60 degrees")
    assert rate >= 0.9


GRASP_CASES = [("single", None, action, "vertical_cylinder") for action in ("move_away", "bring_to_mouth")] + [
    ("multi", setting, action, object_type)
    for setting in trial.SETTINGS
    for action in trial.STUDY_ACTIONS["multi"]
    if action != "push"
    for object_type in trial.STUDY_OBJECTS["multi"]
]


@pytest.mark.parametrize("study, setting, action, object_type", GRASP_CASES)
def test_grasp_actions_reach_their_goal(runner, study, setting, action, object_type):
    distances = []
    for seed in seeds(f"{study}{setting}{action}{object_type}", TRIALS):
        spec = trial.make_trial_spec(action, object_type, study=study, setting=setting, seed=seed)
        result = runner.run(spec)
        distances.append(np.linalg.norm(result.object_final - result.goal))
    rate = np.mean(np.array(distances) < GOAL_TOLERANCE)
    print(f"{study} {setting} {action} {object_type}: {rate:.0%} of {TRIALS} within 5 cm of the goal")
    assert rate >= 0.95, distances


@pytest.mark.parametrize("setting", trial.SETTINGS)
def test_push_rolls_the_horizontal_cylinder_aside(runner, setting):
    # Its near end lies under P1: the fingers come down on it and squeeze it out sideways, turning it about its
    # axis. It must not be flung across the table (the hand once came down through it and shot it 83 cm).
    count = max(TRIALS, 30)
    aside, turns, distances = [], [], []
    for seed in seeds(f"push{setting}", count):
        spec = trial.make_trial_spec("push", "horizontal_cylinder", study="multi", setting=setting, seed=seed)
        result = runner.run(spec)
        start = Rotation.from_quat(result.object_orientations[0])
        end = Rotation.from_quat(result.object_final_orientation)
        turns.append(np.degrees(abs((end * start.inv()).as_rotvec() @ start.apply([1.0, 0.0, 0.0]))))
        aside.append(abs(result.effect[1]))
        distances.append(np.linalg.norm(result.effect[:2]))
    aside_rate, turn_rate = np.mean(np.array(aside) > 0.02), np.mean(np.array(turns) > 15.0)
    print(f"multi {setting} push horizontal_cylinder, {count} trials: {aside_rate:.0%} over 2 cm aside, "
          f"{turn_rate:.0%} turned over 15 degrees (median {np.median(turns):.0f}), "
          f"farthest {max(distances) * 100:.1f} cm")  # fmt: skip
    assert aside_rate >= 0.85
    assert turn_rate >= 0.5
    assert max(distances) < 0.2
