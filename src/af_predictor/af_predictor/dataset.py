"""Data sets for the predictive network: per-trial, per-viewpoint records turned into input/output arrays.

A record is what one observer saw of one trial (a hand window in a frame) joined with the trial's ground
truth. Targets follow the thesis (4.6): the effect is expressed in the window's own frame (so the network
predicts what it would see happen), while the action angle and the object's initial position are parameters
of the actor's action and stay in the world frame for every observer (the observer predicts the actor's
parameters, as the actor itself would have chosen them).
"""

from __future__ import annotations

import hashlib
from collections import Counter, defaultdict
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from af_core.topics import ACTOR_VIEWPOINT
from af_core.trial_events import END
from af_frame import observers
from af_predictor.kinds import FRAME_KINDS
from af_predictor.layout import Layout

TRAIN, TEST = "train", "test"
STUDY_SPLIT = "study"
SPLITS = (STUDY_SPLIT, TRAIN, TEST)
"""How a data set's trials are split: as the study prescribes, or every trial in the training or the test split."""
TEST_FRACTION = 0.2


@dataclass(frozen=True)
class Record:
    """One observer's view of one trial with its ground truth.

    ``hand`` (W, 3) metres and ``effect`` (3,) metres are in the window's frame; ``object_position`` (3,)
    metres is the object's initial position in the world frame; ``angle_deg`` is the action angle.
    """

    trial_id: int
    viewpoint_deg: int
    frame_kind: str
    source: str
    action: str
    object_type: str
    hand: np.ndarray
    effect: np.ndarray
    angle_deg: float
    object_position: np.ndarray


@dataclass(frozen=True)
class Dataset:
    """Network inputs ``X`` (N, n_inputs) and targets ``Y`` (N, n_outputs), float32, with per-sample metadata.

    ``trial_id``, ``viewpoint_deg`` (N,) int64; ``action``, ``object``, ``split`` (N,) str arrays. ``trials``
    holds every trial the input ran, its window made or not, as {trial_id: (action, object, split)}, and
    ``observers`` the viewpoints (degrees) it was watched from: what an accuracy over all trials counts against.
    """

    layout: Layout
    frame: str
    source: str
    X: np.ndarray
    Y: np.ndarray
    trial_id: np.ndarray
    viewpoint_deg: np.ndarray
    action: np.ndarray
    object: np.ndarray
    split: np.ndarray
    trials: Mapping[int, tuple[str, str, str]] = field(default_factory=dict)
    observers: tuple[int, ...] = ()
    effect_targets: str = "simulator"
    """Where the effect targets come from: ``perception`` (perceived object positions) or ``simulator``."""

    def __len__(self) -> int:
        return len(self.X)

    def subset(self, mask: np.ndarray) -> Dataset:
        """The samples where ``mask`` (N,) bool is true."""
        fields = ("X", "Y", "trial_id", "viewpoint_deg", "action", "object", "split")
        arrays = {name: getattr(self, name)[mask] for name in fields}
        kept = {"trials": self.trials, "observers": self.observers, "effect_targets": self.effect_targets}
        return Dataset(self.layout, self.frame, self.source, **arrays, **kept)

    def training(self) -> Dataset:
        """Self-observation training data: the training split as the actor (0 degrees) saw it."""
        return self.subset((self.split == TRAIN) & (self.viewpoint_deg == ACTOR_VIEWPOINT))

    def test(self) -> Dataset:
        """The test split from every viewpoint."""
        return self.subset(self.split == TEST)

    def sha256(self) -> str:
        """Digest of the float32 ``X`` and ``Y`` arrays (shapes included), to tie a model to its training data."""
        digest = hashlib.sha256()
        for array in (self.X, self.Y):
            digest.update(np.asarray(array.shape, dtype="<i8").tobytes())
            digest.update(np.ascontiguousarray(array, dtype="<f4").tobytes())
        return digest.hexdigest()

    def window_digests(self) -> list[str]:
        """Per sample, the first 16 hex digits of the SHA-256 of its float32 ``X`` and ``Y`` rows: what a model
        file keeps of its training windows, to recognise them in other inputs."""
        rows = np.concatenate([np.asarray(self.X, "<f4"), np.asarray(self.Y, "<f4")], axis=1)
        return [hashlib.sha256(np.ascontiguousarray(row).tobytes()).hexdigest()[:16] for row in rows]


class WindowError(ValueError):
    """A window the network cannot take; ``reason`` is a short key for drop counts."""

    def __init__(self, reason: str, message: str):
        super().__init__(message)
        self.reason = reason


