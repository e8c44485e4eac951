"""Which windows ``af eval`` evaluates: the input's held-out windows, never the model's training windows.

The model file keeps a digest of each of its training windows (``extra["train_windows"]``, written by
``af train``). A trial of the input whose actor-view window is one of them is a training trial, and all its
windows (every viewpoint) are left out. A model file without the digests recognises only its whole training
set: the input's study training split, when it reproduces the model's ``data_sha256``.

Splits (``af eval --split``):

- None (the default): the input's test split, that is every window that is not of a training trial: the
  study's test split when the input is the model's own data set, all of it when it is separate test data.
  An input that holds nothing else is refused.
- ``"study"``: the study's test split of the input (as ``af train --split study`` drew it), refused where it
  holds training windows of the model.
- ``"test"``: every window of the input, refused where it holds training windows of the model.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np

from af_core.topics import ACTOR_VIEWPOINT
from af_predictor.dataset import TEST, Dataset, assign_splits

if TYPE_CHECKING:
    from af_predictor.modelfile import PredictorModel

SPLITS = ("study", "test")
"""The ``--split`` values of ``af eval``; None is the default above."""


class SelectionError(ValueError):
    """The options ask for windows that cannot be test data (the message says which and what to do)."""


@dataclass(frozen=True)
class Selection:
    """The windows to evaluate, out of ``total`` of the model's frame and source in the input; ``left_out``
    counts the others by reason; ``split`` says which split ``data`` is."""

    data: Dataset
    total: int
    left_out: dict[str, int]
    split: str

    def summary(self) -> str:
        """One line: ``evaluated N of M windows (split); left out: K (reason), ...``."""
        text = f"evaluated {len(self.data)} of {self.total} windows ({self.split})"
        if self.left_out:
            text += "; left out: " + ", ".join(f"{n} ({reason})" for reason, n in self.left_out.items())
        return text

    def to_json(self) -> dict:
        return {"evaluated": len(self.data), "input": self.total, "split": self.split, "left_out": self.left_out}


def study_splits(data: Dataset, split_seed: int) -> dict[int, str]:
    """The study's split of every trial of ``data`` as ``af train --split study`` drew it (``split_seed``): over
    every trial the input ran (``data.trials``), windows made or not, where the data set knows them."""
    trials = {int(t): (str(a), str(o)) for t, a, o in zip(data.trial_id, data.action, data.object, strict=True)}
    trials |= {int(t): (str(a), str(o)) for t, (a, o, _) in data.trials.items()}
    return assign_splits(trials, data.layout.study, seed=split_seed)


def study_test_mask(data: Dataset, split_seed: int) -> np.ndarray:
    """(N,) bool: the samples of ``data`` in the study's test split of its trials (``split_seed`` as trained)."""
    splits = study_splits(data, split_seed)
    return np.array([splits[int(t)] == TEST for t in data.trial_id], dtype=bool)


def training_mask(data: Dataset, model: PredictorModel, split_seed: int) -> np.ndarray | None:
    """(N,) bool: the samples of ``data`` that are of the model's training trials; None where the model cannot
    tell (no window digests, and the input's study training split is not its training set)."""
    actor = data.viewpoint_deg == ACTOR_VIEWPOINT
    digests = model.extra.get("train_windows")
    if digests is not None:
        known = set(digests)
        hits = [d in known for d in data.window_digests()]
        trained = np.unique(data.trial_id[np.array(hits, dtype=bool) & actor])
        return np.isin(data.trial_id, trained)
    study_train = ~study_test_mask(data, split_seed)
    if data.subset(study_train & actor).sha256() == model.data_sha256:
        return study_train
    return None


def select(
    data: Dataset, dropped: Mapping[str, int], model: PredictorModel, split: str | None, split_seed: int = 0
) -> Selection:
    """The windows of ``data`` (every sample of the input) to evaluate ``model`` on; ``dropped`` counts the input's
    windows that did not make a sample, by reason. Raises :class:`SelectionError` for an impossible request."""
    if split not in (None, *SPLITS):
        raise SelectionError(f"unknown split {split!r}: expected one of {', '.join(SPLITS)}")
    left_out = {str(reason): int(n) for reason, n in dropped.items() if n}
    total = len(data) + sum(left_out.values())
    trained = training_mask(data, model, split_seed)
    n_trained = 0 if trained is None else int(trained.sum())
    if split == "study":
        keep = study_test_mask(data, split_seed)
        clash = 0 if trained is None else int((keep & trained).sum())
        if clash:
            raise SelectionError(
                f"--split study: {clash} windows of the input's study test split are of the model's training "
                "trials (it was trained on another split): leave --split out to evaluate the held-out windows"
            )
        label, reason = "the study's test split, --split study", "the study's training split"
    elif split == "test":
        if n_trained:
            raise SelectionError(
                f"--split test: {n_trained} windows of the input are of the model's training trials: leave "
                "--split out to evaluate the other windows"
            )
        keep = np.ones(len(data), dtype=bool)
        label, reason = "the whole input, --split test", ""
    elif trained is None:
        keep = np.ones(len(data), dtype=bool)
        label = "the whole input: the model file does not list its training windows and these are not its data set"
        reason = ""
    else:
        keep = ~trained
        if not keep.any():
            raise SelectionError(
                f"the input is the model's training data ({n_trained} windows): there is nothing held out to "
                "evaluate; pass its test bags"
            )
        label = (
            "the input's test split: every trial the model was not trained on"
            if n_trained
            else "the whole input: none of it is the model's training data"
        )
        reason = "the model's training trials"
    if (~keep).any():
        left_out[reason] = int((~keep).sum())
    if not keep.any():
        raise SelectionError(f"no test windows in the input ({label})")
    # The trials that ran but are not test data leave the count of trials too (accuracy over all trials).
    excluded = set(np.unique(data.trial_id[~keep]).tolist())
    if split == "study":
        excluded |= {t for t, part in study_splits(data, split_seed).items() if part != TEST}
    held_out = replace(data.subset(keep), trials={t: v for t, v in data.trials.items() if t not in excluded})
    return Selection(held_out, total, left_out, label)
