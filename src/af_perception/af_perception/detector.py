"""Colour-blob detection of the red object and the green gripper in an RGB-D image, with 3D positions in the EF.

Per target: HSV thresholds (``cv2.inRange``; red needs two hue bands, OpenCV hue runs 0..180 and red wraps
around 0), connected blobs (``cv2.findContours``; specks below ``min_blob_pixels`` are dropped), the pixel
centroid (``cv2.moments``), the mask eroded by one pixel so that mixed pixels at the silhouette (foreground
colour, background depth) are not used, back-projection of the remaining pixels with valid depth, a depth
gate around their median (rejects stray background depth), then the centre estimate of :mod:`af_perception.shapes`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import cv2
import numpy as np

from af_perception import kernels
from af_perception.camera import CameraModel
from af_perception.detection import Detection
from af_perception.geometry import Pose
from af_perception.gripper import FreeSpace, GripperModel, find_wrist, fit_gripper
from af_perception.names import GREEN_BANDS as GREEN_BANDS  # the detector's colours, from their home
from af_perception.names import MIN_BLOB_PIXELS, HsvBand
from af_perception.names import RED_BANDS as RED_BANDS
from af_perception.names import WRIST_BANDS as WRIST_BANDS
from af_perception.shapes import ShapePrior, centre_estimate

HAND_REACH = 0.5
"""A gripper further than this (m) from the object is not the acting one: every action starts within 45 cm."""
DEPTH_GATE = 0.15
"""Blob points further than this (m) from the blob's median depth are background seen through or beside it."""
_ERODE_KERNEL = np.ones((3, 3), np.uint8)


@dataclass(frozen=True)
class Target:
    """One thing to find: its name, HSV bands and shape prior."""

    name: str
    bands: tuple[HsvBand, ...]
    prior: ShapePrior = field(default_factory=ShapePrior)
    gripper: GripperModel | None = None
    """Set: the target is the gripper, its position the model fit's centre point (:mod:`af_perception.gripper`)."""
    wrist_bands: tuple[HsvBand, ...] = ()
    """With ``gripper``: the wrist's colour; its sphere fixes the point the hand turns about (empty: not used)."""


@dataclass(frozen=True)
class DetectorSettings:
    min_blob_pixels: int = MIN_BLOB_PIXELS
    """Connected colour regions smaller than this are noise."""
    min_points: int = 3
    """Fewer back-projected points than this and the target counts as not visible."""


class ObjectMemory:
    """Where the object was last seen, for up to ``max_age_s`` seconds.

    The acting gripper is told from the idle one by its nearness to the object. In bring-to-mouth the hand
    carries the object out of some observers' view, who then see only the idle hand: the object's last seen
    position still tells that this gripper is not the acting one (:data:`HAND_REACH`).
    """

    def __init__(self, max_age_s: float = 2.0) -> None:
        self.max_age_s = max_age_s
        self.forget()

    def forget(self) -> None:
        self._position: np.ndarray | None = None
        self._seen_s = -math.inf

    def recall(self, now_s: float) -> np.ndarray | None:
        """The last seen position (3,), or None when there is none from the last ``max_age_s`` seconds."""
        return self._position if 0.0 <= now_s - self._seen_s <= self.max_age_s else None

    def update(self, now_s: float, detection: Detection) -> None:
        if detection.visible:
            self._position, self._seen_s = detection.position, now_s


def hsv_mask(hsv: np.ndarray, bands: tuple[HsvBand, ...]) -> np.ndarray:
    """uint8 mask (H, W) of the pixels of ``hsv`` (H, W, 3) inside any of ``bands``."""
    mask = cv2.inRange(hsv, np.array(bands[0][0], np.uint8), np.array(bands[0][1], np.uint8))
    for low, high in bands[1:]:
        mask |= cv2.inRange(hsv, np.array(low, np.uint8), np.array(high, np.uint8))
    return mask


class EndOcclusion:
    """Whether a blob is cut off beyond given surface points (one end of a cylinder): within ``RING`` pixels of
    where they project lies a pixel outside the blob (``mask``) whose depth is nearer by more than ``MARGIN`` (the
    gripper holding it, the arm in front of it), or the image border. Then that end is not the object's own end.

    ``rotation`` (3, 3): the optical frame's axes in the points' frame (camera at the origin).
    """

    RING = 2
    MARGIN = 0.01

    def __init__(self, mask: np.ndarray, depth: np.ndarray, camera: CameraModel, rotation: np.ndarray) -> None:
        self.mask, self.depth, self.camera, self.rotation = mask, depth, camera, rotation

    def __call__(self, points: np.ndarray) -> bool:
        optical = points @ self.rotation
        uv = np.rint(self.camera.project(optical)).astype(int)
        steps = np.arange(-self.RING, self.RING + 1)
        du, dv = (a.ravel() for a in np.meshgrid(steps, steps))
        u, v = uv[:, 0, None] + du, uv[:, 1, None] + dv
        inside = (u >= 0) & (u < self.camera.width) & (v >= 0) & (v < self.camera.height)
        if not inside.all():
            return True
        nearer = self.depth[v, u] < optical[:, 2, None] - self.MARGIN
        return bool(np.any(nearer & (self.mask[v, u] == 0)))


