"""Bags and trial files give the same records: the bag adapter (FrameWindow + TrialEvent) agrees with the
offline path through af_frame, effect rotation included."""

from __future__ import annotations

import json

import numpy as np
import pytest

from af_predictor.sources import records_from_bags, records_from_trials
from helpers import trial_dicts, write_bag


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
