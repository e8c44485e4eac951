"""Network input windows: the hand samples from the vicinity entry on, expressed in a frame (thesis 4.6.1)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from af_frame import checks
from af_frame.errors import FrameError, MissingSamplesError, TooShortError
from af_frame.frames import Frame, action_frame, egocentric_frame, vicinity_entry
from af_frame.samples import fill_short_gaps, missing_runs, valid_rows
from af_frame.settings import WindowSettings


@dataclass(frozen=True, eq=False)
class Window:
    """One window. ``points``: (length, 3) hand positions in ``frame``, metres. ``filled``: how many of them
    were interpolated. ``entry_index``: trajectory index of the first sample (the vicinity entry)."""

    points: np.ndarray
    filled: int
    entry_index: int
    frame: Frame


@dataclass(frozen=True, eq=False)
class FrameWindows:
    """The same samples seen in the Action Frame and in the egocentric frame of one observer."""

    af: Window
    ef: Window


def window(
    hand: np.ndarray,
    obj: np.ndarray,
    frame: Frame,
    length: int = WindowSettings.length,
    vicinity: float = WindowSettings.vicinity,
    *,
    max_gap: int = WindowSettings.max_gap,
    max_filled: int = WindowSettings.max_filled,
) -> Window:
    """The ``length`` hand samples from the vicinity entry on, expressed in ``frame``.

    ``hand``: (T, 3) positions in time order, missing samples NaN rows; ``obj``: (3,) object position; both in
    the frame ``frame`` was built in. Gaps of at most ``max_gap`` samples between valid ones are interpolated
    (:func:`af_frame.samples.fill_short_gaps`); at most ``max_filled`` window samples may be filled.

    Raises :class:`NoEntryError` when the hand never enters the vicinity, :class:`TooShortError` when the
    trajectory ends inside the window, :class:`MissingSamplesError` when a window sample lies in a gap that
    cannot be filled or too many are filled, and :class:`FrameError` when ``frame`` is an AF built for another
    entry (another vicinity).
    """
    settings = WindowSettings(length=length, vicinity=vicinity, max_gap=max_gap, max_filled=max_filled)
    hand = checks.trajectory("hand", hand)
    entry = vicinity_entry(hand, obj, vicinity)
    if frame.entry_index is not None and frame.entry_index != entry:
        raise FrameError(
            f"the frame was built for a vicinity entry at index {frame.entry_index} but the hand enters "
            f"{vicinity * 100:.1f} cm at index {entry}: build frame and window with the same vicinity"
        )
    stop = entry + settings.length
    if stop > len(hand):
        raise TooShortError(f"the window needs samples {entry}..{stop - 1} but the trajectory has {len(hand)} samples")
    filled, was_filled = fill_short_gaps(hand, settings.max_gap)
    segment = filled[entry:stop]
    unfilled = np.flatnonzero(~valid_rows(segment))
    if len(unfilled):
        index = entry + int(unfilled[0])
        start, end = next(run for run in missing_runs(valid_rows(hand)) if run[0] <= index < run[1])
        where = "runs to the end of the trajectory" if end == len(hand) else f"is {end - start} samples long"
        raise MissingSamplesError(
            f"window sample {index} is missing and its gap ({start}..{end - 1}) {where}; "
            f"only gaps of at most max_gap={settings.max_gap} between valid samples are filled"
        )
    count = int(was_filled[entry:stop].sum())
    if count > settings.max_filled:
        raise MissingSamplesError(
            f"{count} of the {settings.length} window samples from index {entry} are missing, more than "
            f"max_filled={settings.max_filled}"
        )
    return Window(points=frame.transform(segment), filled=count, entry_index=entry, frame=frame)


def frame_windows(hand: np.ndarray, obj: np.ndarray, dt: float, settings: WindowSettings | None = None) -> FrameWindows:
    """AF and EF windows of data expressed in the observer's own levelled frame (the EF rotation is then the
    identity), as the transformer node and the offline dataset build them.

    ``hand``: (T, 3), missing samples NaN; ``obj``: (3,) initial object position; ``dt``: sample period, s.
    """
    settings = WindowSettings() if settings is None else settings
    common = {"length": settings.length, "vicinity": settings.vicinity, "max_gap": settings.max_gap}
    af = action_frame(hand, obj, dt, settings.vicinity, min_speed=settings.min_speed, max_gap=settings.max_gap)
    ef = egocentric_frame(np.eye(3), obj)
    return FrameWindows(
        af=window(hand, obj, af, **common, max_filled=settings.max_filled),
        ef=window(hand, obj, ef, **common, max_filled=settings.max_filled),
    )
