"""Compiled inner loops of the detector (numba), where numpy's per-call overhead on a few dozen points cost more
than the arithmetic: the gripper fit's point-to-model distances with their Jacobians, the Levenberg-Marquardt
refinement of each candidate pose and the free-space check of a posed model against the image
(:mod:`af_perception.gripper` chooses the candidates and reads the results; the maths is documented there), the
sphere and circle fit of :mod:`af_perception.shapes`, and the median point of a blob.

Every loop runs over one candidate at a time, so a candidate that converges stops. Arrays are float64 (the
depth image may be float32); a pose is a rotation (3, 3) whose columns are the gripper-centre frame's axes, a
centre point (3,) and the opening (m) of each finger. The model is its boxes at opening 0 (palm, left finger,
right finger; ``GripperModel.boxes``): ``centres`` (3, 3) and ``halves`` (3, 3) half sizes, m; an opening ``q``
moves the left finger by ``+q`` and the right one by ``-q`` along y (``BOX_SIDES``).

The first call of each kernel compiles it (seconds) and caches the machine code next to this file (or in
numba's user cache); :func:`warm_up` does that once, for processes that must not stall on their first image.
"""

from __future__ import annotations

import numba
import numpy as np

HUBER = 0.005
"""Point-to-model distance (m) beyond which a point's weight falls off (stray points, mixed pixels)."""

_jit = numba.njit(cache=True, nogil=True)


BOX_SIDES = (0.0, 1.0, -1.0)
"""How an opening moves each box along y: palm, left finger, right finger."""


@_jit
def residuals(points, rotation, position, opening, centres, halves, lever_z, distance, jacobian, with_jacobian):
    """Signed distances ``distance`` (N,) of ``points`` (N, 3) to the union of the pose's boxes, written in place,
    and if ``with_jacobian`` their Jacobians ``jacobian`` (N, P): P = 4 (body-frame rotation increment about the
    point ``lever_z`` behind the centre point, opening) or P = 7 (translation first)."""
    sides = BOX_SIDES
    n_parameters = jacobian.shape[1]
    body = np.empty(3)
    gradient = np.empty(3)
    centre = np.empty((3, 3))
    for b in range(3):
        for k in range(3):
            centre[b, k] = centres[b, k]
        centre[b, 1] += sides[b] * opening
    excess = np.empty((3, 3))
    sdf = np.empty(3)
    for i in range(points.shape[0]):
        for k in range(3):
            body[k] = (
                (points[i, 0] - position[0]) * rotation[0, k]
                + (points[i, 1] - position[1]) * rotation[1, k]
                + (points[i, 2] - position[2]) * rotation[2, k]
            )
        for b in range(3):
            outer = 0.0
            for k in range(3):
                excess[b, k] = abs(body[k] - centre[b, k]) - halves[b, k]
                if excess[b, k] > 0.0:
                    outer += excess[b, k] ** 2
            sdf[b] = np.sqrt(outer) + min(max(excess[b, 0], excess[b, 1], excess[b, 2]), 0.0)
        box = 0
        for b in (1, 2):
            if sdf[b] < sdf[box]:
                box = b
        distance[i] = sdf[box]
        if not with_jacobian:
            continue
        outer = 0.0
        for k in range(3):
            if excess[box, k] > 0.0:
                outer += excess[box, k] ** 2
        outer = np.sqrt(outer)
        largest = max(excess[box, 0], excess[box, 1], excess[box, 2])
        for k in range(3):
            sign = 1.0 if body[k] - centre[box, k] >= 0.0 else -1.0
            if outer > 0.0:
                gradient[k] = sign * max(excess[box, k], 0.0) / max(outer, 1e-12)
            else:
                gradient[k] = sign if excess[box, k] == largest else 0.0
        side = sides[box]
        lx, ly, lz = body[0], body[1], body[2] + lever_z
        gx, gy, gz = gradient[0], gradient[1], gradient[2]
        first = n_parameters - 4
        if first:
            for j in range(3):  # the centre point moves: d/dp = -R g
                jacobian[i, j] = -(rotation[j, 0] * gx + rotation[j, 1] * gy + rotation[j, 2] * gz)
        # d(distance)/d(rotation increment) = gradient x lever (the lever from the point the body turns about).
        jacobian[i, first] = gy * lz - gz * ly
        jacobian[i, first + 1] = gz * lx - gx * lz
        jacobian[i, first + 2] = gx * ly - gy * lx
        jacobian[i, first + 3] = -gy * side