def encode(layout: Layout, hand: np.ndarray, object_type: str) -> np.ndarray:
    """The network input (n_inputs,) float32 for one window ``hand`` (W, 3) of an object of ``object_type``.

    Raises :class:`WindowError` naming the problem for a wrong-length or non-finite window or an unknown object.
    """
    hand = np.asarray(hand, dtype=np.float64)
    if hand.shape != (layout.window, 3):
        raise WindowError("wrong_length", f"hand window has shape {hand.shape}, expected ({layout.window}, 3)")
    if not np.all(np.isfinite(hand)):
        raise WindowError("non_finite", "hand window has non-finite coordinates")
    if object_type not in layout.objects:
        raise WindowError(
            "unknown_object", f"unknown object type {object_type!r}: the model knows {list(layout.objects)}"
        )
    x = np.zeros(layout.n_inputs, dtype=np.float32)
    x[layout.hand] = hand.reshape(-1)
    if layout.object_input:
        x[layout.object_onehot.start + layout.objects.index(object_type)] = 1.0
    return x


def target(layout: Layout, record: Record) -> np.ndarray:
    """The network target (n_outputs,) float32 of one record."""
    if record.action not in layout.actions:
        raise ValueError(f"unknown action {record.action!r} in trial {record.trial_id}: expected {layout.actions}")
    y = np.zeros(layout.n_outputs, dtype=np.float32)
    y[layout.effect] = np.asarray(record.effect, dtype=np.float64).reshape(3)
    y[layout.action.start + layout.actions.index(record.action)] = 1.0
    y[layout.angle] = record.angle_deg
    y[layout.position] = np.asarray(record.object_position, dtype=np.float64).reshape(3)
    return y


def assign_splits(
    trials: Mapping[int, tuple[str, str]], study: str, seed: int = 0, test_fraction: float = TEST_FRACTION
) -> dict[int, str]:
    """Train/test split per trial id, within each (action, object) group of ``trials`` {trial_id: (action, object)}.

    Single-object study: a seeded random ``test_fraction`` of each group (thesis: random 800/200). Multi-object
    study: the first ``test_fraction`` of each group by trial id (thesis: the first 200 of 1000).
    """
    groups: dict[tuple[str, str], list[int]] = defaultdict(list)
    for trial_id, key in trials.items():
        groups[key].append(trial_id)
    rng = np.random.default_rng(seed)
    splits = {}
    for key in sorted(groups):
        ids = sorted(groups[key])
        n_test = int(round(test_fraction * len(ids)))
        if study == "single":
            test_ids = set(rng.permutation(np.asarray(ids))[:n_test].tolist())
        elif study == "multi":
            test_ids = set(ids[:n_test])
        else:
            raise ValueError(f"unknown study {study!r}: expected 'single' or 'multi'")
        splits.update({trial_id: TEST if trial_id in test_ids else TRAIN for trial_id in ids})
    return splits


def build_dataset(
    records: Iterable[Record],
    layout: Layout,
    frame: str,
    source: str,
    split_seed: int = 0,
    split: str = STUDY_SPLIT,
    ran: Mapping[int, tuple[str, str]] | None = None,
    observers: Iterable[int] = (),
    effect_targets: str = "simulator",
) -> Dataset:
    """Arrays of every record of frame kind ``frame``, split per trial as the layout's study prescribes
    (``split`` "study"), or all in one split (``split`` "train" or "test": separate training and test inputs).

    ``ran`` {trial_id: (action, object)}: every trial the input ran, also those without a record (their window
    could not be made); the split is drawn over them all, and the data set keeps them (``Dataset.trials``) with
    ``observers``, the viewpoints that watched them. None: the records' trials. ``effect_targets``: where the
    records' effects came from (kept with the data set).
    Raises ``ValueError`` naming the trial for a record of another frame kind, source or an unknown name.
    """
    if frame not in FRAME_KINDS:
        raise ValueError(f"unknown frame kind {frame!r}: expected one of {FRAME_KINDS}")
    records = sorted(records, key=lambda r: (r.trial_id, r.viewpoint_deg))
    if not records:
        raise ValueError(f"no records of frame kind {frame!r} to build a data set from")
    trials: dict[int, tuple[str, str]] = {int(t): (str(a), str(o)) for t, (a, o) in (ran or {}).items()}
    for r in records:
        if r.frame_kind != frame or r.source != source:
            raise ValueError(
                f"trial {r.trial_id} at {r.viewpoint_deg} deg is {r.frame_kind}/{r.source}, expected {frame}/{source}"
            )
        if trials.setdefault(r.trial_id, (r.action, r.object_type)) != (r.action, r.object_type):
            raise ValueError(f"trial {r.trial_id} has records of different actions or objects")
    if split == STUDY_SPLIT:
        splits = assign_splits(trials, layout.study, seed=split_seed)
    elif split in (TRAIN, TEST):
        splits = dict.fromkeys(trials, split)
    else:
        raise ValueError(f"unknown split {split!r}: expected one of {', '.join(SPLITS)}")
    return Dataset(
        layout=layout,
        frame=frame,
        source=source,
        X=np.stack([encode(layout, r.hand, r.object_type) for r in records]),
        Y=np.stack([target(layout, r) for r in records]),
        trial_id=np.array([r.trial_id for r in records], dtype=np.int64),
        viewpoint_deg=np.array([r.viewpoint_deg for r in records], dtype=np.int64),
        action=np.array([r.action for r in records]),
        object=np.array([r.object_type for r in records]),
        split=np.array([splits[r.trial_id] for r in records]),
        trials={t: (action, obj, splits[t]) for t, (action, obj) in trials.items()},
        observers=tuple(sorted({int(v) for v in observers} | {r.viewpoint_deg for r in records})),
        effect_targets=effect_targets,
    )


