"""Properties of the Action Frame and the egocentric frame that hold for any reach (hypothesis)."""

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from af_frame import (
    NoEntryError,
    action_frame,
    egocentric_frame,
    observer_rotation,
    observer_views,
    vicinity_entry,
    window,
)

MIN_SPEED = 0.01  # the library default, m/s


def rotation_z(angle_rad: float) -> np.ndarray:
    c, s = np.cos(angle_rad), np.sin(angle_rad)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


@st.composite
def points_around(draw, obj, r_min, r_max):
    direction = draw(arrays(float, 3, elements=st.floats(-1.0, 1.0)))
    norm = np.linalg.norm(direction)
    assume(norm > 0.1)
    return obj + draw(st.floats(r_min, r_max)) * direction / norm


@st.composite
def reaches(draw):
    """(hand (T, 3), obj (3,), dt): samples outside the 20 cm vicinity, then an entry at least 1 cm inside it (so
    rounding cannot move the entry), then at least four more samples anywhere; the entry step moves at least
    1 mm horizontally and faster than the AF's minimum speed."""
    obj = draw(arrays(float, 3, elements=st.floats(-2.0, 2.0)))
    before = [draw(points_around(obj, 0.21, 0.8)) for _ in range(draw(st.integers(1, 6)))]
    entry = draw(points_around(obj, 0.0, 0.19))
    after = [draw(points_around(obj, 0.0, 0.8)) for _ in range(draw(st.integers(4, 8)))]
    dt = draw(st.floats(0.01, 0.2))
    step = entry - before[-1]
    assume(np.hypot(step[0], step[1]) > max(1e-3, 2 * MIN_SPEED * dt))
    return np.array([*before, entry, *after]), obj, dt


angles_rad = st.floats(-4 * np.pi, 4 * np.pi)
shifts = arrays(float, 3, elements=st.floats(-5.0, 5.0))


@settings(deadline=None)
@given(reaches(), angles_rad, shifts)
def test_af_window_is_invariant_to_rotation_about_z_and_translation(reach, angle, shift):
    hand, obj, dt = reach
    rotation = rotation_z(angle)
    moved_hand, moved_obj = hand @ rotation.T + shift, rotation @ obj + shift

    original = window(hand, obj, action_frame(hand, obj, dt))
    moved = window(moved_hand, moved_obj, action_frame(moved_hand, moved_obj, dt))

    assert moved.entry_index == original.entry_index
    np.testing.assert_allclose(moved.points, original.points, rtol=0, atol=1e-9)


@settings(deadline=None)
@given(reaches(), st.floats(-360.0, 360.0))
def test_ef_window_of_observer_at_phi_is_actor_ef_window_rotated_by_minus_phi(reach, phi):
    """With ``w_0`` the (5, 3) EF window of the actor and ``w_phi`` the EF window of the observer at viewpoint
    ``phi`` (data rotated about the vertical line through the object, expressed in the observer's own levelled
    frame), every sample satisfies ``w_phi[k] = R_z(-phi) @ w_0[k]``: the same vectors from the object to the
    hand, turned clockwise by ``phi`` seen from above. Building the EF from the actor's data with
    ``observer_rotation(phi)`` gives the same window."""
    hand, obj, _ = reach
    actor = window(hand, obj, egocentric_frame(np.eye(3), obj))
    view = observer_views(hand, obj, [phi])[phi]
    observer = window(view.hand, view.obj, egocentric_frame(np.eye(3), view.obj))
    from_actor_data = window(hand, obj, egocentric_frame(observer_rotation(phi), obj))

    expected = actor.points @ rotation_z(np.radians(-phi)).T
    np.testing.assert_allclose(observer.points, expected, rtol=0, atol=1e-9)
    np.testing.assert_allclose(from_actor_data.points, expected, rtol=0, atol=1e-9)
    assert observer.entry_index == actor.entry_index


@settings(deadline=None)
@given(reaches())
def test_action_frame_is_orthonormal_right_handed_with_x_along_the_horizontal_entry_velocity(reach):
    hand, obj, dt = reach
    frame = action_frame(hand, obj, dt)
    rotation = frame.rotation
    np.testing.assert_allclose(rotation @ rotation.T, np.eye(3), rtol=0, atol=1e-12)
    assert np.linalg.det(rotation) == pytest.approx(1.0, abs=1e-12)
    np.testing.assert_allclose(np.cross(frame.x_axis, frame.y_axis), frame.z_axis, atol=1e-12)
    np.testing.assert_array_equal(frame.z_axis, [0.0, 0.0, 1.0])
    entry = frame.entry_index
    velocity = (hand[entry] - hand[entry - 1]) / dt
    horizontal = velocity * [1.0, 1.0, 0.0]
    np.testing.assert_allclose(frame.x_axis, horizontal / np.linalg.norm(horizontal), atol=1e-12)
    np.testing.assert_array_equal(frame.origin, obj)


@st.composite
def distant_trajectories(draw):
    """(hand (T, 3), obj (3,)) whose valid samples all stay more than 20 cm from the object; up to three samples
    are missing (NaN rows, whose distance is NaN and must not count as an entry)."""
    obj = draw(arrays(float, 3, elements=st.floats(-2.0, 2.0)))
    hand = [draw(points_around(obj, 0.2001, 2.0)) for _ in range(draw(st.integers(1, 20)))]
    for index in draw(st.lists(st.integers(0, len(hand) - 1), max_size=3)):
        hand[index] = np.full(3, np.nan)
    return np.array(hand), obj


@settings(deadline=None)
@given(distant_trajectories())
def test_a_hand_that_never_comes_within_20_cm_raises_no_entry_error(trajectory):
    hand, obj = trajectory
    with pytest.raises(NoEntryError, match="never"):
        vicinity_entry(hand, obj, 0.20)
    with pytest.raises(NoEntryError):
        action_frame(hand, obj, 0.1)
    with pytest.raises(NoEntryError):
        window(hand, obj, egocentric_frame(np.eye(3), obj))
