"""The transformer's logic without ROS: ordering by tick, when windows are built, what is counted."""

from collections import Counter

import numpy as np
import pytest

from af_frame import WindowSettings, frame_windows, observer_views
from af_frame.assembly import TrackFailure, TrackKey, TrackWindows, TrialAssembler, TrialInfo
from af_frame.synthetic import reach_trajectory

OBJ = np.array([0.47, 0.0, 1.08])
INFO = TrialInfo(sample_period=1 / 16, object_type="vertical_cylinder")
HAND = reach_trajectory(OBJ, -30.0)
FIRST_TICK = 100


def assembler(**kwargs) -> TrialAssembler:
    return TrialAssembler(WindowSettings(), Counter(), **kwargs)


def feed(asm, trial_id, viewpoint, ticks, hand=HAND, obj=OBJ, now=0.0):
    """Detections of ``ticks`` (indices into ``hand``) for one track; returns everything that came back."""
    key = TrackKey(trial_id, viewpoint, "sim")
    results = []
    for index in ticks:
        results += asm.add(key, FIRST_TICK + index, 1_000 * index, hand[index], obj, now)
    return results


def test_windows_are_published_once_the_window_is_complete_in_any_arrival_order():
    asm = assembler()
    asm.start(1, INFO, 0.0)
    order = list(range(len(HAND)))
    order[3], order[6] = order[6], order[3]
    results = feed(asm, 1, 0, order)
    (published,) = results
    expected = frame_windows(HAND, OBJ, INFO.sample_period)
    np.testing.assert_allclose(published.windows.af.points, expected.af.points, atol=1e-12)
    np.testing.assert_allclose(published.windows.ef.points, expected.ef.points, atol=1e-12)
    entry = expected.af.entry_index
    assert published.windows.af.entry_index == entry and published.stamp_ns == 1_000 * (entry + 4)
    assert asm.counts["out_of_order"] == 3  # ticks 4, 5 and 3 arrive after tick 6
    assert asm.counts["windows_published"] == 1


def test_a_missing_tick_waits_for_the_end_and_is_filled_there():
    asm = assembler(end_grace_s=0.5)
    asm.start(1, INFO, 0.0)
    entry = frame_windows(HAND, OBJ, INFO.sample_period).af.entry_index
    assert feed(asm, 1, 0, [i for i in range(len(HAND)) if i != entry + 1]) == []
    assert asm.end(1, INFO, 1.0) == []  # grace: detections may still be in flight
    (published,) = asm.expire(1.5)
    assert published.windows.af.filled == 1 and asm.open_trials == []
    assert feed(asm, 1, 0, [entry + 1]) == [] and asm.counts["late_detection"] == 1


def test_a_trial_announced_only_by_its_end_event_is_still_transformed():
    asm = assembler(end_grace_s=0.0)
    assert feed(asm, 7, 30, range(len(HAND))) == []
    (published,) = asm.end(7, INFO, 0.1)
    assert isinstance(published, TrackWindows) and published.info == INFO


def test_detections_of_a_trial_no_event_announces_are_counted_after_the_timeout():
    asm = assembler(unknown_trial_timeout_s=2.0)
    feed(asm, 9, 0, range(4), now=0.0)
    assert asm.expire(1.0) == [] and asm.counts["unknown_trial"] == 0
    assert asm.expire(2.5) == [] and asm.counts["unknown_trial"] == 4 and asm.open_trials == []


def test_a_track_that_cannot_give_a_window_is_reported_with_its_reason():
    asm = assembler(end_grace_s=0.0)
    asm.start(2, INFO, 0.0)
    far = HAND + [1.0, 0.0, 0.0]
    feed(asm, 2, 0, range(len(HAND)), hand=far)
    feed(asm, 2, 0, [3])  # a duplicate
    (failure,) = asm.end(2, INFO, 0.0)
    assert isinstance(failure, TrackFailure) and failure.reason == "no_vicinity_entry"
    assert "never comes within 20.0 cm" in failure.message
    assert asm.counts["no_vicinity_entry"] == 1 and asm.counts["duplicate_tick"] == 1


def test_the_oldest_open_trial_is_ended_when_too_many_are_open():
    asm = assembler(max_open_trials=2)
    for trial_id in (1, 2):
        asm.start(trial_id, INFO, 0.0)
        feed(asm, trial_id, 0, range(3))  # not yet in the vicinity: nothing built
    results = asm.start(3, INFO, 0.0)
    assert [r.reason for r in results] == ["no_vicinity_entry"] and asm.open_trials == [2, 3]
    assert asm.counts["trial_evicted"] == 1


@pytest.mark.parametrize("viewpoints", [(0, 180), (30, -120)])
def test_entry_indices_agree_between_observers_when_one_misses_the_first_tick(viewpoints):
    asm = assembler(end_grace_s=0.0)
    asm.start(4, INFO, 0.0)
    views = observer_views(HAND, OBJ, viewpoints)
    first, second = viewpoints
    feed(asm, 4, first, range(len(HAND)), hand=views[first].hand, obj=views[first].obj)
    feed(asm, 4, second, range(1, len(HAND)), hand=views[second].hand, obj=views[second].obj)
    results = asm.end(4, INFO, 0.0)
    assert len(results) == 1  # the first track was published early, the second (tick 0 missing) now
    assert results[0].key.viewpoint_deg == second
    assert results[0].windows.af.entry_index == frame_windows(HAND, OBJ, INFO.sample_period).af.entry_index


def test_a_corrupt_tick_far_from_the_trial_is_dropped_instead_of_buffered():
    asm = assembler(max_trial_samples=1000)
    asm.start(3, INFO, 0.0)
    feed(asm, 3, 0, range(3))
    assert asm.add(TrackKey(3, 0, "sim"), 2**63, 0, HAND[3], OBJ, 0.0) == []
    assert asm.counts["tick_out_of_range"] == 1
    (published,) = feed(asm, 3, 0, range(3, len(HAND)))
    assert published.windows.af.entry_index == frame_windows(HAND, OBJ, INFO.sample_period).af.entry_index