@_jit
def robust_cost(distance: np.ndarray) -> float:
    """Mean Huber cost of signed distances (N,)."""
    total = 0.0
    for d in distance:
        magnitude = abs(d)
        total += magnitude**2 if magnitude <= HUBER else HUBER * (2 * magnitude - HUBER)
    return total / distance.shape[0]


@_jit
def robust_costs(points, rotations, positions, openings, centres, halves) -> np.ndarray:
    """Mean Huber cost (C,) of every candidate pose (C, 3, 3), (C, 3), (C,)."""
    distance = np.empty(points.shape[0])
    unused = np.empty((0, 4))
    costs = np.empty(rotations.shape[0])
    for c in range(rotations.shape[0]):
        residuals(points, rotations[c], positions[c], openings[c], centres, halves, 0.0, distance, unused, False)
        costs[c] = robust_cost(distance)
    return costs


@_jit
def _turned(rotation: np.ndarray, omega: np.ndarray) -> np.ndarray:
    """``rotation`` (3, 3) turned by the body-frame rotation vector ``omega`` (3,) (Rodrigues)."""
    angle = np.sqrt(omega[0] ** 2 + omega[1] ** 2 + omega[2] ** 2)
    axis = omega / max(angle, 1e-12)
    cross = np.zeros((3, 3))
    cross[0, 1], cross[0, 2], cross[1, 2] = -axis[2], axis[1], -axis[0]
    cross[1, 0], cross[2, 0], cross[2, 1] = axis[2], -axis[1], axis[0]
    step = np.eye(3) + np.sin(angle) * cross + (1 - np.cos(angle)) * (cross @ cross)
    return rotation @ step


@_jit
def _normal_equations(distance, jacobian, normal, gradient) -> None:
    """Huber-weighted Gauss-Newton system ``J^T W J`` (P, P) and ``J^T W d`` (P,), written in place."""
    n_parameters = jacobian.shape[1]
    normal[:] = 0.0
    gradient[:] = 0.0
    for i in range(distance.shape[0]):
        magnitude = abs(distance[i])
        weight = 1.0 if magnitude <= HUBER else HUBER / max(magnitude, 1e-12)
        for a in range(n_parameters):
            weighted = weight * jacobian[i, a]
            gradient[a] += weighted * distance[i]
            for b in range(a + 1):
                normal[a, b] += weighted * jacobian[i, b]
    for a in range(n_parameters):
        for b in range(a):
            normal[b, a] = normal[a, b]


@_jit
def _solve_positive(matrix, rhs) -> np.ndarray:
    """``matrix^-1 rhs`` for a symmetric positive definite ``matrix`` (P, P), by Cholesky (P is 4 or 7)."""
    size = rhs.shape[0]
    lower = np.zeros((size, size))
    for a in range(size):
        for b in range(a + 1):
            total = matrix[a, b]
            for k in range(b):
                total -= lower[a, k] * lower[b, k]
            lower[a, b] = np.sqrt(max(total, 1e-300)) if a == b else total / lower[b, b]
    solution = rhs.copy()
    for a in range(size):
        for k in range(a):
            solution[a] -= lower[a, k] * solution[k]
        solution[a] /= lower[a, a]
    for a in range(size - 1, -1, -1):
        for k in range(a + 1, size):
            solution[a] -= lower[k, a] * solution[k]
        solution[a] /= lower[a, a]
    return solution


