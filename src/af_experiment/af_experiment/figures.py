"""The report's pictures of the recorded data (thesis figures 9-10 and camera frames), drawn with the style and
file formats of :mod:`af_predictor.plots`."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.figure import Figure

from af_predictor.plots import save_figure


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


RELIABILITY_VIEWS = ((0, "0 deg"), (180, "180 deg"), (None, "every viewpoint"))
"""The reliability curves each panel of :func:`reliability_figure` draws: a viewpoint of the report axis, or all."""


def reliability_figure(runs: list[dict[str, Any]]) -> Figure:
    """Reliability diagrams (mean confidence against accuracy per confidence bin), a panel per run (frame kind and
    source, ``af eval``'s ``calibration``), a line per viewpoint of ``RELIABILITY_VIEWS``; the diagonal is a
    calibrated ensemble. ``runs``: results with a ``calibration`` entry."""
    from af_core.topics import REPORT_AXIS_DEG

    columns = min(4, len(runs))
    rows = math.ceil(len(runs) / columns)
    fig, axes = plt.subplots(rows, columns, figsize=(3.2 * columns, 3.2 * rows), squeeze=False, layout="constrained")
    for ax, run in zip(axes.flat, runs, strict=False):
        calibration = run["calibration"]
        for viewpoint, label in RELIABILITY_VIEWS:
            group = (
                calibration["all"] if viewpoint is None else calibration["viewpoints"][REPORT_AXIS_DEG.index(viewpoint)]
            )
            if group is None:
                continue
            diagram = group["reliability"]
            points = [(c, a) for c, a in zip(diagram["confidence"], diagram["accuracy"], strict=True) if c is not None]
            if points:
                ece = "-" if group["ece"] is None else f"{group['ece']:.2f}"
                ax.plot(*zip(*points, strict=True), marker="o", markersize=3, label=f"{label} (ECE {ece})")
        ax.plot([0, 1], [0, 1], color="grey", linewidth=0.8, linestyle="--")
        ax.set(xlim=(0, 1), ylim=(0, 1.02), title=f"{run['frame']}, {run['source']}", xlabel="confidence")
        ax.set_ylabel("accuracy")
        ax.legend(fontsize=6, loc="upper left")
    for ax in list(axes.flat)[len(runs) :]:
        ax.axis("off")
    return fig


def plot_reliability(runs: list[dict[str, Any]], path: Path) -> Path:
    """:func:`reliability_figure` saved as ``path`` (PNG, SVG and PDF)."""
    return save_figure(reliability_figure(runs), path)


def _accuracy_by_source(runs: list[dict[str, Any]], xlabel: str, curve) -> tuple[Figure, list]:
    """A panel per source, in each a line per frame kind of ``curve(run)`` (its x and accuracy values): the early
    figures' common layout; returns the figure and the panels' axes."""
    sources = list(dict.fromkeys(run["source"] for run in runs))
    fig, axes = plt.subplots(1, len(sources), figsize=(4.5 * len(sources), 3.6), squeeze=False, layout="constrained")
    for ax, source in zip(axes[0], sources, strict=True):
        for run in (r for r in runs if r["source"] == source):
            ax.plot(*curve(run), marker="o", markersize=3, label=run["frame"])
        ax.set(ylim=(0, 1.02), title=f"{source} data", xlabel=xlabel)
        ax.set_ylabel("accuracy (all viewpoints)")
        ax.legend(fontsize=7)
    return fig, list(axes[0])


def early_figure(runs: list[dict[str, Any]]) -> Figure:
    """Accuracy over the test windows against the samples seen past the vicinity entry (``af eval``'s
    ``early``), a panel per source, a line per frame kind. ``runs``: results with an ``early`` entry."""
    fig, axes = _accuracy_by_source(
        runs, "samples seen past the vicinity entry", lambda run: (run["early"]["samples"], run["early"]["accuracy"])
    )
    for ax in axes:
        ax.set_xticks(runs[0]["early"]["samples"])
    return fig


def plot_early(runs: list[dict[str, Any]], path: Path) -> Path:
    """:func:`early_figure` saved as ``path`` (PNG, SVG and PDF)."""
    return save_figure(early_figure(runs), path)


def early_contact_figure(runs: list[dict[str, Any]]) -> Figure:
    """Accuracy of the early predictions against the time before contact (``af eval``'s
    ``early.before_contact``, bins of ``bin_s``: a point at each bin's centre), a panel per source, a line per
    frame kind; time runs left to right towards the contact at 0. ``runs``: results with that entry."""

    def curve(run: dict[str, Any]) -> tuple[list[float], list[float]]:
        contact = run["early"]["before_contact"]
        return [lower + contact["bin_s"] / 2 for lower in contact["lower_s"]], contact["accuracy"]

    fig, axes = _accuracy_by_source(runs, "time before contact (s)", curve)
    for ax in axes:
        ax.axvline(0.0, color="grey", linewidth=0.8, linestyle="--")
        ax.invert_xaxis()
    return fig


def plot_early_contact(runs: list[dict[str, Any]], path: Path) -> Path:
    """:func:`early_contact_figure` saved as ``path`` (PNG, SVG and PDF)."""
    return save_figure(early_contact_figure(runs), path)


def perception_modes_figure(runs: list[dict[str, Any]]) -> Figure:
    """Accuracy over all test trials against the viewpoint, a panel per frame kind (rows) and object (columns,
    the last the mean over the objects), a line per source (simulator, each depth perception mode), labelled
    with its perception and sensor: the modes side by side, like thesis figure 22 per object. ``runs``:
    results.json runs of one study (runs without trial counts: the accuracy over the windows made)."""
    from af_core.topics import REPORT_AXIS_DEG

    frames = list(dict.fromkeys(run["frame"] for run in runs))
    objects = list(dict.fromkeys(obj for run in runs for obj in run["objects"]))
    columns = [*objects, "mean"] if len(objects) > 1 else objects
    fig, axes = plt.subplots(
        len(frames), len(columns), figsize=(3.3 * len(columns), 2.8 * len(frames)), squeeze=False, layout="constrained"
    )
    for row, frame in zip(axes, frames, strict=True):
        for ax, column in zip(row, columns, strict=True):
            for run in (r for r in runs if r["frame"] == frame):
                metric = "accuracy_all_trials" if "accuracy_all_trials" in run else "accuracy"
                chosen = run["objects"] if column == "mean" else [column] if column in run["objects"] else []
                cells = [run[metric][obj][action]["mean"] for obj in chosen for action in run["actions"]]
                values = [[cell[i] for cell in cells if cell[i] is not None] for i in range(len(REPORT_AXIS_DEG))]
                points = [(v, float(np.mean(kept))) for v, kept in zip(REPORT_AXIS_DEG, values, strict=True) if kept]
                if points:
                    label = f"{run['source']} ({run.get('perception', '-')}, {run.get('sensor', '-')})"
                    ax.plot(*zip(*points, strict=True), marker="o", markersize=3, linewidth=1, label=label)
            ax.set(ylim=(-0.02, 1.02), xticks=range(-180, 181, 60), title=f"{frame.upper()}, {column}")
            ax.set_xlabel("viewpoint (deg)", fontsize=8)
            ax.set_ylabel("accuracy, all trials", fontsize=8)
            ax.grid(alpha=0.3)
    handles, labels = axes[0][0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncols=max(1, len(labels)), fontsize=8, frameon=False)
    return fig


def plot_perception_modes(runs: list[dict[str, Any]], path: Path) -> Path:
    """:func:`perception_modes_figure` saved as ``path`` (PNG, SVG and PDF)."""
    return save_figure(perception_modes_figure(runs), path)


RMSE_LABELS = ("angle RMSE (deg)", "effect RMSE (cm)")
"""The axis labels of :func:`rmse_epochs_figure`'s panels, one per ``af_predictor.rmse_history.METRICS``."""


def rmse_epochs_figure(runs: list[dict[str, Any]]) -> Figure:
    """The held-out RMSE of the angle and of the effect over the training epochs, like thesis figure 13: a panel
    each, a line per run (frame and source; the study too where there are several) with the mean over the seeds
    and a band of ± one standard deviation, clipped at 0. ``runs``: results with an ``rmse_epochs`` entry."""
    from af_predictor.rmse_history import KEY, METRICS

    studies = {f"{run['study']}-{run['setting']}" for run in runs}
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8), layout="constrained")
    for run in runs:
        history = run[KEY]
        label = f"{run['frame'].upper()}, {run['source']}"
        if len(studies) > 1:
            label = f"{run['study']}-{run['setting']} {label}"
        for ax, key in zip(axes, METRICS, strict=True):
            values = np.asarray(history[key], dtype=float)  # (epochs, seeds)
            mean, std = values.mean(axis=1), values.std(axis=1)
            (line,) = ax.plot(history["epochs"], mean, marker=".", markersize=3, label=label)
            band = np.maximum(mean - std, 0.0), mean + std
            ax.fill_between(history["epochs"], *band, color=line.get_color(), alpha=0.2)
    for ax, ylabel in zip(axes, RMSE_LABELS, strict=True):
        ax.set(xlabel="epoch", ylabel=ylabel, ylim=(0, None))
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7)
    windows = sorted({run[KEY]["windows"] for run in runs})
    fig.suptitle(
        f"test RMSE over the epochs (the actor's view of {'/'.join(map(str, windows))} held-out windows; "
        "mean and std over the seeds)",
        fontsize=9,
    )
    return fig


