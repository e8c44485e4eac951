"""The TOROBO-like upper-body humanoid, generated as URDF text from the dimensions below.

The dimensions live here and nowhere else: :func:`urdf` turns them into a URDF (primitives only: boxes,
cylinders, spheres, so observer cameras render fast), :func:`write_urdf` puts it in a file for
``pybullet.loadURDF``.

Kinematic chain (world frame REP 103: x forward from the robot, y to its left, z up; the base link is the
world origin on the floor)::

    base_link (pedestal) -> torso_yaw (z) -> torso_pitch (y) -> torso
      torso -> neck (fixed) -> head -> head_camera (fixed) -> head_camera_optical (fixed)
      torso -> {left,right}_shoulder_pitch (y) -> _shoulder_roll (x) -> _shoulder_yaw (z) -> _elbow (y)
            -> _wrist_yaw (z) -> _wrist_pitch (y) -> _wrist_roll (z) -> _palm (fixed)
            -> _finger_left / _finger_right (prismatic, along the palm's y) and _gripper_center (fixed)

At zero joint angles the arms hang down. ``<side>_gripper_center`` is the point between the finger pads,
1.5 cm short of the fingertips: its z axis is the approach direction (from the palm out through the fingertips),
its y axis the direction along which the fingers close, x = y cross z.

``head_camera`` is a REP 103 body frame (x along the optical axis, y left, z up), pitched down towards the
table; ``head_camera_optical`` is the same point with the optical convention (z forward, x right, y down).
Both move with the torso joints.

Colours: gripper (palm and fingers) green, everything else neutral greys and whites, so that a colour
detector can segment the gripper (green) and the object (red, see :mod:`af_sim.world`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from xml.sax.saxutils import quoteattr

GRIPPER_RGBA = (0.0, 0.8, 0.0, 1.0)
"""Pure-ish green of palm and fingers."""
LIGHT_GREY_RGBA = (0.82, 0.82, 0.82, 1.0)
DARK_GREY_RGBA = (0.45, 0.45, 0.47, 1.0)
WHITE_RGBA = (0.95, 0.95, 0.95, 1.0)

PEDESTAL_HEIGHT = 0.95
"""Height of the torso joints above the floor, m."""
TORSO_SIZE = (0.20, 0.34, 0.50)
"""Torso box (depth x, width y, height z), m; its bottom sits on the torso joints."""
SHOULDER_OFFSET = (0.0, 0.22, 0.45)
"""Left shoulder relative to the torso joints, m (the right shoulder mirrors y)."""
UPPER_ARM_LENGTH = 0.33
FOREARM_LENGTH = 0.31
ARM_RADIUS = 0.04
HEAD_RADIUS = 0.10
HEAD_OFFSET = (0.0, 0.0, 0.62)
"""Head centre relative to the torso joints, m (world z = 1.47 at zero torso angles)."""
HEAD_CAMERA_OFFSET = (0.09, 0.0, 0.03)
"""Head camera relative to the head centre, m."""
HEAD_CAMERA_PITCH = 0.87
"""Head camera pitch below the horizontal, rad (looks at the table centre in front of the robot)."""
MOUTH_OFFSET = (0.10, 0.0, -0.05)
"""Mouth relative to the head centre, m (there is no mouth link; bring-to-mouth aims in front of it)."""

WRIST_RADIUS = 0.028
"""Dark grey wrist sphere, centred on the wrist joints, m."""
WRIST_TO_PALM = 0.03
"""Wrist joints to the palm's centre along the hand axis, m."""
PALM_SIZE = (0.04, 0.10, 0.03)
"""Palm box (x, y = finger travel direction, z = along the hand axis), m."""
FINGER_SIZE = (0.02, 0.012, 0.06)
"""Finger box (width, thickness, length), m."""
FINGER_TRAVEL = 0.045
"""Finger joint range: 0 closed (inner faces meet at the centre plane) to this opening per finger, m."""
TOOL_INSET = 0.015
"""Gripper centre point short of the fingertips, m."""

