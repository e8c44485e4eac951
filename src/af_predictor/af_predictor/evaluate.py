"""Offline evaluation as the thesis reports it (5.1.2, chapter VI), per viewpoint, action and object.

Each ensemble member is scored on its own, then the figures are averaged over members (mean and population
standard deviation). Accuracy is the fraction of samples whose action-block argmax is the true action; the
angle RMSE (degrees) and the effect RMSE (Euclidean distance, centimetres) count only the samples that member
recognised correctly. A member that recognised none of a group's samples has no error for it and is left
out of that group's error mean; a group no member recognised reports ``None``.

Accuracy comes in two forms: ``accuracy`` over the windows made, and ``accuracy_all_trials`` over every test
trial the observer watched, a trial whose window could not be made counting as not recognised; ``coverage`` is
the share of those trials with a window (``n_samples`` / ``n_trials``).
"""

from __future__ import annotations

import csv
import math
from pathlib import Path
from typing import Any

import numpy as np

from af_core.topics import REPORT_AXIS_DEG, canonical_viewpoint
from af_predictor.calibration import auroc, calibration_summary, disagreement, ensemble_probabilities
from af_predictor.dataset import Dataset
from af_predictor.early import early_outputs
from af_predictor.layout import Layout
from af_predictor.modelfile import PredictorModel
from af_predictor.predict import member_outputs, out_of_range

METRICS = ("accuracy", "angle_rmse_deg", "effect_rmse_cm")
ACCOUNTING = ("accuracy_all_trials", "coverage")
"""The metrics counted against every test trial (in the shape of ``accuracy``; coverage's std is 0)."""
Z_95 = 1.959963984540054
"""The standard normal quantile of 0.975: a two-sided 95 % interval."""


def wilson_interval(p: float, n: int, z: float = Z_95) -> tuple[float, float] | None:
    """The Wilson score interval (lower, upper) of a proportion ``p`` observed over ``n`` trials (Wilson 1927);
    None for ``n`` 0. ``p`` may be a mean over seeds of the same trials: the seeds share the trials, so the
    interval rests on ``n`` trials, not on trials times seeds."""
    if n <= 0:
        return None
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z / (1 + z * z / n) * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n))
    return max(0.0, centre - half), min(1.0, centre + half)


def sample_scores(layout: Layout, outputs: np.ndarray, Y: np.ndarray) -> dict[str, np.ndarray]:
    """Per-member, per-sample scores from member outputs (S, N, out) and targets Y (N, out), raw units.

    Returns ``correct`` (S, N) bool, ``angle_error_deg`` (S, N) and ``effect_error_m`` (S, N) Euclidean.
    """
    correct = np.argmax(outputs[..., layout.action], axis=-1) == np.argmax(Y[:, layout.action], axis=-1)
    angle_error = outputs[..., layout.angle.start] - Y[:, layout.angle.start]
    effect_error = np.linalg.norm(outputs[..., layout.effect] - Y[:, layout.effect], axis=-1)
    return {"correct": correct, "angle_error_deg": angle_error, "effect_error_m": effect_error}


