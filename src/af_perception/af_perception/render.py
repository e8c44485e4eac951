"""RGB and metric depth images of a pybullet client's scene, seen by a :class:`~af_perception.camera.CameraModel`."""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from af_perception.camera import CameraModel, gl_view
from af_perception.geometry import Pose
from af_sim.bullet import pybullet


@dataclass(frozen=True)
class RgbdImage:
    """``rgb`` (H, W, 3) uint8 and ``depth`` (H, W) float32, metres along the optical axis (+inf: no return)."""

    rgb: np.ndarray
    depth: np.ndarray


class Renderer:
    """Renders the scene of pybullet client ``client`` with the CPU TinyRenderer, shadows off.

    Shadows off because the thesis disabled them for detectability and they would darken the colour blobs; the
    segmentation mask is not requested (it costs time and the detector works from colour, like a real camera).
    """

    def __init__(self, client: int, camera: CameraModel):
        self.client = client
        self.camera = camera
        self._projection = camera.gl_projection()

    def render_raw(self, pose: Pose) -> tuple[np.ndarray, np.ndarray]:
        """pybullet's own output for an optical-frame ``pose``: RGBA (H, W, 4) uint8, depth buffer (H, W) float32."""
        _, _, rgba, buffer, _ = pybullet.getCameraImage(
            self.camera.width,
            self.camera.height,
            viewMatrix=gl_view(pose),
            projectionMatrix=self._projection,
            shadow=0,
            renderer=pybullet.ER_TINY_RENDERER,
            flags=pybullet.ER_NO_SEGMENTATION_MASK,
            physicsClientId=self.client,
        )
        shape = (self.camera.height, self.camera.width)
        return np.reshape(rgba, (*shape, 4)), np.reshape(buffer, shape)

    def render(self, pose: Pose) -> RgbdImage:
        """RGB and metric depth seen from the optical-frame ``pose``."""
        rgba, buffer = self.render_raw(pose)
        return RgbdImage(cv2.cvtColor(rgba, cv2.COLOR_RGBA2RGB), self.camera.metric_depth(buffer))
