"""The gripper's centre point from its visible green surface: a fit of the known palm-and-fingers box model.

The simulator's hand position (``<side>_gripper_center`` of :mod:`af_sim.robot`) is the point between the finger
pads 1.5 cm short of the fingertips, in empty space 4-8 cm from the middle of the visible green surface, in a
direction set by the gripper's orientation. No push along the viewing ray finds it; a model does. The model, in the
gripper-centre frame (z = approach, palm -> fingertips; y = closing direction; x = y cross z), from af_sim's
geometry constants:

* palm box, size ``PALM_SIZE``, centre ``(0, 0, -(L - inset + palm_z/2))``;
* two finger boxes, size ``FINGER_SIZE``, centres ``(0, ±(q + thickness/2), -(L/2 - inset))``, q the opening of
  each finger (0 closed .. ``FINGER_TRAVEL``).

The fit: 7 parameters (the pose, 6, and q) minimising the robust (Huber) sum of squared signed distances of the
green points to the union of the three boxes, Levenberg-Marquardt with analytic Jacobians, from several starts
built from the principal axes of the points (which axis is the approach and its sign are not known in advance).
The surface fit alone leaves some poses ambiguous (a box face seen edge-on, the model turned so that points lie on
faces that should be hidden), so each converged candidate is also scored by free space: model surface that faces
the camera and lies inside the image must be seen green there, or hidden behind something nearer; model surface
projected where the camera sees further background counts against it. The candidate with the lowest combined score
wins; its origin is the hand position. Too few points, or no candidate that explains the image, and the caller
falls back (see :func:`fit_gripper`'s ``status``).

Points are in a levelled frame with the camera at the origin (the observer frame's axes), metres.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from af_sim import robot

HUBER = 0.005
"""Point-to-model distance (m) beyond which a point's weight falls off (stray points, mixed pixels)."""
MIN_POINTS = 12
"""Fewer green points and the model is not fitted (the caller falls back and flags it)."""
MAX_POINTS = 160
"""More green points than this are thinned evenly (cost; the fit needs far fewer)."""
FREE_SPACE_WEIGHT = 4.0
"""Weight of the contradicted fraction of camera-facing model surface against the mean squared distance / HUBER^2."""
APPROACH_PRIOR_RANGE = 0.25
"""An object this close to the green points' mean (m) tells the fit which way the fingertips face."""
MAX_RMS = 0.006
"""A fit whose robust RMS point-to-model distance exceeds this (m) does not explain the points."""


@dataclass(frozen=True)
class GripperModel:
    """Box sizes (m) of af_sim's gripper and the centre point's inset from the fingertips."""

    palm: tuple[float, float, float] = robot.PALM_SIZE
    finger: tuple[float, float, float] = robot.FINGER_SIZE
    travel: float = robot.FINGER_TRAVEL
    inset: float = robot.TOOL_INSET

    def boxes(self, opening: float) -> tuple[np.ndarray, np.ndarray]:
        """Centres (3, 3) and half sizes (3, 3) of palm, left finger, right finger in the gripper-centre frame."""
        length = self.finger[2]
        finger_z = -(length / 2 - self.inset)
        palm_z = -(length - self.inset + self.palm[2] / 2)
        half_y = opening + self.finger[1] / 2
        centres = np.array([[0.0, 0.0, palm_z], [0.0, half_y, finger_z], [0.0, -half_y, finger_z]])
        halves = np.array([self.palm, self.finger, self.finger]) / 2
        return centres, halves


@dataclass(frozen=True)
class GripperFit:
    """``position`` (3,) of the centre point, ``rotation`` (3, 3) gripper-centre frame axes as columns,
    ``opening`` per finger (m), ``rms`` robust point-to-model RMS (m), ``free_space`` fraction of camera-facing
    model surface contradicted by the image, ``status`` "model" (fitted) or why not."""

    position: np.ndarray
    rotation: np.ndarray
    opening: float
    rms: float
    free_space: float
    status: str


