"""The gripper model fit (af_perception.gripper) on synthetic surface points of af_sim's gripper geometry."""

import numpy as np

from af_perception import gripper
from af_perception.gripper import GripperModel, find_wrist, fit_gripper, posed_surface


def _rotation(rng) -> np.ndarray:
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q = q * np.sign(np.diag(r))
    return q if np.linalg.det(q) > 0 else -q


def _visible_surface(rotation, position, opening, model):
    """Model surface samples facing a camera at the origin, finely spaced (a dense depth image's points)."""
    samples, normals = (a[0] for a in posed_surface(rotation[None], position[None], [opening], model, step=0.004))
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


def _sphere_cap(centre, radius, rng, count=80):
    """Points on the half of a sphere that faces a camera at the origin."""
    directions = rng.normal(size=(count * 3, 3))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    points = centre + radius * directions
    return points[np.einsum("ij,ij->i", directions, points) < 0][:count]


def test_wrist_sphere_is_found_among_stray_dark_points():
    model, rng = GripperModel(), np.random.default_rng(7)
    wrist = np.array([0.05, -0.02, 0.6])
    green = wrist + np.array([0.0, 0.0, 0.06]) + rng.normal(scale=0.01, size=(40, 3))
    dark = np.vstack([_sphere_cap(wrist, model.wrist_radius, rng), rng.uniform(-0.5, 0.5, size=(30, 3)) + [0, 0, 1]])
    found = find_wrist(dark, green, model)
    assert found is not None and np.linalg.norm(found - wrist) < 0.002
    # A flat dark patch is no wrist, and a wrist far from the green points belongs to something else.
    patch = np.column_stack([rng.uniform(-0.03, 0.03, (60, 2)), np.zeros(60)]) + wrist
    assert find_wrist(patch, green, model) is None
    assert find_wrist(_sphere_cap(wrist + [0.3, 0, 0], model.wrist_radius, rng), green, model) is None


def _behind_forearm(points, wrist, backwards, radius=0.034, length=0.3):
    """``points`` not hidden from a camera at the origin by a forearm: a cylinder from ``wrist`` along ``backwards``."""
    along_ray = np.linspace(0.0, 0.97, 60)[None, :, None] * points[:, None, :]  # (N, 60, 3) towards each point
    offset = along_ray - wrist
    axial = offset @ backwards
    radial = np.linalg.norm(offset - axial[..., None] * backwards, axis=2)
    hidden = ((axial > 0) & (axial < length) & (radial < radius)).any(axis=1)
    return points[~hidden]


def test_the_wrist_places_a_gripper_seen_from_behind():
    # Fingertips pointing away from the camera, the forearm hiding the middle of the hand: what is left is the
    # palm's ends and the fingers' outer sides. The hand turns about the wrist, 9 cm behind the centre point.
    model, rng = GripperModel(), np.random.default_rng(11)
    recovered = 0
    for _ in range(12):
        rotation = _rotation(rng)
        if rotation[:, 2] @ [0.0, 0.0, 1.0] < 0:
            rotation = rotation @ np.diag([1.0, -1.0, -1.0])  # approach along +z, away from the camera
        position = np.array([0.0, 0.0, 0.7]) + rng.normal(scale=0.05, size=3)
        wrist = position - model.wrist_offset * rotation[:, 2]
        points = _behind_forearm(_visible_surface(rotation, position, model.travel / 3, model), wrist, -rotation[:, 2])
        assert len(points) >= 20
        fit = fit_gripper(points, model, wrist=wrist)
        assert fit.wrist and fit.status == "model"
        recovered += np.linalg.norm(fit.position - position) < 0.01
    assert recovered == 12, recovered


def _pivot(fit, model) -> np.ndarray:
    """The point the fitted hand turns about: ``wrist_offset`` behind the centre point along the approach."""
    return fit.position - model.wrist_offset * fit.rotation[:, 2]


def test_a_wrist_a_few_millimetres_off_does_not_move_the_hand():
    # The wrist sphere is fitted to its visible side only; the hand must not inherit its error.
    model, rng = GripperModel(), np.random.default_rng(5)
    errors = []
    for _ in range(8):
        rotation, position = _rotation(rng), np.array([0.0, 0.0, 0.8]) + rng.normal(scale=0.05, size=3)
        miss = np.cross(rotation[:, 2], rng.normal(size=3))
        wrist = position - model.wrist_offset * rotation[:, 2] + 0.005 * miss / np.linalg.norm(miss)
        fit = fit_gripper(_visible_surface(rotation, position, 0.0, model), model, wrist=wrist)
        assert fit.status == "model"
        errors.append(np.linalg.norm(fit.position - position))
    # Turning about the given wrist puts the centre point about 5 mm off; released, the surface places it.
    assert np.median(errors) < 0.001 and max(errors) < 0.003, np.round(np.array(errors) * 1000, 2)


def test_the_wrist_seen_bounds_how_far_the_released_pivot_moves(monkeypatch):
    model, rng = GripperModel(), np.random.default_rng(6)
    rotation, position = _rotation(rng), np.array([0.0, 0.0, 0.8])
    miss = np.cross(rotation[:, 2], [1.0, 0.0, 0.0])
    wrist = position - model.wrist_offset * rotation[:, 2] + 0.03 * miss / np.linalg.norm(miss)
    points = _visible_surface(rotation, position, 0.0, model)
    slack = gripper.WRIST_SLACK
    fit = fit_gripper(points, model, wrist=wrist)
    assert np.linalg.norm(_pivot(fit, model) - wrist) <= slack
    # Without the bound the surface would pull the pivot 3 cm from the wrist the image showed.
    monkeypatch.setattr(gripper, "WRIST_SLACK", 1.0)
    unbounded = fit_gripper(points, model, wrist=wrist)
    assert np.linalg.norm(_pivot(unbounded, model) - wrist) > 2 * slack
