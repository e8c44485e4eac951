"""The one homes of small shared concepts agree with what they stand for: stamps, trial events, the study
vocabulary and the window settings."""

import pytest

from af_core import stamps, trial_events
from af_core.study import STUDIES, STUDY_ACTIONS, STUDY_OBJECTS


@pytest.mark.parametrize("ns", [0, 1, 999_999_999, 1_000_000_000, 1_234_567_890_123])
def test_stamps_round_trip_through_nanoseconds(ns):
    stamp = stamps.from_ns(ns)
    assert stamp.sec * stamps.NS_PER_S + stamp.nanosec == ns and 0 <= stamp.nanosec < stamps.NS_PER_S
    assert stamps.to_ns(stamp) == ns
    assert stamps.to_seconds(stamp) == pytest.approx(ns * 1e-9)


@pytest.mark.parametrize("seconds", [0.0, 1 / 16, 1.3125, 12.5 + 1 / 3, 0.9999999999])
def test_seconds_become_whole_nanoseconds_and_a_valid_stamp(seconds):
    whole = int(seconds)
    assert stamps.seconds_to_ns(seconds) == whole * 1_000_000_000 + round((seconds - whole) * 1e9)
    stamp = stamps.from_seconds(seconds)
    assert stamps.to_ns(stamp) == stamps.seconds_to_ns(seconds) and stamp.nanosec < stamps.NS_PER_S


def test_trial_event_kinds_are_the_messages():
    from af_msgs.msg import TrialEvent

    assert (trial_events.START, trial_events.END) == (TrialEvent.START, TrialEvent.END)


def test_the_predictor_layout_speaks_the_study_vocabulary():
    from af_predictor.layout import MULTI_OBJECTS, study_layout

    assert sorted(MULTI_OBJECTS) == sorted(STUDY_OBJECTS["multi"])
    for study in STUDIES:
        layout = study_layout(study)
        assert layout.actions == STUDY_ACTIONS[study] and sorted(layout.objects) == sorted(STUDY_OBJECTS[study])


def test_the_window_defaults_have_one_home():
    import inspect

    from af_frame import WindowSettings, action_frame, fill_short_gaps, vicinity_entry, window
    from af_predictor.layout import Layout

    defaults = WindowSettings()
    assert (defaults.length, defaults.vicinity, defaults.max_gap, defaults.max_filled, defaults.min_speed) == (
        5, 0.20, 2, 2, 0.01,
    )  # fmt: skip
    for function in (action_frame, fill_short_gaps, vicinity_entry, window):
        for name, parameter in inspect.signature(function).parameters.items():
            if name in ("vicinity", "max_gap", "max_filled", "min_speed", "length"):
                assert parameter.default == getattr(defaults, name), (function.__name__, name)
    assert Layout("single", ("push",), ("sphere",)).window == defaults.length
