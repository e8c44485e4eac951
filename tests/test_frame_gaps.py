"""Missing samples: short gaps are interpolated and counted, long ones raise, the entry ignores missing rows."""

import numpy as np
import pytest

from af_frame import (
    MissingSamplesError,
    TooShortError,
    WindowSettings,
    action_frame,
    fill_short_gaps,
    frame_windows,
    object_origin,
    vicinity_entry,
)

OBJ = np.array([0.47, 0.0, 1.08])
DT = 0.1


def straight_reach(samples: int = 14) -> np.ndarray:
    """(samples, 3): constant velocity through the object, 5 cm per sample, heading 45 degrees from +x, slightly
    descending; sample 3 is 20.1 cm from the object, sample 4 (the entry) 15.1 cm, sample 7 is the object."""
    direction = np.array([np.cos(np.pi / 4), np.sin(np.pi / 4), -0.1])
    return OBJ + (np.arange(samples)[:, None] - 7) * 0.05 * direction


def test_straight_reach_enters_at_sample_4():
    distances = np.linalg.norm(straight_reach() - OBJ, axis=1)
    assert vicinity_entry(straight_reach(), OBJ) == 4, distances.round(3)


def test_a_gap_of_two_window_samples_is_filled_exactly_and_counted():
    clean = frame_windows(straight_reach(), OBJ, DT)
    hand = straight_reach()
    hand[6:8] = np.nan
    gappy = frame_windows(hand, OBJ, DT)
    assert gappy.af.filled == gappy.ef.filled == 2 and clean.af.filled == 0
    np.testing.assert_allclose(gappy.af.points, clean.af.points, atol=1e-12)
    np.testing.assert_allclose(gappy.ef.points, clean.ef.points, atol=1e-12)


def test_a_gap_of_three_window_samples_raises():
    hand = straight_reach()
    hand[5:8] = np.nan
    with pytest.raises(MissingSamplesError, match="3 samples long"):
        frame_windows(hand, OBJ, DT)


def test_more_filled_samples_than_allowed_raise_and_the_limit_is_a_setting():
    hand = straight_reach()
    hand[[5, 6, 8]] = np.nan  # two gaps, three filled window samples
    with pytest.raises(MissingSamplesError, match="max_filled=2"):
        frame_windows(hand, OBJ, DT)
    assert frame_windows(hand, OBJ, DT, WindowSettings(max_filled=3)).af.filled == 3


def test_a_gap_running_to_the_end_of_the_trajectory_is_not_extrapolated():
    hand = straight_reach(samples=9)
    hand[8] = np.nan
    with pytest.raises(MissingSamplesError, match="end of the trajectory"):
        frame_windows(hand, OBJ, DT)


def test_a_trajectory_ending_inside_the_window_raises():
    with pytest.raises(TooShortError, match="samples 4..8 but the trajectory has 7"):
        frame_windows(straight_reach(samples=7), OBJ, DT)


def test_the_entry_is_the_first_valid_sample_inside_the_vicinity():
    hand = straight_reach()
    hand[4] = np.nan  # the true entry is occluded: the window starts at the next measured sample
    windows = frame_windows(hand, OBJ, DT)
    assert windows.af.entry_index == 5 and windows.af.filled == 0
    # The velocity uses the interpolated sample 4, so for a straight reach the frame does not change.
    np.testing.assert_allclose(windows.af.frame.rotation, action_frame(straight_reach(), OBJ, DT).rotation)


def test_the_sample_before_the_entry_in_a_long_gap_raises():
    hand = straight_reach()
    hand[1:4] = np.nan
    with pytest.raises(MissingSamplesError, match="before the vicinity entry"):
        action_frame(hand, OBJ, DT)


def test_fill_short_gaps_leaves_end_gaps_and_long_gaps_missing():
    points = np.arange(30.0).reshape(10, 3)
    points[[0, 2, 5, 6, 7, 9]] = np.nan
    points[4, 1] = np.nan  # one bad coordinate makes the whole row missing
    filled, was_filled = fill_short_gaps(points, max_gap=2)
    np.testing.assert_array_equal(was_filled, [False, False, True, False, False, False, False, False, False, False])
    np.testing.assert_allclose(filled[2], [6.0, 7.0, 8.0])
    assert np.isnan(filled[[0, 4, 5, 6, 7, 9]]).all()
    _, was_filled = fill_short_gaps(points, max_gap=4)
    assert was_filled[[2, 4, 5, 6, 7]].all() and not was_filled[[0, 9]].any()


def test_object_origin_is_the_median_of_the_first_visible_samples():
    samples = np.tile(OBJ, (8, 1))
    samples[0] = np.nan
    samples[2] += [0.0, 0.0, 0.5]  # a wrong blob on one sample
    samples[6:] += [0.3, 0.0, 0.0]  # later the hand has moved the object
    np.testing.assert_allclose(object_origin(samples, samples=5), OBJ)
    with pytest.raises(MissingSamplesError, match="missing in all 3"):
        object_origin(np.full((3, 3), np.nan))
