"""The gripper's centre point from its visible green surface and its dark wrist: a fit of the known hand model.

The simulator's hand position (``<side>_gripper_center`` of :mod:`af_sim.robot`) is the point between the finger
pads 1.5 cm short of the fingertips, in empty space 4-8 cm from the middle of the visible green surface, in a
direction set by the gripper's orientation. No push along the viewing ray finds it; a model does. The model, in the
gripper-centre frame (z = approach, palm -> fingertips; y = closing direction; x = y cross z), from af_sim's
geometry constants:

* palm box, size ``PALM_SIZE``, centre ``(0, 0, -(L - inset + palm_z/2))``;
* two finger boxes, size ``FINGER_SIZE``, centres ``(0, ±(q + thickness/2), -(L/2 - inset))``, q the opening of
  each finger (0 closed .. ``FINGER_TRAVEL``);
* the wrist: a dark grey sphere of radius ``WRIST_RADIUS`` centred on the hand axis at ``(0, 0, -d)``,
  d = ``WRIST_TO_PALM`` + palm_z/2 + L - inset (9 cm).

From behind the hand (the actor's own head camera looks down its forearm) only slivers of the palm show: the
surface alone admits many poses, several centimetres apart. The wrist settles it. Its sphere, fitted to the dark
pixels next to the gripper (:func:`find_wrist`), fixes the point the hand turns about, leaving the orientation and
the opening (4 parameters) to the green points. Without a wrist the pose can be fitted whole (7 parameters), but
measurably worse (docs/perception.md): the detector then reports the hand not visible unless told otherwise.

The fit: the robust (Huber) sum of squared signed distances of the green points to the union of the three boxes,
Levenberg-Marquardt with analytic Jacobians, run for many start poses at once (numpy over a leading candidate axis).
Starts: with a wrist, approach directions spread over the sphere that put the points ahead of the wrist, each with four
rolls; without one, every principal axis of the points, either sign, as the approach. The cheapest are refined; each
refined candidate is also scored by free space: model surface that faces the camera and lies inside the image must be
seen green there, or hidden behind something nearer; model surface projected where the camera sees further background
counts against it. The lowest combined score wins. With a wrist, the winner is then refined once more with its pivot
released (all 7 parameters, from inside the basin the wrist found): the wrist sphere, fitted to its visible side, is a
few millimetres off, and turning about it carries that error into the centre point. The released pose is kept where its
pivot stays within ``WRIST_SLACK`` of the wrist seen (the free-space score is too coarse to judge millimetres: a 1 cm
sample grid, a 12 mm tolerance). The winner's origin is the hand position. Too few points, or no candidate that explains
the image, and the caller reports the hand not visible (see :func:`fit_gripper`'s ``status``).

Points are in a levelled frame with the camera at the origin (the observer frame's axes), metres.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from af_perception import kernels
from af_perception.kernels import HUBER
from af_perception.shapes import fit_sphere
from af_sim import robot

MIN_POINTS = 12
"""Fewer green points and the model is not fitted (the caller flags the hand not visible)."""
MAX_POINTS = 60
"""More green points than this are thinned evenly (cost; the fit needs far fewer)."""
FREE_SPACE_WEIGHT = 4.0
"""Weight of the contradicted fraction of camera-facing model surface against the mean squared distance / HUBER^2."""
APPROACH_PRIOR_RANGE = 0.25
"""Without a wrist: an object this close to the green points' mean (m) tells which way the fingertips face."""
MAX_RMS = 0.006
"""A fit whose robust RMS point-to-model distance exceeds this (m) does not explain the points."""
COARSE = 12
"""Start poses, the cheapest, that take ``COARSE_STEPS`` Levenberg-Marquardt steps."""
COARSE_BY_SCORE = 8
"""Start poses, the best by surface and free space, that take them too."""
COARSE_STEPS = 2
REFINED = 3
"""Of those, the best by surface and free space, refined for up to ``FINE_STEPS`` more."""
FINE_STEPS = 6
RELEASED_STEPS = 8
"""Levenberg-Marquardt steps of the best wrist-constrained pose once the pivot is released."""
WRIST_SLACK = 0.015
"""A released pose may move its pivot this far (m) from the wrist sphere's centre; further, the image's wrist wins."""
WRIST_GATE = 0.12
"""Dark points further than this (m) from the green points' median cannot be this gripper's wrist."""
WRIST_MIN_POINTS = 4
WRIST_MAX_RMS = 0.004
"""A wrist sphere fit with a larger RMS distance (m) of its inliers is not trusted."""
_DIRECTIONS = 64
_ROLLS = 4


