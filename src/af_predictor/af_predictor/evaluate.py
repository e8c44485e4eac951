"""Offline evaluation as the thesis reports it (5.1.2, chapter VI), per viewpoint, action and object.

Each ensemble member is scored on its own, then the figures are averaged over members (mean and population
standard deviation). Accuracy is the fraction of samples whose action-block argmax is the true action; the
angle RMSE (degrees) and the effect RMSE (Euclidean distance, centimetres) count only the samples that member
recognised correctly. A member that recognised none of a group's samples has no error for it and is left
out of that group's error mean; a group no member recognised reports ``None``.
"""

from __future__ import annotations

import csv
from pathlib import Path
from typing import Any

import numpy as np

from af_core.topics import REPORT_AXIS_DEG, canonical_viewpoint
from af_predictor.dataset import Dataset
from af_predictor.layout import Layout
from af_predictor.modelfile import PredictorModel
from af_predictor.predict import member_outputs

METRICS = ("accuracy", "angle_rmse_deg", "effect_rmse_cm")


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


def evaluate(model: PredictorModel, data: Dataset, setting: str = "") -> dict[str, Any]:
    """Results of ``model`` on ``data`` (normally the test split from all viewpoints).

    Shape: ``{"study", "setting", "source", "frame", "seeds", "objects", "actions", "viewpoints_deg",
    "n_samples", metric: {object: {action: {"mean": [13], "std": [13]}}}}`` for each metric in ``METRICS``, on
    ``REPORT_AXIS_DEG`` (-180 and 180 are the same observer and carry the same value; ``None`` where there is
    no sample or no correct recognition).
    """
    layout = model.layout
    if data.frame != model.frame:
        raise ValueError(f"data set is in frame {data.frame!r}, the model was trained in {model.frame!r}")
    scores = sample_scores(layout, member_outputs(model, data.X), data.Y)
    viewpoints = np.array([canonical_viewpoint(v) for v in data.viewpoint_deg])
    results: dict[str, Any] = {
        "study": layout.study,
        "setting": setting or model.setting,
        "source": data.source,
        "frame": model.frame,
        "seeds": list(model.config.seeds),
        "objects": list(layout.objects),
        "actions": list(layout.actions),
        "viewpoints_deg": list(REPORT_AXIS_DEG),
    }
    for metric in METRICS:
        results[metric] = {o: {a: {"mean": [], "std": []} for a in layout.actions} for o in layout.objects}
    results["n_samples"] = {o: {a: [] for a in layout.actions} for o in layout.objects}
    for obj in layout.objects:
        for action in layout.actions:
            for axis_deg in REPORT_AXIS_DEG:
                mask = (data.object == obj) & (data.action == action) & (viewpoints == canonical_viewpoint(axis_deg))
                results["n_samples"][obj][action].append(int(mask.sum()))
                group = member_metrics({key: value[:, mask] for key, value in scores.items()}) if mask.any() else None
                for metric in METRICS:
                    mean, std = _mean_std(group[metric]) if group is not None else (None, None)
                    results[metric][obj][action]["mean"].append(mean)
                    results[metric][obj][action]["std"].append(std)
    return results


def write_csv(results: dict[str, Any], path: str | Path) -> Path:
    """One row per metric, object, action and report-axis viewpoint: the results in long form."""
    path = Path(path)
    with path.open("w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(["frame", "source", "metric", "object", "action", "viewpoint_deg", "n", "mean", "std"])
        for metric in METRICS:
            for obj in results["objects"]:
                for action in results["actions"]:
                    cell = results[metric][obj][action]
                    for i, viewpoint in enumerate(results["viewpoints_deg"]):
                        row = [results["frame"], results["source"], metric, obj, action, viewpoint]
                        n = results["n_samples"][obj][action][i]
                        writer.writerow([*row, n, _text(cell["mean"][i]), _text(cell["std"][i])])
    return path


def _text(value: float | None) -> str:
    return "" if value is None else f"{value:.6g}"
