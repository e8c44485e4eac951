"""The depth detector's side of :mod:`af_perception.detector_node`: its targets, settings and object memory,
built from the node's parameter values, and one detection per colour and depth pair.

A module of its own so that the simulator-source detector never imports it (OpenCV, the numba kernels, the
gripper model): that detector's start-up stays that of the ROS messages and the scene.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from af_perception import kernels
from af_perception.camera import CameraModel
from af_perception.detection import Detection
from af_perception.detector import DetectorSettings, ObjectMemory, Target, detect
from af_perception.geometry import Pose
from af_perception.gripper import GripperModel
from af_perception.scene import object_prior
from af_perception.shapes import ShapePrior
from af_perception.thesis_detector import detect_thesis


def parse_bands(values: list[int]) -> tuple:
    """HSV bands from a flat parameter ``[h, s, v, h, s, v, ...]`` (6 numbers per band, low then high; checked by
    the declaration)."""
    return tuple((tuple(values[i : i + 3]), tuple(values[i + 3 : i + 6])) for i in range(0, len(values), 6))


class DepthSource:
    """Colour blobs in RGB-D images as hand and object detections, from the detector's parameter ``values``."""

    def __init__(self, values: dict[str, Any]):
        self.perception, self.shape, self.study = values["perception"], values["object_shape"], values["study"]
        red, green = parse_bands(values["red_hsv"]), parse_bands(values["green_hsv"])
        radius, length = values["object_radius"], values["object_length"]
        hand_model, wrist = values["hand_model"], parse_bands(values["wrist_hsv"])
        fixed = self.shape not in ("auto", "none")
        self.settings = DetectorSettings(min_blob_pixels=values["min_blob_pixels"])
        model = GripperModel() if hand_model else None
        wrist_bands = wrist if hand_model and values["hand_wrist"] else ()
        hand_prior = ShapePrior(offset=values["hand_offset"])
        self.hand_target = Target("hand", green, hand_prior, gripper=model, wrist_bands=wrist_bands)
        self.object_target = Target("object", red, ShapePrior(self.shape, radius, length) if fixed else ShapePrior())
        self.memory, self.memory_trial = ObjectMemory(values["object_memory"]), 0
        if self.perception == "model":
            kernels.warm_up()  # compiled (or loaded) now, not on the first image of a lockstep tick

    def detect(
        self,
        rgb: np.ndarray,
        depth: np.ndarray,
        camera: CameraModel,
        camera_pose: Pose,
        object_type: str | None,
        trial: int,
        now_s: float,
        drop: Callable[[str, str], None],
    ) -> tuple[Detection, Detection]:
        """Hand and object in ``rgb`` (H, W, 3) uint8 and ``depth`` (H, W) float32 m, taken at ``now_s`` (s) in
        ``trial``; ``object_type`` (from the world state, None when unknown) picks the shape prior of
        ``object_shape: auto``, and an unknown one is reported through ``drop(reason, detail)``."""
        target = self.object_target
        if self.shape == "auto" and object_type is not None:
            try:
                target = Target("object", target.bands, object_prior(object_type, self.study))
            except ValueError as error:
                drop("unknown_object", str(error))
        if trial != self.memory_trial:
            self.memory.forget()
            self.memory_trial = trial
        targets = (self.hand_target, target)
        if self.perception == "thesis":
            found = detect_thesis(rgb, depth, camera, camera_pose, targets, self.settings)
        else:
            found = detect(rgb, depth, camera, camera_pose, targets, self.settings, self.memory.recall(now_s))
            self.memory.update(now_s, found["object"])
        return found["hand"], found["object"]
