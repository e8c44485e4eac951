"""Observer geometry: camera poses of the twelve viewpoints and the observer frames detections are expressed in.

Conventions (REP 103, right-handed, metres):

* A pose is a position ``(3,)`` and a rotation ``(3, 3)`` whose columns are the frame's axes in the parent frame.
* A camera pose is the pose of its optical frame (z forward along the optical axis, x right, y down).
* Viewpoint ``phi`` (degrees) is the actor's head camera pose rotated by ``phi`` about the vertical axis (+z,
  counter-clockwise seen from above) through the pivot, the fixed object position. The actor is 0.
* The observer frame ``observer_<k>`` (its egocentric frame, EF) is the actor's frame, the world frame (x forward
  = the horizontal heading of the actor's head camera, z up), rotated the same way. It is levelled: x is the
  observer camera's viewing direction projected on the horizontal plane, z up, y = z cross x. A point's observer
  coordinates are :func:`af_frame.observers.to_observer_frame` of its world coordinates, and the optical frame
  sits in every observer frame exactly where the head camera sits in the world frame. Simulator-provided and
  depth-camera detections therefore share one transform.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from af_frame.observers import to_observer_frame


def rotation_z(angle_deg: float) -> np.ndarray:
    """Rotation ``(3, 3)`` by ``angle_deg`` about +z (counter-clockwise seen from above)."""
    a = np.radians(angle_deg)
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def quaternion_to_matrix(xyzw) -> np.ndarray:
    """Rotation ``(3, 3)`` of a quaternion ``(x, y, z, w)`` (normalised here; zero length is an error)."""
    q = np.asarray(xyzw, dtype=float)
    norm = np.linalg.norm(q)
    if q.shape != (4,) or not np.isfinite(norm) or norm < 1e-9:
        raise ValueError(f"quaternion must be 4 finite numbers (x, y, z, w) of non-zero length, got {xyzw!r}")
    x, y, z, w = q / norm
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


@dataclass(frozen=True)
class Pose:
    """A rigid pose: ``position`` (3,) m and ``rotation`` (3, 3), columns = the frame's axes in the parent."""

    position: np.ndarray
    rotation: np.ndarray

    @classmethod
    def from_xyz_quaternion(cls, values) -> Pose:
        """From 7 numbers ``[x, y, z, qx, qy, qz, qw]`` (a static transform of a real camera)."""
        array = np.asarray(values, dtype=float)
        if array.shape != (7,) or not np.isfinite(array).all():
            raise ValueError(f"a pose is 7 finite numbers [x, y, z, qx, qy, qz, qw], got {list(values)!r}")
        return cls(array[:3], quaternion_to_matrix(array[3:]))


@dataclass(frozen=True)
class ObserverGeometry:
    """The actor's head camera pose (world frame) and the pivot; every viewpoint is derived from them."""

    head_camera: Pose
    pivot: np.ndarray
    """The fixed object position (3,), world m; only its x and y matter (the rotation axis is vertical)."""

    def observer_pose(self, viewpoint_deg: float) -> Pose:
        """World pose of the observer frame ``observer_<k>`` at ``viewpoint_deg``: the world frame turned by
        ``viewpoint_deg`` about the vertical through the pivot (the inverse of :meth:`world_to_observer`)."""
        rotation = rotation_z(viewpoint_deg)
        pivot = np.asarray(self.pivot, dtype=float)
        return Pose(pivot - rotation @ pivot, rotation)

    def camera_pose(self, viewpoint_deg: float) -> Pose:
        """World pose of the optical frame of the observer camera at ``viewpoint_deg`` (where to render from)."""
        rotation = rotation_z(viewpoint_deg)
        pivot = np.asarray(self.pivot, dtype=float)
        position = rotation @ (np.asarray(self.head_camera.position, dtype=float) - pivot) + pivot
        return Pose(position, rotation @ self.head_camera.rotation)

    def optical_in_observer(self) -> Pose:
        """Pose of any observer's optical frame in that observer's frame (the same for every viewpoint)."""
        return self.head_camera

    def world_to_observer(self, points: np.ndarray, viewpoint_deg: float) -> np.ndarray:
        """World points ``(N, 3)`` -> ``(N, 3)`` in the frame of the observer at ``viewpoint_deg``."""
        return to_observer_frame(np.asarray(points, dtype=float), viewpoint_deg, np.asarray(self.pivot, dtype=float))


def transform(pose: Pose, points: np.ndarray) -> np.ndarray:
    """Points ``(N, 3)`` in the frame of ``pose`` -> ``(N, 3)`` in its parent frame."""
    return np.asarray(points, dtype=float) @ np.asarray(pose.rotation).T + np.asarray(pose.position)
