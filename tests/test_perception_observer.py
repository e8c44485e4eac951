"""The one ObserverDetector: on the frames of recorded trials it gives the detections the detector node and the
offline pipeline gave before they shared it, and it keeps the object memory per trial.

``data/observer_detections.json`` holds what ``perceive_trial`` returned for the cases of :data:`CASES` before
the per-frame steps moved into :class:`ObserverDetector` (rendered af_sim trials, ideal and kinect depth, the
model and the thesis detector); the test renders the same frames and compares every detection to 1e-6.
"""

import json
from pathlib import Path

import numpy as np
import pytest

from af_perception.camera import kinect
from af_perception.detector import Detection
from af_perception.observer_detector import PERCEPTIONS, ObserverDetector, check_perception
from af_perception.pipeline import perceive_trial
from af_perception.scene import SimScene
from af_sim.trial import TrialRunner, make_trial_spec

RECORDED = json.loads((Path(__file__).parent / "data" / "observer_detections.json").read_text())
FIELDS = ("hand", "object", "hand_visible", "object_visible", "hand_pixels", "object_pixels")


@pytest.fixture(scope="module")
def scene():
    with SimScene("multi") as scene:
        yield scene


def _rows(values) -> np.ndarray:
    return np.array([[np.nan] * 3 if row is None else row for row in values], dtype=float)


@pytest.mark.parametrize("case", RECORDED, ids=lambda c: f"{c['action']}-{c['object']}-{c['perception']}-{c['sensor']}")
def test_the_same_detections_for_the_same_frames(scene, case):
    spec = make_trial_spec(
        case["action"], case["object"], study="multi", setting="fixed", angle_deg=case["angle_deg"], seed=case["seed"]
    )
    with TrialRunner() as runner:
        result = runner.run(spec)
    viewpoints = [view["viewpoint_deg"] for view in case["views"]]
    views = perceive_trial(scene, result, viewpoints, "depth", perception=case["perception"], sensor=case["sensor"])
    for recorded in case["views"]:
        now = views[recorded["viewpoint_deg"]].to_json()
        for name in ("hand", "object"):
            np.testing.assert_allclose(_rows(now[name]), _rows(recorded[name]), atol=1e-6, rtol=0, err_msg=name)
        for name in FIELDS[2:]:
            assert now[name] == recorded[name], (recorded["viewpoint_deg"], name)


def _frame(object_seen: bool) -> tuple[np.ndarray, np.ndarray]:
    """A 64 x 48 frame 1 m deep: a red square in the middle when ``object_seen``, else nothing to see."""
    rgb = np.full((48, 64, 3), 128, np.uint8)
    depth = np.ones((48, 64), np.float32)
    if object_seen:
        rgb[20:28, 28:36] = (220, 10, 10)
    return rgb, depth


def test_the_object_memory_lasts_its_time_within_a_trial_and_no_longer():
    from af_perception.geometry import Pose

    camera, pose = kinect(10), Pose(np.zeros(3), np.array([[0.0, 0, 1], [-1, 0, 0], [0, -1, 0]]))
    detector = ObserverDetector("multi", memory_s=1.0)
    seen = detector.detect(*_frame(True), camera, pose, 0.0, trial_id=3, object_type="sphere")
    assert isinstance(seen["object"], Detection) and seen["object"].visible
    detector.detect(*_frame(False), camera, pose, 0.5, trial_id=3, object_type="sphere")
    np.testing.assert_allclose(detector.memory.recall(0.5), seen["object"].position)
    assert detector.memory.recall(1.5) is None  # older than memory_s
    detector.detect(*_frame(False), camera, pose, 0.6, trial_id=4, object_type="sphere")
    assert detector.memory.recall(0.6) is None  # a new trial forgets the object


def test_targets_follow_the_object_type_unless_the_shape_is_fixed():
    from af_perception.shapes import ShapePrior

    detector = ObserverDetector("multi")
    assert detector.targets("sphere")[1].prior.kind == "sphere"
    assert detector.targets(None)[1].prior == ShapePrior()
    with pytest.raises(ValueError, match="cube"):
        detector.targets("cube")
    fixed = ObserverDetector("multi", object_shape=ShapePrior("vertical_cylinder", 0.03, 0.13))
    assert fixed.targets("sphere")[1].prior.kind == "vertical_cylinder"
    assert [check_perception(p) for p in PERCEPTIONS] == list(PERCEPTIONS)
    with pytest.raises(ValueError, match="perception must be one of model, thesis, got 'blob'"):
        ObserverDetector(perception="blob")
