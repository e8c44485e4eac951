"""The baseline frame kinds beside AF and EF (af_predictor.kinds): their windows, the rotation augmentation and
the view-adaptive network, on small synthetic data sets (seconds each)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from af_frame.canonical import hand_centred, principal_rotation
from af_frame.errors import DegenerateVelocityError
from af_predictor.dataset import Dataset
from af_predictor.evaluate import sample_scores
from af_predictor.kinds import FRAME_KINDS, augmented, rotate_about_z, window_in
from af_predictor.model import configure_torch
from af_predictor.modelfile import PredictorModel, load_model, save_model
from af_predictor.predict import member_outputs
from af_predictor.train import TrainConfig, train_ensemble
from af_predictor.view_adaptive import train_view_adaptive
from helpers import LAYOUT, reach, synthetic


@pytest.fixture(autouse=True)
def one_thread():
    """One torch thread, as the commands use (threads spinning on a busy machine make training crawl)."""
    threads = torch.get_num_threads()
    configure_torch()
    yield
    torch.set_num_threads(threads)


def accuracy(model: PredictorModel, data: Dataset) -> float:
    return float(sample_scores(LAYOUT, member_outputs(model, data.X), data.Y)["correct"].mean())


def wrap_deg(angle: np.ndarray) -> np.ndarray:
    return (np.asarray(angle) + 180.0) % 360.0 - 180.0


def test_the_principal_frame_and_the_hand_centred_window_do_not_depend_on_the_view():
    window = reach(20.0, 0.03)
    canonical, _ = window_in("pca", window)
    for turn in (90.0, 180.0, -150.0):
        turned = rotate_about_z(window[None], np.radians([turn]))[0]
        np.testing.assert_allclose(window_in("pca", turned)[0], canonical, atol=1e-9)
    assert np.allclose(principal_rotation(window)[2], [0, 0, 1])
    assert principal_rotation(window)[0] @ (window[-1] - window[0]) > 0  # x along the motion
    np.testing.assert_allclose(hand_centred(window)[0], 0.0)
    np.testing.assert_allclose(np.diff(hand_centred(window), axis=0), np.diff(window, axis=0))
    with pytest.raises(DegenerateVelocityError, match="principal direction"):
        principal_rotation(np.tile([0.1, 0.0, 0.0], (5, 1)))
    assert set(FRAME_KINDS) == {"af", "ef", "ef-rot", "hand-af", "pca", "view-adaptive"}


def test_augmentation_turns_windows_and_effects_and_keeps_the_world_targets():
    data = synthetic(4, (0.0, 0.0), seed=1)
    more = augmented(data, copies=3, seed=2)
    assert len(more) == 12 and list(more.trial_id) == [0, 0, 0, 1, 1, 1, 2, 2, 2, 3, 3, 3]
    hand, effect = more.X.reshape(12, 5, 3), more.Y[:, LAYOUT.effect]
    np.testing.assert_allclose(
        np.linalg.norm(hand[..., :2], axis=-1),
        np.repeat(np.linalg.norm(data.X.reshape(4, 5, 3)[..., :2], axis=-1), 3, 0),
        atol=1e-6,
    )
    np.testing.assert_allclose(hand[..., 2], np.repeat(data.X.reshape(4, 5, 3)[..., 2], 3, 0), atol=1e-7)
    # the effect turns with the window: its angle to the window's motion stays
    motion = hand[:, -1] - hand[:, 0]
    np.testing.assert_allclose(motion[:, 0] * effect[:, 1] - motion[:, 1] * effect[:, 0], 0.0, atol=1e-6)
    np.testing.assert_array_equal(more.Y[:, LAYOUT.action.start :], np.repeat(data.Y[:, LAYOUT.action.start :], 3, 0))


def test_rotation_augmentation_lets_the_ef_model_recognise_off_view_where_the_plain_ef_cannot():
    train = synthetic(160, (-20.0, 20.0), seed=3)
    config = TrainConfig(epochs=150, seeds=(7, 13))
    plain = train_ensemble(train.X, train.Y, config)
    turned = train_ensemble(augmented(train).X, augmented(train).Y, config)
    models = [
        PredictorModel(t.ensemble, t.x_scaler, t.y_scaler, LAYOUT, "ef", "sim", config, "") for t in (plain, turned)
    ]
    at_0, at_180 = synthetic(100, (-20.0, 20.0), seed=4), synthetic(100, (-20.0, 20.0), seed=4, turn_deg=180.0)
    assert accuracy(models[0], at_0) > 0.95 and accuracy(models[1], at_0) > 0.95
    # from across the table a left bend of the reach looks like ... the actor's right bend, turned: the plain EF
    # network has never seen windows there and does no better than chance; the augmented one recognises them
    assert accuracy(models[0], at_180) < 0.7
    assert accuracy(models[1], at_180) > 0.9


def test_the_view_adaptive_network_recovers_a_known_rotation_and_survives_its_model_file(tmp_path):
    train = augmented(synthetic(120, (-20.0, 20.0), seed=5), copies=8)
    config = TrainConfig(epochs=60, seeds=(7, 13))
    torch.manual_seed(0)
    trained = train_view_adaptive(train.X, train.Y, LAYOUT, config)
    model = PredictorModel(
        trained.ensemble, trained.x_scaler, trained.y_scaler, LAYOUT, "view-adaptive", "sim", config, "digest"
    )
    network = load_model(save_model(model, tmp_path / "va.afm")).ensemble
    base = synthetic(20, (-20.0, 20.0), seed=6)
    scaled = torch.from_numpy(model.x_scaler.transform(base.X))
    for turn in (90.0, 180.0, -120.0):
        seen = synthetic(20, (-20.0, 20.0), seed=6, turn_deg=turn)
        turned = torch.from_numpy(model.x_scaler.transform(seen.X))
        # to see the turned window as it saw the original, the subnetwork turns it back by the known angle
        difference = wrap_deg(network.rotation_deg(turned) - network.rotation_deg(scaled) + turn)
        assert np.median(np.abs(difference)) < 15.0, (turn, difference.round(0))
    assert accuracy(model, synthetic(100, (-20.0, 20.0), seed=7, turn_deg=150.0)) > 0.9
    np.testing.assert_allclose(
        member_outputs(load_model(tmp_path / "va.afm"), base.X), member_outputs(model, base.X), atol=1e-5
    )