@dataclass(frozen=True)
class GripperModel:
    """Box sizes (m) of af_sim's gripper, the centre point's inset from the fingertips and the wrist sphere."""

    palm: tuple[float, float, float] = robot.PALM_SIZE
    finger: tuple[float, float, float] = robot.FINGER_SIZE
    travel: float = robot.FINGER_TRAVEL
    inset: float = robot.TOOL_INSET
    wrist_radius: float = robot.WRIST_RADIUS
    wrist_to_palm: float = robot.WRIST_TO_PALM

    @property
    def wrist_offset(self) -> float:
        """Distance (m) from the wrist centre forward along the approach axis to the centre point."""
        return self.wrist_to_palm + self.palm[2] / 2 + self.finger[2] - self.inset

    def boxes(self, openings) -> tuple[np.ndarray, np.ndarray]:
        """Centres (..., 3, 3) for ``openings`` (...) and half sizes (3, 3) of palm, left finger, right finger in
        the gripper-centre frame."""
        openings = np.asarray(openings, dtype=float)
        length = self.finger[2]
        centres = np.zeros((*openings.shape, 3, 3))
        centres[..., 0, 2] = -(length - self.inset + self.palm[2] / 2)
        centres[..., 1:, 2] = -(length / 2 - self.inset)
        centres[..., 1, 1] = openings + self.finger[1] / 2
        centres[..., 2, 1] = -(openings + self.finger[1] / 2)
        return centres, np.array([self.palm, self.finger, self.finger]) / 2


@lru_cache(maxsize=8)
def model_surface(model: GripperModel, step: float = 0.01) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Samples (M, 3) ``step`` apart on the model's box faces at opening 0, their outward normals (M, 3), and per
    sample the sign (M,) with which the opening moves it along y (0 palm, +1 left finger, -1 right finger)."""
    centres, halves = model.boxes(0.0)
    samples, normals, signs = [], [], []
    for centre, half, sign in zip(centres, halves, (0.0, 1.0, -1.0), strict=True):
        face_samples, face_normals = _box_surface(centre, half, step)
        samples.append(face_samples)
        normals.append(face_normals)
        signs.append(np.full(len(face_samples), sign))
    return np.concatenate(samples), np.concatenate(normals), np.concatenate(signs)


def _box_surface(centre: np.ndarray, half: np.ndarray, step: float) -> tuple[np.ndarray, np.ndarray]:
    """Points (M, 3) on the faces of a box and their outward normals (M, 3)."""
    samples, normals = [], []
    for axis in range(3):
        others = [i for i in range(3) if i != axis]
        grids = []
        for other in others:
            line = np.linspace(-half[other], half[other], max(2, int(round(2 * half[other] / step)) + 1))
            grids.append(line[1:-1] if len(line) > 2 else line)
        uu, vv = np.meshgrid(*grids)
        for sign in (1.0, -1.0):
            face = np.zeros((uu.size, 3))
            face[:, others[0]], face[:, others[1]] = uu.ravel(), vv.ravel()
            face[:, axis] = sign * half[axis]
            normal = np.zeros((uu.size, 3))
            normal[:, axis] = sign
            samples.append(face + centre)
            normals.append(normal)
    return np.concatenate(samples), np.concatenate(normals)


@dataclass(frozen=True)
class GripperFit:
    """``position`` (3,) of the centre point, ``rotation`` (3, 3) gripper-centre frame axes as columns,
    ``opening`` per finger (m), ``rms`` robust point-to-model RMS (m), ``free_space`` fraction of camera-facing
    model surface contradicted by the image, ``wrist`` whether a wrist fixed the pivot, ``status`` "model"
    (fitted) or why not."""

    position: np.ndarray
    rotation: np.ndarray
    opening: float
    rms: float
    free_space: float
    wrist: bool
    status: str


def _place(rotations: np.ndarray, wrist: np.ndarray, model: GripperModel) -> np.ndarray:
    """Centre points (C, 3) of gripper ``rotations`` (C, 3, 3) turning about ``wrist`` (3,)."""
    return wrist + model.wrist_offset * rotations[:, :, 2]


@lru_cache(maxsize=8)
def _boxes_at_rest(model: GripperModel) -> tuple[np.ndarray, np.ndarray]:
    """``model.boxes(0.0)``, computed once per model."""
    return model.boxes(0.0)


def robust_costs(points, rotations, positions, openings, model: GripperModel) -> np.ndarray:
    """Mean Huber cost (C,) of the signed distances of ``points`` (N, 3) to each candidate's union of boxes."""
    centres, halves = _boxes_at_rest(model)
    return kernels.robust_costs(points, rotations, positions, np.asarray(openings, dtype=float), centres, halves)


