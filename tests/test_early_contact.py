"""Time before contact of the early predictions (af_predictor.contact) and the accuracy counted against it
(af_predictor.evaluate.contact_results), on hand-made trials worked out by hand."""

from __future__ import annotations

import numpy as np
import pytest

from af_predictor.contact import MOTION_THRESHOLD, contact_index, from_bags, times_before_contact, trial_samples
from af_predictor.evaluate import contact_results

PERIOD_NS = 100_000_000  # 0.1 s between samples
START_NS = 7_000_000_000


def world_state(trial_id: int, tick: int, x: float):
    from af_core.stamps import from_ns
    from af_msgs.msg import WorldState

    state = WorldState(tick=tick, trial_id=trial_id, object_type="sphere")
    state.header.stamp = from_ns(START_NS * trial_id + (tick % 100) * PERIOD_NS)
    state.object_pose.position.x, state.object_pose.position.z = x, 1.03
    return state


def trial_states(trial_id: int, moves_at: int | None, ticks: int = 21) -> list:
    """A trial whose object rests until sample ``moves_at`` and then moves 2 cm a sample (never, with None); at
    rest it jitters by a little under the threshold."""
    xs = [0.5 + 0.8 * MOTION_THRESHOLD * (i % 2) for i in range(ticks)]
    if moves_at is not None:
        xs = [x if i < moves_at else 0.5 + 0.02 * (i - moves_at + 1) for i, x in enumerate(xs)]
    return [world_state(trial_id, 100 * trial_id + i, x) for i, x in enumerate(xs)]


def window(trial_id: int, viewpoint: int, entry: int, samples: int = 5, source: str = "sim"):
    from geometry_msgs.msg import Point

    from af_msgs.msg import FrameWindow

    hand = [Point(x=0.1 * i) for i in range(samples)]
    return FrameWindow(
        trial_id=trial_id, viewpoint_deg=viewpoint, frame_kind="af", source=source, hand=hand, entry_index=entry
    )


def test_contact_is_the_first_sample_the_object_moved_beyond_the_threshold():
    positions = np.zeros((8, 3))
    positions[3:, 0] = [0.8 * MOTION_THRESHOLD, 0.0, 1.2 * MOTION_THRESHOLD, 0.03, 0.06]
    assert contact_index(positions) == 5
    assert contact_index(np.zeros((8, 3))) is None


def test_the_time_before_contact_of_each_prediction_counts_from_its_last_sample_to_the_contact():
    # trial 1 moves at sample 12 (stamp 1.2 s after its first); trial 2 (ticks out of order) at 3; trial 3 never
    states = trial_states(1, 12) + trial_states(2, 3)[::-1] + trial_states(3, None)
    samples = trial_samples(states)
    assert sorted(samples) == [1, 2, 3] and samples[2][0][0] == 2 * START_NS
    windows = [window(1, 0, 8), window(1, 180, 9, source="depth"), window(2, 0, 1), window(3, 0, 8)]
    windows.append(window(1, 90, 17))  # its last samples past the trial's 21
    windows.append(window(1, 30, 2, samples=2))  # a prefix window: the full ones say it
    found = times_before_contact(windows, samples, 5)
    assert sorted(found) == [(1, 0, "sim"), (1, 90, "sim"), (1, 180, "depth"), (2, 0, "sim")]
    np.testing.assert_allclose(found[(1, 0, "sim")], [0.4, 0.3, 0.2, 0.1, 0.0], atol=1e-9)
    np.testing.assert_allclose(found[(1, 180, "depth")], [0.3, 0.2, 0.1, 0.0, -0.1], atol=1e-9)
    np.testing.assert_allclose(found[(2, 0, "sim")], [0.2, 0.1, 0.0, -0.1, -0.2], atol=1e-9)
    np.testing.assert_allclose(found[(1, 90, "sim")], [-0.5, -0.6, -0.7, -0.8, np.nan], atol=1e-9)


def test_the_bags_world_states_and_windows_give_the_same_times(tmp_path):
    from rclpy.serialization import serialize_message

    from af_bag.writer import BagWriter
    from af_core import topics

    bag = tmp_path / "bag"
    with BagWriter(bag) as writer:
        writer.add_topic(topics.WORLD_STATE, "af_msgs/msg/WorldState")
        writer.add_topic(topics.observer_topic(0, "window"), "af_msgs/msg/FrameWindow")
        for t, state in enumerate(trial_states(1, 12), start=1):
            writer.write(topics.WORLD_STATE, serialize_message(state), t)
        writer.write(topics.observer_topic(0, "window"), serialize_message(window(1, 0, 8)), 100)
    found = from_bags([bag], 5)
    assert list(found) == [(1, 0, "sim")]
    np.testing.assert_allclose(found[(1, 0, "sim")], [0.4, 0.3, 0.2, 0.1, 0.0], atol=1e-9)


