"""A camera frame with what the detector made of it drawn on top, like the thesis's figure 25.

The blob outlines come from the detector's own masks (:func:`~af_perception.detector.hsv_mask`,
:func:`~af_perception.detector.blob_mask`); the detected 3D positions and the simulator's are projected back into
the image, so the picture shows both what was segmented and how far the 3D estimate lies from the truth.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np

from af_perception import camera as camera_model
from af_perception.detector import DetectorSettings, Target, blob_mask, detect, hsv_mask
from af_perception.geometry import Pose
from af_perception.observer_detector import ObserverDetector, hand_target
from af_perception.render import Renderer
from af_perception.scene import SimScene

OUTLINE = {"object": (255, 255, 0), "hand": (0, 255, 255)}
"""Outline colours (RGB): yellow around the red object's blobs, cyan around the green gripper's."""


@dataclass(frozen=True)
class AnnotatedView:
    """One observer's annotated frame: ``image`` (H, W, 3) uint8 RGB and the 3D errors (cm, NaN: unseen)."""

    viewpoint_deg: int
    image: np.ndarray
    object_error_cm: float
    hand_error_cm: float


def _project(camera: camera_model.CameraModel, optical_in_observer: Pose, points: np.ndarray) -> np.ndarray:
    """Observer-frame points (N, 3) -> pixel coordinates (N, 2) of the camera whose optical frame is given."""
    rotation, position = np.asarray(optical_in_observer.rotation), np.asarray(optical_in_observer.position)
    return camera.project((np.asarray(points, dtype=float) - position) @ rotation)


def annotate(
    rgb: np.ndarray,
    depth: np.ndarray,
    camera: camera_model.CameraModel,
    optical_in_observer: Pose,
    targets: Sequence[Target],
    truth: dict[str, np.ndarray],
    settings: DetectorSettings | None = None,
) -> tuple[np.ndarray, dict[str, float]]:
    """Detect ``targets`` in one RGB-D frame and draw the result: blob outlines, a filled dot at each detected
    position and a ring at the true one (``truth``: target name -> observer-frame position (3,)).

    Returns the annotated RGB image (H, W, 3) uint8, enlarged 2x for legibility, and the 3D error per target (cm).
    """
    settings = settings or DetectorSettings()
    scale = 2
    image = cv2.resize(rgb, None, fx=scale, fy=scale, interpolation=cv2.INTER_NEAREST)
    hsv = cv2.cvtColor(rgb, cv2.COLOR_RGB2HSV)
    found = detect(rgb, depth, camera, optical_in_observer, tuple(targets), settings)
    errors = {}
    for target in targets:
        mask = blob_mask(hsv_mask(hsv, target.bands), settings.min_blob_pixels)
        contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
        colour = OUTLINE.get(target.name, (255, 255, 255))
        cv2.drawContours(image, [c * scale for c in contours], -1, colour, 1)
        detection, expected = found[target.name], np.asarray(truth[target.name], dtype=float)
        (u, v) = _project(camera, optical_in_observer, expected[None])[0] * scale
        cv2.circle(image, (int(round(u)), int(round(v))), 5, colour, 1)
        if detection.visible:
            (u, v) = _project(camera, optical_in_observer, detection.position[None])[0] * scale
            cv2.circle(image, (int(round(u)), int(round(v))), 2, colour, -1)
            errors[target.name] = 100.0 * float(np.linalg.norm(detection.position - expected))
        else:
            errors[target.name] = float("nan")
    return image, errors


def annotated_views(
    scene: SimScene,
    joint_names: Sequence[str],
    joint_positions: Sequence[float],
    object_type: str,
    object_pose: tuple[np.ndarray, np.ndarray],
    hand_world: np.ndarray,
    viewpoints: Sequence[int],
    downsample: int = camera_model.DEFAULT_DOWNSAMPLE,
    hand_model: bool = True,
) -> list[AnnotatedView]:
    """Pose ``scene`` as one recorded world state and render, detect and annotate it from every viewpoint, with
    the camera node's renderer and the detector node's targets (``hand_model``: the gripper model fit)."""
    scene.apply(joint_names, joint_positions, object_type, object_pose)
    camera = camera_model.kinect(downsample)
    renderer = Renderer(scene.client, camera)
    targets = ObserverDetector(scene.study, hand=hand_target(model=hand_model)).targets(object_type)
    in_observer = scene.geometry.optical_in_observer()
    world = np.stack([np.asarray(hand_world, float), np.asarray(object_pose[0], float)])
    views = []
    for viewpoint in viewpoints:
        frame = renderer.render(scene.geometry.camera_pose(viewpoint))
        hand_seen, object_seen = scene.geometry.world_to_observer(world, viewpoint)
        image, errors = annotate(
            frame.rgb, frame.depth, camera, in_observer, targets, {"hand": hand_seen, "object": object_seen}
        )
        views.append(AnnotatedView(int(viewpoint), image, errors["object"], errors["hand"]))
    return views