TORSO_JOINTS = ("torso_yaw", "torso_pitch")
ARM_JOINT_SUFFIXES = (
    "shoulder_pitch",
    "shoulder_roll",
    "shoulder_yaw",
    "elbow",
    "wrist_yaw",
    "wrist_pitch",
    "wrist_roll",
)
FINGER_SUFFIXES = ("finger_left", "finger_right")


def arm_joints(side: str) -> tuple[str, ...]:
    """The seven arm joint names of ``side`` ("left" or "right"), shoulder to wrist."""
    return tuple(f"{side}_{suffix}" for suffix in ARM_JOINT_SUFFIXES)


def finger_joints(side: str) -> tuple[str, ...]:
    return tuple(f"{side}_{suffix}" for suffix in FINGER_SUFFIXES)


def gripper_link(side: str) -> str:
    return f"{side}_gripper_center"


BASE_LINK = "base_link"
"""The root link, at the world origin."""
HEAD_CAMERA_LINK = "head_camera"
HEAD_CAMERA_OPTICAL_LINK = "head_camera_optical"

START_JOINTS: dict[str, float] = {
    "torso_yaw": 0.0,
    "torso_pitch": 0.0,
    "left_shoulder_pitch": 0.2,
    "left_shoulder_roll": 0.15,
    "left_shoulder_yaw": 0.0,
    "left_elbow": -2.3,
    "left_wrist_yaw": 0.0,
    "left_wrist_pitch": 0.6,
    "left_wrist_roll": 0.0,
    "right_shoulder_pitch": 0.0,
    "right_shoulder_roll": -0.15,
    "right_shoulder_yaw": 0.0,
    "right_elbow": -0.3,
    "right_wrist_yaw": 0.0,
    "right_wrist_pitch": 0.0,
    "right_wrist_roll": 0.0,
}
"""The fixed start configuration (P0), rad; fingers start open for grasp actions and closed otherwise."""

JOINT_LIMITS: dict[str, tuple[float, float]] = {
    "torso_yaw": (-0.6, 0.6),
    "torso_pitch": (-0.1, 0.5),
    "shoulder_pitch": (-3.0, 1.2),
    "shoulder_roll": (-1.3, 1.8),
    "shoulder_yaw": (-2.6, 2.6),
    "elbow": (-2.6, 0.05),
    "wrist_yaw": (-2.9, 2.9),
    "wrist_pitch": (-1.9, 1.9),
    "wrist_roll": (-3.1, 3.1),
}
"""Joint limits, rad, by joint name or arm-joint suffix (left arm; the right arm mirrors roll and yaw)."""

ARM_LINK_MASSES = (1.5, 1.2, 1.8, 1.0, 1.2, 0.5, 0.3)
"""Masses of the links moved by each arm joint, kg (upper arm 1.8 kg, forearm 1.2 kg, hand about 0.8 kg)."""


@dataclass(frozen=True)
class _Shape:
    kind: str  # "box" | "cylinder" | "sphere"
    size: tuple[float, ...]  # box (x, y, z); cylinder (radius, length); sphere (radius,)
    xyz: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rgba: tuple[float, float, float, float] = LIGHT_GREY_RGBA


def _inertia(shape: _Shape, mass: float) -> tuple[float, float, float]:
    """Principal moments of inertia (ixx, iyy, izz) of a solid primitive about its centre, kg m^2."""
    if shape.kind == "box":
        x, y, z = shape.size
        return (mass * (y * y + z * z) / 12, mass * (x * x + z * z) / 12, mass * (x * x + y * y) / 12)
    if shape.kind == "cylinder":
        r, h = shape.size
        side = mass * (3 * r * r + h * h) / 12
        return (side, side, mass * r * r / 2)
    r = shape.size[0]
    return (2 * mass * r * r / 5,) * 3


def _fmt(values) -> str:
    return " ".join(f"{v:.6g}" for v in values)


def _geometry(shape: _Shape) -> str:
    if shape.kind == "box":
        return f'<box size="{_fmt(shape.size)}"/>'
    if shape.kind == "cylinder":
        return f'<cylinder radius="{shape.size[0]:.6g}" length="{shape.size[1]:.6g}"/>'
    return f'<sphere radius="{shape.size[0]:.6g}"/>'


