"""The gripper model fit (af_perception.gripper) on synthetic surface points of af_sim's gripper geometry."""

import numpy as np

from af_perception.gripper import GripperModel, fit_gripper, surface_samples


def _rotation(rng) -> np.ndarray:
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q = q * np.sign(np.diag(r))
    return q if np.linalg.det(q) > 0 else -q


def _visible_surface(rotation, position, opening, model):
    """Model surface samples facing a camera at the origin, finely spaced (a dense depth image's points)."""
    samples, normals = surface_samples(rotation, position, opening, model, step=0.004)
    return samples[np.einsum("ij,ij->i", samples, normals) < 0]


def test_fit_recovers_the_centre_point_from_the_visible_surface():
    model, rng = GripperModel(), np.random.default_rng(4)
    hits = 0
    for _ in range(12):
        rotation, position = _rotation(rng), np.array([0.0, 0.0, 0.9]) + rng.normal(scale=0.05, size=3)
        opening = rng.uniform(0.0, model.travel)
        fit = fit_gripper(_visible_surface(rotation, position, opening, model), model)
        assert fit.status in ("model", "poor_fit")
        hits += np.linalg.norm(fit.position - position) < 0.01
    # Without the image's free space some views stay ambiguous (a face seen edge-on); most are recovered.
    assert hits >= 9, hits


def test_too_few_points_is_flagged_not_faked():
    fit = fit_gripper(np.zeros((5, 3)) + [0.0, 0.0, 1.0])
    assert fit.status == "too_few_points" and not np.isfinite(fit.position).any()


def test_an_object_near_the_fingertips_decides_the_approach_direction():
    model, rng = GripperModel(), np.random.default_rng(4)
    recovered = {"with": 0, "without": 0}
    for _ in range(12):
        rotation, position = _rotation(rng), np.array([0.0, 0.0, 0.9]) + rng.normal(scale=0.05, size=3)
        points = _visible_surface(rotation, position, model.travel / 2, model)
        toward = position + 0.04 * rotation[:, 2]  # an object just beyond the fingertips
        fit = fit_gripper(points, model, toward=toward)
        assert fit.rotation[:, 2] @ (toward - fit.position) > 0, "the fingertips must face the object"
        recovered["with"] += np.linalg.norm(fit.position - position) < 0.01
        recovered["without"] += np.linalg.norm(fit_gripper(points, model).position - position) < 0.01
    assert recovered["with"] >= recovered["without"], recovered
    # Far from the hand the object says nothing about it: the prior is not applied.
    far = position + 0.5 * rotation[:, 2]
    assert np.allclose(fit_gripper(points, model, toward=far).position, fit_gripper(points, model).position)
