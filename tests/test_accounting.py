"""Honest accounting: accuracy over all test trials beside the windows made, the coverage, Wilson intervals."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest
from scipy.stats import binomtest

from af_core.topics import REPORT_AXIS_DEG
from af_experiment.report import headline, headline_table, interval_text, shortfalls
from af_predictor import evaluate as evaluation
from af_predictor.dataset import TEST, Record, build_dataset
from af_predictor.layout import study_layout
from af_predictor.model import MinMaxScaler


def _record(trial_id: int, viewpoint: int, action: str = "push") -> Record:
    hand = np.linspace([0.2, 0.0, 0.06], [0.08, 0.0, 0.06], 5)
    zero = np.zeros(3)
    return Record(trial_id, viewpoint, "af", "depth", action, "vertical_cylinder", hand, zero, -60.0, zero)


def _evaluate_perfectly(monkeypatch, data):
    """``evaluate`` with two members that both recognise every window made (their outputs are the targets)."""
    monkeypatch.setattr(evaluation, "member_outputs", lambda model, X: np.stack([data.Y, data.Y]))
    config = SimpleNamespace(seeds=(7, 13))
    scaler = MinMaxScaler.fit(data.X)  # the out-of-range flag's training range
    model = SimpleNamespace(
        layout=data.layout, frame="af", setting="fixed", config=config, x_scaler=scaler, prefixes={}
    )
    return evaluation.evaluate(model, data)


def test_a_trial_without_a_window_counts_as_not_recognised(monkeypatch):
    layout = study_layout("single")
    ran = {t: ("push", "vertical_cylinder") for t in range(1, 6)}
    # Trials 4 and 5 ran but no window of theirs was made at 90 deg; every trial has its window at 0 deg.
    records = [_record(t, 0) for t in range(1, 6)] + [_record(t, 90) for t in range(1, 4)]
    data = build_dataset(records, layout, "af", "depth", split=TEST, ran=ran, observers=(0, 90))
    results = _evaluate_perfectly(monkeypatch, data.test())
    i, j = REPORT_AXIS_DEG.index(90), REPORT_AXIS_DEG.index(0)
    cell = {key: results[key]["vertical_cylinder"]["push"] for key in ("accuracy", "accuracy_all_trials", "coverage")}
    assert cell["accuracy"]["mean"][i] == 1.0  # the three windows made are right
    assert math.isclose(cell["accuracy_all_trials"]["mean"][i], 0.6) and cell["accuracy_all_trials"]["std"][i] == 0.0
    assert math.isclose(cell["coverage"]["mean"][i], 0.6)
    assert results["n_samples"]["vertical_cylinder"]["push"][i] == 3
    assert results["n_trials"]["vertical_cylinder"]["push"][i] == 5
    assert cell["accuracy_all_trials"]["mean"][j] == cell["coverage"]["mean"][j] == 1.0
    # An observer that watched no trial of a cell has no figure there.
    assert cell["accuracy_all_trials"]["mean"][REPORT_AXIS_DEG.index(30)] is None
    # The other actions ran no trial: no figure, no trial counted.
    assert results["n_trials"]["vertical_cylinder"]["poke"][j] == 0


def test_without_the_trials_that_ran_the_windows_are_the_trials(monkeypatch):
    layout = study_layout("single")
    data = build_dataset([_record(t, 0) for t in range(1, 4)], layout, "af", "depth", split=TEST)
    results = _evaluate_perfectly(monkeypatch, data.test())
    assert results["coverage"]["vertical_cylinder"]["push"]["mean"][REPORT_AXIS_DEG.index(0)] == 1.0


def test_the_split_is_drawn_over_every_trial_that_ran():
    """A trial with no window anywhere keeps the split it would have had: the test trials do not shift."""
    layout = study_layout("multi")
    ran = {t: ("push", "vertical_cylinder") for t in range(1, 11)}
    records = [_record(t, 0) for t in range(2, 11)]  # trial 1 (the first: a test trial in the multi study) lost
    data = build_dataset(records, layout, "af", "depth", ran=ran, observers=(0,))
    assert data.trials[1][2] == TEST and data.trials[2][2] == TEST
    assert sorted(set(data.trial_id[data.split == TEST].tolist())) == [2]


@pytest.mark.parametrize(("k", "n"), [(8, 10), (0, 10), (10, 10), (3, 45), (44, 45)])
def test_the_wilson_interval_is_scipys(k, n):
    expected = binomtest(k, n).proportion_ci(method="wilson")
    lower, upper = evaluation.wilson_interval(k / n, n)
    assert math.isclose(lower, expected.low, abs_tol=1e-9) and math.isclose(upper, expected.high, abs_tol=1e-9)


def test_the_wilson_interval_of_8_in_10():
    lower, upper = evaluation.wilson_interval(0.8, 10)
    assert round(lower, 3) == 0.490 and round(upper, 3) == 0.943
    assert evaluation.wilson_interval(0.5, 0) is None
    assert interval_text(0.8, 10) == "0.800 (0.49-0.94, 10)" and interval_text(None, 10) == "-"


def _run(made: dict[int, float], every: dict[int, float], windows: dict[int, int], trials: int) -> dict:
    def axis(values, default=None):
        return [values.get(180 if v == -180 else v, default) for v in REPORT_AXIS_DEG]

    cell = {"mean": axis(made), "std": [0.0] * 13}
    return {
        "study": "multi",
        "setting": "fixed",
        "frame": "af",
        "source": "depth",
        "perception": "model",
        "sensor": "ideal",
        "seeds": [7, 13, 26],
        "objects": ["sphere"],
        "actions": ["push"],
        "accuracy": {"sphere": {"push": cell}},
        "accuracy_all_trials": {"sphere": {"push": {"mean": axis(every), "std": [0.0] * 13}}},
        "n_samples": {"sphere": {"push": axis(windows, 0)}},
        "n_trials": {"sphere": {"push": axis(dict.fromkeys(windows, trials), 0)}},
    }


def test_the_headline_leads_with_all_trials_and_says_what_each_figure_rests_on():
    run = _run({0: 1.0, 90: 0.9, 180: 1.0}, {0: 1.0, 90: 0.6, 180: 0.8}, {0: 10, 90: 6, 180: 8}, 10)
    top = headline(run)
    assert top["all_trials"]["min"] == (0.6, 10) and top["made"]["min"] == (0.9, 6)
    assert top["windows"] == 24 and top["trials"] == 30  # -180 is 180's observer: counted once
    header, _, row = headline_table([run])
    assert header.index("all trials: min over viewpoints") < header.index("min over viewpoints")
    cells = [c.strip() for c in row.strip("|").split("|")]
    assert cells[:5] == ["multi-fixed", "AF", "depth", "model", "ideal"]
    assert cells[5] == interval_text(0.6, 10) and cells[6] == interval_text(0.8, 30)
    assert cells[-3:] == ["24 (80 %)", "30", "3"]


def test_a_cell_falls_short_on_its_all_trials_accuracy():
    run = _run({0: 1.0, 90: 1.0}, {0: 1.0, 90: 0.6}, {0: 10, 90: 6}, 10)
    (line,) = shortfalls(run, None)
    assert line.startswith("sphere push at 90 deg: 0.60 (0.31-0.83, 10) over all trials, 1.00 (0.61-1.00, 6)")
    assert "3 seeds (target 0.95)" in line


def test_a_viewpoint_that_made_no_window_enters_the_all_trials_figures_as_zero():
    run = _run({0: 1.0}, {0: 1.0, 30: 0.0}, {0: 10, 30: 0}, 10)
    top = headline(run)
    assert top["all_trials"]["min"] == (0.0, 10) and top["all_trials"]["mean"] == (0.5, 20)
    assert top["made"]["min"] == (1.0, 10) and top["trials"] == 20 and top["windows"] == 10
    (line,) = shortfalls(run, None)
    assert line.startswith("sphere push at 30 deg: 0.00 (0.00-0.28, 10) over all trials, - over the windows made")


def test_af_eval_prints_both_forms_and_the_coverage(monkeypatch):
    from af_predictor.commands.eval_model import _summary

    ran = {t: ("push", "vertical_cylinder") for t in range(1, 6)}
    records = [_record(t, 0) for t in range(1, 6)] + [_record(t, 90) for t in range(1, 4)]
    data = build_dataset(records, study_layout("single"), "af", "depth", split=TEST, ran=ran, observers=(0, 90))
    text = _summary(_evaluate_perfectly(monkeypatch, data.test()))
    (push,) = [line for line in text.splitlines() if "push" in line]
    assert push.split()[2:] == ["1.000", "/", "1.000", "(100%)", "0.600", "/", "1.000", "(", "60%)", "-"]


def test_depth_effect_targets_come_from_the_first_and_last_perceived_object_positions():
    from af_predictor.dataset import perceived_effects, records_from_messages

    ring = lambda x, y, z: {"x": x, "y": y, "z": z}  # noqa: E731

    def seen(tick, x, visible=True, source="depth", viewpoint=90):
        return {
            "tick": tick, "trial_id": 4, "viewpoint_deg": viewpoint, "source": source,
            "object": ring(x, 0.5, 0.0) if visible else ring(float("nan"), 0.0, 0.0), "object_visible": visible,
        }  # fmt: skip

    # Out of order, unseen at the end and a simulator detection: the last *seen* depth position counts.
    detections = [seen(3, 0.30), seen(1, 0.10), seen(5, 0.0, visible=False), seen(2, 0.9, source="sim")]
    effects = perceived_effects(detections)
    np.testing.assert_allclose(effects[(4, 90)], [0.2, 0.0, 0.0])
    window = {
        "trial_id": 4, "viewpoint_deg": 90, "frame_kind": "af", "source": "depth",
        "hand": [ring(0.1 * i, 0.0, 0.05) for i in range(5)],
        "x_axis": ring(0.0, 1.0, 0.0), "y_axis": ring(-1.0, 0.0, 0.0), "z_axis": ring(0.0, 0.0, 1.0),
    }  # fmt: skip
    end = {
        "event": 1, "trial_id": 4, "action": "push", "object_type": "vertical_cylinder", "action_angle_deg": -90.0,
        "effect": ring(0.5, 0.0, 0.0), "object_initial_pose": {"position": ring(0.47, 0.0, 1.08)},
    }  # fmt: skip
    unseen = dict(window, viewpoint_deg=180)
    records, dropped = records_from_messages([window, unseen], [end], effects=effects)
    (record,) = records
    np.testing.assert_allclose(record.effect, [0.0, -0.2, 0.0], atol=1e-12)  # the perceived 0.2, not the 0.5
    assert dropped == {"object never seen": 1}
    simulator, _ = records_from_messages([window], [end])
    assert not np.allclose(simulator[0].effect, record.effect)
