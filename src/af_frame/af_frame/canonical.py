"""Frames a window defines by itself, beside the AF and EF: the baselines of the predictor's other frame kinds.

- **principal frame** (``pca``): z up, x along the principal horizontal direction of the window's own samples
  (the first principal axis of their horizontal coordinates), its sign along the motion from the first to the
  last sample; origin unchanged (the object). Like the AF it needs no observer, but it takes its direction from
  the whole window instead of the entry velocity.
- **hand-centred AF** (``hand-af``): the AF's axes with the origin at the hand at the vicinity entry, the
  thesis's future work: the window then carries the motion only, not where the hand is beside the object.

Pure numpy; every function takes a window (W, 3) in metres whose z axis points against gravity.
"""

from __future__ import annotations

import numpy as np

from af_frame.errors import DegenerateVelocityError, FrameError

MIN_SPREAD = 1e-4
"""Smallest horizontal extent (m) of a window whose principal direction is more than noise."""


def _window(points: np.ndarray) -> np.ndarray:
    points = np.asarray(points, dtype=float)
    if points.ndim != 2 or points.shape[1] != 3 or len(points) < 2:
        raise FrameError(f"a window must have shape (W>=2, 3), got shape {points.shape}")
    if not np.isfinite(points).all():
        raise FrameError("a window must be finite to define a frame of its own")
    return points


def principal_rotation(points: np.ndarray) -> np.ndarray:
    """The rotation (3, 3) about z (rows: the frame's x, y, z axes in the window's frame) whose x axis is the
    first principal axis of the window's horizontal coordinates, pointing along the motion (last minus first
    sample). Raises :class:`DegenerateVelocityError` when the window spreads less than ``MIN_SPREAD`` m
    horizontally (a hand standing still has no direction)."""
    horizontal = _window(points)[:, :2]
    centred = horizontal - horizontal.mean(axis=0)
    _, singular, vt = np.linalg.svd(centred, full_matrices=False)
    if singular[0] < MIN_SPREAD:
        raise DegenerateVelocityError(
            f"the window spreads {singular[0] * 100:.3f} cm horizontally, less than {MIN_SPREAD * 100:g} cm: "
            "it has no principal direction"
        )
    axis = vt[0]
    if float(axis @ (horizontal[-1] - horizontal[0])) < 0.0:
        axis = -axis
    return np.array([[axis[0], axis[1], 0.0], [-axis[1], axis[0], 0.0], [0.0, 0.0, 1.0]])


def hand_centred(points: np.ndarray) -> np.ndarray:
    """The window (W, 3) moved so that its first sample (the hand at the vicinity entry) is the origin."""
    points = _window(points)
    return points - points[0]