def refine(points, rotations, positions, openings, model: GripperModel, wrist=None, iterations: int = 12):
    """Levenberg-Marquardt of every candidate; returns (rotations, positions, openings, robust costs), copies.

    ``wrist`` (3,): the centre point stays ``model.wrist_offset`` ahead of it along the approach axis.
    """
    rotations, positions = np.array(rotations, dtype=float), np.array(positions, dtype=float)
    openings = np.array(openings, dtype=float)
    centres, halves = _boxes_at_rest(model)
    pivot = np.full(3, np.nan) if wrist is None else np.asarray(wrist, dtype=float)
    cost = kernels.refine(
        points, rotations, positions, openings, centres, halves, model.travel, pivot, model.wrist_offset, iterations
    )
    return rotations, positions, openings, cost


def _frames(approaches: np.ndarray, closings: np.ndarray) -> np.ndarray:
    """Rotations (C, 3, 3) with z = ``approaches`` (C, 3) and y = ``closings`` (C, 3) made orthogonal to it."""
    closings = closings - np.einsum("ij,ij->i", closings, approaches)[:, None] * approaches
    closings /= np.linalg.norm(closings, axis=1, keepdims=True)
    return np.stack([np.cross(closings, approaches), closings, approaches], axis=2)


@lru_cache(maxsize=1)
def _directions() -> np.ndarray:
    """Unit vectors (D, 3) spread evenly over the sphere (a Fibonacci lattice); read-only."""
    index = np.arange(_DIRECTIONS) + 0.5
    polar, azimuth = np.arccos(1 - 2 * index / _DIRECTIONS), np.pi * (1 + 5**0.5) * index
    directions = np.column_stack([np.sin(polar) * np.cos(azimuth), np.sin(polar) * np.sin(azimuth), np.cos(polar)])
    directions.setflags(write=False)
    return directions


def _rolled_frames(approaches: np.ndarray) -> np.ndarray:
    """Rotations (A * 4, 3, 3): each approach direction (A, 3) with four rolls about it, a quarter of a half turn
    apart (the gripper looks the same turned by half a turn)."""
    reference = np.where(np.abs(approaches[:, 2:3]) < 0.9, [[0.0, 0.0, 1.0]], [[1.0, 0.0, 0.0]])
    first = np.cross(approaches, reference)
    first /= np.linalg.norm(first, axis=1, keepdims=True)
    second = np.cross(approaches, first)
    rolls = np.arange(_ROLLS) * np.pi / _ROLLS
    closings = np.cos(rolls)[None, :, None] * first[:, None] + np.sin(rolls)[None, :, None] * second[:, None]
    return _frames(np.repeat(approaches, _ROLLS, axis=0), closings.reshape(-1, 3))


@lru_cache(maxsize=1)
def _start_frames() -> np.ndarray:
    """:func:`_rolled_frames` of every direction of :func:`_directions` (D * 4, 3, 3), in that order; read-only."""
    frames = _rolled_frames(_directions())
    frames.setflags(write=False)
    return frames


def starts(points: np.ndarray, model: GripperModel) -> tuple[np.ndarray, np.ndarray]:
    """Start poses without a wrist, rotations (C, 3, 3) and centre points (C, 3): every orientation of
    :func:`_rolled_frames` over the sphere's directions, placed so that the model's mean surface point lies half a
    palm depth behind the points' mean (the visible surface is the side facing the camera)."""
    rotations = _start_frames()
    mean = points.mean(axis=0)
    behind = mean / max(np.linalg.norm(mean), 1e-9) * model.palm[0] / 2
    surface, _, signs = model_surface(model)
    centroid = (surface + model.travel / 2 * signs[:, None] * np.array([0.0, 1.0, 0.0])).mean(axis=0)
    return rotations, mean + behind - rotations @ centroid


