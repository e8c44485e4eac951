"""Observer geometry: the twelve viewpoints around the table as the simulator-provided observers define them.

Convention: the observer at viewpoint ``phi`` (degrees) stands where the actor's head is after rotating it by
``phi`` about +z (counter-clockwise seen from above) around the vertical line through a pivot, the object's
(fixed-setting) position. Its levelled egocentric frame is the actor's frame turned the same way, so it sees the
world rotated by ``-phi`` about that line. The actor's frame is the input (world) frame: ``phi = 0`` changes
nothing, and the pivot has the same coordinates in every observer frame.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from af_core.topics import VIEWPOINTS_DEG
from af_frame import checks


def observer_rotation(viewpoint_deg: float) -> np.ndarray:
    """(3, 3): rows are the levelled x, y, z axes of the observer at ``viewpoint_deg`` in the actor's frame.

    It is also the matrix that turns actor-frame directions into observer-frame ones, and the
    ``observer_rotation`` argument of :func:`af_frame.frames.egocentric_frame`.
    """
    phi = np.radians(float(viewpoint_deg))
    c, s = np.cos(phi), np.sin(phi)
    return np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])


def to_observer_frame(points: np.ndarray, viewpoint_deg: float, pivot: np.ndarray) -> np.ndarray:
    """Actor-frame points (N, 3) or (3,) in the levelled frame of the observer at ``viewpoint_deg``.

    ``pivot``: (3,) the point on the vertical rotation axis, actor frame, metres. NaN rows stay NaN.
    Result: ``observer_rotation(phi) @ (p - pivot) + pivot``.
    """
    pivot = checks.vector3("pivot", pivot)
    return (np.asarray(points, dtype=float) - pivot) @ observer_rotation(viewpoint_deg).T + pivot


@dataclass(frozen=True, eq=False)
class ObserverView:
    """One trial as one observer sees it: ``hand`` (T, 3) and ``obj`` (3,) in the observer's frame, metres."""

    viewpoint_deg: float
    hand: np.ndarray
    obj: np.ndarray


def observer_views(
    hand: np.ndarray,
    obj: np.ndarray,
    viewpoints: Iterable[float] = VIEWPOINTS_DEG,
    pivot: np.ndarray | None = None,
) -> dict[float, ObserverView]:
    """One trial from every viewpoint, keyed by viewpoint: ``hand`` (T, 3) and ``obj`` (3,) in the actor's
    frame, rotated about the vertical line through ``pivot`` (default: ``obj``, the fixed-setting case)."""
    hand = checks.trajectory("hand", hand)
    obj = checks.vector3("obj", obj)
    pivot = obj if pivot is None else checks.vector3("pivot", pivot)
    return {
        phi: ObserverView(phi, to_observer_frame(hand, phi, pivot), to_observer_frame(obj, phi, pivot))
        for phi in viewpoints
    }
