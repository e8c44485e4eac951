"""Thesis-style result figures (figures 14-24): rows accuracy, angle error, effect error; a column per object;
x the viewpoint difference; a line per action with its standard-deviation band over the seeds.

Every figure is written three times side by side: PNG at 300 dpi, SVG and PDF (vector, fonts embedded), without
dates in the files so that redrawing the same data gives the same bytes. Legends sit outside the axes, where
they cannot cover a curve.
"""

from __future__ import annotations

import io
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")  # files only: no display on robots, CI or containers
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from af_core.files import write_atomic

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
            drawn = io.BytesIO()  # drawn in memory, then written whole: a full disk leaves no half figure
            fig.savefig(drawn, format=suffix, dpi=PNG_DPI, metadata=_METADATA[suffix])
            write_atomic(png.with_suffix(f".{suffix}"), drawn.getvalue())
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