def wrist_starts(points: np.ndarray, wrist: np.ndarray) -> np.ndarray:
    """Start rotations (C, 3, 3) about a known ``wrist`` (3,): :func:`_rolled_frames` of the sphere's directions
    that put at least 90 % of the points ahead of the wrist."""
    ahead = np.mean((points - wrist) @ _directions().T > 0.0, axis=0) >= 0.9
    return _start_frames()[np.repeat(ahead, _ROLLS)] if ahead.any() else _start_frames()


def find_wrist(points: np.ndarray, green: np.ndarray, model: GripperModel | None = None) -> np.ndarray | None:
    """The wrist sphere's centre (3,) from the dark points (N, 3) of an image and the gripper's green points
    (M, 3) (camera at the origin), or None when no sphere of the wrist's radius explains the dark points near
    the green ones (the wrist hidden, or out of view).

    Only dark points within ``WRIST_GATE`` of the green median count (the elbow, the other arm and the head
    camera are further). The sphere is fitted, then refitted twice to the points within 8 mm of its surface.
    """
    model = model or GripperModel()
    if len(points) < WRIST_MIN_POINTS or len(green) == 0:
        return None
    points = points[np.linalg.norm(points - kernels.median_point(green), axis=1) <= WRIST_GATE]
    if len(points) < WRIST_MIN_POINTS:
        return None
    median = kernels.median_point(points)
    centre = median * (1 + model.wrist_radius / np.sqrt(2) / np.linalg.norm(median))
    centre = fit_sphere(points, model.wrist_radius, centre)
    for _ in range(2):
        inliers = points[np.abs(np.linalg.norm(points - centre, axis=1) - model.wrist_radius) <= 0.008]
        if len(inliers) < WRIST_MIN_POINTS:
            return None
        centre = fit_sphere(inliers, model.wrist_radius, centre)
    rms = np.sqrt(np.mean((np.linalg.norm(inliers - centre, axis=1) - model.wrist_radius) ** 2))
    # The green surface lies between 1.5 and 10.5 cm ahead of the wrist centre (palm back to fingertips).
    reach = np.linalg.norm(green - centre, axis=1)
    plausible = kernels.median(reach) <= model.wrist_offset + model.inset + 0.01 and np.min(reach) >= 0.005
    return centre if rms <= WRIST_MAX_RMS and plausible else None