def _link(name: str, shape: _Shape | None = None, mass: float = 0.0) -> str:
    if shape is None:
        # Frame-only link: a tiny mass keeps pybullet from treating it as static.
        return (
            f'<link name="{name}"><inertial><mass value="0.001"/>'
            '<inertia ixx="1e-7" iyy="1e-7" izz="1e-7" ixy="0" ixz="0" iyz="0"/></inertial></link>'
        )
    ixx, iyy, izz = _inertia(shape, mass)
    origin = f'<origin xyz="{_fmt(shape.xyz)}" rpy="0 0 0"/>'
    geometry = _geometry(shape)
    return (
        f'<link name="{name}">'
        f'<inertial>{origin}<mass value="{mass:.6g}"/>'
        f'<inertia ixx="{ixx:.6g}" iyy="{iyy:.6g}" izz="{izz:.6g}" ixy="0" ixz="0" iyz="0"/></inertial>'
        f"<visual>{origin}<geometry>{geometry}</geometry>"
        f'<material name={quoteattr(name + "_material")}><color rgba="{_fmt(shape.rgba)}"/></material></visual>'
        f"<collision>{origin}<geometry>{geometry}</geometry></collision>"
        "</link>"
    )


def _joint(
    name: str,
    kind: str,
    parent: str,
    child: str,
    xyz=(0.0, 0.0, 0.0),
    rpy=(0.0, 0.0, 0.0),
    axis=(0.0, 0.0, 1.0),
    limits: tuple[float, float] = (0.0, 0.0),
    effort: float = 150.0,
    velocity: float = 3.0,
) -> str:
    text = (
        f'<joint name="{name}" type="{kind}"><parent link="{parent}"/><child link="{child}"/>'
        f'<origin xyz="{_fmt(xyz)}" rpy="{_fmt(rpy)}"/>'
    )
    if kind != "fixed":
        text += (
            f'<axis xyz="{_fmt(axis)}"/>'
            f'<limit lower="{limits[0]:.6g}" upper="{limits[1]:.6g}" effort="{effort:.6g}" velocity="{velocity:.6g}"/>'
            '<dynamics damping="0.5" friction="0.0"/>'
        )
    return text + "</joint>"


def _arm(side: str) -> list[str]:
    """Links and joints of one arm with its parallel gripper."""
    mirror = 1.0 if side == "left" else -1.0
    parts = []
    sx, sy, sz = SHOULDER_OFFSET
    axes = ((0, 1, 0), (1, 0, 0), (0, 0, 1), (0, 1, 0), (0, 0, 1), (0, 1, 0), (0, 0, 1))
    offsets = (
        (sx, mirror * sy, sz),
        (0, 0, 0),
        (0, 0, 0),
        (0, 0, -UPPER_ARM_LENGTH),
        (0, 0, 0),
        (0, 0, -FOREARM_LENGTH),
        (0, 0, 0),
    )
    grey_sphere = _Shape("sphere", (ARM_RADIUS,), rgba=DARK_GREY_RGBA)
    shapes = (
        grey_sphere,
        _Shape("sphere", (ARM_RADIUS * 0.9,), rgba=LIGHT_GREY_RGBA),
        _Shape("cylinder", (ARM_RADIUS, UPPER_ARM_LENGTH - 0.02), (0, 0, -UPPER_ARM_LENGTH / 2), LIGHT_GREY_RGBA),
        grey_sphere,
        _Shape("cylinder", (ARM_RADIUS * 0.85, FOREARM_LENGTH - 0.02), (0, 0, -FOREARM_LENGTH / 2), WHITE_RGBA),
        _Shape("sphere", (WRIST_RADIUS,), rgba=DARK_GREY_RGBA),
        _Shape("cylinder", (0.025, 0.02), (0, 0, -0.01), DARK_GREY_RGBA),
    )
    parent = "torso"
    for suffix, axis, xyz, shape, mass in zip(ARM_JOINT_SUFFIXES, axes, offsets, shapes, ARM_LINK_MASSES, strict=True):
        low, high = JOINT_LIMITS[suffix]
        if side == "right" and suffix in ("shoulder_roll", "shoulder_yaw", "wrist_yaw", "wrist_roll"):
            low, high = -high, -low
        link = f"{side}_{suffix}_link"
        parts.append(_link(link, shape, mass))
        parts.append(_joint(f"{side}_{suffix}", "revolute", parent, link, xyz=xyz, axis=axis, limits=(low, high)))
        parent = link
    palm = f"{side}_palm"
    palm_z = -WRIST_TO_PALM
    parts.append(_link(palm, _Shape("box", PALM_SIZE, rgba=GRIPPER_RGBA), 0.25))
    parts.append(_joint(f"{side}_palm_mount", "fixed", parent, palm, xyz=(0, 0, palm_z)))
    width, thickness, length = FINGER_SIZE
    finger_root = -PALM_SIZE[2] / 2
    for suffix, sign in zip(FINGER_SUFFIXES, (1.0, -1.0), strict=True):
        finger = f"{side}_{suffix}_link"
        shape = _Shape("box", FINGER_SIZE, (0, sign * thickness / 2, -length / 2), GRIPPER_RGBA)
        parts.append(_link(finger, shape, 0.05))
        parts.append(
            _joint(
                f"{side}_{suffix}",
                "prismatic",
                palm,
                finger,
                xyz=(0, 0, finger_root),
                axis=(0, sign, 0),
                limits=(0.0, FINGER_TRAVEL),
                effort=20.0,
                velocity=0.3,
            )
        )
    # The gripper frame looks out through the fingertips: rotate the hand's -z onto the frame's +z.
    parts.append(_link(gripper_link(side)))
    parts.append(
        _joint(
            f"{side}_gripper_center_mount",
            "fixed",
            palm,
            gripper_link(side),
            xyz=(0, 0, finger_root - length + TOOL_INSET),
            rpy=(math.pi, 0, 0),
        )
    )
    return parts


