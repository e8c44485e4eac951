"""Where records come from: recorded bags (FrameWindow + TrialEvent), or simulated trials as JSON lines.

Bags hold what the live graph saw, windows cut by the transformer node. Trial files (one ``af trial --json``
object per line: the actor's hand trajectory and the object poses in the world frame) are turned into every
observer's windows offline with the same :mod:`af_frame` functions the transformer node uses, as the
simulator-provided observers see them (the actor's data rotated about the vertical through the object).
"""

from __future__ import annotations

import json
from collections import Counter
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from af_core import topics, trial_events
from af_frame import errors as frame_errors
from af_frame import frames, observers, windows
from af_frame.settings import WindowSettings
from af_predictor.dataset import Record, perceived_effects, records_from_messages
from af_predictor.kinds import derive, kind
from af_predictor.names import EFFECT_TARGETS

WINDOW_TOPICS = f"{topics.NAMESPACE}/observer_*/window"
TRIAL_KEYS = ("hand", "object_initial", "object_final", "action", "object", "angle_deg")


@dataclass
class Source:
    """Records of one frame kind, the drops by reason, the study and setting the trials declare, every trial that
    ran {trial_id: (action, object)} (a window made for it or not) and the viewpoints (degrees) that watched them."""

    records: list[Record]
    dropped: Counter
    studies: set[str]
    settings: set[str]
    trials: dict[int, tuple[str, str]]
    observers: set[int]
    rejected: str = ""  # what the bag reader rejected (chunks failing their CRC), as one line; "" for none
    effect_targets: str = "simulator"
    """Where the records' effect targets come from (``EFFECT_TARGETS``)."""


def windows_and_events(bag_dirs: Sequence[str | Path], rejected: Any = None) -> tuple[list[Any], list[Any]]:
    """Every af_msgs FrameWindow and TrialEvent message recorded in ``bag_dirs``; what failed its CRC is skipped
    and added to ``rejected`` (an :class:`af_bag.mcap_file.Rejections`) when given."""
    from af_bag.reader import read_messages

    windows, events = [], []
    for bag_dir in bag_dirs:
        messages = read_messages(bag_dir, [WINDOW_TOPICS, topics.TRIAL_EVENTS])
        for topic, message, _ in messages:
            (events if topic == topics.TRIAL_EVENTS else windows).append(message)
        if rejected is not None:
            rejected.add(messages.rejected)
    return windows, events


def depth_detections(bag_dirs: Sequence[str | Path]) -> list[Any]:
    """Every af_msgs Detection message of the depth source recorded in ``bag_dirs``."""
    from af_bag.reader import read_messages

    found = []
    for bag_dir in bag_dirs:
        for _, message, _ in read_messages(bag_dir, [f"{topics.NAMESPACE}/observer_*/detections"]):
            if message.source == "depth":
                found.append(message)
    return found


def records_from_bags(
    bag_dirs: Sequence[str | Path], frame: str, source: str, effect_targets: str = EFFECT_TARGETS[0]
) -> Source:
    """Records of frame kind ``frame`` from perception source ``source`` (sim|depth), from bags recorded with the
    transformer node's windows and trial events (a graph with both sources records both). The trials that ran are
    those with an END event; the observers, every viewpoint with a window of any frame kind or source (the
    simulator source makes one for every trial). ``effect_targets`` (one of ``EFFECT_TARGETS``) says where the
    depth windows' effect targets come from (the simulator source always has the simulator's)."""
    from af_bag.mcap_file import Rejections

    if effect_targets not in EFFECT_TARGETS:
        raise ValueError(f"unknown effect targets {effect_targets!r}: expected one of {EFFECT_TARGETS}")
    rejected = Rejections()
    windows_seen, events = windows_and_events(bag_dirs, rejected)
    base = kind(frame).base
    wanted = [w for w in windows_seen if w.frame_kind == base and w.source == source]
    perceived = source == "depth" and effect_targets == "perception"
    effects = perceived_effects(depth_detections(bag_dirs)) if perceived else None
    # windows of fewer samples than the rest are the transformer's early-recognition prefixes (prefix_windows)
    full = max((len(w.hand) for w in wanted), default=0)
    prefixes = sum(len(w.hand) < full for w in wanted)
    records, dropped = records_from_messages([w for w in wanted if len(w.hand) == full], events, effects=effects)
    records = derived(records, frame, dropped)
    if prefixes:
        dropped["prefix window (early recognition)"] += prefixes
    ends = [e for e in events if e.event == trial_events.END]
    ran = {int(e.trial_id): (str(e.action), str(e.object_type)) for e in ends}
    observers = {int(w.viewpoint_deg) for w in windows_seen}
    targets = "perception" if perceived else "simulator"
    studies, settings = {e.study for e in ends}, {e.setting for e in ends}
    return Source(records, dropped, studies, settings, ran, observers, rejected.describe(), targets)


