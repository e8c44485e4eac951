"""Missing and noisy samples: which rows are valid, filling short gaps, a robust object position.

A missing sample (occlusion, a lost message) is a NaN row. Gaps of at most ``max_gap`` consecutive missing
samples that have a valid sample on both sides are filled by linear interpolation in time; longer gaps and gaps
at either end stay missing, because filling them would be a guess (extrapolation).
"""

from __future__ import annotations

import numpy as np

from af_frame import checks
from af_frame.errors import MissingSamplesError
from af_frame.settings import WindowSettings


def valid_rows(points: np.ndarray) -> np.ndarray:
    """(T,) bool: rows of a (T, 3) array whose three coordinates are all finite."""
    return np.isfinite(points).all(axis=1)


def missing_runs(valid: np.ndarray) -> list[tuple[int, int]]:
    """Runs of consecutive missing samples as ``(start, stop)`` index pairs (``stop`` exclusive), in order."""
    runs = []
    start = None
    for index, ok in enumerate(valid):
        if not ok and start is None:
            start = index
        elif ok and start is not None:
            runs.append((start, index))
            start = None
    if start is not None:
        runs.append((start, len(valid)))
    return runs


def fill_short_gaps(points: np.ndarray, max_gap: int = WindowSettings.max_gap) -> tuple[np.ndarray, np.ndarray]:
    """Fill gaps of at most ``max_gap`` missing rows between two valid rows by linear interpolation in time.

    ``points``: (T, 3), missing rows NaN (a row with any non-finite coordinate counts as missing).
    Returns ``(filled, was_filled)``: a (T, 3) copy in which the short gaps are filled and every other missing
    row is all NaN, and a (T,) bool array marking the filled rows. Samples are assumed equally spaced in time.
    """
    points = checks.trajectory("points", points)
    max_gap = checks.count("max_gap", max_gap, 0)
    valid = valid_rows(points)
    filled = np.where(valid[:, None], points, np.nan)
    was_filled = np.zeros(len(points), dtype=bool)
    for start, stop in missing_runs(valid):
        bounded = start > 0 and stop < len(points)
        if not bounded or stop - start > max_gap:
            continue
        before, after = points[start - 1], points[stop]
        fraction = (np.arange(start, stop) - (start - 1)) / (stop - (start - 1))
        filled[start:stop] = before + fraction[:, None] * (after - before)
        was_filled[start:stop] = True
    return filled, was_filled


def object_origin(object_points: np.ndarray, samples: int = 5) -> np.ndarray:
    """Robust initial object position: the coordinate-wise median of the first ``samples`` valid rows.

    ``object_points``: (T, 3) object positions in time order, missing rows NaN. The object stands still until
    the hand reaches it, so the first valid samples of a trial see it at its initial position; the median
    rejects a single outlier among them (a wrong blob, a depth edge). Fewer valid rows than ``samples`` are
    used as they are. Returns (3,), metres; raises :class:`MissingSamplesError` when no row is valid.
    """
    object_points = checks.trajectory("object_points", object_points)
    samples = checks.count("samples", samples, 1)
    valid = object_points[valid_rows(object_points)]
    if len(valid) == 0:
        raise MissingSamplesError(f"the object is missing in all {len(object_points)} samples")
    return np.median(valid[:samples], axis=0)