def mask_pixels(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rows and columns (N,) of the non-zero pixels of a uint8 ``mask`` (H, W), row by row (``numpy.nonzero``'s
    order; OpenCV's scan is several times faster on these sparse masks)."""
    found = cv2.findNonZero(mask)
    if found is None:
        return np.zeros(0, dtype=np.intp), np.zeros(0, dtype=np.intp)
    return found[:, 0, 1].astype(np.intp), found[:, 0, 0].astype(np.intp)


def blob_mask(mask: np.ndarray, min_blob_pixels: int) -> np.ndarray:
    """``mask`` (H, W) uint8 restricted to its connected regions of at least ``min_blob_pixels`` pixels.

    All large-enough regions are kept: the gripper's fingers or an occluded object break into several blobs.
    """
    contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    small = [c for c in contours if cv2.contourArea(c) + cv2.arcLength(c, True) / 2 + 1 < min_blob_pixels]
    if small:
        mask = mask.copy()
        cv2.drawContours(mask, small, -1, 0, thickness=cv2.FILLED)
    return mask


def detect_target(
    hsv: np.ndarray,
    depth: np.ndarray,
    camera: CameraModel,
    camera_pose: Pose,
    target: Target,
    settings: DetectorSettings,
    hint: np.ndarray | None = None,
) -> Detection:
    """Find ``target`` in ``hsv`` (H, W, 3) uint8 with ``depth`` (H, W) m.

    ``camera_pose`` is the optical frame's pose in the output frame, which must have z up (a levelled frame such
    as the observer frame): the shape fits assume a vertical z. ``hint``: the object's position in that frame, if
    known; of several green grippers the one nearest it is fitted.
    """
    mask = blob_mask(hsv_mask(hsv, target.bands), settings.min_blob_pixels)
    moments = cv2.moments(mask, binaryImage=True)
    pixels = int(round(moments["m00"]))
    if pixels == 0:
        return Detection.unseen()
    centroid = (moments["m10"] / moments["m00"], moments["m01"] / moments["m00"])
    if target.gripper is not None:
        return _detect_gripper(hsv, mask, depth, camera, camera_pose, target, settings, pixels, centroid, hint)
    rotation = np.asarray(camera_pose.rotation)
    inner = cv2.erode(mask, _ERODE_KERNEL)
    # Small or thin blobs (far, or mostly hidden) would vanish under erosion: use them whole.
    surface = inner if cv2.countNonZero(inner) >= settings.min_points else mask
    # The fits want the camera at the origin: points in the output frame's axes here, translated after.
    points = _back_project(surface, depth, camera, rotation)[2]
    if len(points) < settings.min_points:
        return Detection.unseen(pixels, centroid, "no_depth")
    points = _depth_gated(points, rotation)
    # Erosion would cut a pixel off each end of a cylinder (up to 7 mm here): its extent comes from the whole blob.
    outline = _depth_gated(_back_project(mask, depth, camera, rotation)[2], rotation)
    centre = centre_estimate(points, target.prior, EndOcclusion(mask, depth, camera, rotation), outline)
    if centre is None:
        # Both ends of a cylinder cut off (something nearer, the border): its visible middle could be anywhere.
        return Detection.unseen(pixels, centroid, "occluded", len(points))
    return Detection(True, centre + np.asarray(camera_pose.position), pixels, len(points), centroid)


def _depth_gated(points: np.ndarray, rotation: np.ndarray) -> np.ndarray:
    """The blob's points (N, 3) within ``DEPTH_GATE`` of their median depth along the optical axis (the third
    column of ``rotation``): background seen through or beside the blob is further."""
    depth_along = points @ rotation[:, 2]
    return points[np.abs(depth_along - kernels.median(depth_along)) <= DEPTH_GATE]


def _back_project(mask, depth, camera, rotation) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Rows, columns (N,) of the pixels of ``mask`` with valid depth and their points (N, 3) in the output
    frame's axes, camera at the origin."""
    rows, cols = mask_pixels(mask)
    z = depth[rows, cols]
    valid = np.isfinite(z) & (z >= camera.near) & (z <= camera.far)
    rows, cols, z = rows[valid], cols[valid], z[valid]
    return rows, cols, camera.back_project(cols, rows, z) @ rotation.T


def _detect_gripper(hsv, mask, depth, camera, camera_pose, target, settings, pixels, centroid, hint) -> Detection:
    """The gripper: every green pixel with depth (the fingers are one or two pixels wide: no erosion; the
    renderer's pixels are not mixed), grouped into 3D clusters (both arms have green grippers); the cluster
    nearest the object ``hint`` (or the only one, if the object is not seen) is fitted with the hand model about
    its wrist, checked against the image's free space (:mod:`af_perception.gripper`)."""
    model = target.gripper
    n_labels, labels = cv2.connectedComponents(mask, connectivity=8)
    rotation = np.asarray(camera_pose.rotation)
    rows, cols, points = _back_project(mask, depth, camera, rotation)
    if len(points) < settings.min_points:
        return Detection.unseen(pixels, centroid, "no_depth")
    label = labels[rows, cols]
    # Components whose medians lie within the depth gate of each other are one gripper (fingers split apart).
    medians = {k: kernels.median_point(points[label == k]) for k in np.unique(label)}
    groups: list[list[int]] = []
    for k in sorted(medians, key=lambda k: -np.count_nonzero(label == k)):
        for group in groups:
            if np.linalg.norm(medians[k] - medians[group[0]]) <= DEPTH_GATE:
                group.append(k)
                break
        else:
            groups.append([k])
    # The object, in the camera-centred frame of the points: picks the acting gripper and its approach direction.
    local = (
        np.asarray(hint) - np.asarray(camera_pose.position) if hint is not None and np.isfinite(hint).all() else None
    )
    if len(groups) > 1 and local is None:
        # Which of several grippers acts is told by the object; without it, guessing could pick the idle one.
        return Detection.unseen(pixels, centroid, "ambiguous", len(points))
    if local is not None:
        reach = {i: min(np.linalg.norm(medians[k] - local) for k in g) for i, g in enumerate(groups)}
        nearest = min(reach, key=reach.get)
        if reach[nearest] > HAND_REACH:
            # The only gripper in view is the idle one (the acting hand, with the object, is hidden).
            return Detection.unseen(pixels, centroid, "ambiguous", len(points))
        chosen = np.zeros(n_labels, dtype=bool)  # label -> in the chosen gripper
        chosen[groups[nearest]] = True
        points = points[chosen[label]]
        green = chosen[labels]
    else:
        green = mask > 0
    points = _depth_gated(points, rotation)
    wrist = None
    if target.wrist_bands:
        wrist = find_wrist(_back_project(hsv_mask(hsv, target.wrist_bands), depth, camera, rotation)[2], points, model)
        if wrist is None:
            # Without its pivot the green surface fits poses centimetres apart (docs/perception.md): not placed.
            return Detection.unseen(pixels, centroid, "no_wrist", len(points))
    elif green[0].any() or green[-1].any() or green[:, 0].any() or green[:, -1].any():
        # Cut off by the image border, with no wrist to turn about: too little of the hand to place its centre.
        return Detection.unseen(pixels, centroid, "truncated", len(points))
    fit = fit_gripper(points, model, FreeSpace(camera, rotation, depth, green), local, wrist)
    if fit.status != "model":
        return Detection.unseen(pixels, centroid, fit.status, len(points))
    return Detection(True, fit.position + np.asarray(camera_pose.position), pixels, len(points), centroid, "model")


def check_images(rgb: np.ndarray, depth: np.ndarray, camera: CameraModel) -> None:
    """``ValueError`` naming the problem unless ``rgb`` is (H, W, 3) uint8 and ``depth`` (H, W), ``camera``'s size."""
    if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8:
        raise ValueError(f"colour image must be (H, W, 3) uint8, got {rgb.shape} {rgb.dtype}")
    if depth.shape != rgb.shape[:2]:
        raise ValueError(f"depth image {depth.shape[::-1]} and colour image {rgb.shape[1::-1]} differ in size (W, H)")
    if depth.shape != (camera.height, camera.width):
        raise ValueError(f"images are {depth.shape[::-1]} (W, H) but the camera is {camera.width} x {camera.height}")


def detect(
    rgb: np.ndarray,
    depth: np.ndarray,
    camera: CameraModel,
    camera_pose: Pose,
    targets: tuple[Target, ...],
    settings: DetectorSettings | None = None,
    last_object: np.ndarray | None = None,
) -> dict[str, Detection]:
    """Detect every target in ``rgb`` (H, W, 3) uint8 and ``depth`` (H, W) float m; results by target name,
    positions in the frame in which ``camera_pose`` is the optical frame's pose (z up).

    ``last_object`` (3,), same frame: where the object was seen last (:class:`ObjectMemory`); it picks the acting
    gripper when the object is not in this image.

    Raises ``ValueError`` naming the problem when the images do not match each other or the camera.
    """
    settings = settings or DetectorSettings()
    check_images(rgb, depth, camera)
    hsv = cv2.cvtColor(rgb, cv2.COLOR_RGB2HSV)
    found = {t.name: detect_target(hsv, depth, camera, camera_pose, t, settings) for t in targets if t.gripper is None}
    # The gripper last: the object found first tells which of several green grippers is the acting one.
    objects = [d.position for d in found.values() if d.visible]
    hint = objects[0] if objects else last_object
    for t in targets:
        if t.gripper is not None:
            found[t.name] = detect_target(hsv, depth, camera, camera_pose, t, settings, hint)
    return {t.name: found[t.name] for t in targets}