def derived(records: Iterable[Record], frame: str, dropped: Counter) -> list[Record]:
    """``records`` of frame kind ``frame``'s base as records of ``frame`` (``af_predictor.kinds.derive``); a
    window that defines no such frame is counted in ``dropped`` by its error's name."""
    made = []
    for record in records:
        try:
            made.append(derive(record, frame))
        except frame_errors.FrameError as error:
            dropped[type(error).__name__] += 1
    return made


def read_trials(path: str | Path) -> list[dict[str, Any]]:
    """The trial objects of a JSON-lines file; raises ``ValueError`` naming the line of a bad one."""
    trials = []
    with Path(path).open() as handle:
        for number, line in enumerate(handle, start=1):
            if not line.strip():
                continue
            try:
                trial = json.loads(line)
            except json.JSONDecodeError as error:
                raise ValueError(f"{path}:{number}: not a JSON object ({error})") from None
            missing = [key for key in TRIAL_KEYS if not isinstance(trial, dict) or key not in trial]
            if missing:
                raise ValueError(f"{path}:{number}: trial lacks {missing} (expected the keys of 'af trial --json')")
            trials.append(trial)
    return trials


def _sample_period(trial: dict[str, Any]) -> float:
    if "sample_period" in trial:
        return float(trial["sample_period"])
    stamps = np.asarray(trial.get("stamps", []), dtype=float)
    if len(stamps) < 2:
        raise ValueError("trial has neither 'sample_period' nor two 'stamps' to derive it from")
    return float(np.median(np.diff(stamps)))


def records_from_trial(
    trial: dict[str, Any],
    trial_id: int,
    frame: str,
    viewpoints: Iterable[int] = topics.VIEWPOINTS_DEG,
    settings: WindowSettings | None = None,
) -> tuple[list[Record], Counter]:
    """Every observer's record of one simulated trial in frame kind ``frame``, and the drops by reason.

    The observers turn about the vertical through the initial object position; any other vertical line gives
    the same records, since both frames put their origin at the object and the targets are rotations. A trial
    whose AF cannot be built is dropped in both frames, so that AF and EF are compared on the same samples.
    """
    hand = np.asarray(trial["hand"], dtype=float)
    initial, final = np.asarray(trial["object_initial"], float), np.asarray(trial["object_final"], float)
    dt = _sample_period(trial)
    records, dropped = [], Counter()
    base = kind(frame).base
    for phi, view in observers.observer_views(hand, initial, viewpoints).items():
        try:
            window = getattr(windows.frame_windows(view.hand, view.obj, dt, settings), base)
        except frame_errors.FrameError as error:
            dropped[type(error).__name__] += 1
            continue
        final_seen = observers.to_observer_frame(final, phi, initial)
        records.append(
            Record(
                trial_id=trial_id,
                viewpoint_deg=int(phi),
                frame_kind=base,
                source="sim",
                action=str(trial["action"]),
                object_type=str(trial["object"]),
                hand=window.points,
                effect=frames.effect_in_frame(view.obj, final_seen, window.frame),
                angle_deg=float(trial["angle_deg"]),
                object_position=initial,
            )
        )
    return derived(records, frame, dropped), dropped


def records_from_trials(
    path: str | Path, frame: str, progress: Callable[[Iterable], Iterable] = lambda items: items
) -> Source:
    """Records of frame kind ``frame`` from a JSON-lines file of simulated trials (trial id: ``trial_id`` or
    the line's position). ``progress`` wraps the trial loop (a progress bar)."""
    records, dropped, studies, settings, ran = [], Counter(), set(), set(), {}
    for index, trial in enumerate(progress(read_trials(path)), start=1):
        trial_id = int(trial.get("trial_id", index))
        ran[trial_id] = (str(trial["action"]), str(trial["object"]))
        try:
            more, lost = records_from_trial(trial, trial_id, frame)
        except ValueError as error:
            raise ValueError(f"{path}: trial {index}: {error}") from None
        records += more
        dropped += lost
        studies.add(str(trial.get("study", "")))
        settings.add(str(trial.get("setting", "")))
    return Source(records, dropped, studies - {""}, settings - {""}, ran, set(topics.VIEWPOINTS_DEG))
