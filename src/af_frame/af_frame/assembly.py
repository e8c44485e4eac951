"""From per-tick detections to the AF and EF windows of every (trial, observer, source): the transformer
node's logic, free of ROS so that it can be tested and reused offline.

Samples of one observer are ordered by tick, whatever order they arrive in; index 0 of a trial is the lowest
tick any of its observers delivered, so entry indices agree between observers. A tick with no detection is a
missing sample. A track's windows are built as soon as every tick from the trial's first one to the newest has
arrived and the first ``object_samples`` visible object positions are in: later samples cannot change them
then (see :func:`af_frame.windows.window`). Otherwise they are built when the trial ends, ``end_grace_s`` after
its END event, so that detections still in flight are included. Problems are counted in ``counts`` by reason.
"""

from __future__ import annotations

from collections import Counter, deque
from dataclasses import dataclass, field, replace

import numpy as np

from af_frame import checks
from af_frame.errors import (
    DegenerateVelocityError,
    FrameError,
    MissingSamplesError,
    NoEntryError,
    TooShortError,
)
from af_frame.samples import object_origin, valid_rows
from af_frame.settings import WindowSettings
from af_frame.windows import FrameWindows, frame_windows

FAILURE_REASONS: dict[type[FrameError], str] = {
    NoEntryError: "no_vicinity_entry",
    DegenerateVelocityError: "degenerate_velocity",
    MissingSamplesError: "missing_samples",
    TooShortError: "too_short",
    FrameError: "frame_error",
}


@dataclass(frozen=True)
class TrialInfo:
    """What a trial event tells about a trial: ``sample_period`` in seconds and the ``object_type``."""

    sample_period: float
    object_type: str


@dataclass(frozen=True)
class TrackKey:
    """One observer's view of one trial from one perception source (``"sim"`` or ``"depth"``)."""

    trial_id: int
    viewpoint_deg: int
    source: str


@dataclass(frozen=True, eq=False)
class TrackWindows:
    """Windows ready to publish. ``stamp_ns``: stamp of the newest detection inside the window."""

    key: TrackKey
    info: TrialInfo
    windows: FrameWindows
    stamp_ns: int


@dataclass(frozen=True)
class TrackFailure:
    """A track whose windows could not be built when its trial ended; ``reason`` is a key of the counts."""

    key: TrackKey
    reason: str
    message: str


@dataclass
class _Track:
    samples: dict[int, tuple[int, np.ndarray, np.ndarray]] = field(default_factory=dict)  # tick: stamp, hand, obj
    published: bool = False
    prefixes: set[int] = field(default_factory=set)  # the lengths of the prefix windows published


@dataclass
class _Trial:
    created_s: float
    info: TrialInfo | None = None
    end_s: float | None = None
    tracks: dict[TrackKey, _Track] = field(default_factory=dict)

    def first_tick(self) -> int:
        return min(min(track.samples) for track in self.tracks.values() if track.samples)

    def span_with(self, tick: int) -> int:
        """Ticks from the trial's first to its last sample if ``tick`` were added."""
        ticks = [tick, *(t for track in self.tracks.values() for t in (min(track.samples), max(track.samples)))]
        return max(ticks) - min(ticks) + 1


Result = TrackWindows | TrackFailure


