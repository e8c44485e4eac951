"""A Kinect-like pinhole RGB-D camera: intrinsics, projection, back-projection, OpenGL matrices, metric depth.

Pixel coordinates follow ``sensor_msgs/CameraInfo``: ``(u, v)`` = (column, row) with the centre of pixel (0, 0)
at (0, 0); points are in the optical frame (z forward, x right, y down), metres.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from af_perception.geometry import Pose
from af_perception.names import DEFAULT_DOWNSAMPLE

KINECT_WIDTH = 640
KINECT_HEIGHT = 480
KINECT_HFOV_DEG = 57.0
KINECT_VFOV_DEG = 43.0


@dataclass(frozen=True)
class CameraModel:
    """Pinhole intrinsics (pixels) of a ``width`` x ``height`` image and the depth range ``near``..``far`` (m)."""

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    near: float = 0.1
    far: float = 5.0

    def __post_init__(self) -> None:
        if self.width < 1 or self.height < 1:
            raise ValueError(f"camera image size must be at least 1 x 1 pixels, got {self.width} x {self.height}")
        if not (self.fx > 0 and self.fy > 0):
            raise ValueError(f"camera focal lengths must be > 0 pixels, got fx={self.fx}, fy={self.fy}")
        if not 0 < self.near < self.far:
            raise ValueError(f"camera depth range must satisfy 0 < near < far, got near={self.near}, far={self.far}")

    def project(self, points: np.ndarray) -> np.ndarray:
        """Optical-frame points ``(N, 3)`` (z > 0) -> pixel coordinates ``(N, 2)`` (u, v)."""
        points = np.asarray(points, dtype=float).reshape(-1, 3)
        z = points[:, 2]
        return np.column_stack([self.fx * points[:, 0] / z + self.cx, self.fy * points[:, 1] / z + self.cy])

    def back_project(self, u: np.ndarray, v: np.ndarray, depth: np.ndarray) -> np.ndarray:
        """Pixels ``(N,)`` u, v with depth along the optical axis ``(N,)`` m -> optical-frame points ``(N, 3)``."""
        depth = np.asarray(depth, dtype=float)
        x = (np.asarray(u, dtype=float) - self.cx) / self.fx * depth
        y = (np.asarray(v, dtype=float) - self.cy) / self.fy * depth
        return np.column_stack([x, y, depth])

    def gl_projection(self) -> list[float]:
        """The OpenGL projection matrix of these intrinsics, 16 floats column-major (pybullet's layout).

        Built from fx, fy, cx, cy rather than a field of view, so non-square pixels and an off-centre principal
        point render exactly. pybullet's TinyRenderer samples pixel (u, v) at the viewport point (u, H - 1 - v),
        not at a pixel centre (u + 0.5, H - 0.5 - v): so the principal point enters as (cx, cy + 1), and a point
        at (x, y, z) lands on pixel ``project`` says. (With the pixel-centre convention every rendered surface sat
        half a pixel right of and above its model position: 2.3 mm at 0.7 m in the default image.)
        """
        w, h, n, f = self.width, self.height, self.near, self.far
        matrix = np.array(
            [
                [2 * self.fx / w, 0.0, 1 - 2 * self.cx / w, 0.0],
                [0.0, 2 * self.fy / h, 2 * (self.cy + 1) / h - 1, 0.0],
                [0.0, 0.0, -(f + n) / (f - n), -2 * f * n / (f - n)],
                [0.0, 0.0, -1.0, 0.0],
            ]
        )
        return matrix.T.ravel().tolist()

    def metric_depth(self, depth_buffer: np.ndarray) -> np.ndarray:
        """pybullet's non-linear depth buffer ``(H, W)`` in [0, 1] -> depth along the optical axis ``(H, W)``, m.

        Pixels where nothing was hit (buffer 1, the far plane) become +inf: "no return, too far" (REP 118).
        """
        buffer = np.asarray(depth_buffer, dtype=np.float32)
        depth = self.far * self.near / (self.far - (self.far - self.near) * buffer)
        return np.where(buffer >= 1.0, np.float32(np.inf), depth).astype(np.float32)


def gl_view(camera: Pose) -> list[float]:
    """The OpenGL view matrix (world -> GL eye, 16 floats column-major) of an optical-frame camera pose.

    The GL eye frame looks along -z with y up: the optical frame with y and z negated.
    """
    eye = np.asarray(camera.rotation, dtype=float) @ np.diag([1.0, -1.0, -1.0])
    view = np.eye(4)
    view[:3, :3] = eye.T
    view[:3, 3] = -eye.T @ np.asarray(camera.position, dtype=float)
    return view.T.ravel().tolist()


def kinect(downsample: int = DEFAULT_DOWNSAMPLE, near: float = 0.1, far: float = 5.0) -> CameraModel:
    """The Kinect-like camera (640 x 480, 57 x 43 degrees) with its image down-sampled by ``downsample``."""
    if isinstance(downsample, bool) or int(downsample) != downsample or not 1 <= downsample <= 32:
        raise ValueError(f"downsample must be an integer in 1..32, got {downsample!r}")
    width, height = KINECT_WIDTH // downsample, KINECT_HEIGHT // downsample
    return CameraModel(
        width=width,
        height=height,
        fx=width / 2 / math.tan(math.radians(KINECT_HFOV_DEG) / 2),
        fy=height / 2 / math.tan(math.radians(KINECT_VFOV_DEG) / 2),
        cx=(width - 1) / 2,
        cy=(height - 1) / 2,
        near=near,
        far=far,
    )
