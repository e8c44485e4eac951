"""What a detector finds of one target in one image; numpy only, so the simulator-source detector imports it
without OpenCV or the numba kernels."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Detection:
    """One target in one image: ``position`` (3,) in the EF (NaN when not ``visible``), blob ``pixels``,
    ``points`` used, and the blob's pixel ``centroid`` (u, v) (NaN when there is no blob)."""

    visible: bool
    position: np.ndarray
    pixels: int
    points: int
    centroid: tuple[float, float]
    status: str = "ok"
    """Why not visible ("no_blob", "no_depth", "occluded" for a cylinder cut off at both ends, and for the gripper
    model "ambiguous", "no_wrist", "truncated", "too_few_points", "poor_fit"), or how
    the position was found ("ok"; "model" for a gripper model fit)."""

    @classmethod
    def unseen(
        cls,
        pixels: int = 0,
        centroid: tuple[float, float] = (math.nan, math.nan),
        status: str = "no_blob",
        points: int = 0,
    ) -> Detection:
        return cls(False, np.full(3, np.nan), pixels, points, centroid, status)
