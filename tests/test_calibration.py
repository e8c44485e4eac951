"""Calibration figures on hand-made cases (af_predictor.calibration): probabilities, disagreement, ECE,
reliability bins and AUROC, each checked against numbers worked out by hand."""

from __future__ import annotations

import numpy as np
import pytest

from af_predictor.calibration import (
    auroc,
    calibration_summary,
    disagreement,
    ensemble_probabilities,
    expected_calibration_error,
    reliability,
)


def test_probabilities_clip_normalise_and_average_the_members_scores():
    scores = np.array(
        [
            [[1.2, -0.1, 0.0], [0.0, 0.0, 0.0]],  # member 0: clipped to (1, 0, 0); all zero -> uniform
            [[0.5, 0.5, 0.0], [0.0, 0.2, 0.6]],  # member 1
        ]
    )
    p = ensemble_probabilities(scores)
    np.testing.assert_allclose(p, [[0.75, 0.25, 0.0], [1 / 6, 1 / 6 + 0.125, 1 / 6 + 0.375]])
    np.testing.assert_allclose(p.sum(axis=1), 1.0)
    # member argmax: window 0: 0 and 0 (ties go to the first); window 1: 0 and 2
    np.testing.assert_allclose(disagreement(scores, np.array([0, 2])), [0.0, 0.5])


def test_expected_calibration_error_and_reliability_bins_by_hand():
    confidence = np.array([0.95, 0.95, 0.95, 0.95, 0.55, 0.55, 1.0])
    correct = np.array([True, True, True, False, True, False, True])
    diagram = reliability(confidence, correct, bins=10)
    assert diagram["count"][9] == 5 and diagram["count"][5] == 2 and sum(diagram["count"]) == 7  # 1.0: last bin
    assert diagram["accuracy"][9] == pytest.approx(0.8) and diagram["confidence"][9] == pytest.approx(0.96)
    assert diagram["accuracy"][0] is None
    # bin 9: |0.8 - 0.96| * 5, bin 5: |0.5 - 0.55| * 2, over 7 windows
    assert expected_calibration_error(confidence, correct) == pytest.approx((0.16 * 5 + 0.05 * 2) / 7)
    assert expected_calibration_error(np.ones(4), np.ones(4, bool)) == pytest.approx(0.0)
    assert expected_calibration_error(np.array([]), np.array([], bool)) is None
    summary = calibration_summary(confidence, correct)
    assert summary["windows"] == 7 and summary["accuracy"] == pytest.approx(5 / 7)


def test_auroc_counts_pairs_and_ties_by_hand():
    wrong = np.array([True, True, False, False, False])
    assert auroc(np.array([0.9, 0.8, 0.1, 0.2, 0.3]), wrong) == pytest.approx(1.0)
    assert auroc(np.array([0.1, 0.2, 0.9, 0.8, 0.7]), wrong) == pytest.approx(0.0)
    # a binary flag raised on one wrong and one right prediction: pairs (wrong, right) = 6; the flagged wrong one
    # beats the 2 unflagged right ones and ties the flagged one (0.5); the unflagged wrong one ties 2, loses 1
    flag = np.array([1.0, 0.0, 1.0, 0.0, 0.0])
    assert auroc(flag, wrong) == pytest.approx((2 + 0.5 + 1.0) / 6)
    assert auroc(flag, np.zeros(5, bool)) is None


def test_every_window_gets_its_prediction_probability_and_disagreement(tmp_path):
    import csv

    from af_predictor.evaluate import PREDICTION_COLUMNS, write_predictions
    from af_predictor.modelfile import PredictorModel
    from af_predictor.train import TrainConfig, train_ensemble
    from helpers import LAYOUT, synthetic

    data = synthetic(12, (-20.0, 20.0), seed=3)
    config = TrainConfig(epochs=5, seeds=(7, 13, 26))
    t = train_ensemble(data.X, data.Y, config)
    model = PredictorModel(t.ensemble, t.x_scaler, t.y_scaler, LAYOUT, "ef", "sim", config, "")
    with write_predictions(model, data, tmp_path / "p.csv").open() as handle:
        rows = list(csv.DictReader(handle))
    assert tuple(rows[0]) == PREDICTION_COLUMNS and len(rows) == 12
    assert all(0.0 <= float(r["probability"]) <= 1.0 for r in rows)
    assert all(abs(3 * float(r["disagreement"]) - round(3 * float(r["disagreement"]))) < 1e-3 for r in rows)  # of 3
    assert {r["predicted"] for r in rows} <= set(LAYOUT.actions) and [r["action"] for r in rows] == list(data.action)
