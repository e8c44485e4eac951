"""The thesis's own detector (its chapter IV and section 6.2.3): the ``thesis`` perception mode.

Per colour: the image and the point cloud down-sampled to an eighth of the Kinect's 640 x 480
(:data:`THESIS_DOWNSAMPLE`, taking every ``step``-th pixel of whatever image arrives), ``cv2.inRange`` on the
HSV bands, ``cv2.findContours`` and ``cv2.moments`` per blob, and per blob the closest visible point of its
point cloud to the camera. The target is the largest blob (its ``m00``) with a valid depth: one position per
colour, as the thesis's pipeline reported. Nothing else: no erosion, no depth gate, no shape priors, no hand
model, no object memory, nothing from the simulator.

Unseen (no blob of the colour, or no valid depth in any blob): the thesis "accepted [it] as at the origin
(0, 0, 0)" and fed it on like a position. So does this: :data:`PLACEHOLDER` in the output frame, status
``"placeholder"``, ``visible`` true (the next stages use it, as the thesis's network did), ``points`` 0.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from af_perception.camera import KINECT_WIDTH, CameraModel
from af_perception.detection import Detection
from af_perception.detector import DetectorSettings, HsvBand, Target, check_images, hsv_mask
from af_perception.geometry import Pose

THESIS_DOWNSAMPLE = 8
"""The thesis down-sampled image and point cloud by 8: 80 x 60 of the Kinect's 640 x 480."""
PLACEHOLDER = np.zeros(3)
"""Where an unseen target is placed: the output frame's origin (thesis section 6.2.3)."""
PLACEHOLDER_STATUS = "placeholder"


@dataclass(frozen=True)
class Blob:
    """One connected colour region of the down-sampled image: its ``pixels`` (``m00``), ``centroid`` (u, v) in
    the down-sampled image, and ``closest`` (3,), its point nearest the camera in the output frame (NaN when
    none of its pixels has a valid depth)."""

    pixels: int
    centroid: tuple[float, float]
    closest: np.ndarray


def thesis_step(camera: CameraModel) -> int:
    """Pixels of ``camera``'s image per down-sampled pixel: its width over the Kinect's 640 / 8 (at least 1)."""
    return max(1, round(camera.width * THESIS_DOWNSAMPLE / KINECT_WIDTH))


def subsample(camera: CameraModel, step: int) -> CameraModel:
    """The intrinsics of every ``step``-th pixel (rows and columns from 0) of ``camera``'s image."""
    return CameraModel(
        width=-(-camera.width // step),
        height=-(-camera.height // step),
        fx=camera.fx / step,
        fy=camera.fy / step,
        cx=camera.cx / step,
        cy=camera.cy / step,
        near=camera.near,
        far=camera.far,
    )


def find_blobs(
    hsv: np.ndarray,
    depth: np.ndarray,
    camera: CameraModel,
    camera_pose: Pose,
    bands: tuple[HsvBand, ...],
    min_blob_pixels: int,
) -> list[Blob]:
    """The blobs of ``bands`` in ``hsv`` (H, W, 3) uint8 with ``depth`` (H, W) m (already down-sampled, as
    ``camera``), largest first; ``camera_pose``: the optical frame in the output frame."""
    mask = hsv_mask(hsv, bands)
    contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    rotation, origin = np.asarray(camera_pose.rotation), np.asarray(camera_pose.position)
    blobs = []
    for contour in contours:
        region = np.zeros_like(mask)
        cv2.drawContours(region, [contour], -1, 255, thickness=cv2.FILLED)
        region &= mask  # holes of the contour are not the colour
        moments = cv2.moments(region, binaryImage=True)
        if moments["m00"] < max(min_blob_pixels, 1):
            continue
        rows, cols = np.nonzero(region)
        z = depth[rows, cols]
        valid = np.isfinite(z) & (z >= camera.near) & (z <= camera.far)
        closest = np.full(3, np.nan)
        if valid.any():
            points = camera.back_project(cols[valid], rows[valid], z[valid])
            closest = rotation @ points[np.argmin(np.linalg.norm(points, axis=1))] + origin
        centroid = (moments["m10"] / moments["m00"], moments["m01"] / moments["m00"])
        blobs.append(Blob(int(round(moments["m00"])), centroid, closest))
    return sorted(blobs, key=lambda b: -b.pixels)


def detect_thesis(
    rgb: np.ndarray,
    depth: np.ndarray,
    camera: CameraModel,
    camera_pose: Pose,
    targets: tuple[Target, ...],
    settings: DetectorSettings | None = None,
) -> dict[str, Detection]:
    """Every target of ``targets`` (their names and HSV bands; priors and hand models are not used) in ``rgb``
    (H, W, 3) uint8 and ``depth`` (H, W) float m of ``camera``, positions in the frame in which ``camera_pose``
    is the optical frame's pose. Raises ``ValueError`` naming the problem when the images do not match."""
    settings = settings or DetectorSettings()
    check_images(rgb, depth, camera)
    step = thesis_step(camera)
    small = subsample(camera, step)
    hsv = cv2.cvtColor(np.ascontiguousarray(rgb[::step, ::step]), cv2.COLOR_RGB2HSV)
    depth = depth[::step, ::step]
    found = {}
    for target in targets:
        blobs = find_blobs(hsv, depth, small, camera_pose, target.bands, settings.min_blob_pixels)
        pixels = sum(b.pixels for b in blobs)
        seen = [b for b in blobs if np.isfinite(b.closest).all()]
        if seen:
            found[target.name] = Detection(True, seen[0].closest, pixels, 1, seen[0].centroid)
        else:
            centroid = blobs[0].centroid if blobs else (math.nan, math.nan)
            found[target.name] = Detection(True, PLACEHOLDER.copy(), pixels, 0, centroid, PLACEHOLDER_STATUS)
    return found
