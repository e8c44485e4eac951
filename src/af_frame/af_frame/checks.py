"""Shape and value checks shared by the library functions; each names the bad input and what was expected."""

from __future__ import annotations

import math

import numpy as np

from af_frame.errors import FrameError


def trajectory(name: str, value: object) -> np.ndarray:
    """``value`` as a float (T, 3) array (T >= 1); NaN rows are allowed (missing samples), infinities are not."""
    array = np.array(value, dtype=float)
    if array.ndim != 2 or array.shape[1] != 3 or array.shape[0] < 1:
        raise FrameError(f"{name} must have shape (T, 3) with T >= 1, got shape {array.shape}")
    if np.isinf(array).any():
        raise FrameError(f"{name} contains infinite values; mark missing samples with NaN rows")
    return array


def vector3(name: str, value: object) -> np.ndarray:
    """``value`` as a finite float (3,) array."""
    array = np.array(value, dtype=float)
    if array.shape != (3,):
        raise FrameError(f"{name} must have shape (3,), got shape {array.shape}")
    if not np.isfinite(array).all():
        raise FrameError(f"{name} must be finite, got {array.tolist()}")
    return array


def positive(name: str, value: float, unit: str) -> float:
    """``value`` as a finite float > 0."""
    number = float(value)
    if not math.isfinite(number) or number <= 0.0:
        raise FrameError(f"{name} must be a finite number > 0 {unit}, got {value!r}")
    return number


def non_negative(name: str, value: float, unit: str) -> float:
    """``value`` as a finite float >= 0."""
    number = float(value)
    if not math.isfinite(number) or number < 0.0:
        raise FrameError(f"{name} must be a finite number >= 0 {unit}, got {value!r}")
    return number


def count(name: str, value: int, minimum: int) -> int:
    """``value`` as an int >= ``minimum`` (bools are rejected: ``True`` is not a sample count)."""
    if isinstance(value, bool) or int(value) != value or value < minimum:
        raise FrameError(f"{name} must be an integer >= {minimum}, got {value!r}")
    return int(value)
