"""The detector's compiled kernels against plain numpy: distances and Jacobians, the round fits, the free-space
check and the medians (af_perception.kernels)."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from af_perception import kernels
from af_perception.gripper import GripperModel, model_surface, posed_surface

MODEL = GripperModel()
CENTRES, HALVES = MODEL.boxes(0.0)


def _pose(seed: int) -> tuple[np.ndarray, np.ndarray, float]:
    rng = np.random.default_rng(seed)
    return Rotation.random(random_state=seed).as_matrix(), rng.normal(0.0, 0.05, 3) + [0, 0, 0.6], 0.01


def _distances(points, rotation, position, opening, lever_z=0.0, parameters=7):
    distance = np.empty(len(points))
    jacobian = np.empty((len(points), parameters))
    kernels.residuals(points, rotation, position, opening, CENTRES, HALVES, lever_z, distance, jacobian, True)
    return distance, jacobian


def _box_distance(points, rotation, position, opening):
    """Signed distance to the union of the three boxes, numpy, from the model's own box description."""
    centres, halves = MODEL.boxes(opening)
    body = (points - position) @ rotation
    per_box = []
    for centre, half in zip(centres, halves, strict=True):
        excess = np.abs(body - centre) - half
        per_box.append(np.linalg.norm(np.maximum(excess, 0.0), axis=1) + np.minimum(excess.max(axis=1), 0.0))
    return np.min(per_box, axis=0)


@pytest.mark.parametrize("seed", range(4))
def test_distances_are_the_signed_distance_to_the_boxes(seed):
    rotation, position, opening = _pose(seed)
    points = position + np.random.default_rng(seed).normal(0.0, 0.04, (200, 3))
    distance, _ = _distances(points, rotation, position, opening)
    np.testing.assert_allclose(distance, _box_distance(points, rotation, position, opening), atol=1e-12)


@pytest.mark.parametrize("tied", [False, True])
def test_jacobian_matches_finite_differences(tied):
    rotation, position, opening = _pose(7)
    surface = posed_surface(rotation[None], position[None], np.array([opening]), MODEL, step=0.004)[0][0]
    points = surface + np.random.default_rng(1).normal(0.0, 0.004, surface.shape)
    lever = MODEL.wrist_offset if tied else 0.0
    parameters = 4 if tied else 7
    _, jacobian = _distances(points, rotation, position, opening, lever, parameters)
    wrist = position - lever * rotation[:, 2]
    h = 1e-6

    def moved(step):
        if tied:
            turned = rotation @ Rotation.from_rotvec(step[:3]).as_matrix()
            return turned, wrist + lever * turned[:, 2], opening + step[3]
        turned = rotation @ Rotation.from_rotvec(step[3:6]).as_matrix()
        return turned, position + step[:3], opening + step[6]

    numeric = np.empty_like(jacobian)
    for p in range(parameters):
        step = np.zeros(parameters)
        step[p] = h
        numeric[:, p] = (_box_distance(points, *moved(step)) - _box_distance(points, *moved(-step))) / (2 * h)
    # Points within h of a box edge or of the boundary between two boxes have a kink there: compare the rest.
    smooth = np.all(np.abs(numeric - jacobian) < 1e-3, axis=1)
    assert smooth.mean() > 0.9
    np.testing.assert_allclose(jacobian[smooth], numeric[smooth], atol=1e-5)


def test_refine_recovers_a_perturbed_pose_from_its_surface():
    rotation, position, opening = _pose(3)
    surface = posed_surface(rotation[None], position[None], np.array([opening]), MODEL, step=0.006)[0][0]
    start = rotation @ Rotation.from_rotvec([0.15, -0.1, 0.1]).as_matrix()
    rotations, positions = start[None].copy(), (position + [0.01, -0.008, 0.005])[None].copy()
    openings = np.array([0.02])
    costs = kernels.refine(
        surface, rotations, positions, openings, CENTRES, HALVES, MODEL.travel, np.full(3, np.nan), 0.0, 30
    )
    assert np.linalg.norm(positions[0] - position) < 1e-3
    assert abs(openings[0] - opening) < 1e-3
    assert costs[0] < 1e-7