def _field(obj: Any, name: str) -> Any:
    return obj[name] if isinstance(obj, Mapping) else getattr(obj, name)


def _vector(obj: Any) -> np.ndarray:
    return np.array([float(_field(obj, axis)) for axis in "xyz"])


def perceived_effects(detections: Iterable[Any]) -> dict[tuple[int, int], np.ndarray]:
    """The effect each depth observer perceived of each trial, as thesis 6.2.3 takes it: the last minus the first
    visible object position of the trial's depth detections (observer frame, (3,) metres), by (trial_id,
    viewpoint_deg); a trial whose object that observer never saw has none."""
    seen: dict[tuple[int, int], list[tuple[int, np.ndarray]]] = defaultdict(list)
    for d in detections:
        if str(_field(d, "source")) == "depth" and bool(_field(d, "object_visible")):
            key = (int(_field(d, "trial_id")), int(_field(d, "viewpoint_deg")))
            seen[key].append((int(_field(d, "tick")), _vector(_field(d, "object"))))
    effects = {}
    for key, samples in seen.items():
        samples.sort(key=lambda sample: sample[0])
        effects[key] = samples[-1][1] - samples[0][1]
    return effects


def records_from_messages(
    windows: Iterable[Any],
    trial_events: Iterable[Any],
    observer_rotation: Callable[[float], np.ndarray] = observers.observer_rotation,
    effects: Mapping[tuple[int, int], np.ndarray] | None = None,
) -> tuple[list[Record], Counter]:
    """Join af_msgs ``FrameWindow`` windows with the ground truth of ``TrialEvent`` END events.

    Messages may be message objects or their dicts (``af_core.messages.to_dict``). The world-frame effect is
    rotated into each window's frame: ``observer_rotation(viewpoint_deg)`` (3, 3) world -> observer frame (the
    simulator-provided observers of :mod:`af_frame.observers`), then the window's axes (observer frame).
    ``effects`` (:func:`perceived_effects`): the observer-frame effects a depth window's target takes instead
    (effect targets from perception); a depth window without one is dropped (its object never seen).
    Returns the records and a count of dropped windows by reason (no END event for the trial, non-finite window,
    object never seen).
    """
    truth = {}
    for event in trial_events:
        if int(_field(event, "event")) == END:  # the only event with the final pose and effect
            truth[int(_field(event, "trial_id"))] = event
    records, dropped = [], Counter()
    for window in windows:
        trial_id = int(_field(window, "trial_id"))
        event = truth.get(trial_id)
        if event is None:
            dropped["no END event"] += 1
            continue
        hand = np.array([_vector(p) for p in _field(window, "hand")]).reshape(-1, 3)
        if not np.all(np.isfinite(hand)):
            dropped["non-finite window"] += 1
            continue
        viewpoint = int(_field(window, "viewpoint_deg"))
        axes = np.stack([_vector(_field(window, name)) for name in ("x_axis", "y_axis", "z_axis")])
        if effects is not None and str(_field(window, "source")) == "depth":
            seen = effects.get((trial_id, viewpoint))
            if seen is None:
                dropped["object never seen"] += 1
                continue
            effect = axes @ seen
        else:
            effect = axes @ observer_rotation(viewpoint) @ _vector(_field(event, "effect"))
        records.append(
            Record(
                trial_id=trial_id,
                viewpoint_deg=viewpoint,
                frame_kind=str(_field(window, "frame_kind")),
                source=str(_field(window, "source")),
                action=str(_field(event, "action")),
                object_type=str(_field(event, "object_type")),
                hand=hand,
                effect=effect,
                angle_deg=float(_field(event, "action_angle_deg")),
                object_position=_vector(_field(_field(event, "object_initial_pose"), "position")),
            )
        )
    return records, dropped