def plot_rmse_epochs(runs: list[dict[str, Any]], path: Path) -> Path:
    """:func:`rmse_epochs_figure` saved as ``path`` (PNG, SVG and PDF)."""
    return save_figure(rmse_epochs_figure(runs), path)


def sequence_figure(sequence: dict[str, Any]) -> Figure:
    """One trial as observers saw it, like thesis figures 28-31: a 3D panel per viewpoint in that observer's
    egocentric frame (x forward from the observer, z up, metres), the gripper's path coloured by time, the object
    at every tick, and the window the egocentric network is given (large dots).

    ``sequence``: ``action``, ``object``, ``trial_id`` and ``views``: {viewpoint (deg): {``hand`` (T, 3),
    ``object`` (T, 3), ``window`` (W, 3) or None}}, in the observer's frame (:func:`af_experiment.report.sequences`).
    """
    views = sequence["views"]
    fig = plt.figure(figsize=(5.2 * len(views), 4.8), layout="constrained")
    for index, (viewpoint, view) in enumerate(sorted(views.items(), key=lambda item: abs(item[0])), start=1):
        ax = fig.add_subplot(1, len(views), index, projection="3d")
        hand, obj = np.asarray(view["hand"], dtype=float), np.asarray(view["object"], dtype=float)
        ax.plot(*hand.T, color="grey", linewidth=0.8)
        points = ax.scatter(*hand.T, c=np.arange(len(hand)), cmap="viridis", s=8, label="gripper")
        ax.scatter(*obj.T, color="red", marker="s", s=8, label="object")
        if view.get("window") is not None:
            window = np.asarray(view["window"], dtype=float)
            ax.scatter(*window.T, facecolors="none", edgecolors="black", s=60, label="EF window")
        ax.set(xlabel="x (m)", ylabel="y (m)", zlabel="z (m)")
        ax.set_aspect("equal")
        who = "the actor" if viewpoint == 0 else "an observer"
        ax.set_title(f"{who} at {viewpoint} deg", fontsize=9)
        ax.legend(fontsize=7, loc="upper left")
    fig.colorbar(points, ax=fig.axes, shrink=0.6, label="sample (tick order)")
    fig.suptitle(
        f"{sequence['action']} of the {sequence['object'].replace('_', ' ')} (trial {sequence['trial_id']}), in "
        "each observer's egocentric frame",
        fontsize=10,
    )
    return fig


def plot_sequence(sequence: dict[str, Any], path: Path) -> Path:
    """:func:`sequence_figure` saved as ``path`` (PNG, SVG and PDF)."""
    return save_figure(sequence_figure(sequence), path)