def test_round_fit_finds_a_sphere_from_a_noisy_cap_and_a_circle_from_an_arc():
    rng = np.random.default_rng(0)
    centre, radius = np.array([0.1, -0.2, 0.8]), 0.03
    directions = rng.normal(size=(80, 3))
    directions[:, 2] = -np.abs(directions[:, 2])  # the half facing the camera at the origin
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    cap = centre + radius * directions + rng.normal(0.0, 0.0005, (80, 3))
    found = kernels.fit_round(cap, radius, centre + [0.01, 0.01, -0.02], 20)
    assert np.linalg.norm(found - centre) < 0.002
    angles = rng.uniform(0.0, np.pi, 40)
    arc = np.column_stack([np.cos(angles), np.sin(angles)]) * radius + [0.3, 0.4]
    assert np.linalg.norm(kernels.fit_round(arc, radius, np.array([0.31, 0.38]), 20) - [0.3, 0.4]) < 1e-6


def test_medians_are_numpys():
    points = np.random.default_rng(2).normal(size=(31, 3))
    np.testing.assert_array_equal(kernels.median_point(points), np.median(points, axis=0))
    assert kernels.median(points[:30, 0]) == np.median(points[:30, 0])


INTRINSICS = np.array([60.0, 60.0, 40.0, 30.0, 0.1])  # fx, fy, cx, cy, near of an 80 x 60 image


def _free_space(position, depth, green):
    samples, normals, signs = model_surface(MODEL)
    rotations, openings = np.eye(3)[None].copy(), np.array([0.01])
    return kernels.free_space(
        samples, normals, signs, rotations, np.array([position], dtype=float), openings, np.eye(3), INTRINSICS,
        depth, green, 0.012,
    )[0]  # fmt: skip


def _model_depth(position):
    """Depth image (60, 80) of the model's camera-facing surface samples at ``position`` (nearest per pixel)."""
    samples, normals = posed_surface(np.eye(3)[None], np.array([position]), np.array([0.01]), MODEL, step=0.002)
    samples, normals = samples[0], normals[0]
    facing = samples[np.einsum("mi,mi->m", samples, normals) < 0]
    u = np.rint(INTRINSICS[0] * facing[:, 0] / facing[:, 2] + INTRINSICS[2]).astype(int)
    v = np.rint(INTRINSICS[1] * facing[:, 1] / facing[:, 2] + INTRINSICS[3]).astype(int)
    depth = np.full((60, 80), np.inf, dtype=np.float32)
    np.minimum.at(depth, (v, u), facing[:, 2].astype(np.float32))
    return depth


def test_free_space_counts_model_surface_the_image_contradicts():
    wall, everywhere, nowhere = np.ones((60, 80), np.float32), np.ones((60, 80), bool), np.zeros((60, 80), bool)
    assert _free_space([0.0, 0.0, 0.5], wall, everywhere) == 1.0  # the camera sees past where the model would be
    assert _free_space([0.0, 0.0, 1.5], wall, nowhere) == 0.0  # hidden behind a nearer surface: not counted against
    assert _free_space([5.0, 0.0, 0.5], wall, everywhere) == 1.0  # out of the image: nothing counted
    own = _model_depth([0.0, 0.0, 0.5])
    assert _free_space([0.0, 0.0, 0.5], own, everywhere) < 0.05  # the image the model itself makes, green
    # The same surface in another colour: every sample in view is wrong (the rest hide behind nearer faces).
    assert _free_space([0.0, 0.0, 0.5], own, nowhere) > 0.5
    assert _free_space([0.03, 0.0, 0.5], own, everywhere) > 0.3  # moved 3 cm: part of it over empty space
