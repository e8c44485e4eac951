"""Thesis-style result figures (figures 14-24): rows accuracy, angle error, effect error; a column per object;
x the viewpoint difference; a line per action with its standard-deviation band over the seeds.

Every figure is written three times side by side: PNG at 300 dpi, SVG and PDF (vector, fonts embedded), without
dates in the files so that redrawing the same data gives the same bytes. Legends sit outside the axes, where
they cannot cover a curve.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")  # files only: no display on robots, CI or containers
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

ROWS = (("accuracy", "accuracy"), ("angle_rmse_deg", "angle RMSE (deg)"), ("effect_rmse_cm", "effect RMSE (cm)"))
FORMATS = ("png", "svg", "pdf")
PNG_DPI = 300
"""Journals ask for 300 dpi for line art with text."""
GAP_MARKER = "x"
"""Drawn on the x axis of an error row where a viewpoint has windows but no correct recognition (no error)."""
_METADATA = {"png": {"Software": None}, "svg": {"Date": None}, "pdf": {"CreationDate": None}}
STYLE = {"pdf.fonttype": 42, "svg.fonttype": "path", "svg.hashsalt": "af-mirror"}
"""TrueType fonts in PDFs (editable text), text as paths in SVGs (no font needed to show it), stable ids."""


def save_figure(fig: Figure, path: str | Path) -> Path:
    """Write ``fig`` as ``path`` with the suffixes png, svg and pdf, close it and return the PNG's path."""
    png = Path(path).with_suffix(".png")
    with matplotlib.rc_context(STYLE):
        for suffix in FORMATS:
            fig.savefig(png.with_suffix(f".{suffix}"), dpi=PNG_DPI, metadata=_METADATA[suffix])
    plt.close(fig)
    return png


def _series(values: list[float | None]) -> np.ndarray:
    return np.array([np.nan if v is None else v for v in values], dtype=float)


def gaps(results: dict[str, Any], metric: str, obj: str, action: str) -> list[int]:
    """Viewpoints (degrees, report axis) where ``metric`` (an error) has no value though windows were scored
    there: no seed recognised any of them, so there is no error to average."""
    accuracy = results["accuracy"][obj][action]["mean"]
    values = results[metric][obj][action]["mean"]
    return [
        v for v, a, e in zip(results["viewpoints_deg"], accuracy, values, strict=True) if a is not None and e is None
    ]


def _scored(results: dict[str, Any], obj: str, action: str) -> bool:
    return any(v is not None for v in results["accuracy"][obj][action]["mean"])


def results_figure(results: dict[str, Any]) -> Figure:
    """The figure of ``results`` (the structure of :func:`af_predictor.evaluate.evaluate`)."""
    x = results["viewpoints_deg"]
    # Objects and actions without a scored window (a run on a subset of the study) would be empty panels.
    objects = [o for o in results["objects"] if any(_scored(results, o, a) for a in results["actions"])]
    actions = [a for a in results["actions"] if any(_scored(results, o, a) for o in objects)]
    objects, actions = objects or results["objects"], actions or results["actions"]
    fig, axes = plt.subplots(
        len(ROWS), len(objects), figsize=(4.2 * len(objects), 9.0), squeeze=False, sharex=True, layout="constrained"
    )
    handles: dict[str, Any] = {}
    for col, obj in enumerate(objects):
        for row, (metric, label) in enumerate(ROWS):
            ax = axes[row][col]
            for action in actions:
                mean = _series(results[metric][obj][action]["mean"])
                std = _series(results[metric][obj][action]["std"])
                (line,) = ax.plot(x, mean, marker="o", markersize=3, label=action)
                handles.setdefault(action, line)
                # A band of mean +- std would leave the range a metric can take: clip it there.
                high = 1.0 if metric == "accuracy" else np.inf
                low, top = np.clip(mean - std, 0.0, high), np.clip(mean + std, 0.0, high)
                ax.fill_between(x, low, top, color=line.get_color(), alpha=0.2, linewidth=0)
                missing = gaps(results, metric, obj, action) if metric != "accuracy" else []
                if missing:
                    # On the x axis (axes coordinates in y): the marker does not change the error scale.
                    (gap,) = ax.plot(
                        missing, [0.0] * len(missing), GAP_MARKER, color=line.get_color(), markersize=6,
                        transform=ax.get_xaxis_transform(), clip_on=False,
                    )  # fmt: skip
                    handles.setdefault("gap", gap)
            ax.set_xticks(x[::2])
            ax.grid(alpha=0.3)
            if row == 0:
                ax.set_title(obj.replace("_", " "))
                ax.set_ylim(-0.05, 1.05)
            else:
                ax.set_ylim(bottom=0.0)
            if col == 0:
                ax.set_ylabel(label)
            if row == len(ROWS) - 1:
                ax.set_xlabel("viewpoint difference (deg)")
    labels = list(actions)
    lines = [handles[a] for a in actions if a in handles]
    if "gap" in handles:
        lines.append(Line2D([], [], linestyle="", marker=GAP_MARKER, color="0.3"))
        labels.append("no correct recognition: no error (gap in the line)")
    fig.legend(lines, labels, loc="outside lower center", ncols=min(len(labels), 6), fontsize=8, frameon=False)
    seeds = len(results["seeds"])
    fig.suptitle(
        f"{results['frame'].upper()}, {results['source']} data, {results['study']}-object study, {seeds} seeds"
    )
    return fig


def plot_results(results: dict[str, Any], path: str | Path) -> Path:
    """Draw ``results`` into ``path`` (PNG, SVG and PDF side by side); returns the PNG's path."""
    return save_figure(results_figure(results), path)


def trajectories_figure(trials: list[dict[str, Any]], per_action: int = 6) -> Figure:
    """Hand trajectories of recorded trials like thesis figures 9-10: top view (x forward, y left) and side view
    (x, z) in the world frame, a colour per action, the object's initial position marked.

    ``trials``: dicts with ``action``, ``object``, ``hand`` (T, 3) and ``object_initial`` (3,), metres.
    """
    actions = list(dict.fromkeys(t["action"] for t in trials))
    fig, (top, side) = plt.subplots(1, 2, figsize=(11, 5.2), layout="constrained")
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
    fig.legend(loc="outside lower center", ncols=max(1, min(len(actions), 6)), fontsize=8, frameon=False)
    fig.suptitle("recorded hand trajectories (world frame; red squares: the object at the start)")
    return fig


def plot_trajectories(trials: list[dict[str, Any]], path: str | Path, per_action: int = 6) -> Path:
    """Draw :func:`trajectories_figure` into ``path`` (PNG, SVG and PDF); returns the PNG's path."""
    return save_figure(trajectories_figure(trials, per_action), path)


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
    return save_figure(fig, path)
