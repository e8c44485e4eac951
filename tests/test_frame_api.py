"""The frame API's contract: shapes, clear errors, effects, and no ROS in the library."""

import subprocess
import sys

import numpy as np
import pytest

from af_frame import (
    DegenerateVelocityError,
    Frame,
    FrameError,
    action_frame,
    effect_in_frame,
    egocentric_frame,
    observer_rotation,
    window,
)

OBJ = np.array([0.47, 0.0, 1.08])
# Straight along +y at 5 cm per sample (0.1 s), 2 cm above the object: enters the 20 cm vicinity at sample 3.
REACH = OBJ + np.array([[0.0, -0.32 + 0.05 * i, 0.02] for i in range(12)])


def test_action_frame_of_a_reach_along_plus_y():
    frame = action_frame(REACH, OBJ, 0.1)
    assert frame.kind == "af" and frame.entry_index == 3
    np.testing.assert_allclose(frame.rotation, [[0, 1, 0], [-1, 0, 0], [0, 0, 1]], atol=1e-12)
    points = window(REACH, OBJ, frame).points
    np.testing.assert_allclose(points[:, 0], [-0.17, -0.12, -0.07, -0.02, 0.03], atol=1e-12)  # along the motion
    np.testing.assert_allclose(points[:, 1:], np.tile([0.0, 0.02], (5, 1)), atol=1e-12)


def test_effect_in_frame_rotates_without_translating():
    frame = action_frame(REACH, OBJ, 0.1)
    effect = effect_in_frame(OBJ, OBJ + [0.0, 0.1, 0.0], frame)  # pushed 10 cm along the motion
    np.testing.assert_allclose(effect, [0.1, 0.0, 0.0], atol=1e-12)


@pytest.mark.parametrize(
    ("hand", "obj", "dt", "message"),
    [
        (REACH[:, :2], OBJ, 0.1, r"hand must have shape \(T, 3\)"),
        (REACH, OBJ[:2], 0.1, r"obj must have shape \(3,\)"),
        (REACH, OBJ, 0.0, "dt must be a finite number > 0 s"),
        (np.where(np.arange(12)[:, None] == 5, np.inf, REACH), OBJ, 0.1, "infinite values"),
    ],
)
def test_bad_inputs_name_the_input_and_the_expectation(hand, obj, dt, message):
    with pytest.raises(FrameError, match=message):
        action_frame(hand, obj, dt)


def test_a_vertical_entry_or_an_entry_at_the_first_sample_has_no_af_direction():
    vertical = OBJ + np.array([[0.0, 0.0, 0.4 - 0.05 * i] for i in range(10)])
    with pytest.raises(DegenerateVelocityError, match="horizontal hand speed"):
        action_frame(vertical, OBJ, 0.1)
    with pytest.raises(DegenerateVelocityError, match="first sample"):
        action_frame(REACH[3:], OBJ, 0.1)


def test_a_window_with_another_vicinity_than_its_frame_is_refused():
    frame = action_frame(REACH, OBJ, 0.1, vicinity=0.20)
    with pytest.raises(FrameError, match="same vicinity"):
        window(REACH, OBJ, frame, vicinity=0.10)


def test_egocentric_frame_needs_a_levelled_observer_and_frames_a_proper_rotation():
    frame = egocentric_frame(observer_rotation(30), OBJ)
    assert frame.kind == "ef" and frame.entry_index is None
    tilted = observer_rotation(30) @ np.array(
        [[1, 0, 0], [0, np.cos(0.3), -np.sin(0.3)], [0, np.sin(0.3), np.cos(0.3)]]
    )
    with pytest.raises(FrameError, match="levelled"):
        egocentric_frame(tilted, OBJ)
    with pytest.raises(FrameError, match="right-handed"):
        Frame(origin=OBJ, rotation=np.diag([1.0, -1.0, 1.0]), kind="ef")
    with pytest.raises(FrameError, match="kind"):
        Frame(origin=OBJ, rotation=np.eye(3), kind="world")
    with pytest.raises(ValueError, match="read-only"):
        frame.origin[0] = 0.0


def test_the_library_imports_without_ros():
    code = (
        "import sys, af_frame, af_frame.assembly, af_frame.synthetic; "
        "print(sorted(m for m in sys.modules if m.split('.')[0] in ('rclpy', 'af_msgs')))"
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == "[]"