def urdf() -> str:
    """The robot's URDF text."""
    parts = [
        '<?xml version="1.0"?>',
        '<robot name="torobo_like">',
        _link(BASE_LINK, _Shape("box", (0.30, 0.40, PEDESTAL_HEIGHT - 0.02), (-0.03, 0, (PEDESTAL_HEIGHT - 0.02) / 2),
                                  DARK_GREY_RGBA), 40.0),
        _link("torso_yaw_link", _Shape("cylinder", (0.09, 0.02), (0, 0, -0.01), LIGHT_GREY_RGBA), 2.0),
        _joint("torso_yaw", "revolute", "base_link", "torso_yaw_link", xyz=(0, 0, PEDESTAL_HEIGHT),
               axis=(0, 0, 1), limits=JOINT_LIMITS["torso_yaw"], effort=400.0, velocity=1.5),
        _link("torso", _Shape("box", TORSO_SIZE, (0, 0, TORSO_SIZE[2] / 2), WHITE_RGBA), 15.0),
        _joint("torso_pitch", "revolute", "torso_yaw_link", "torso", axis=(0, 1, 0),
               limits=JOINT_LIMITS["torso_pitch"], effort=400.0, velocity=1.5),
        _link("head", _Shape("sphere", (HEAD_RADIUS,), rgba=LIGHT_GREY_RGBA), 3.0),
        _joint("neck", "fixed", "torso", "head", xyz=HEAD_OFFSET),
        _link(HEAD_CAMERA_LINK, _Shape("box", (0.03, 0.10, 0.03), rgba=DARK_GREY_RGBA), 0.2),
        _joint("head_camera_mount", "fixed", "head", HEAD_CAMERA_LINK, xyz=HEAD_CAMERA_OFFSET,
               rpy=(0, HEAD_CAMERA_PITCH, 0)),
        _link(HEAD_CAMERA_OPTICAL_LINK),
        _joint("head_camera_optical_mount", "fixed", HEAD_CAMERA_LINK, HEAD_CAMERA_OPTICAL_LINK,
               rpy=(-math.pi / 2, 0, -math.pi / 2)),
    ]  # fmt: skip
    parts += _arm("left")
    parts += _arm("right")
    parts.append("</robot>")
    return "\n".join(parts) + "\n"


def write_urdf(directory: str | Path) -> Path:
    """Write :func:`urdf` to ``directory``; returns the file path."""
    path = Path(directory) / "torobo_like.urdf"
    path.write_text(urdf())
    return path