@_jit
def refine(points, rotations, positions, openings, centres, halves, travel, wrist, wrist_offset, iterations):
    """Levenberg-Marquardt of each candidate pose, in place, openings kept in 0..``travel``; returns the robust
    costs (C,).

    ``wrist`` (3,) all finite: the centre point stays ``wrist_offset`` ahead of it along the approach axis and
    only rotation and opening are fitted; NaN: the whole pose (7 parameters).
    """
    tied = np.isfinite(wrist).all()
    n_parameters = 4 if tied else 7
    lever_z = wrist_offset if tied else 0.0
    n = points.shape[0]
    distance, new_distance = np.empty(n), np.empty(n)
    jacobian, new_jacobian = np.empty((n, n_parameters)), np.empty((n, n_parameters))
    costs = np.empty(rotations.shape[0])
    for c in range(rotations.shape[0]):
        rotation, opening = rotations[c].copy(), openings[c]
        position = wrist + wrist_offset * rotation[:, 2] if tied else positions[c].copy()
        residuals(points, rotation, position, opening, centres, halves, lever_z, distance, jacobian, True)
        cost = robust_cost(distance)
        damping = 1e-3
        normal, gradient = np.empty((n_parameters, n_parameters)), np.empty(n_parameters)
        for _ in range(iterations):
            _normal_equations(distance, jacobian, normal, gradient)
            for p in range(n_parameters):
                normal[p, p] = normal[p, p] * (1 + damping) + 1e-9 * damping
            step = _solve_positive(normal, -gradient)
            new_rotation = _turned(rotation, step[n_parameters - 4 : n_parameters - 1])
            new_opening = min(max(opening + step[n_parameters - 1], 0.0), travel)
            if tied:
                new_position = wrist + wrist_offset * new_rotation[:, 2]
            else:
                new_position = position + step[:3]
            new = (new_rotation, new_position, new_opening)
            residuals(points, *new, centres, halves, lever_z, new_distance, new_jacobian, True)
            new_cost = robust_cost(new_distance)
            better = new_cost < cost
            if better:
                rotation, position, opening, cost = new_rotation, new_position, new_opening, new_cost
                distance, new_distance = new_distance, distance
                jacobian, new_jacobian = new_jacobian, jacobian
                damping = max(damping / 3, 1e-6)
            else:
                damping *= 10
            if better and np.abs(step[: n_parameters - 1]).max() < 1e-5:
                break
            if damping > 1e4:
                break
        rotations[c], positions[c], openings[c], costs[c] = rotation, position, opening, cost
    return costs


@_jit
def free_space(
    samples, normals, signs, rotations, positions, openings, optical, intrinsics, depth, green, tolerance
) -> np.ndarray:
    """Per candidate pose the fraction (C,) of its camera-facing model surface, inside the image, that the image
    contradicts: the camera sees clearly further there, or a surface at the model's depth that is not green.

    ``samples``, ``normals`` (M, 3) and ``signs`` (M,) the model surface at opening 0 (an opening moves a sample
    ``sign * opening`` along y); ``optical`` (3, 3) the optical frame's axes (columns) in the points' frame;
    ``intrinsics`` ``[fx, fy, cx, cy, near]``; ``depth`` (H, W) m; ``green`` (H, W) bool. A candidate with no
    counted sample gets 1.
    """
    fx, fy, cx, cy, near = intrinsics[0], intrinsics[1], intrinsics[2], intrinsics[3], intrinsics[4]
    height, width = depth.shape
    fractions = np.empty(rotations.shape[0])
    body = np.empty(3)
    point = np.empty(3)
    normal = np.empty(3)
    for c in range(rotations.shape[0]):
        rotation = rotations[c]
        counted = bad = 0
        for m in range(samples.shape[0]):
            body[0], body[1], body[2] = samples[m, 0], samples[m, 1] + openings[c] * signs[m], samples[m, 2]
            facing = 0.0
            for j in range(3):
                point[j] = rotation[j, 0] * body[0] + rotation[j, 1] * body[1] + rotation[j, 2] * body[2]
                point[j] += positions[c, j]
                normal[j] = rotation[j, 0] * normals[m, 0] + rotation[j, 1] * normals[m, 1]
                normal[j] += rotation[j, 2] * normals[m, 2]
                facing += point[j] * normal[j]
            if facing >= 0.0:
                continue
            x = point[0] * optical[0, 0] + point[1] * optical[1, 0] + point[2] * optical[2, 0]
            y = point[0] * optical[0, 1] + point[1] * optical[1, 1] + point[2] * optical[2, 1]
            z = point[0] * optical[0, 2] + point[1] * optical[1, 2] + point[2] * optical[2, 2]
            if z <= near:
                continue
            u, v = int(np.rint(fx * x / z + cx)), int(np.rint(fy * y / z + cy))
            if u < 0 or u >= width or v < 0 or v >= height:
                continue
            counted += 1
            seen = depth[v, u]
            if not np.isfinite(seen):
                seen = np.inf
            if seen > z + tolerance or (abs(seen - z) <= tolerance and not green[v, u]):
                bad += 1
        fractions[c] = bad / counted if counted > 0 else 1.0
    return fractions


