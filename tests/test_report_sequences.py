"""The sample action sequences of the report (thesis figures 28-31): one trial per action from a tiny recorded bag,
as the actor and the observer at 90 degrees saw it, drawn into ``figures/sequences_<action>.png``."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from af_core import topics
from af_experiment.report import StudyBags, sequence_lines, sequences

TRIALS = [(1, "push", "sphere"), (2, "push", "vertical_cylinder"), (3, "bring_left", "sphere")]
TICKS = 12


def observed(trial_id: int, viewpoint: int) -> tuple[np.ndarray, np.ndarray]:
    """The gripper path (TICKS, 3) and the object (3,) observer ``viewpoint`` sees in trial ``trial_id``."""
    a = np.radians(viewpoint)
    rot = np.array([[np.cos(a), np.sin(a), 0], [-np.sin(a), np.cos(a), 0], [0, 0, 1]])
    hand = np.linspace([0.2, 0.1 * trial_id, 0.3], [0.47, 0.0, 0.08], TICKS)
    return (hand - [1.0, 0, 0]) @ rot.T, rot @ ([0.47, 0.0, 0.06] - np.array([1.0, 0, 0]))


def write_sequence_bag(path: Path) -> None:
    """Detections (sim and depth sources) and EF windows of observers 0, 90 and 180, and the END events."""
    from geometry_msgs.msg import Point, Vector3
    from rclpy.serialization import serialize_message

    from af_bag.writer import BagWriter
    from af_msgs.msg import Detection, FrameWindow, TrialEvent

    with BagWriter(path) as bag:
        bag.add_topic(topics.TRIAL_EVENTS, "af_msgs/msg/TrialEvent")
        for k in (0, 90, 180):
            bag.add_topic(topics.observer_topic(k, "detections"), "af_msgs/msg/Detection")
            bag.add_topic(topics.observer_topic(k, "window"), "af_msgs/msg/FrameWindow")
        t = 0
        for trial_id, action, obj in TRIALS:
            for k in (0, 90, 180):
                hand, centre = observed(trial_id, k)
                for tick, p in enumerate(hand, start=1):
                    for source, shift in (("sim", 0.0), ("depth", 0.5)):
                        msg = Detection(tick=tick, trial_id=trial_id, viewpoint_deg=k, source=source)
                        msg.hand = Point(x=p[0] + shift, y=p[1], z=p[2])
                        msg.object = Point(x=centre[0], y=centre[1], z=centre[2])
                        msg.hand_visible = msg.object_visible = True
                        t += 1
                        bag.write(topics.observer_topic(k, "detections"), serialize_message(msg), t)
                window = FrameWindow(trial_id=trial_id, viewpoint_deg=k, frame_kind="ef", source="sim")
                # EF axes turned by 90 degrees about z, so that the test sees them undone
                window.x_axis, window.y_axis, window.z_axis = Vector3(y=1.0), Vector3(x=-1.0), Vector3(z=1.0)
                window.origin = Point(x=centre[0], y=centre[1], z=centre[2])
                local = (hand[5:10] - centre) @ np.array([[0, 1, 0], [-1, 0, 0], [0, 0, 1]]).T
                window.hand = [Point(x=x, y=y, z=z) for x, y, z in local]
                t += 1
                bag.write(topics.observer_topic(k, "window"), serialize_message(window), t)
            end = TrialEvent(event=TrialEvent.END, trial_id=trial_id, study="multi", setting="fixed")
            end.action, end.object_type = action, obj
            t += 1
            bag.write(topics.TRIAL_EVENTS, serialize_message(end), t)


@pytest.fixture(scope="module")
def bag(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("sequences") / "test-000"
    write_sequence_bag(path)
    return path


def test_one_trial_per_action_the_vertical_cylinder_first_as_0_and_90_degrees_saw_it(bag):
    found = {s["action"]: s for s in sequences(StudyBags.load([bag]))}
    assert sorted(found) == ["bring_left", "push"]
    push = found["push"]
    assert (push["trial_id"], push["object"]) == (2, "vertical_cylinder")  # the thesis's object, not the first
    assert sorted(push["views"]) == [0, 90]
    for k in (0, 90):
        hand, centre = observed(2, k)
        view = push["views"][k]
        np.testing.assert_allclose(view["hand"], hand)  # the simulator source's, in tick order
        np.testing.assert_allclose(view["object"], np.repeat([centre], TICKS, axis=0))
        np.testing.assert_allclose(view["window"], hand[5:10], atol=1e-12)  # back in the observer's frame


def test_the_figures_are_written_under_plain_names_and_named_in_the_report(bag, tmp_path):
    lines = sequence_lines(StudyBags.load([bag]), tmp_path)
    for action in ("push", "bring_left"):
        png = tmp_path / "figures" / f"sequences_{action}.png"
        assert png.is_file() and png.with_suffix(".svg").is_file() and png.with_suffix(".pdf").is_file()
        assert f"![{action}](figures/sequences_{action}.png)" in lines


def test_bags_without_those_viewpoints_give_no_section(tmp_path):
    from af_bag.writer import BagWriter

    with BagWriter(tmp_path / "empty") as writer:
        writer.add_topic(topics.TRIAL_EVENTS, "af_msgs/msg/TrialEvent")
    empty = StudyBags.load([tmp_path / "empty"])
    assert sequences(empty) == [] and sequence_lines(empty, tmp_path) == []
