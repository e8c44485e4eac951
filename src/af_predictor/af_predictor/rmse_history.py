"""The held-out RMSE of the angle and effect outputs over the training epochs (thesis figure 13).

``af train --test-bags`` evaluates the ensemble on held-out windows every ``--test-every`` epochs
(:func:`af_predictor.train.train_study`, which records each member's mean squared error per output); this module
turns that record into the model file's ``extra["rmse_epochs"]``, which ``af eval`` copies into its results::

    {"epochs": [100, 200, ...], "windows": 45,
     "angle_rmse_deg": [[seed 1, seed 2, ...], ...],   # one row per entry of "epochs"
     "effect_rmse_cm": [[...], ...]}

The RMSE is over every held-out window (not only the recognised ones, unlike ``af eval``'s errors): the angle's
``sqrt(mean(error**2))`` in degrees and the effect's ``sqrt(mean(|error|**2))`` of the Euclidean distance, cm.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from af_predictor.layout import Layout

KEY = "rmse_epochs"
"""The name of the history in the model file's ``extra`` and in ``af eval``'s results."""
METRICS = ("angle_rmse_deg", "effect_rmse_cm")
"""The history's two RMSE series, (epochs, seeds) each."""


def rmse_history(epochs: np.ndarray, mse: np.ndarray, layout: Layout, windows: int) -> dict[str, Any]:
    """The history of the epochs ``epochs`` (K,) from each member's mean squared error per output ``mse``
    (K, S, out) in raw units over ``windows`` held-out windows."""
    mse = np.asarray(mse, dtype=np.float64)
    if mse.ndim != 3 or len(mse) != len(epochs) or mse.shape[2] != layout.n_outputs:
        raise ValueError(f"held-out errors of shape {mse.shape}: expected ({len(epochs)}, S, {layout.n_outputs})")
    angle = np.sqrt(mse[..., layout.angle.start])
    effect = 100.0 * np.sqrt(mse[..., layout.effect].sum(axis=-1))
    return {
        "epochs": [int(e) for e in epochs],
        "windows": int(windows),
        "angle_rmse_deg": angle.round(6).tolist(),
        "effect_rmse_cm": effect.round(6).tolist(),
    }