def test_accuracy_against_time_before_contact_counts_every_prediction_in_its_bin():
    # two members, three windows, predictions after 1 and 2 samples; window 2's contact is unknown
    seconds = np.array([[0.35, 0.25, np.nan], [0.25, 0.15, np.nan]])  # (K, N)
    correct = np.array(
        [
            [[False, True, True], [True, True, True]],  # after 1 sample: members 0 and 1
            [[True, True, False], [True, False, True]],  # after 2 samples
        ]
    )  # (K, S, N)
    found = contact_results(correct, seconds)
    assert found["lower_s"] == [0.3, 0.2, 0.1]  # the latest bin first
    assert found["predictions"] == [1, 2, 1]
    # 0.3-0.4: window 0 after 1 sample, members (F, T); 0.2-0.3: window 1 after 1 (T, T), window 0 after 2 (T, T);
    # 0.1-0.2: window 1 after 2 (T, F)
    assert found["accuracy"] == pytest.approx([0.5, 1.0, 0.5])
    assert found["median_s"] == pytest.approx([0.3, 0.2]) and found["min_s"] == pytest.approx([0.25, 0.15])
    assert found["windows"] == 2 and found["bin_s"] == 0.1
    edge = contact_results(np.ones((1, 1, 2), bool), np.array([[0.3, -0.1]]))  # a time on an edge opens its bin
    assert edge["lower_s"] == [0.3, -0.1]


def test_the_report_shows_accuracy_against_time_before_contact_per_frame_with_its_figure(tmp_path):
    from af_core.topics import REPORT_AXIS_DEG
    from af_experiment.report import early_lines

    def run(frame: str, accuracy: list[float]) -> dict:
        contact = {"bin_s": 0.1, "lower_s": [0.3, 0.2, -0.1], "accuracy": accuracy, "predictions": [4, 6, 2]}
        contact |= {"median_s": [0.3, 0.2], "min_s": [0.25, 0.1], "max_s": [0.4, 0.3], "windows": 3}
        per_view = [[1.0] * len(REPORT_AXIS_DEG)] * 2
        early = {"samples": [1, 2], "accuracy": [0.5, 1.0], "viewpoints": per_view, "windows": [3] * 13}
        early["before_contact"] = contact
        return {"study": "multi", "setting": "fixed", "frame": frame, "source": "sim", "early": early}

    (tmp_path / "figures").mkdir()
    lines = early_lines([run("af", [0.75, 1.0, 1.0]), run("ef", [0.25, 0.5, 0.0])], tmp_path)
    text = "\n".join(lines)
    assert "### Accuracy against time before contact" in text
    assert "| multi-fixed | sim | 0.30 (0.25 to 0.40) | 0.20 (0.10 to 0.30) | 3 |" in text  # once: shared windows
    assert "| study | frame | source | 0.3 to 0.4 s | 0.2 to 0.3 s | -0.1 to 0.0 s |" in text
    assert "| multi-fixed | ef | sim | 0.25 (4) | 0.50 (6) | 0.00 (2) |" in text
    assert (tmp_path / "figures" / "early_time.png").stat().st_size > 0
    assert "![early recognition against time before contact](figures/early_time.png)" in text
    no_contact = run("af", [1.0, 1.0, 1.0])
    del no_contact["early"]["before_contact"]
    assert "time before contact" not in "\n".join(early_lines([no_contact], tmp_path))


def test_af_eval_on_bags_writes_the_accuracy_against_time_before_contact(tmp_path):
    import json
    import subprocess

    from rclpy.serialization import serialize_message

    from af_bag.writer import BagWriter
    from af_core import topics
    from helpers import AF, trial_dicts, write_bag

    trials = trial_dicts()
    train = tmp_path / "train.jsonl"  # the same reaches 2 mm higher: other windows than the test bag's
    moved = [t | {"trial_id": 10 + t["trial_id"], "hand": (np.array(t["hand"]) + 0.002).tolist()} for t in trials]
    train.write_text("".join(json.dumps(t) + "\n" for t in moved))
    model = tmp_path / "early.afm"
    argv = [AF, "train", "--trials", str(train), "--frame", "af", "--early", "--epochs", "5", "--seeds", "7"]
    subprocess.run([*argv, "--out", str(model)], check=True, capture_output=True, timeout=300)
    write_bag(tmp_path / "windows", trials)  # every observer's windows of trials 1 and 2, entry index 0
    with BagWriter(tmp_path / "states") as writer:
        writer.add_topic(topics.WORLD_STATE, "af_msgs/msg/WorldState")
        for t, state in enumerate(trial_states(1, 12) + trial_states(2, 10), start=1):
            writer.write(topics.WORLD_STATE, serialize_message(state), t)
    bags = [str(tmp_path / "windows"), str(tmp_path / "states")]
    subprocess.run([AF, "eval", "--model", str(model), "--bags", *bags, "--out", str(tmp_path / "ev")], check=True,
                   capture_output=True, timeout=300)  # fmt: skip
    early = json.loads((tmp_path / "ev" / "results.json").read_text())["early"]
    contact = early["before_contact"]
    # 12 observers' windows of trial 1 (contact 1.2 s after the entry sample) and of trial 2 (1.0 s)
    assert contact["windows"] == 24 and sum(contact["predictions"]) == 24 * 5
    assert contact["median_s"] == pytest.approx([1.1, 1.0, 0.9, 0.8, 0.7])
    assert contact["min_s"][0] == pytest.approx(1.0) and contact["max_s"][-1] == pytest.approx(0.8)
    assert contact["lower_s"] == [1.2, 1.1, 1.0, 0.9, 0.8, 0.7, 0.6]
