"""Simulator-provided data of real simulated trials, seen from all twelve viewpoints: one AF window for all,
a different EF window for each (thesis 5.1.2: in a noise-free simulation the AF views are identical)."""

import itertools

import numpy as np
import pytest

from af_core.topics import VIEWPOINTS_DEG
from af_frame.observers import observer_views
from af_frame.windows import frame_windows
from af_sim.trial import TrialRunner, make_trial_spec


@pytest.fixture(scope="module")
def simulated_trials():
    with TrialRunner() as runner:
        yield [
            runner.run(make_trial_spec("push", "vertical_cylinder", study="single", seed=3)),
            runner.run(make_trial_spec("move_away", "sphere", study="multi", setting="fixed", seed=4)),
        ]


def test_real_trials_give_one_af_window_and_twelve_ef_windows(simulated_trials):
    for result in simulated_trials:
        views = observer_views(result.hand, result.object_initial, VIEWPOINTS_DEG)
        windows = {phi: frame_windows(v.hand, v.obj, result.spec.sample_period) for phi, v in views.items()}
        actor = windows[0]
        assert actor.af.filled == 0 and actor.af.points.shape == (5, 3)
        for phi, seen in windows.items():
            np.testing.assert_allclose(seen.af.points, actor.af.points, atol=1e-9, err_msg=f"AF at {phi} deg")
            assert seen.af.entry_index == actor.af.entry_index
        for a, b in itertools.combinations(VIEWPOINTS_DEG, 2):
            difference = np.abs(windows[a].ef.points - windows[b].ef.points).max()
            assert difference > 0.01, f"{result.spec.action}: EF windows at {a} and {b} deg are alike"
