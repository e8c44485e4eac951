"""What ``af eval`` evaluates: the input's held-out windows, counted, never the model's training windows."""

from __future__ import annotations

from collections import Counter
from types import SimpleNamespace

import numpy as np
import pytest

from af_predictor.dataset import Record, build_dataset
from af_predictor.held_out import SelectionError, select
from af_predictor.layout import study_layout

LAYOUT = study_layout("multi")
VIEWPOINTS = (0, 90, 180)


def records(first_id: int, trials_per_group: int, seed: int) -> list[Record]:
    """Trials of two actions on one object, each seen from VIEWPOINTS, with random windows."""
    rng = np.random.default_rng(seed)
    out, trial_id = [], first_id
    for action in ("push", "move_away"):
        for _ in range(trials_per_group):
            for viewpoint in VIEWPOINTS:
                hand, effect = rng.normal(size=(5, 3)), rng.normal(size=3)
                out.append(Record(trial_id, viewpoint, "af", "sim", action, "sphere", hand, effect, -90.0, np.zeros(3)))
            trial_id += 1
    return out


def dataset(recs, split="test"):
    return build_dataset(recs, LAYOUT, "af", "sim", 0, split)


def model_trained_on(recs, split: str, digests: bool = True):
    """A stand-in for a model file: what af train records of the training windows of ``recs`` split by ``split``."""
    train = dataset(recs, split).training()
    extra = {"train_windows": train.window_digests()} if digests else {}
    return SimpleNamespace(extra=extra, data_sha256=train.sha256())


def test_own_data_set_gives_its_study_test_split():
    own = records(1, 10, seed=1)  # multi study: the first 2 of 10 trials per group are test trials
    model = model_trained_on(own, "study")
    chosen = select(dataset(own), Counter({"non-finite window": 4}), model, None)
    assert set(chosen.data.trial_id) == {1, 2, 11, 12}
    assert (len(chosen.data), chosen.total) == (12, 64)
    assert chosen.left_out == {"non-finite window": 4, "the model's training trials": 48}
    assert chosen.summary().startswith("evaluated 12 of 64 windows (the input's test split")


def test_separate_test_bags_are_evaluated_whole():
    model = model_trained_on(records(1, 10, seed=1), "train")
    test = records(21, 3, seed=2)
    chosen = select(dataset(test), Counter(), model, None)
    assert (len(chosen.data), chosen.total, chosen.left_out) == (18, 18, {})
    assert chosen.summary() == "evaluated 18 of 18 windows (the whole input: none of it is the model's training data)"
    # what the README's command did before: the study split of test bags, a third of them, now only on request
    study = select(dataset(test), Counter(), model, "study")
    assert (len(study.data), study.left_out) == (6, {"the study's training split": 12})


def test_training_and_test_bags_together_leave_out_exactly_the_training_trials():
    train, test = records(1, 10, seed=1), records(21, 3, seed=2)
    model = model_trained_on(train, "train")
    chosen = select(dataset(train + test), Counter(), model, None)
    assert set(chosen.data.trial_id) == set(range(21, 27))
    assert chosen.left_out == {"the model's training trials": 60}


def test_requests_that_would_evaluate_training_windows_are_refused():
    train, test = records(1, 10, seed=1), records(21, 3, seed=2)
    model = model_trained_on(train, "train")
    with pytest.raises(SelectionError, match="--split test: 60 windows"):
        select(dataset(train + test), Counter(), model, "test")
    with pytest.raises(SelectionError, match="nothing held out"):
        select(dataset(train), Counter(), model, None)
    with pytest.raises(SelectionError, match="--split study"):
        select(dataset(train), Counter(), model, "study")


def test_a_model_without_window_digests_falls_back_on_its_data_digest():
    own = records(1, 10, seed=1)
    old = model_trained_on(own, "study", digests=False)
    assert len(select(dataset(own), Counter(), old, None).data) == 12
    whole = select(dataset(records(21, 3, seed=2)), Counter(), old, None)
    assert len(whole.data) == 18 and "does not list its training windows" in whole.split


def test_the_trials_counted_against_are_the_held_out_trials_only():
    # The model's own data set, with two trials whose window was never made (ids 40, 41): the accuracy over all
    # trials must count the test trials that ran (windows made or not), never the model's training trials.
    own = records(1, 10, seed=1)
    ran = {r.trial_id: (r.action, r.object_type) for r in own} | {40: ("push", "sphere"), 41: ("move_away", "sphere")}
    train = build_dataset(own, LAYOUT, "af", "sim", 0, "study", ran, VIEWPOINTS).training()
    model = SimpleNamespace(extra={"train_windows": train.window_digests()}, data_sha256=train.sha256())
    data = build_dataset(own, LAYOUT, "af", "sim", 0, "test", ran, VIEWPOINTS)
    chosen = select(data, Counter(), model, None)
    assert set(chosen.data.trials) == {1, 2, 11, 12, 40, 41}
    study = select(build_dataset(own, LAYOUT, "af", "sim", 0, "test", ran, VIEWPOINTS), Counter(), model, "study")
    tests_drawn = {t for t, (_, _, part) in build_dataset(own, LAYOUT, "af", "sim", 0, "study", ran).trials.items()
                   if part == "test"}  # fmt: skip
    assert set(study.data.trials) == tests_drawn