def _residuals(points: np.ndarray, rotation: np.ndarray, position: np.ndarray, opening: float, model: GripperModel):
    """Signed distances (N,) of ``points`` to the model's union of boxes and their Jacobian (N, 7) w.r.t.
    (translation, rotation increment in the body frame, opening)."""
    body = (points - position) @ rotation
    centres, halves = model.boxes(opening)
    offsets = body[:, None, :] - centres[None]  # (N, 3 boxes, 3)
    signs = np.where(offsets >= 0, 1.0, -1.0)
    excess = np.abs(offsets) - halves[None]
    outside = np.maximum(excess, 0.0)
    outer = np.linalg.norm(outside, axis=2)
    inner = np.minimum(excess.max(axis=2), 0.0)
    sdf = outer + inner
    box = np.argmin(sdf, axis=1)
    rows = np.arange(len(points))
    distance = sdf[rows, box]
    out_b, exc_b, sign_b = outside[rows, box], excess[rows, box], signs[rows, box]
    outer_b = outer[rows, box]
    gradient = np.where(
        (outer_b > 0)[:, None],
        sign_b * out_b / np.maximum(outer_b, 1e-12)[:, None],
        sign_b * (exc_b == exc_b.max(axis=1, keepdims=True)),
    )
    jacobian = np.empty((len(points), 7))
    jacobian[:, :3] = -gradient @ rotation.T
    jacobian[:, 3:6] = np.cross(gradient, body)
    side = np.where(box == 1, 1.0, np.where(box == 2, -1.0, 0.0))
    jacobian[:, 6] = -gradient[:, 1] * side
    return distance, jacobian


def _rotate(rotation: np.ndarray, omega: np.ndarray) -> np.ndarray:
    angle = np.linalg.norm(omega)
    if angle < 1e-12:
        return rotation
    k = omega / angle
    cross = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    step = np.eye(3) + np.sin(angle) * cross + (1 - np.cos(angle)) * cross @ cross
    return rotation @ step


def _huber_weights(distance: np.ndarray) -> np.ndarray:
    magnitude = np.abs(distance)
    return np.where(magnitude <= HUBER, 1.0, HUBER / np.maximum(magnitude, 1e-12))


def _robust_cost(distance: np.ndarray) -> float:
    magnitude = np.abs(distance)
    return float(np.mean(np.where(magnitude <= HUBER, magnitude**2, HUBER * (2 * magnitude - HUBER))))


def refine(points, rotation, position, opening, model: GripperModel, iterations: int = 12):
    """Levenberg-Marquardt from a start pose; returns (rotation, position, opening, robust cost)."""
    damping = 1e-3
    distance, jacobian = _residuals(points, rotation, position, opening, model)
    cost = _robust_cost(distance)
    for _ in range(iterations):
        weights = _huber_weights(distance)
        weighted = jacobian * weights[:, None]
        normal = weighted.T @ jacobian
        gradient = weighted.T @ distance
        normal += damping * np.diag(np.diag(normal) + 1e-9)
        step = -np.linalg.solve(normal, gradient)
        new_rotation = _rotate(rotation, step[3:6])
        new_position = position + step[:3]
        new_opening = float(np.clip(opening + step[6], 0.0, model.travel))
        new_distance, new_jacobian = _residuals(points, new_rotation, new_position, new_opening, model)
        new_cost = _robust_cost(new_distance)
        if new_cost < cost:
            rotation, position, opening = new_rotation, new_position, new_opening
            distance, jacobian, cost = new_distance, new_jacobian, new_cost
            damping = max(damping / 3, 1e-6)
            if np.linalg.norm(step[:3]) < 1e-5 and np.linalg.norm(step[3:6]) < 1e-4:
                break
        else:
            damping *= 10
            if damping > 1e4:
                break
    return rotation, position, opening, cost


def starts(points: np.ndarray, model: GripperModel):
    """Start poses (rotation, position): every principal axis of the points, either sign, as the approach
    direction, with either remaining axis as the closing direction; the centre point placed from the points'
    mean so that the model's own mean (half-way along the fingers) meets it."""
    mean = points.mean(axis=0)
    _, vectors = np.linalg.eigh(np.cov((points - mean).T))
    behind = mean / max(np.linalg.norm(mean), 1e-9) * model.finger[0] / 2  # the visible surface is in front
    for a in range(3):
        for sign in (1.0, -1.0):
            approach = sign * vectors[:, a]
            for b in range(3):
                if b == a:
                    continue
                closing = vectors[:, b]
                rotation = np.column_stack([np.cross(closing, approach), closing, approach])
                yield rotation, mean + behind + approach * (model.finger[2] / 2 - model.inset)


