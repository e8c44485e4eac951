"""One trial seen from the twelve viewpoints: identical AF windows, different EF windows (thesis chapter V)."""

import itertools

import numpy as np
import pytest

from af_core.topics import VIEWPOINTS_DEG
from af_frame import frame_windows, observer_views, to_observer_frame
from af_frame.synthetic import reach_trajectory

PIVOT = np.array([0.47, 0.0, 1.08])  # the fixed-setting object position, world frame, m
DT = 1 / 16


def views_of_reach(obj, heading_deg):
    hand = reach_trajectory(obj, heading_deg)
    return observer_views(hand, obj, VIEWPOINTS_DEG, pivot=PIVOT)


@pytest.mark.parametrize("heading_deg", [0.0, -30.0, 45.0, 170.0])
@pytest.mark.parametrize("offset", [(0.0, 0.0), (0.05, -0.04)], ids=["fixed", "variable"])
def test_twelve_viewpoints_give_identical_af_windows_and_different_ef_windows(heading_deg, offset):
    obj = PIVOT + [*offset, 0.0]
    windows = {phi: frame_windows(view.hand, view.obj, DT) for phi, view in views_of_reach(obj, heading_deg).items()}
    actor = windows[0]
    assert actor.af.filled == 0 and 0 < actor.af.entry_index < 10
    for phi, seen in windows.items():
        assert seen.af.entry_index == actor.af.entry_index, phi
        np.testing.assert_allclose(seen.af.points, actor.af.points, rtol=0, atol=1e-9, err_msg=f"AF at {phi}")
    for a, b in itertools.combinations(VIEWPOINTS_DEG, 2):
        difference = np.linalg.norm(windows[a].ef.points - windows[b].ef.points, axis=1).max()
        # Two observers 30 degrees apart see a hand 5-15 cm from the object at least 2.5 cm apart.
        assert difference > 0.025, (a, b, difference)


def test_observers_see_the_same_object_position_and_stand_around_it():
    views = views_of_reach(PIVOT, 0.0)
    for view in views.values():
        np.testing.assert_allclose(view.obj, PIVOT, atol=1e-12)
    actor_origin = np.array([0.0, 0.0, PIVOT[2]])
    # Across the table (180) the actor stands 2 x 0.47 m ahead; at 90 (the actor's head turned 90 degrees
    # counter-clockwise about the object, to the actor's right) the actor is ahead-left of the observer.
    np.testing.assert_allclose(to_observer_frame(actor_origin, 180, PIVOT), [0.94, 0.0, PIVOT[2]], atol=1e-12)
    np.testing.assert_allclose(to_observer_frame(actor_origin, 90, PIVOT), [0.47, 0.47, PIVOT[2]], atol=1e-12)
    np.testing.assert_allclose(to_observer_frame(actor_origin, -90, PIVOT), [0.47, -0.47, PIVOT[2]], atol=1e-12)
