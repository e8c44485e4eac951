"""Error tables from recorded messages (af_perception.errors.table_from_messages), on hand-made messages."""

from types import SimpleNamespace as Msg

import numpy as np
import pytest

from af_core.topics import REPORT_AXIS_DEG
from af_core.trial_events import END
from af_perception.errors import table_from_messages
from af_perception.geometry import ObserverGeometry, Pose


def _point(x, y, z):
    return Msg(x=x, y=y, z=z)


def _state(trial_id: int, tick: int, hand, obj):
    return Msg(
        trial_id=trial_id, tick=tick, gripper_pose=Msg(position=_point(*hand)), object_pose=Msg(position=_point(*obj))
    )


def _detection(trial_id: int, tick: int, viewpoint: int, hand, obj, source="depth", hand_visible=True):
    return Msg(
        trial_id=trial_id,
        tick=tick,
        viewpoint_deg=viewpoint,
        source=source,
        hand=_point(*hand),
        hand_visible=hand_visible,
        object=_point(*obj),
        object_visible=True,
    )


@pytest.fixture
def geometry():
    return ObserverGeometry(Pose(np.array([0.0, 0.0, 1.5]), np.eye(3)), np.array([0.5, 0.0, 1.0]))


def test_each_detection_is_measured_against_its_own_trials_world_state(geometry):
    # Two graph runs both count ticks from 1: trial 1 and trial 31 each have a tick 1, at different places.
    states = [_state(1, 1, (0.3, 0.1, 1.1), (0.5, 0.0, 1.0)), _state(31, 1, (0.2, -0.2, 1.2), (0.5, 0.0, 1.0))]
    events = [
        Msg(event=END, trial_id=1, object_type="sphere", action="push"),
        Msg(event=END, trial_id=31, object_type="sphere", action="bring_left"),
    ]
    detections = []
    for state in states:
        hand, obj = geometry.world_to_observer(
            np.array([[p.x, p.y, p.z] for p in (state.gripper_pose.position, state.object_pose.position)]), 90
        )
        hand = hand + [0.0, 0.0, 0.02]  # 2 cm off, straight up
        detections.append(_detection(state.trial_id, state.tick, 90, hand, obj))
    detections.append(_detection(1, 1, 90, (9.0, 9.0, 9.0), (9.0, 9.0, 9.0), source="sim"))  # not measured
    detections.append(_detection(31, 1, 90, (0.0, 0.0, 0.0), obj, hand_visible=False))
    cells = table_from_messages(states, detections, events, geometry).to_dict()["sphere"]
    i = REPORT_AXIS_DEG.index(90)
    assert cells["gripper"]["push"]["mean"][i] == pytest.approx(2.0)
    assert cells["gripper"]["bring_left"]["mean"][i] == pytest.approx(2.0)
    assert cells["gripper"]["bring_left"]["unseen"][i] == pytest.approx(0.5)
    assert cells["object"]["push"]["mean"][i] == pytest.approx(0.0, abs=1e-9)
    assert cells["object"]["push"]["samples"][i] == 1 and cells["object"]["push"]["samples"][0] == 0
