"""Thesis-style result figures (figures 14-24): rows accuracy, angle error, effect error; a column per object;
x the viewpoint difference; a line per action with its standard-deviation band over the seeds."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")  # files only: no display on robots, CI or containers
import matplotlib.pyplot as plt
import numpy as np

ROWS = (("accuracy", "accuracy"), ("angle_rmse_deg", "angle RMSE (deg)"), ("effect_rmse_cm", "effect RMSE (cm)"))


def _series(values: list[float | None]) -> np.ndarray:
    return np.array([np.nan if v is None else v for v in values], dtype=float)


def plot_results(results: dict[str, Any], path: str | Path) -> Path:
    """Draw ``results`` (the structure of :func:`af_predictor.evaluate.evaluate`) into the image file ``path``."""
    objects, actions, x = results["objects"], results["actions"], results["viewpoints_deg"]
    fig, axes = plt.subplots(len(ROWS), len(objects), figsize=(4.2 * len(objects), 8.5), squeeze=False, sharex=True)
    for col, obj in enumerate(objects):
        for row, (metric, label) in enumerate(ROWS):
            ax = axes[row][col]
            for action in actions:
                mean = _series(results[metric][obj][action]["mean"])
                std = _series(results[metric][obj][action]["std"])
                (line,) = ax.plot(x, mean, marker="o", markersize=3, label=action)
                ax.fill_between(x, mean - std, mean + std, color=line.get_color(), alpha=0.2, linewidth=0)
            ax.set_xticks(x[::2])
            ax.grid(alpha=0.3)
            if row == 0:
                ax.set_title(obj.replace("_", " "))
                ax.set_ylim(-0.05, 1.05)
            if col == 0:
                ax.set_ylabel(label)
            if row == len(ROWS) - 1:
                ax.set_xlabel("viewpoint difference (deg)")
    axes[0][0].legend(fontsize=8)
    seeds = len(results["seeds"])
    fig.suptitle(
        f"{results['frame'].upper()}, {results['source']} data, {results['study']}-object study, {seeds} seeds"
    )
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
