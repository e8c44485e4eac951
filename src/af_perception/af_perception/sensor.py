"""Depth sensor profiles: what a Kinect-like structured-light camera measures of the rendered (exact) depth.

``ideal`` returns the rendered depth unchanged. ``kinect`` models the Kinect v1 after Khoshelham and Elberink
(2012), "Accuracy and resolution of Kinect depth data for indoor mapping applications", Sensors 12(2):
1437-1454. Depth comes from the disparity d = f b / Z between the infrared projector and camera (baseline
b = 7.5 cm, focal length f = 580 px), stored in steps of 1/8 px (m = 1/8), and the random error of the depth
grows with its square (their equation 9):

    sigma_Z = (m / (f b)) Z^2 sigma_d,   sigma_d = 0.5 (normalised disparity units, i.e. 1/16 px)

which is 1.44e-3 Z^2: 0.70 mm at 0.7 m, 2.1 mm at 1.2 m, 3.6 cm at 5 m. Their sigma_d is a measured
disparity error, quantisation included, so the Gaussian part added here is the rest,
sqrt(sigma_d^2 - step^2 / 12), and rounding to the 1/8 px step brings the total back to the formula (tested).
Depth ends at 5 m, the far end of their measurements. The real sensor's near limit (0.5 m) is not imposed by
default: the actor's head camera sees its own hand from 0.39 m, and with it the actor would never see its hand.

Beyond the paper: lateral noise, the depth of each pixel taken from a neighbour offset by a Gaussian of
0.8 native pixels (Nguyen, Izadi and Lovell 2012, "Modeling Kinect sensor noise for improved 3D reconstruction
and tracking", 3DIMPVT: sigma_L about 0.8 px for surfaces facing the camera); no return within 2 native pixels
of a depth discontinuity (the stereo matching window straddles two surfaces there); and no return in the
projector's shadow: surface the camera sees but the projector, 7.5 cm to the camera's right (+x of the optical
frame), does not light.

Invalid pixels follow REP 118: NaN (no measurement), -inf (nearer than the range), +inf (further, or nothing).
Every draw comes from a generator seeded per camera and tick (:func:`sensor_rng`), so runs repeat exactly.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from af_perception.camera import KINECT_WIDTH, CameraModel
from af_perception.names import DEFAULT_SENSOR as DEFAULT_SENSOR  # the sensors' names, from their home
from af_perception.names import SENSORS


@dataclass(frozen=True)
class KinectProfile:
    """The Kinect v1's figures (Khoshelham and Elberink 2012; lateral noise: Nguyen et al. 2012)."""

    baseline: float = 0.075
    """m, infrared projector to infrared camera."""
    focal_px: float = 580.0
    """Native (640 px wide) focal length of the disparity computation, px."""
    disparity_step: float = 1 / 8
    """px: the disparity is stored in eighths of a pixel (m = 1/8)."""
    disparity_sigma: float = 0.5
    """Random disparity error, in disparity steps (their sigma_d = 0.5: 1/16 px), quantisation included."""
    lateral_sigma_px: float = 0.8
    """Native pixels."""
    edge_px: float = 2.0
    """Native pixels on each side of a depth discontinuity without a return."""
    edge_jump: float = 0.04
    """A discontinuity: neighbouring depths differing by more than this fraction of the nearer one."""
    min_range: float = 0.0
    """m: nearer returns -inf. The Kinect v1's 0.5 m would blind the actor's head camera to its own hand."""
    max_range: float = 5.0

    def axial_sigma(self, depth: np.ndarray | float) -> np.ndarray | float:
        """sigma_Z = (m / (f b)) Z^2 sigma_d (m) at ``depth`` (m): Khoshelham and Elberink's equation 9."""
        return self.disparity_step / (self.focal_px * self.baseline) * np.square(depth) * self.disparity_sigma


def sensor_rng(seed: int, trial: int, tick: int, viewpoint_deg: int) -> np.random.Generator:
    """The generator of one camera's frame: one stream per (seed, trial, tick, viewpoint), reproducible."""
    return np.random.default_rng(np.random.SeedSequence([int(seed), int(trial), int(tick), int(viewpoint_deg) % 360]))


def check_sensor(name: str) -> str:
    """``name`` if it is one of :data:`SENSORS`; ``ValueError`` naming it and the choices otherwise."""
    if name not in SENSORS:
        raise ValueError(f"sensor must be one of {', '.join(SENSORS)}, got {name!r}")
    return name


