"""From the visible surface of a known shape to its centre.

A depth camera sees only the surface facing it, so the mean, the median or (as in the thesis) the closest of a
blob's points lies in front of the centre by a view-dependent amount. For shapes of known size the centre is
recovered by fitting the shape to the points, which needs no assumption about the view:

* sphere of radius r: least squares ``sum (|p - c| - r)^2`` over the visible cap (every visible point is exactly
  r from the centre, however much of the sphere is hidden);
* cylinder of radius r, length L: the cross-section circle of radius r fitted to the points projected on the
  plane normal to the axis (side points lie on the circle; points of a fully visible end cap fill the disc
  symmetrically about the centre, so they leave the fit's optimum in place), and along the axis the middle of
  the points' extent, or the top minus L/2 for an upright cylinder seen from above (its bottom may be hidden).

The fits start from the median pushed back along the viewing ray by the median visible depth offset of the
shape under a distant view: r/sqrt(2) for a sphere (for a hemisphere seen from far away the offset
``sqrt(r^2 - rho^2)`` with ``rho^2`` uniform over the disc has median r/sqrt(2)) and r*sqrt(3)/2 for a cylinder
seen side-on (``|rho|`` uniform in [0, r] has median r/2). With too few points for a fit the start is the answer.

Points are in a levelled frame with the camera at the origin and z up (the observer frame's axes), metres.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from af_perception import kernels
from af_perception.names import SHAPE_KINDS

KINDS = SHAPE_KINDS
SPHERE_PUSH = 1 / np.sqrt(2)
CYLINDER_PUSH = np.sqrt(3) / 2
MIN_FIT_POINTS = 8


@dataclass(frozen=True)
class ShapePrior:
    """What the detector knows about a target: ``kind`` (one of :data:`KINDS`), ``radius`` and ``length`` (m),
    and ``offset``, a distance (m) to push a shapeless (``none``) estimate back along the viewing ray."""

    kind: str = "none"
    radius: float = 0.0
    length: float = 0.0
    offset: float = 0.0

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(f"shape kind must be one of {', '.join(KINDS)}, got {self.kind!r}")
        if self.kind != "none" and not self.radius > 0:
            raise ValueError(f"a {self.kind} needs a radius > 0 m, got {self.radius!r}")
        if self.kind.endswith("cylinder") and not self.length > 0:
            raise ValueError(f"a {self.kind} needs a length > 0 m, got {self.length!r}")


def _push(point: np.ndarray, distance: float) -> np.ndarray:
    """``point`` moved ``distance`` further from the origin (the camera) along its own ray."""
    norm = np.linalg.norm(point)
    return point if norm == 0 else point * (1 + distance / norm)


def fit_sphere(points: np.ndarray, radius: float, start: np.ndarray, iterations: int = 8) -> np.ndarray:
    """Centre (3,) of the sphere of ``radius`` through ``points`` (N, 3), by Gauss-Newton from ``start`` (3,)."""
    return _fit_round(points, radius, start, iterations)


def fit_circle(points: np.ndarray, radius: float, start: np.ndarray, iterations: int = 8) -> np.ndarray:
    """Centre (2,) of the circle of ``radius`` through ``points`` (N, 2), by Gauss-Newton from ``start`` (2,)."""
    return _fit_round(points, radius, start, iterations)


def _fit_round(points: np.ndarray, radius: float, start: np.ndarray, iterations: int) -> np.ndarray:
    centre = kernels.fit_round(
        np.ascontiguousarray(points, dtype=float), float(radius), np.array(start, dtype=float), iterations
    )
    # A fit that wanders off (too few or degenerate points) is worse than its start.
    return centre if np.linalg.norm(centre - start) < 2 * radius else np.asarray(start, dtype=float)


EXTENT_PERCENTILES = (0.5, 99.5)
"""A cylinder's visible extent along its axis: these percentiles of its points (a stray pixel does not stretch it;
an end seen edge-on, a thin line of pixels, is not cut off as the 2nd-98th were)."""
END_SLAB = 0.01
"""Points within this distance (m) of a cylinder's visible extremity along its axis make up that end."""


def centre_estimate(
    points: np.ndarray,
    prior: ShapePrior,
    hidden: Callable[[np.ndarray], bool] | None = None,
    outline: np.ndarray | None = None,
) -> np.ndarray | None:
    """The target's centre (3,) from its visible surface points (N >= 1, 3) (camera at the origin, z up), or None
    when what is visible does not fix it.

    ``hidden(end_points (K, 3)) -> bool``: whether the blob is cut off right beyond those points, by something
    nearer (the gripper holding a cylinder, the arm in front of it) or the image border. A cylinder whose visible
    extent along its axis is shorter than its length is placed half a length from an end that is seen when the
    other is hidden; with both ends hidden the visible part could be anywhere along it (None). Otherwise as described in
    the module docstring. ``outline`` (M, 3): the points of the whole blob, for a cylinder's extent along its axis
    (``points`` may be eroded for the surface fits); default ``points``.
    """
    median = kernels.median_point(points)
    if prior.kind == "none":
        return _push(median, prior.offset)
    if prior.kind == "sphere":
        start = _push(median, SPHERE_PUSH * prior.radius)
        return fit_sphere(points, prior.radius, start) if len(points) >= MIN_FIT_POINTS else start
    if prior.kind == "vertical_cylinder":
        axis = np.array([0.0, 0.0, 1.0])
    else:
        axis = _horizontal_axis(points)
    across = np.cross([0.0, 0.0, 1.0], axis) if prior.kind == "horizontal_cylinder" else np.array([1.0, 0.0, 0.0])
    normal = np.cross(axis, across)
    # Cross-section coordinates (across, normal) and the coordinate along the axis.
    section = np.column_stack([points @ across, points @ normal])
    start_section = _push(kernels.median_point(section), CYLINDER_PUSH * prior.radius)
    if len(points) >= MIN_FIT_POINTS:
        centre_section = fit_circle(section, prior.radius, start_section)
    else:
        centre_section = start_section
    outline = points if outline is None or len(outline) == 0 else outline
    along = outline @ axis
    low, high = np.percentile(along, EXTENT_PERCENTILES)
    cut = (False, False)
    if hidden is not None and high - low < prior.length - END_SLAB:
        cut = (hidden(outline[along <= low + END_SLAB]), hidden(outline[along >= high - END_SLAB]))
    if cut == (True, True):
        return None
    if cut == (True, False):
        centre_along = high - prior.length / 2
    elif cut == (False, True):
        centre_along = low + prior.length / 2
    elif prior.kind == "vertical_cylinder" and high < 0:
        # Seen from above, the top cap is visible while the bottom may hide behind the table edge or the hand.
        centre_along = high - prior.length / 2
    else:
        centre_along = (low + high) / 2
    return centre_section[0] * across + centre_section[1] * normal + centre_along * axis


def _horizontal_axis(points: np.ndarray) -> np.ndarray:
    """Unit horizontal direction (3,) of the largest spread of ``points`` (N, 3): a lying cylinder's axis."""
    xy = points[:, :2] - points[:, :2].mean(axis=0)
    if len(points) < 2:
        return np.array([1.0, 0.0, 0.0])
    _, vectors = np.linalg.eigh(xy.T @ xy)
    direction = vectors[:, -1]
    return np.array([direction[0], direction[1], 0.0])