@_jit
def fit_round(points: np.ndarray, radius: float, centre: np.ndarray, iterations: int) -> np.ndarray:
    """Gauss-Newton of ``sum (|p - c| - radius)^2`` over ``points`` (N, D) from ``centre`` (D,), in place.

    The normal equations carry a tiny ridge so that degenerate points (all on a line) give a small step instead
    of a singular system.
    """
    n, dims = points.shape
    for _ in range(iterations):
        normal = np.zeros((dims, dims))
        gradient = np.zeros(dims)
        for i in range(n):
            offset = points[i] - centre
            distance = max(np.sqrt(np.sum(offset**2)), 1e-12)
            row = -offset / distance
            residual = distance - radius
            for a in range(dims):
                gradient[a] += row[a] * residual
                for b in range(dims):
                    normal[a, b] += row[a] * row[b]
        for a in range(dims):
            normal[a, a] += 1e-12
        step = -np.linalg.solve(normal, gradient)
        centre += step
        if np.sqrt(np.sum(step**2)) < 1e-6:
            break
    return centre


@_jit
def median(values: np.ndarray) -> float:
    """Median of ``values`` (N >= 1,)."""
    return np.median(values)


@_jit
def median_point(points: np.ndarray) -> np.ndarray:
    """Coordinate-wise median (D,) of ``points`` (N >= 1, D)."""
    median = np.empty(points.shape[1])
    for k in range(points.shape[1]):
        median[k] = np.median(points[:, k])
    return median


def warm_up() -> None:
    """Compile (or load from the cache) every kernel for the argument types the detector passes."""
    fit_round(np.eye(3), 1.0, np.zeros(3), 2)
    median_point(np.eye(3))
    median(np.ones(3))
    centres = np.array([[0.0, 0.0, -0.06], [0.0, 0.01, -0.02], [0.0, -0.01, -0.02]])
    halves = np.array([[0.02, 0.04, 0.015], [0.01, 0.005, 0.03], [0.01, 0.005, 0.03]])
    points = np.random.default_rng(0).normal(0.0, 0.02, (16, 3)) + [0.0, 0.0, 0.5]
    rotations, positions = np.tile(np.eye(3), (2, 1, 1)), np.tile([0.0, 0.0, 0.5], (2, 1))
    openings = np.full(2, 0.01)
    robust_costs(points, rotations, positions, openings, centres, halves)
    for wrist in (np.array([0.0, 0.0, 0.4]), np.full(3, np.nan)):
        refine(points, rotations.copy(), positions.copy(), openings.copy(), centres, halves, 0.04, wrist, 0.09, 2)
    intrinsics = np.array([100.0, 100.0, 8.0, 6.0, 0.1])
    green = np.ones((12, 16), dtype=bool)
    for depth in (np.ones((12, 16), dtype=np.float32), np.ones((12, 16))):
        surface = (points, points, np.zeros(16))
        free_space(*surface, rotations, positions, openings, np.eye(3), intrinsics, depth, green, 0.01)
