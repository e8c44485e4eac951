"""The Action Frame (AF) and the egocentric frame (EF) of thesis section 4.5, as one frame type.

Conventions: positions in metres in a right-handed input frame whose z axis points against gravity (the world
frame, or an observer's levelled egocentric frame). A :class:`Frame` is given by its origin and by a rotation
matrix whose rows are the frame's x, y and z axes expressed in the input frame, so that a point ``p`` has the
frame coordinates ``rotation @ (p - origin)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from af_frame import checks
from af_frame.errors import DegenerateVelocityError, FrameError, MissingSamplesError, NoEntryError
from af_frame.samples import fill_short_gaps, valid_rows
from af_frame.settings import WindowSettings

UP = np.array([0.0, 0.0, 1.0])
"""The z axis of every frame here: against gravity, ``-g / |g|``."""

FRAME_KINDS = ("af", "ef")
_ORTHONORMAL_TOLERANCE = 1e-6


@dataclass(frozen=True, eq=False)
class Frame:
    """A right-handed Cartesian frame expressed in an input frame.

    ``origin``: (3,) metres. ``rotation``: (3, 3), rows are the unit x, y, z axes (orthonormal, determinant +1).
    ``kind``: ``"af"`` or ``"ef"``. ``entry_index``: for an AF, the sample at which the hand entered the
    vicinity of the object (the velocity that fixes x was taken there); ``None`` for an EF.
    The arrays are read-only copies.
    """

    origin: np.ndarray
    rotation: np.ndarray
    kind: str
    entry_index: int | None = None

    def __post_init__(self) -> None:
        origin = checks.vector3("origin", self.origin)
        rotation = np.array(self.rotation, dtype=float)
        if rotation.shape != (3, 3) or not np.isfinite(rotation).all():
            raise FrameError(f"rotation must be a finite (3, 3) array, got shape {rotation.shape}")
        if not np.allclose(rotation @ rotation.T, np.eye(3), atol=_ORTHONORMAL_TOLERANCE):
            raise FrameError(f"rotation rows must be orthonormal, got {rotation.tolist()}")
        if np.linalg.det(rotation) < 0.0:
            raise FrameError("rotation must be right-handed (determinant +1), got determinant -1")
        if self.kind not in FRAME_KINDS:
            raise FrameError(f"kind must be one of {FRAME_KINDS}, got {self.kind!r}")
        for array in (origin, rotation):
            array.setflags(write=False)
        object.__setattr__(self, "origin", origin)
        object.__setattr__(self, "rotation", rotation)

    @property
    def x_axis(self) -> np.ndarray:
        return self.rotation[0]

    @property
    def y_axis(self) -> np.ndarray:
        return self.rotation[1]

    @property
    def z_axis(self) -> np.ndarray:
        return self.rotation[2]

    def transform(self, points: np.ndarray) -> np.ndarray:
        """Points (N, 3) or (3,) of the input frame, in this frame: ``rotation @ (p - origin)``. NaN stays NaN."""
        return (np.asarray(points, dtype=float) - self.origin) @ self.rotation.T

    def transform_vector(self, vectors: np.ndarray) -> np.ndarray:
        """Directions or displacements (N, 3) or (3,) of the input frame, in this frame (no translation)."""
        return np.asarray(vectors, dtype=float) @ self.rotation.T


def vicinity_entry(hand: np.ndarray, obj: np.ndarray, vicinity: float = WindowSettings.vicinity) -> int:
    """Index of the first valid sample of ``hand`` (T, 3) within ``vicinity`` metres (inclusive) of ``obj`` (3,).

    Missing (NaN) samples never count as an entry: an interpolated position is a guess, and the entry decides
    which samples the window holds. Raises :class:`NoEntryError` naming the closest valid approach.
    """
    hand = checks.trajectory("hand", hand)
    obj = checks.vector3("obj", obj)
    vicinity = checks.positive("vicinity", vicinity, "m")
    valid = valid_rows(hand)
    if not valid.any():
        raise NoEntryError(f"the hand is missing in all {len(hand)} samples, so it never enters the vicinity")
    distance = np.where(valid, np.linalg.norm(hand - obj, axis=1), np.inf)
    inside = np.flatnonzero(distance <= vicinity)
    if len(inside) == 0:
        closest = int(np.argmin(distance))
        raise NoEntryError(
            f"the hand never comes within {vicinity * 100:.1f} cm of the object: its closest valid sample "
            f"(index {closest}) is {distance[closest] * 100:.1f} cm away"
        )
    return int(inside[0])


def action_frame(
    hand: np.ndarray,
    obj: np.ndarray,
    dt: float,
    vicinity: float = WindowSettings.vicinity,
    *,
    min_speed: float = WindowSettings.min_speed,
    max_gap: int = WindowSettings.max_gap,
) -> Frame:
    """The Action Frame of one reach: origin at the object, x along the hand's horizontal entry velocity, z up.

    ``hand``: (T, 3) hand positions in time order, sample period ``dt`` seconds, missing samples NaN rows, in
    any right-handed frame whose z points against gravity. ``obj``: (3,) object position in the same frame.
    ``vicinity``: metres; the entry is the first valid sample within it (:func:`vicinity_entry`).

    Velocity: the backward difference ``(hand[e] - hand[e - 1]) / dt`` at the entry sample ``e``. It uses only
    the entry and the sample before it, so an online observer has it the moment the hand enters (a central
    difference would wait one sample for the future), and it is the velocity with which the hand crossed into
    the vicinity. A missing ``hand[e - 1]`` is taken from the short-gap interpolation of
    :func:`af_frame.samples.fill_short_gaps` (which makes the estimate the chord to the last valid sample);
    a longer gap raises :class:`MissingSamplesError`.

    Axes: ``x = v_h / |v_h|`` with ``v_h`` the velocity's horizontal projection, ``z = [0, 0, 1]`` and
    ``y = z × x``, so that ``x × y = z`` (right-handed, y to the left of the motion). The thesis writes
    ``y = x × z``, which is ``-y`` here and makes its frame left-handed.

    Raises :class:`NoEntryError` when the hand never enters the vicinity, :class:`DegenerateVelocityError`
    when the entry is the first sample or ``|v_h| < min_speed`` m/s (the direction would be noise), and
    :class:`FrameError` for wrong shapes or settings.
    """
    hand = checks.trajectory("hand", hand)
    obj = checks.vector3("obj", obj)
    dt = checks.positive("dt", dt, "s")
    min_speed = checks.positive("min_speed", min_speed, "m/s")
    entry = vicinity_entry(hand, obj, vicinity)
    if entry == 0:
        raise DegenerateVelocityError(
            "the hand is already inside the vicinity at its first sample: no sample before the entry to "
            "estimate the entry velocity from"
        )
    filled, _ = fill_short_gaps(hand, max_gap)
    if not np.isfinite(filled[entry - 1]).all():
        raise MissingSamplesError(
            f"the sample before the vicinity entry (index {entry - 1}) is missing in a gap longer than "
            f"max_gap={max_gap} or at the start, so the entry velocity cannot be estimated"
        )
    velocity = (hand[entry] - filled[entry - 1]) / dt
    horizontal = velocity - velocity[2] * UP
    speed = float(np.linalg.norm(horizontal))
    if speed < min_speed:
        raise DegenerateVelocityError(
            f"the horizontal hand speed at the vicinity entry (index {entry}) is {speed:.4g} m/s, below "
            f"min_speed={min_speed:g} m/s: the Action Frame has no reliable x direction"
        )
    x_axis = horizontal / speed
    rotation = np.stack([x_axis, np.cross(UP, x_axis), UP])
    return Frame(origin=obj, rotation=rotation, kind="af", entry_index=entry)


def egocentric_frame(observer_rotation: np.ndarray, obj: np.ndarray) -> Frame:
    """The egocentric frame of the thesis: the observer's orientation, origin translated to the object.

    ``observer_rotation``: (3, 3), rows are the observer's levelled x, y, z axes in the input frame (z row
    ``[0, 0, 1]``; see :func:`af_frame.observers.observer_rotation`). ``obj``: (3,) object position in the input
    frame. The translation removes the large offset between one's own hand and another's (thesis 4.7.1). For
    data already in the observer's own levelled frame, pass ``numpy.eye(3)``.
    """
    rotation = np.array(observer_rotation, dtype=float)
    if rotation.shape != (3, 3):
        raise FrameError(f"observer_rotation must have shape (3, 3), got shape {rotation.shape}")
    if not np.allclose(rotation[2], UP, atol=_ORTHONORMAL_TOLERANCE):
        raise FrameError(f"observer_rotation must be levelled (z row [0, 0, 1]), got z row {rotation[2].tolist()}")
    return Frame(origin=obj, rotation=rotation, kind="ef")


def effect_in_frame(initial: np.ndarray, final: np.ndarray, frame: Frame) -> np.ndarray:
    """The effect of an action, ``final - initial`` object position (both (3,), input frame), rotated into
    ``frame``: (3,) metres. A displacement has no origin, so only the frame's rotation applies."""
    initial = checks.vector3("initial", initial)
    final = checks.vector3("final", final)
    return frame.transform_vector(final - initial)
