"""Bags and trial files give the same records: the bag adapter (FrameWindow + TrialEvent) agrees with the
offline path through af_frame, effect rotation included."""

from __future__ import annotations

import json

import numpy as np
import pytest

from af_frame import observers, windows
from af_frame.synthetic import reach_trajectory
from af_predictor.sources import records_from_bags, records_from_trials

OBJECT = np.array([0.47, 0.0, 1.08])
TRIALS = [("push", -80.0, (0.10, 0.02, 0.0)), ("poke", -100.0, (0.03, -0.01, -0.02))]


def trial_dicts() -> list[dict]:
    trials = []
    for trial_id, (action, angle, effect) in enumerate(TRIALS, start=1):
        hand = reach_trajectory(OBJECT, heading_deg=angle + 180.0)
        trials.append(
            {
                "trial_id": trial_id, "study": "single", "setting": "fixed", "action": action,
                "object": "vertical_cylinder", "angle_deg": angle, "sample_period": 1 / 16, "hand": hand.tolist(),
                "object_initial": OBJECT.tolist(), "object_final": (OBJECT + effect).tolist(),
            }
        )  # fmt: skip
    return trials


def write_bag(path, trials: list[dict]) -> None:
    from geometry_msgs.msg import Point, Vector3
    from rclpy.serialization import serialize_message

    from af_bag.writer import BagWriter
    from af_core import topics
    from af_msgs.msg import FrameWindow, TrialEvent

    with BagWriter(path) as bag:
        bag.add_topic(topics.TRIAL_EVENTS, "af_msgs/msg/TrialEvent")
        for k in topics.VIEWPOINTS_DEG:
            bag.add_topic(topics.observer_topic(k, "window"), "af_msgs/msg/FrameWindow")
        t = 0
        for trial in trials:
            hand, initial = np.array(trial["hand"]), np.array(trial["object_initial"])
            for k, view in observers.observer_views(hand, initial).items():
                both = windows.frame_windows(view.hand, view.obj, trial["sample_period"])
                for kind in ("af", "ef"):
                    w = getattr(both, kind)
                    msg = FrameWindow(trial_id=trial["trial_id"], viewpoint_deg=k, frame_kind=kind, source="sim")
                    msg.object_type = trial["object"]
                    msg.hand = [Point(x=x, y=y, z=z) for x, y, z in w.points]
                    msg.x_axis, msg.y_axis, msg.z_axis = (Vector3(x=a[0], y=a[1], z=a[2]) for a in w.frame.rotation)
                    t += 1
                    bag.write(topics.observer_topic(k, "window"), serialize_message(msg), t)
            end = TrialEvent(event=TrialEvent.END, trial_id=trial["trial_id"], study="single", setting="fixed")
            end.action, end.object_type, end.action_angle_deg = trial["action"], trial["object"], trial["angle_deg"]
            p = end.object_initial_pose.position
            p.x, p.y, p.z = trial["object_initial"]
            end.effect.x, end.effect.y, end.effect.z = np.subtract(trial["object_final"], trial["object_initial"])
            t += 1
            bag.write(topics.TRIAL_EVENTS, serialize_message(end), t)


@pytest.mark.parametrize("frame", ["af", "ef"])
def test_bag_and_trial_file_give_the_same_records(tmp_path, frame):
    trials = trial_dicts()
    path = tmp_path / "trials.jsonl"
    path.write_text("".join(json.dumps(t) + "\n" for t in trials))
    write_bag(tmp_path / "bag", trials)
    from_file, from_bag = records_from_trials(path, frame), records_from_bags([tmp_path / "bag"], frame, "sim")
    assert from_bag.studies == {"single"} and from_bag.settings == {"fixed"} and not from_bag.dropped
    # Every trial that ran and every observer that watched, what an accuracy over all trials counts against.
    ran = {i: (t["action"], t["object"]) for i, t in enumerate(trials, start=1)}
    assert from_bag.trials == from_file.trials == ran
    assert from_bag.observers == {int(r.viewpoint_deg) for r in from_bag.records} and len(from_bag.observers) > 1
    key = lambda r: (r.trial_id, r.viewpoint_deg)  # noqa: E731
    expected, got = sorted(from_file.records, key=key), sorted(from_bag.records, key=key)
    assert [key(r) for r in got] == [key(r) for r in expected] and len(got) == 24
    for a, b in zip(expected, got, strict=True):
        assert (a.action, a.object_type, a.angle_deg, a.frame_kind) == (b.action, b.object_type, b.angle_deg, frame)
        np.testing.assert_allclose(b.hand, a.hand, atol=1e-12)
        np.testing.assert_allclose(b.effect, a.effect, atol=1e-12)
        np.testing.assert_allclose(b.object_position, a.object_position, atol=1e-12)
    af_effects = {r.viewpoint_deg: r.effect for r in got if r.trial_id == 1}
    if frame == "af":  # the effect seen in the Action Frame is the same from every viewpoint
        np.testing.assert_allclose(af_effects[180], af_effects[0], atol=1e-9)
    else:  # in the egocentric frame it turns with the observer
        np.testing.assert_allclose(af_effects[180][:2], -af_effects[0][:2], atol=1e-9)
