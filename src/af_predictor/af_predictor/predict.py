"""What the ensemble makes of inputs: every member's raw outputs, and the ensemble's combined prediction."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from af_predictor.calibration import disagreement, ensemble_probabilities
from af_predictor.dataset import encode
from af_predictor.modelfile import PredictorModel
from af_predictor.predictor_declaration import RANGE_MARGIN


def member_outputs(model: PredictorModel, X: np.ndarray) -> np.ndarray:
    """Raw inputs ``X`` (N, n_inputs) -> every member's unscaled outputs (S, N, n_outputs), float64."""
    X = np.asarray(X)
    if X.ndim != 2 or X.shape[1] != model.layout.n_inputs:
        raise ValueError(f"inputs have shape {X.shape}, the model expects (N, {model.layout.n_inputs})")
    scaled = model.ensemble.predict(torch.from_numpy(model.x_scaler.transform(X))).numpy()
    return model.y_scaler.inverse(scaled)


def out_of_range(model: PredictorModel, X: np.ndarray, margin: float = RANGE_MARGIN) -> np.ndarray:
    """Per row of ``X`` (N, n_inputs), whether any input lies beyond the training min/max by more than ``margin``
    of its span: (N,) bool."""
    slack = margin * (model.x_scaler.hi - model.x_scaler.lo)
    X = np.asarray(X)
    return np.any((X < model.x_scaler.lo - slack) | (X > model.x_scaler.hi + slack), axis=-1)


@dataclass(frozen=True)
class EnsemblePrediction:
    """The ensemble's prediction for one window: means over members and their spread (population std).

    ``action_scores`` (A,) is the mean action block; ``action`` its argmax; ``confidence`` the fraction of
    members whose own argmax is ``action``; ``probability`` the ensemble's probability of ``action`` and
    ``disagreement`` the share of members whose argmax is another action (:mod:`af_predictor.calibration`).
    ``effect``, ``effect_std`` (3,) metres in the window's frame; ``object_position``, ``object_position_std``
    (3,) metres in the world frame.
    """

    action_scores: np.ndarray
    action: str
    confidence: float
    angle_deg: float
    angle_std_deg: float
    effect: np.ndarray
    effect_std: np.ndarray
    object_position: np.ndarray
    object_position_std: np.ndarray
    out_of_range: bool
    probability: float
    disagreement: float


def predict_window(
    model: PredictorModel, hand: np.ndarray, object_type: str, margin: float = RANGE_MARGIN
) -> EnsemblePrediction:
    """Predict from one hand window (W, 3) in the model's frame; raises ``ValueError`` for a bad window."""
    layout = model.layout
    x = encode(layout, hand, object_type)
    out = member_outputs(model, x[None, :])[:, 0, :]  # (S, n_outputs)
    scores = out[:, layout.action]
    mean_scores = scores.mean(axis=0)
    best = int(np.argmax(mean_scores))
    return EnsemblePrediction(
        action_scores=mean_scores,
        action=layout.actions[best],
        confidence=float(np.mean(np.argmax(scores, axis=1) == best)),
        angle_deg=float(out[:, layout.angle].mean()),
        angle_std_deg=float(out[:, layout.angle].std()),
        effect=out[:, layout.effect].mean(axis=0),
        effect_std=out[:, layout.effect].std(axis=0),
        object_position=out[:, layout.position].mean(axis=0),
        object_position_std=out[:, layout.position].std(axis=0),
        out_of_range=bool(out_of_range(model, x[None, :], margin)[0]),
        probability=float(ensemble_probabilities(scores[:, None, :])[0, best]),
        disagreement=float(disagreement(scores[:, None, :], np.array([best]))[0]),
    )
