"""Conversions between numpy arrays / camera models and ``sensor_msgs`` messages (no cv_bridge on PyPI).

Imports only message types, never rclpy, so the offline tools can use them too.
"""

from __future__ import annotations

import numpy as np
from geometry_msgs.msg import PoseStamped
from sensor_msgs.msg import CameraInfo, Image

from af_msgs.msg import Detection
from af_perception.camera import CameraModel
from af_perception.geometry import Pose, quaternion_to_matrix

ENCODINGS: dict[str, tuple[np.dtype, int]] = {
    "rgb8": (np.dtype(np.uint8), 3),
    "bgr8": (np.dtype(np.uint8), 3),
    "32FC1": (np.dtype(np.float32), 1),
    "16UC1": (np.dtype(np.uint16), 1),
    "mono16": (np.dtype(np.uint16), 1),
}
"""Encodings the detector reads: colour as rgb8/bgr8, depth as 32FC1 metres or 16UC1/mono16 millimetres (the
convention of real RGB-D drivers)."""


def image_to_numpy(msg: Image) -> np.ndarray:
    """``sensor_msgs/Image`` -> array (H, W, C) or (H, W), in the message's encoding and channel order.

    Honours ``step`` (row padding) and ``is_bigendian``; raises ``ValueError`` naming an unsupported encoding or
    a buffer whose size does not match ``height``, ``width`` and ``step``.
    """
    if msg.encoding not in ENCODINGS:
        raise ValueError(f"unsupported image encoding {msg.encoding!r}; expected one of {', '.join(ENCODINGS)}")
    dtype, channels = ENCODINGS[msg.encoding]
    dtype = dtype.newbyteorder(">" if msg.is_bigendian else "<")
    row_bytes = msg.width * channels * dtype.itemsize
    if msg.step < row_bytes or len(msg.data) != msg.step * msg.height:
        raise ValueError(
            f"{msg.encoding} image {msg.width}x{msg.height} needs step >= {row_bytes} and step*height bytes of "
            f"data, got step {msg.step} and {len(msg.data)} bytes"
        )
    # Straight from the message's buffer, one copy (the array owns its pixels, native byte order, writeable).
    rows = np.frombuffer(msg.data, np.uint8).reshape(msg.height, msg.step)[:, :row_bytes]
    pixels = rows.view(dtype).astype(dtype.newbyteorder("="))
    return pixels.reshape(msg.height, msg.width, channels) if channels > 1 else pixels.reshape(msg.height, msg.width)


def numpy_to_image(array: np.ndarray, encoding: str, stamp, frame_id: str) -> Image:
    """Array (H, W, C) or (H, W) -> ``sensor_msgs/Image`` with ``encoding``, header ``stamp`` and ``frame_id``."""
    if encoding not in ENCODINGS:
        raise ValueError(f"unsupported image encoding {encoding!r}; expected one of {', '.join(ENCODINGS)}")
    dtype, channels = ENCODINGS[encoding]
    expected = (channels,) if channels > 1 else ()
    if array.ndim != 2 + len(expected) or array.shape[2:] != expected:
        wanted = f"(H, W, {channels})" if channels > 1 else "(H, W)"
        raise ValueError(f"{encoding} needs an array of shape {wanted}, got {array.shape}")
    data = np.ascontiguousarray(array, dtype=dtype.newbyteorder("<"))
    msg = Image()
    msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    msg.height, msg.width = int(array.shape[0]), int(array.shape[1])
    msg.encoding = encoding
    msg.is_bigendian = 0
    msg.step = msg.width * channels * dtype.itemsize
    msg.data = data.tobytes()
    return msg


def camera_info(camera: CameraModel, stamp, frame_id: str) -> CameraInfo:
    """The ``sensor_msgs/CameraInfo`` of ``camera`` (plumb_bob, no distortion, P = [K | 0])."""
    msg = CameraInfo()
    msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    msg.width, msg.height = camera.width, camera.height
    msg.distortion_model = "plumb_bob"
    msg.d = [0.0] * 5
    msg.k = [camera.fx, 0.0, camera.cx, 0.0, camera.fy, camera.cy, 0.0, 0.0, 1.0]
    msg.r = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
    msg.p = [camera.fx, 0.0, camera.cx, 0.0, 0.0, camera.fy, camera.cy, 0.0, 0.0, 0.0, 1.0, 0.0]
    return msg


def camera_from_info(msg: CameraInfo, near: float = 0.1, far: float = 5.0) -> CameraModel:
    """The pinhole model of a ``CameraInfo`` (its K; distortion is ignored: rectified or simulated images)."""
    fx, fy, cx, cy = msg.k[0], msg.k[4], msg.k[2], msg.k[5]
    return CameraModel(int(msg.width), int(msg.height), float(fx), float(fy), float(cx), float(cy), near, far)


def detection_message(
    stamp, frame_id: str, viewpoint_deg: int, source: str, hand, obj, tick: int = 0, trial_id: int = 0
):
    """``af_msgs/Detection`` from two :class:`af_perception.detection.Detection` results (hand, object).

    A target that is not visible keeps NaN coordinates and its blob pixel count; nothing is invented for it.
    """
    msg = Detection()
    msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    msg.tick, msg.trial_id, msg.viewpoint_deg, msg.source = int(tick), int(trial_id), int(viewpoint_deg), source
    for name, result in (("hand", hand), ("object", obj)):
        point = getattr(msg, name)
        point.x, point.y, point.z = (float(v) for v in result.position)
        setattr(msg, f"{name}_visible", bool(result.visible))
        setattr(msg, f"{name}_pixels", int(result.pixels))
    return msg


def pose_tuple(pose) -> tuple[np.ndarray, np.ndarray]:
    """``geometry_msgs/Pose`` -> (position (3,), quaternion (4,) x, y, z, w)."""
    p, q = pose.position, pose.orientation
    return np.array([p.x, p.y, p.z]), np.array([q.x, q.y, q.z, q.w])


def pose_message(pose: Pose, stamp, frame_id: str) -> PoseStamped:
    """A :class:`Pose` (a frame's pose in ``frame_id``) as ``geometry_msgs/PoseStamped``."""
    from scipy.spatial.transform import Rotation  # only the cameras publish poses: not for the detectors' start-up

    msg = PoseStamped()
    msg.header.stamp, msg.header.frame_id = stamp, frame_id
    msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = (float(v) for v in pose.position)
    q = msg.pose.orientation
    q.x, q.y, q.z, q.w = (float(v) for v in Rotation.from_matrix(np.asarray(pose.rotation)).as_quat())
    return msg


def pose_from_message(msg: PoseStamped) -> Pose:
    """``geometry_msgs/PoseStamped`` -> :class:`Pose`; raises ``ValueError`` naming a non-finite position or a
    quaternion that is not a rotation."""
    position, quaternion = pose_tuple(msg.pose)
    if not np.isfinite(position).all():
        raise ValueError(f"pose position must be finite, got {position.tolist()}")
    return Pose(position, quaternion_to_matrix(quaternion))
