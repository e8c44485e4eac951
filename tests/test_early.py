"""Early recognition (af_predictor.early): one ensemble per prefix length, causal, kept in the model file."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from af_predictor.early import early_outputs, prefix_dataset, prefix_inputs, prefix_lengths
from af_predictor.evaluate import sample_scores
from af_predictor.model import configure_torch
from af_predictor.modelfile import PredictorModel, load_model, save_model
from af_predictor.train import TrainConfig, train_study
from helpers import LAYOUT, synthetic


@pytest.fixture(autouse=True)
def one_thread():
    threads = torch.get_num_threads()
    configure_torch()
    yield
    torch.set_num_threads(threads)


def early_model(epochs: int = 150) -> PredictorModel:
    """A model of the synthetic bending reaches with its early ensembles for 1..4 samples."""
    train = synthetic(160, (-20.0, 20.0), seed=11)
    config = TrainConfig(epochs=epochs, seeds=(7, 13))
    cuts = {k: prefix_dataset(train, k) for k in (*prefix_lengths(LAYOUT), LAYOUT.window)}
    results = {k: train_study([(cut.X, cut.Y)], config)[0] for k, cut in cuts.items()}

    def wrap(k: int) -> PredictorModel:
        t = results[k]
        return PredictorModel(t.ensemble, t.x_scaler, t.y_scaler, cuts[k].layout, "ef", "sim", config, "d")

    model = wrap(LAYOUT.window)
    model.prefixes = {k: wrap(k) for k in prefix_lengths(LAYOUT)}
    return model


def test_a_prediction_after_k_samples_does_not_change_when_later_samples_change(tmp_path):
    model = load_model(save_model(early_model(epochs=20), tmp_path / "early.afm"))
    assert sorted(model.prefixes) == [1, 2, 3, 4] and model.prefixes[2].layout.window == 2
    X = synthetic(30, (-20.0, 20.0), seed=12).X
    before = early_outputs(model, X)
    for k in (1, 2, 3, 4):
        changed = X.copy()
        changed[:, 3 * k : LAYOUT.hand.stop] += np.random.default_rng(k).normal(0.0, 0.1, (30, 3 * (5 - k)))
        after = early_outputs(model, changed)
        np.testing.assert_array_equal(after[k], before[k])  # causal: samples k.. are never seen
        for j in range(1, k + 1):
            np.testing.assert_array_equal(after[j], before[j])
        assert np.abs(after[5] - before[5]).max() > 1e-3  # the full window does see them
    np.testing.assert_array_equal(prefix_inputs(LAYOUT, X, 2), X[:, :6])


def test_recognition_improves_as_the_samples_that_tell_the_actions_apart_arrive():
    model = early_model()
    test = synthetic(200, (-20.0, 20.0), seed=13)
    accuracy = {
        k: float(sample_scores(LAYOUT, out, test.Y)["correct"].mean())
        for k, out in early_outputs(model, test.X).items()
    }
    # the first sample lies on the straight line to the object for both bends: nothing to tell them apart yet
    assert accuracy[1] < 0.75, accuracy
    assert accuracy[3] > 0.95 and accuracy[5] > 0.95, accuracy


def test_the_transformer_logic_publishes_each_prefix_window_as_its_sample_arrives_and_never_changes_it():
    from collections import Counter

    from af_frame import WindowSettings, frame_windows
    from af_frame.assembly import TrackKey, TrialAssembler, TrialInfo
    from af_frame.synthetic import reach_trajectory

    obj, info = np.array([0.47, 0.0, 1.08]), TrialInfo(1 / 16, "vertical_cylinder")
    hand = reach_trajectory(obj, -30.0)
    full = frame_windows(hand, obj, info.sample_period)
    entry = full.af.entry_index
    asm = TrialAssembler(WindowSettings(), Counter(), prefix_windows=True)
    asm.start(1, info, 0.0)
    arrived = {}
    for index in range(len(hand)):
        for result in asm.add(TrackKey(1, 0, "sim"), index, index, hand[index], obj, 0.0):
            arrived[len(result.windows.af.points)] = (index, result)
    # after k samples past the entry (index entry + k - 1) the window of k samples is out, and it is the first k
    # samples of the full window: what later samples bring changes nothing already published
    assert sorted(arrived) == [1, 2, 3, 4, 5]
    for k, (index, result) in arrived.items():
        assert index == max(entry + k - 1, 4)  # the origin waits for 5 object samples
        np.testing.assert_allclose(result.windows.af.points, full.af.points[:k], atol=1e-12)
        np.testing.assert_allclose(result.windows.ef.points, full.ef.points[:k], atol=1e-12)
    assert asm.counts["prefix_windows_published"] == 4 and asm.counts["windows_published"] == 1
