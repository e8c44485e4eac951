"""How far the ensemble's confidence can be trusted: per-window probability and disagreement, the expected
calibration error, reliability diagrams, and the AUROC of a flag as a detector of wrong predictions.

The networks regress the one-hot action (MSE, thesis 4.6), so a member's action scores estimate the indicator of
each action. A member's probabilities are its scores clipped to [0, 1] and normalised to sum 1 (uniform where
all are 0); the ensemble's ``probability`` of an action is the mean of its members' probabilities, its
prediction the action of highest probability, and its ``disagreement`` the share of members whose own argmax is
another action.
"""

from __future__ import annotations

from typing import Any

import numpy as np

BINS = 10
"""Equal-width confidence bins of the calibration error and the reliability diagrams."""


def ensemble_probabilities(scores: np.ndarray) -> np.ndarray:
    """Members' action scores (S, N, A) -> the ensemble's probabilities (N, A), each row summing to 1."""
    clipped = np.clip(np.asarray(scores, dtype=np.float64), 0.0, 1.0)
    total = clipped.sum(axis=-1, keepdims=True)
    members = np.where(total > 0, clipped / np.where(total > 0, total, 1.0), 1.0 / clipped.shape[-1])
    return members.mean(axis=0)


def disagreement(scores: np.ndarray, chosen: np.ndarray) -> np.ndarray:
    """Share (N,) of the members (scores (S, N, A)) whose own argmax is not the ensemble's ``chosen`` (N,)."""
    return (np.argmax(scores, axis=-1) != np.asarray(chosen)[None, :]).mean(axis=0)


def reliability(confidence: np.ndarray, correct: np.ndarray, bins: int = BINS) -> dict[str, list]:
    """The reliability diagram of predictions with ``confidence`` (N,) in [0, 1] and ``correct`` (N,) bool:
    per equal-width bin (the last one closed) its ``count``, mean ``confidence`` and ``accuracy`` (None when
    empty), and the bin ``edges`` (bins + 1)."""
    confidence, correct = np.asarray(confidence, dtype=np.float64), np.asarray(correct, dtype=bool)
    index = np.minimum((confidence * bins).astype(int), bins - 1)
    counts = np.bincount(index, minlength=bins)
    with np.errstate(invalid="ignore"):
        mean_conf = np.bincount(index, confidence, minlength=bins) / counts
        accuracy = np.bincount(index, correct.astype(float), minlength=bins) / counts
    return {
        "edges": np.linspace(0.0, 1.0, bins + 1).tolist(),
        "count": counts.tolist(),
        "confidence": [None if c == 0 else float(v) for c, v in zip(counts, mean_conf, strict=True)],
        "accuracy": [None if c == 0 else float(v) for c, v in zip(counts, accuracy, strict=True)],
    }


def expected_calibration_error(confidence: np.ndarray, correct: np.ndarray, bins: int = BINS) -> float | None:
    """ECE: the count-weighted mean over the bins of ``|accuracy - mean confidence|`` (Guo et al. 2017); None
    without predictions."""
    diagram = reliability(confidence, correct, bins)
    total = sum(diagram["count"])
    if total == 0:
        return None
    return float(
        sum(
            n * abs(a - c)
            for n, a, c in zip(diagram["count"], diagram["accuracy"], diagram["confidence"], strict=True)
            if n
        )
        / total
    )


def auroc(score: np.ndarray, positive: np.ndarray) -> float | None:
    """Area under the ROC curve of ``score`` (N,) as a detector of ``positive`` (N,) bool: the probability that
    a positive scores above a negative, ties counting one half (the Mann-Whitney U statistic over the pairs);
    None without both classes."""
    from scipy.stats import mannwhitneyu

    score, positive = np.asarray(score, dtype=np.float64), np.asarray(positive, dtype=bool)
    pos, neg = score[positive], score[~positive]
    if len(pos) == 0 or len(neg) == 0:
        return None
    return float(mannwhitneyu(pos, neg, method="asymptotic").statistic / (len(pos) * len(neg)))


def calibration_summary(confidence: np.ndarray, correct: np.ndarray, bins: int = BINS) -> dict[str, Any]:
    """``windows``, ``accuracy``, mean ``confidence``, ``ece`` and the ``reliability`` diagram of one group of
    predictions (None figures where it is empty)."""
    confidence, correct = np.asarray(confidence, dtype=np.float64), np.asarray(correct, dtype=bool)
    return {
        "windows": len(correct),
        "accuracy": float(correct.mean()) if len(correct) else None,
        "confidence": float(confidence.mean()) if len(correct) else None,
        "ece": expected_calibration_error(confidence, correct, bins),
        "reliability": reliability(confidence, correct, bins),
    }