def fit_gripper(
    points: np.ndarray, model: GripperModel | None = None, free_space=None, toward: np.ndarray | None = None
) -> GripperFit:
    """Fit the gripper model to ``points`` (N, 3) (camera at the origin); ``free_space`` optionally a callable
    (model-surface points (M, 3) with outward normals (M, 3)) -> fraction contradicted by the image.

    ``toward`` (3,), same frame: the object, when it is within ``APPROACH_PRIOR_RANGE`` of the points. A hand
    near an object faces it fingertips first (every action approaches, grasps or carries that way); from behind
    the hand, where the forearm hides the palm, the surface alone cannot tell the two approach directions apart.
    """
    model = model or GripperModel()
    if len(points) < MIN_POINTS:
        return GripperFit(np.full(3, np.nan), np.full((3, 3), np.nan), np.nan, np.nan, np.nan, "too_few_points")
    if len(points) > MAX_POINTS:
        points = points[np.linspace(0, len(points) - 1, MAX_POINTS).astype(int)]
    if toward is not None and np.linalg.norm(np.asarray(toward) - points.mean(axis=0)) > APPROACH_PRIOR_RANGE:
        toward = None
    candidates = [refine(points, r, p, model.travel / 2, model, iterations=6) for r, p in starts(points, model)]
    if toward is not None:
        facing = [c for c in candidates if c[0][:, 2] @ (np.asarray(toward) - c[1]) > 0]
        candidates = facing or candidates
    candidates.sort(key=lambda c: c[3])
    best = None
    for rotation, position, opening, cost in candidates[:4]:
        rotation, position, opening, cost = refine(points, rotation, position, opening, model, iterations=12)
        contradicted = free_space(*surface_samples(rotation, position, opening, model)) if free_space else 0.0
        score = cost / HUBER**2 + FREE_SPACE_WEIGHT * contradicted
        if best is None or score < best[0]:
            best = (score, rotation, position, opening, cost, contradicted)
    _, rotation, position, opening, cost, contradicted = best
    rms = float(np.sqrt(cost))
    status = "model" if rms <= MAX_RMS else "poor_fit"
    return GripperFit(position, rotation, opening, rms, float(contradicted), status)


def surface_samples(rotation, position, opening, model: GripperModel, step: float = 0.01):
    """Points (M, 3) on the model's box faces and their outward normals (M, 3), in the points' frame."""
    centres, halves = model.boxes(opening)
    samples, normals = [], []
    for centre, half in zip(centres, halves, strict=True):
        for axis in range(3):
            others = [i for i in range(3) if i != axis]
            u = np.linspace(-half[others[0]], half[others[0]], max(2, int(round(2 * half[others[0]] / step)) + 1))
            v = np.linspace(-half[others[1]], half[others[1]], max(2, int(round(2 * half[others[1]] / step)) + 1))
            uu, vv = np.meshgrid(u[1:-1] if len(u) > 2 else u, v[1:-1] if len(v) > 2 else v)
            for sign in (1.0, -1.0):
                face = np.zeros((uu.size, 3))
                face[:, others[0]], face[:, others[1]] = uu.ravel(), vv.ravel()
                face[:, axis] = sign * half[axis]
                normal = np.zeros((uu.size, 3))
                normal[:, axis] = sign
                samples.append(face + centre)
                normals.append(normal)
    body, normal = np.concatenate(samples), np.concatenate(normals)
    return body @ rotation.T + position, normal @ rotation.T


class FreeSpace:
    """How much of a posed model the image contradicts: of the model surface samples that face the camera and
    project inside the image, the fraction where the camera sees something clearly further away (the model would
    hide it) or a non-green surface at the model's depth. Samples behind something nearer are not counted against
    (occlusion by the object, the arm or the model itself).

    ``camera`` the intrinsics, ``rotation`` (3, 3) the optical frame's axes in the points' frame, ``depth`` (H, W) m,
    ``green`` (H, W) bool mask of the target's colour.
    """

    TOLERANCE = 0.012

    def __init__(self, camera, rotation: np.ndarray, depth: np.ndarray, green: np.ndarray):
        self.camera, self.rotation, self.depth, self.green = camera, np.asarray(rotation), depth, green

    def __call__(self, samples: np.ndarray, normals: np.ndarray) -> float:
        facing = np.einsum("ij,ij->i", samples, normals) < 0
        optical = samples[facing] @ self.rotation
        optical = optical[optical[:, 2] > self.camera.near]
        if len(optical) == 0:
            return 1.0
        uv = np.rint(self.camera.project(optical)).astype(int)
        inside = (uv[:, 0] >= 0) & (uv[:, 0] < self.camera.width) & (uv[:, 1] >= 0) & (uv[:, 1] < self.camera.height)
        if not inside.any():
            return 1.0
        u, v, z = uv[inside, 0], uv[inside, 1], optical[inside, 2]
        seen = self.depth[v, u]
        seen = np.where(np.isfinite(seen), seen, np.inf)
        further = seen > z + self.TOLERANCE
        wrong_colour = (np.abs(seen - z) <= self.TOLERANCE) & ~self.green[v, u]
        return float(np.mean(further | wrong_colour))