class TrialAssembler:
    """Buffers detections per track and hands back windows (or failures) when they are due.

    ``now_s`` arguments are seconds of a monotonic clock; they only time the END grace and the timeout for
    detections of trials no event announced. Every method returns the results that became due.
    """

    def __init__(
        self,
        settings: WindowSettings,
        counts: Counter,
        *,
        object_samples: int = 5,
        end_grace_s: float = 0.5,
        unknown_trial_timeout_s: float = 5.0,
        max_open_trials: int = 4,
        max_trial_samples: int = 10_000,
        prefix_windows: bool = False,
    ) -> None:
        self.settings = settings
        self.counts = counts
        self.object_samples = checks.count("object_samples", object_samples, 1)
        self.end_grace_s = checks.non_negative("end_grace_s", end_grace_s, "s")
        self.unknown_trial_timeout_s = checks.positive("unknown_trial_timeout_s", unknown_trial_timeout_s, "s")
        self.max_open_trials = checks.count("max_open_trials", max_open_trials, 1)
        self.max_trial_samples = checks.count("max_trial_samples", max_trial_samples, 1)
        self.prefix_windows = bool(prefix_windows)
        self._trials: dict[int, _Trial] = {}
        self._finished: deque[int] = deque(maxlen=1000)

    @property
    def open_trials(self) -> list[int]:
        return list(self._trials)

    def start(self, trial_id: int, info: TrialInfo, now_s: float) -> list[Result]:
        """A trial START event. Re-using the id of a finished trial opens a new trial."""
        if trial_id in self._finished:
            self._finished.remove(trial_id)
        trial = self._trials.setdefault(trial_id, _Trial(created_s=now_s))
        if trial.info is not None:
            self.counts["duplicate_start"] += 1
            return []
        trial.info = info
        results = [result for key in list(trial.tracks) for result in self._try_early(trial, key)]
        announced = [tid for tid, t in self._trials.items() if t.info is not None]
        for oldest in announced[: max(0, len(announced) - self.max_open_trials)]:
            self.counts["trial_evicted"] += 1
            results += self._finish(oldest)
        return results

    def end(self, trial_id: int, info: TrialInfo, now_s: float) -> list[Result]:
        """A trial END event (which carries the trial's info too, in case START was missed)."""
        trial = self._trials.get(trial_id)
        if trial is None:
            if trial_id in self._finished:
                self.counts["duplicate_end"] += 1
                return []
            trial = self._trials[trial_id] = _Trial(created_s=now_s)
        if trial.info is None:
            trial.info = info
        if trial.end_s is None:
            trial.end_s = now_s
        return self.expire(now_s)

    def add(
        self, key: TrackKey, tick: int, stamp_ns: int, hand: np.ndarray, obj: np.ndarray, now_s: float
    ) -> list[Result]:
        """One detection: ``hand`` and ``obj`` (3,) in the observer frame, NaN where not seen."""
        if key.trial_id in self._finished:
            self.counts["late_detection"] += 1
            return []
        trial = self._trials.setdefault(key.trial_id, _Trial(created_s=now_s))
        track = trial.tracks.get(key, _Track())
        if track.published:
            return []
        if tick in track.samples:
            self.counts["duplicate_tick"] += 1
            return []
        if trial.span_with(tick) > self.max_trial_samples:  # a corrupt tick must not make a huge buffer
            self.counts["tick_out_of_range"] += 1
            return []
        if track.samples and tick < max(track.samples):
            self.counts["out_of_order"] += 1
        trial.tracks[key] = track
        track.samples[tick] = (int(stamp_ns), np.asarray(hand, dtype=float), np.asarray(obj, dtype=float))
        return self._try_early(trial, key) if trial.info is not None else []

    def expire(self, now_s: float) -> list[Result]:
        """Finish trials whose END grace has passed; drop detections of trials never announced in time."""
        results = []
        for trial_id, trial in list(self._trials.items()):
            if trial.end_s is not None and now_s - trial.end_s >= self.end_grace_s:
                results += self._finish(trial_id)
            elif trial.info is None and now_s - trial.created_s >= self.unknown_trial_timeout_s:
                self.counts["unknown_trial"] += sum(len(track.samples) for track in trial.tracks.values())
                del self._trials[trial_id]
        return results

    def _try_early(self, trial: _Trial, key: TrackKey) -> list[Result]:
        track = trial.tracks[key]
        if track.published or not track.samples:
            return []
        first = trial.first_tick()
        complete = max(track.samples) - first + 1 == len(track.samples)
        visible_objects = int(valid_rows(np.array([obj for _, _, obj in track.samples.values()])).sum())
        if not complete or visible_objects < self.object_samples:
            return []
        results: list[Result] = []
        for k in range(1, self.settings.length) if self.prefix_windows else ():
            if k not in track.prefixes:
                try:
                    results.append(self._publish(trial, key, first, k))
                except FrameError:
                    break  # not there yet; a longer prefix cannot be either
        try:
            return [*results, self._publish(trial, key, first)]
        except FrameError:
            return results  # not there yet (the hand has not entered, the window is not full): try again later

    def _finish(self, trial_id: int) -> list[Result]:
        trial = self._trials.pop(trial_id)
        self._finished.append(trial_id)
        results: list[Result] = []
        for key, track in trial.tracks.items():
            if track.published or not track.samples:
                continue
            try:
                results.append(self._publish(trial, key, trial.first_tick()))
            except FrameError as error:
                reason = FAILURE_REASONS[type(error)]
                self.counts[reason] += 1
                results.append(TrackFailure(key, reason, str(error)))
        return results

    def _publish(self, trial: _Trial, key: TrackKey, first_tick: int, prefix: int | None = None) -> TrackWindows:
        """The track's windows, or with ``prefix`` its windows of the first ``prefix`` samples past the vicinity
        entry (early recognition: published as they arrive, before the full window)."""
        track = trial.tracks[key]
        length = max(track.samples) - first_tick + 1
        hand = np.full((length, 3), np.nan)
        obj = np.full((length, 3), np.nan)
        stamps = np.zeros(length, dtype=np.int64)
        for tick, (stamp_ns, hand_point, obj_point) in track.samples.items():
            index = tick - first_tick
            stamps[index], hand[index], obj[index] = stamp_ns, hand_point, obj_point
        origin = object_origin(obj, self.object_samples)
        settings = self.settings
        if prefix is not None:  # at most prefix - 1 filled samples: one at least is measured
            settings = replace(settings, length=prefix, max_filled=min(settings.max_filled, prefix - 1))
        windows = frame_windows(hand, origin, trial.info.sample_period, settings)
        stop = windows.af.entry_index + settings.length
        if prefix is None:
            track.published = True
            self.counts["windows_published"] += 1
        else:
            track.prefixes.add(prefix)
            self.counts["prefix_windows_published"] += 1
        return TrackWindows(key, trial.info, windows, int(stamps[windows.af.entry_index : stop].max()))
