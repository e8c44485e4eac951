"""The depth sensor profiles: Kinect axial noise against Khoshelham and Elberink's formula, reproducible draws,
holes at discontinuities and in the projector's shadow, the range limits; ``ideal`` leaves the depth alone."""

import numpy as np
import pytest

from af_perception.camera import kinect
from af_perception.sensor import KinectProfile, measure, sensor_rng

PROFILE = KinectProfile()


def _plane(camera, depth: float) -> np.ndarray:
    """A wall facing the camera, tilted so that its depth runs +-5 mm across the image (no discontinuity)."""
    ramp = np.linspace(-0.005, 0.005, camera.width, dtype=np.float32)
    return np.broadcast_to(depth + ramp, (camera.height, camera.width)).copy()


def test_axial_sigma_is_the_papers_formula():
    # sigma_Z = (m / (f b)) Z^2 sigma_d with m = 1/8, f = 580 px, b = 7.5 cm, sigma_d = 0.5: 1.437e-3 Z^2.
    assert PROFILE.axial_sigma(1.0) == pytest.approx(0.125 / (580 * 0.075) * 0.5)
    assert PROFILE.axial_sigma(0.7) == pytest.approx(0.704e-3, rel=1e-3)
    assert PROFILE.axial_sigma(1.2) == pytest.approx(2.069e-3, rel=1e-3)


@pytest.mark.parametrize("depth", [0.7, 1.2])
def test_kinect_noise_has_the_formulas_standard_deviation(depth):
    camera = kinect(2)
    exact = _plane(camera, depth)
    measured = measure(exact, camera, "kinect", sensor_rng(0, 1, 2, 30))
    error = (measured - exact)[np.isfinite(measured)]
    assert error.size > 0.99 * exact.size  # a wall: no edges, no shadow
    assert abs(error.mean()) < 0.1 * PROFILE.axial_sigma(depth)
    assert error.std() == pytest.approx(PROFILE.axial_sigma(depth), rel=0.10)
    # Quantised: depths come from whole eighths of a pixel of disparity.
    steps = 580 * 0.075 / measured[np.isfinite(measured)] / (1 / 8)
    assert np.allclose(steps, np.rint(steps), atol=1e-3)


def test_same_seed_same_noise_and_other_ticks_or_cameras_differ():
    camera = kinect(4)
    exact = _plane(camera, 0.9)
    first = measure(exact, camera, "kinect", sensor_rng(7, 3, 11, -90))
    again = measure(exact, camera, "kinect", sensor_rng(7, 3, 11, -90))
    assert np.array_equal(first, again, equal_nan=True)
    for other in (sensor_rng(7, 3, 12, -90), sensor_rng(7, 3, 11, 90), sensor_rng(8, 3, 11, -90)):
        assert not np.array_equal(first, measure(exact, camera, "kinect", other), equal_nan=True)
    assert measure(exact, camera, "ideal", sensor_rng(7, 3, 11, -90)) is exact


def test_holes_at_discontinuities_and_in_the_projectors_shadow():
    # A box 0.8 m away in front of a wall at 1.5 m, columns 60-99 of 160.
    camera = kinect(4)
    exact = np.full((camera.height, camera.width), 1.5, np.float32)
    exact[40:80, 60:100] = 0.8
    measured = measure(exact, camera, "kinect", sensor_rng(0, 0, 0, 0))
    holes = np.isnan(measured)
    # The projector, 7.5 cm to the camera's right, lights the wall left of the box only beyond its shadow, which
    # is fx b (1/0.8 - 1/1.5) = 4.3 pixels wide here.
    width = camera.fx * PROFILE.baseline * (1 / 0.8 - 1 / 1.5)
    assert holes[45:75, 60 - int(width) : 59].all()
    assert not holes[45:75, 50:54].any() and not holes[45:75, 103:110].any()
    # The right edge (no shadow there) loses pixels within 2 native pixels (half a pixel here) of the jump only.
    assert 0.2 < holes[45:75, 99:101].mean() < 0.8
    assert not holes[45:75, 65:95].any() and not holes[:30].any()


def test_range_limits_follow_rep_118():
    camera = kinect(8)
    exact = np.full((camera.height, camera.width), 0.4, np.float32)
    exact[:, 40:] = np.inf  # nothing hit
    exact[:20, 40:] = 6.0  # beyond 5 m
    measured = measure(exact, camera, "kinect", sensor_rng(0, 0, 0, 0))
    assert np.isfinite(measured[:, 5:35]).all()  # no near limit by default: the actor sees its hand from 0.39 m
    assert np.isposinf(measured[:18, 42:]).all() and np.isposinf(measured[22:, 42:]).all()
    # The Kinect v1's own near limit, where asked for (outside the edge band, which is NaN).
    near = measure(exact, camera, "kinect", sensor_rng(0, 0, 0, 0), KinectProfile(min_range=0.5))
    assert np.isneginf(near[25:, 5:35]).all()


def test_unknown_sensor_is_named():
    camera = kinect(8)
    with pytest.raises(ValueError, match="sensor must be one of kinect, ideal, got 'kinnect'"):
        measure(np.ones((camera.height, camera.width), np.float32), camera, "kinnect", sensor_rng(0, 0, 0, 0))