def measure(
    depth: np.ndarray,
    camera: CameraModel,
    sensor: str,
    rng: np.random.Generator,
    profile: KinectProfile | None = None,
) -> np.ndarray:
    """The depth image (H, W) float32 (m) the ``sensor`` reports of the exact rendered ``depth`` (H, W) (m,
    +inf where nothing was hit), seen through ``camera``; draws from ``rng``."""
    check_sensor(sensor)
    if sensor == "ideal":
        return depth
    profile = profile or KinectProfile()
    # Native pixels per image pixel: the sensor works at 640 px; the image may be down-sampled.
    scale = KINECT_WIDTH / camera.width
    exact = _lateral(np.asarray(depth, dtype=np.float64), profile.lateral_sigma_px / scale, rng)
    invalid = _near_edges(exact, profile, scale, rng) | _shadowed(exact, camera, profile)
    measured = _axial(exact, profile, rng)
    measured[invalid & np.isfinite(exact)] = np.nan
    with np.errstate(invalid="ignore"):
        measured[measured < profile.min_range] = -np.inf
        measured[measured > profile.max_range] = np.inf
    return measured.astype(np.float32)


def _lateral(depth: np.ndarray, sigma_px: float, rng: np.random.Generator) -> np.ndarray:
    """Each pixel's depth from the pixel at a Gaussian offset of ``sigma_px`` image pixels (rounded)."""
    rows, cols = depth.shape
    dv, du = np.rint(rng.standard_normal((2, rows, cols), dtype=np.float32) * np.float32(sigma_px)).astype(np.intp)
    # At the default resolution about 2 % of the pixels move: index only those.
    moved = (dv != 0) | (du != 0)
    v, u = np.nonzero(moved)
    out = depth.copy()
    out[v, u] = depth[np.clip(v + dv[moved], 0, rows - 1), np.clip(u + du[moved], 0, cols - 1)]
    return out


def _axial(depth: np.ndarray, profile: KinectProfile, rng: np.random.Generator) -> np.ndarray:
    """Gaussian disparity error, then the 1/8 px step (both in native pixels), back to depth."""
    fb = profile.focal_px * profile.baseline
    total = profile.disparity_sigma * profile.disparity_step
    gaussian = math.sqrt(total**2 - profile.disparity_step**2 / 12)
    with np.errstate(divide="ignore"):
        disparity = fb / depth + gaussian * rng.standard_normal(depth.shape, dtype=np.float32)
        steps = np.rint(disparity / profile.disparity_step) * profile.disparity_step
        # A disparity of zero steps is "too far" (+inf), as is nothing hit.
        return np.where(np.isfinite(depth) & (steps > 0), fb / np.maximum(steps, 1e-12), np.inf)


def _near_edges(depth: np.ndarray, profile: KinectProfile, scale: float, rng: np.random.Generator) -> np.ndarray:
    """(H, W) bool: pixels within ``edge_px`` native pixels of a depth discontinuity.

    A pixel next to a jump (either side) lies a uniform 0..``scale`` native pixels from it; ``m`` pixels further
    on, ``m`` times ``scale`` more.
    """
    with np.errstate(invalid="ignore"):
        jump_u = np.abs(np.diff(depth, axis=1)) > profile.edge_jump * np.minimum(depth[:, 1:], depth[:, :-1])
        jump_v = np.abs(np.diff(depth, axis=0)) > profile.edge_jump * np.minimum(depth[1:], depth[:-1])
    edge = np.zeros(depth.shape, bool)
    edge[:, 1:] |= jump_u
    edge[:, :-1] |= jump_u
    edge[1:] |= jump_v
    edge[:-1] |= jump_v
    if not edge.any():
        return edge
    steps = cv2.distanceTransform((~edge).astype(np.uint8), cv2.DIST_L1, 3)
    return (steps + rng.uniform(0.0, 1.0, depth.shape)) * scale < profile.edge_px


def _shadowed(depth: np.ndarray, camera: CameraModel, profile: KinectProfile) -> np.ndarray:
    """(H, W) bool: pixels the projector (``baseline`` along the optical +x) does not light.

    A point at column u and depth Z is on the projector's column u - fx b / Z of the same row (rectified
    geometry). Seen from the projector, a surface hides whatever lies to its left in the image whose projector
    column it covers: scanning each row from the right, a pixel whose projector column is not left of every
    column met so far is in a shadow.
    """
    with np.errstate(divide="ignore"):
        column = np.arange(camera.width)[None, :] - camera.fx * profile.baseline / depth
    column = np.where(np.isfinite(depth), column, np.inf)  # no surface: casts no shadow
    right_min = np.minimum.accumulate(column[:, ::-1], axis=1)[:, ::-1]
    beyond = np.full_like(column, np.inf)
    beyond[:, :-1] = right_min[:, 1:]
    return column >= beyond