def fit_gripper(
    points: np.ndarray,
    model: GripperModel | None = None,
    free_space=None,
    toward: np.ndarray | None = None,
    wrist: np.ndarray | None = None,
) -> GripperFit:
    """Fit the gripper model to ``points`` (N, 3) (camera at the origin); ``free_space`` optionally a callable
    (rotations (C, 3, 3), centre points (C, 3), openings (C,), model) -> fraction (C,) of each posed model's
    surface contradicted by the image (:class:`FreeSpace`).

    ``wrist`` (3,), same frame: the wrist centre (:func:`find_wrist`); the hand then turns about it.
    ``toward`` (3,), same frame, used only without a wrist: the object, when it is within
    ``APPROACH_PRIOR_RANGE`` of the points. A hand near an object faces it fingertips first (every action
    approaches, grasps or carries that way); from behind the hand, where the forearm hides the palm, the surface
    alone cannot tell the two approach directions apart.
    """
    model = model or GripperModel()
    if len(points) < MIN_POINTS:
        nothing = np.full(3, np.nan)
        return GripperFit(nothing, np.full((3, 3), np.nan), np.nan, np.nan, np.nan, wrist is not None, "too_few_points")
    if len(points) > MAX_POINTS:
        points = points[np.linspace(0, len(points) - 1, MAX_POINTS).astype(int)]
    if wrist is not None:
        rotations = wrist_starts(points, wrist)
        positions = _place(rotations, wrist, model)
    else:
        rotations, positions = starts(points, model)
    openings = np.full(len(rotations), model.travel / 2)
    candidates = (rotations, positions, openings)

    def score(candidates, cost):
        contradicted = free_space(*candidates, model) if free_space else np.zeros_like(cost)
        return cost / HUBER**2 + FREE_SPACE_WEIGHT * contradicted, contradicted

    def keep(candidates, cost, chosen):
        return tuple(c[chosen] for c in candidates), cost[chosen]

    cost = robust_costs(points, *candidates, model)
    # Coarse to fine: the cheapest starts and the best by surface and free space take a few steps each, then the
    # best of those by both to the end. (A start near the truth can fit the few points worse than a wrong one
    # that the image contradicts.)
    by_score = np.argsort(score(candidates, cost)[0]) if free_space and COARSE_BY_SCORE else np.array([], int)
    chosen = np.unique(np.concatenate([np.argsort(cost)[:COARSE], by_score[:COARSE_BY_SCORE]]))
    candidates, cost = keep(candidates, cost, chosen)
    *candidates, cost = refine(points, *candidates, model, wrist, iterations=COARSE_STEPS)
    if wrist is None and toward is not None and np.linalg.norm(toward - points.mean(axis=0)) <= APPROACH_PRIOR_RANGE:
        facing = np.einsum("ci,ci->c", candidates[0][:, :, 2], np.asarray(toward) - candidates[1]) > 0
        if facing.any():
            candidates, cost = keep(candidates, cost, facing)
    candidates, cost = keep(candidates, cost, np.argsort(score(candidates, cost)[0])[:REFINED])
    rotations, positions, openings, cost = refine(points, *candidates, model, wrist, iterations=FINE_STEPS)
    total, contradicted = score((rotations, positions, openings), cost)
    best = int(np.argmin(total))
    rotation, position, opening = rotations[best], positions[best], openings[best]
    best_cost, contradiction = cost[best], contradicted[best]
    if wrist is not None:
        # The wrist sphere is fitted to its visible side and lies a few millimetres off, an error the turn about
        # it carries into the centre point. From the basin it found, the green points alone place the hand
        # (7 parameters), as long as the pivot stays near the wrist the image showed.
        *released, released_cost = refine(
            points, rotation[None], position[None], np.array([opening]), model, None, iterations=RELEASED_STEPS
        )
        pivot = released[1][0] - model.wrist_offset * released[0][0][:, 2]
        if np.linalg.norm(pivot - wrist) <= WRIST_SLACK:
            (rotation,), (position,), (opening,) = released
            best_cost, contradiction = released_cost[0], score(released, released_cost)[1][0]
    rms = float(np.sqrt(best_cost))
    status = "model" if rms <= MAX_RMS else "poor_fit"
    return GripperFit(position, rotation, float(opening), rms, float(contradiction), wrist is not None, status)


def posed_surface(rotations, positions, openings, model: GripperModel, step: float = 0.01):
    """The model's surface samples (C, M, 3) ``step`` apart and outward normals (C, M, 3) for candidate poses
    ``rotations`` (C, 3, 3), ``positions`` (C, 3), ``openings`` (C,), in the points' frame."""
    samples, normals, signs = model_surface(model, step)
    body = samples[None] + np.asarray(openings)[:, None, None] * signs[None, :, None] * np.array([0.0, 1.0, 0.0])
    transposed = rotations.transpose(0, 2, 1)
    return body @ transposed + np.asarray(positions)[:, None], normals @ transposed


class FreeSpace:
    """How much of each posed model the image contradicts: of the model surface samples that face the camera and
    project inside the image, the fraction where the camera sees something clearly further away (the model would
    hide it) or a non-green surface at the model's depth. Samples behind something nearer are not counted against
    (occlusion by the object, the arm or the model itself).

    ``camera`` the intrinsics, ``rotation`` (3, 3) the optical frame's axes in the points' frame, ``depth`` (H, W) m,
    ``green`` (H, W) bool mask of the target's colour.
    """

    TOLERANCE = 0.012

    def __init__(self, camera, rotation: np.ndarray, depth: np.ndarray, green: np.ndarray):
        self.camera, self.rotation = camera, np.ascontiguousarray(rotation, dtype=float)
        self.depth, self.green = np.ascontiguousarray(depth), np.ascontiguousarray(green, dtype=bool)

    def __call__(self, rotations, positions, openings, model: GripperModel) -> np.ndarray:
        """Fractions (C,) for candidate poses ``rotations`` (C, 3, 3), ``positions`` (C, 3), ``openings`` (C,)."""
        samples, normals, signs = model_surface(model)
        camera = self.camera
        intrinsics = np.array([camera.fx, camera.fy, camera.cx, camera.cy, camera.near])
        return kernels.free_space(
            samples, normals, signs, rotations, positions, np.asarray(openings, dtype=float), self.rotation,
            intrinsics, self.depth, self.green, self.TOLERANCE,
        )  # fmt: skip