def member_metrics(scores: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Per-member metrics (S,) over the samples in ``scores``: accuracy, RMSEs over correct samples (NaN if none)."""
    correct = scores["correct"]
    n_correct = correct.sum(axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        angle = np.sqrt(np.where(correct, scores["angle_error_deg"] ** 2, 0.0).sum(axis=1) / n_correct)
        effect = np.sqrt(np.where(correct, scores["effect_error_m"] ** 2, 0.0).sum(axis=1) / n_correct)
    return {"accuracy": correct.mean(axis=1), "angle_rmse_deg": angle, "effect_rmse_cm": 100.0 * effect}


def _mean_std(values: np.ndarray) -> tuple[float | None, float | None]:
    values = values[np.isfinite(values)]
    if len(values) == 0:
        return None, None
    return float(values.mean()), float(values.std())


def trial_counts(data: Dataset) -> dict[tuple[str, str, int], int]:
    """How many trials of ``data``'s splits each observer watched, by (object, action, canonical viewpoint):
    from ``data.trials`` and ``data.observers`` (a trial without a window counts), or, where the data set does
    not know the trials that ran, its samples."""
    counts: dict[tuple[str, str, int], int] = {}
    if not data.trials:
        for obj, action, viewpoint in zip(data.object, data.action, data.viewpoint_deg, strict=True):
            key = (str(obj), str(action), canonical_viewpoint(viewpoint))
            counts[key] = counts.get(key, 0) + 1
        return counts
    splits = set(data.split.tolist())
    for action, obj, split in data.trials.values():
        if split in splits:
            for viewpoint in {canonical_viewpoint(v) for v in data.observers}:
                counts[(obj, action, viewpoint)] = counts.get((obj, action, viewpoint), 0) + 1
    return counts


def evaluate(
    model: PredictorModel, data: Dataset, setting: str = "", before_contact: np.ndarray | None = None
) -> dict[str, Any]:
    """Results of ``model`` on ``data`` (normally the test split from all viewpoints); ``before_contact``
    (N, window) the seconds before contact of each window's prediction after 1 .. window samples
    (:mod:`af_predictor.contact`, NaN where unknown), for the early results of a model with prefix ensembles.

    Shape: ``{"study", "setting", "source", "frame", "effect_targets", "seeds", "objects", "actions", "viewpoints_deg",
    "n_samples", "n_trials", metric: {object: {action: {"mean": [13], "std": [13]}}}}`` for each metric in
    ``METRICS`` and ``ACCOUNTING``, on ``REPORT_AXIS_DEG`` (-180 and 180 are the same observer and carry the
    same value; ``None`` where there is no sample or no correct recognition, or no trial). ``n_samples``
    counts the windows made, ``n_trials`` the trials watched (:func:`trial_counts`).
    """
    layout = model.layout
    if data.frame != model.frame:
        raise ValueError(f"data set is in frame {data.frame!r}, the model was trained in {model.frame!r}")
    outputs = member_outputs(model, data.X)
    scores = sample_scores(layout, outputs, data.Y)
    viewpoints = np.array([canonical_viewpoint(v) for v in data.viewpoint_deg])
    results: dict[str, Any] = {
        "study": layout.study,
        "setting": setting or model.setting,
        "source": data.source,
        "frame": model.frame,
        "effect_targets": data.effect_targets,
        "seeds": list(model.config.seeds),
        "objects": list(layout.objects),
        "actions": list(layout.actions),
        "viewpoints_deg": list(REPORT_AXIS_DEG),
    }
    for metric in (*METRICS, *ACCOUNTING):
        results[metric] = {o: {a: {"mean": [], "std": []} for a in layout.actions} for o in layout.objects}
    for count in ("n_samples", "n_trials"):
        results[count] = {o: {a: [] for a in layout.actions} for o in layout.objects}
    trials = trial_counts(data)
    for obj in layout.objects:
        for action in layout.actions:
            for axis_deg in REPORT_AXIS_DEG:
                mask = (data.object == obj) & (data.action == action) & (viewpoints == canonical_viewpoint(axis_deg))
                made = int(mask.sum())
                # A window is made for a trial that ran: more windows than trials would be a wrong trial list.
                n_trials = max(trials.get((obj, action, canonical_viewpoint(axis_deg)), 0), made)
                results["n_samples"][obj][action].append(made)
                results["n_trials"][obj][action].append(n_trials)
                group = member_metrics({key: value[:, mask] for key, value in scores.items()}) if mask.any() else None
                for metric in METRICS:
                    mean, std = _mean_std(group[metric]) if group is not None else (None, None)
                    results[metric][obj][action]["mean"].append(mean)
                    results[metric][obj][action]["std"].append(std)
                correct = scores["correct"][:, mask].sum(axis=1)  # (S,)
                accounted = {
                    "accuracy_all_trials": _mean_std(correct / n_trials) if n_trials else (None, None),
                    "coverage": (made / n_trials, 0.0) if n_trials else (None, None),
                }
                for metric, (mean, std) in accounted.items():
                    results[metric][obj][action]["mean"].append(mean)
                    results[metric][obj][action]["std"].append(std)
    results |= confidence_results(model, data, outputs, viewpoints)
    if model.prefixes:
        results["early"] = early_results(model, data, viewpoints, before_contact)
    return results


PREDICTION_COLUMNS = (
    "trial_id", "viewpoint_deg", "object", "action", "predicted", "probability", "disagreement", "out_of_range",
)  # fmt: skip


def write_predictions(model: PredictorModel, data: Dataset, path: str | Path) -> Path:
    """One row per window of ``data``: its trial, viewpoint, object and true action, the ensemble's prediction,
    its probability and the members' disagreement (:mod:`af_predictor.calibration`) and the out-of-range flag."""
    layout = model.layout
    scores = member_outputs(model, data.X)[..., layout.action]
    chosen = np.argmax(scores.mean(axis=0), axis=-1)
    probability = ensemble_probabilities(scores)[np.arange(len(chosen)), chosen]
    doubt, flagged = disagreement(scores, chosen), out_of_range(model, data.X)
    path = Path(path)
    with path.open("w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(PREDICTION_COLUMNS)
        for i in range(len(chosen)):
            writer.writerow(
                [
                    int(data.trial_id[i]),
                    int(data.viewpoint_deg[i]),
                    data.object[i],
                    data.action[i],
                    layout.actions[chosen[i]],
                    f"{probability[i]:.4f}",
                    f"{doubt[i]:.4f}",
                    int(flagged[i]),
                ]
            )
    return path


def early_results(
    model: PredictorModel, data: Dataset, viewpoints: np.ndarray, before_contact: np.ndarray | None = None
) -> dict[str, Any]:
    """Accuracy after ``k`` samples past the vicinity entry (``af_predictor.early``), over the windows made:
    ``samples`` the prefix lengths k (the last is the full window), ``accuracy`` per k the mean over members of
    the share of all windows recognised, ``viewpoints`` per k the same per report viewpoint (13, None without
    windows), and ``windows`` the windows per report viewpoint. With ``before_contact`` (N, window) seconds,
    ``before_contact`` holds :func:`contact_results`."""
    outputs = early_outputs(model, data.X)
    truth = np.argmax(data.Y[:, model.layout.action], axis=-1)
    masks = [viewpoints == canonical_viewpoint(v) for v in REPORT_AXIS_DEG]
    accuracy, per_view, correct_k = [], [], []
    for out in outputs.values():
        correct = np.argmax(out[..., model.layout.action], axis=-1) == truth[None, :]  # (S, N)
        correct_k.append(correct)
        accuracy.append(float(correct.mean()))
        per_view.append([float(correct[:, m].mean()) if m.any() else None for m in masks])
    results: dict[str, Any] = {
        "samples": list(outputs),
        "accuracy": accuracy,
        "viewpoints": per_view,
        "windows": [int(m.sum()) for m in masks],
    }
    if before_contact is not None:
        seconds = np.asarray(before_contact, dtype=float)[:, [k - 1 for k in outputs]].T  # (K, N)
        results["before_contact"] = contact_results(np.stack(correct_k), seconds)
    return results


CONTACT_BIN_S = 0.1
"""Width of the bins of time before contact the early accuracy is counted in, s (one sample at 10 Hz)."""


def contact_results(correct: np.ndarray, seconds: np.ndarray, bin_s: float = CONTACT_BIN_S) -> dict[str, Any]:
    """Accuracy against time before contact, from ``correct`` (K, S, N) bool (member S's prediction of window N
    after the K-th number of samples) and ``seconds`` (K, N) before contact of those predictions (NaN unknown).

    ``lower_s``: each bin's lower edge (a bin holds the times in [lower, lower + ``bin_s``), the latest first);
    ``accuracy``: the mean over members of the share of the (window, samples) predictions in the bin that are
    right; ``predictions``: how many there are. ``median_s``, ``min_s``, ``max_s``: per K the time before contact
    over the windows (None where none is known); ``windows``: the windows with a known contact.
    """
    known = np.isfinite(seconds)
    bins = np.floor(np.where(known, seconds, 0.0) / bin_s + 1e-9).astype(int)  # 1e-9: a time on an edge opens its bin
    lower, accuracy, counts = [], [], []
    for b in sorted(set(bins[known].tolist()), reverse=True):
        chosen = known & (bins == b)  # (K, N)
        lower.append(round(b * bin_s, 6))
        accuracy.append(float(correct.transpose(1, 0, 2)[:, chosen].mean()))
        counts.append(int(chosen.sum()))

    def per_k(reduce) -> list[float | None]:
        known_k = [row[np.isfinite(row)] for row in seconds]  # sample periods 1/16, 1/10 s: 6 decimals keep them
        return [round(float(reduce(row)), 6) if len(row) else None for row in known_k]

    return {
        "bin_s": bin_s,
        "lower_s": lower,
        "accuracy": accuracy,
        "predictions": counts,
        "median_s": per_k(np.median),
        "min_s": per_k(np.min),
        "max_s": per_k(np.max),
        "windows": int(known.any(axis=0).sum()),
    }


def confidence_results(
    model: PredictorModel, data: Dataset, outputs: np.ndarray, viewpoints: np.ndarray
) -> dict[str, Any]:
    """The ensemble's calibration and the out-of-range flag as a detector of its wrong predictions, from the
    member ``outputs`` (S, N, out) of ``data`` and the windows' canonical ``viewpoints`` (N,).

    ``calibration``: ``all`` and per report viewpoint (13, None without windows) the
    :func:`af_predictor.calibration.calibration_summary` of the ensemble's probability of its prediction.
    ``out_of_range``: windows ``flagged``, ensemble predictions ``wrong``, and the AUROC (None without both
    right and wrong predictions) of the flag, of ``1 - probability`` and of the disagreement as detectors of
    the wrong ones.
    """
    layout = model.layout
    scores = outputs[..., layout.action]
    chosen = np.argmax(scores.mean(axis=0), axis=-1)
    probability = ensemble_probabilities(scores)[np.arange(len(chosen)), chosen]
    wrong = chosen != np.argmax(data.Y[:, layout.action], axis=-1)
    flagged = out_of_range(model, data.X)
    per_view = []
    for axis_deg in REPORT_AXIS_DEG:
        mask = viewpoints == canonical_viewpoint(axis_deg)
        per_view.append(calibration_summary(probability[mask], ~wrong[mask]) if mask.any() else None)
    return {
        "calibration": {"all": calibration_summary(probability, ~wrong), "viewpoints": per_view},
        "out_of_range": {
            "flagged": int(flagged.sum()),
            "wrong": int(wrong.sum()),
            "windows": int(len(wrong)),
            "auroc_flag": auroc(flagged.astype(float), wrong),
            "auroc_probability": auroc(1.0 - probability, wrong),
            "auroc_disagreement": auroc(disagreement(scores, chosen), wrong),
        },
    }


def write_csv(results: dict[str, Any], path: str | Path) -> Path:
    """One row per metric, object, action and report-axis viewpoint: the results in long form."""
    path = Path(path)
    with path.open("w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(["frame", "source", "metric", "object", "action", "viewpoint_deg", "n", "mean", "std"])
        for metric in (*METRICS, *ACCOUNTING):
            for obj in results["objects"]:
                for action in results["actions"]:
                    cell = results[metric][obj][action]
                    for i, viewpoint in enumerate(results["viewpoints_deg"]):
                        row = [results["frame"], results["source"], metric, obj, action, viewpoint]
                        counts = results["n_trials" if metric in ACCOUNTING else "n_samples"]
                        n = counts[obj][action][i]
                        writer.writerow([*row, n, _text(cell["mean"][i]), _text(cell["std"][i])])
    return path


def _text(value: float | None) -> str:
    return "" if value is None else f"{value:.6g}"
