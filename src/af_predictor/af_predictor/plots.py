"""Thesis-style result figures (figures 14-24): rows accuracy, angle error, effect error; a column per object;
x the viewpoint difference; a line per action with its standard-deviation band over the seeds."""

from __future__ import annotations

import math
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


def plot_trajectories(trials: list[dict[str, Any]], path: str | Path, per_action: int = 6) -> Path:
    """Hand trajectories of recorded trials like thesis figures 9-10: top view (x forward, y left) and side view
    (x, z) in the world frame, a colour per action, the object's initial position marked.

    ``trials``: dicts with ``action``, ``object``, ``hand`` (T, 3) and ``object_initial`` (3,), metres.
    """
    actions = list(dict.fromkeys(t["action"] for t in trials))
    fig, (top, side) = plt.subplots(1, 2, figsize=(11, 4.8))
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for index, action in enumerate(actions):
        colour = colours[index % len(colours)]
        chosen = [t for t in trials if t["action"] == action][:per_action]
        for n, trial in enumerate(chosen):
            hand = np.asarray(trial["hand"], dtype=float)
            label = action if n == 0 else None
            top.plot(hand[:, 0], hand[:, 1], color=colour, linewidth=1, marker=".", markersize=3, label=label)
            side.plot(hand[:, 0], hand[:, 2], color=colour, linewidth=1, marker=".", markersize=3)
            obj = np.asarray(trial["object_initial"], dtype=float)
            top.plot(obj[0], obj[1], "s", color="red", markersize=4)
            side.plot(obj[0], obj[2], "s", color="red", markersize=4)
    top.set(xlabel="x (m, forward)", ylabel="y (m, left)", title="top view", aspect="equal")
    side.set(xlabel="x (m, forward)", ylabel="z (m, up)", title="side view", aspect="equal")
    for ax in (top, side):
        ax.grid(alpha=0.3)
    top.legend(fontsize=8, loc="best")
    fig.suptitle("recorded hand trajectories (world frame; red squares: the object at the start)")
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_camera_frames(views: list[Any], path: str | Path, title: str) -> Path:
    """A grid of annotated camera frames (:class:`af_perception.overlay.AnnotatedView`), one per viewpoint,
    each titled with its viewpoint and the 3D errors of the object and gripper estimates."""
    columns = 4
    rows = math.ceil(len(views) / columns)
    fig, axes = plt.subplots(rows, columns, figsize=(3.4 * columns, 2.8 * rows), squeeze=False)
    for ax in axes.flat:
        ax.axis("off")
    for ax, view in zip(axes.flat, views, strict=False):
        ax.imshow(view.image)

        def text(value: float) -> str:
            return "unseen" if not np.isfinite(value) else f"{value:.1f} cm"

        ax.set_title(
            f"{view.viewpoint_deg} deg: object {text(view.object_error_cm)}, gripper {text(view.hand_error_cm)}",
            fontsize=8,
        )
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path
