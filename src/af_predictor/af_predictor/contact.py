"""Time before contact: how long before the hand touches the object each early prediction is available.

Contact is when the effect begins, as the recorded world states show it: the first sample of a trial whose object
position lies more than :data:`MOTION_THRESHOLD` from its position at the trial's first sample (the touch itself
lies between that sample and the one before, so the figure is resolved to one sample period; for a grasp the
object first moves when the lift begins). The ``k``-th sample past the vicinity entry of a window is the trial's
sample ``entry_index + k - 1`` (the transformer counts a trial's samples from the first tick any of its detectors
delivered, :mod:`af_frame.assembly`: the trial's first in a graph with the simulator source, which misses none);
its stamp is that world state's. The time
before contact after ``k`` samples is the contact's stamp minus that sample's: negative when the object was
already moving.
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from af_core import stamps, topics

MOTION_THRESHOLD = 0.005
"""An object that moved farther than this from its first recorded position has been touched, m (a resting
object moves under 0.2 mm per 0.1 s, ``af_sim.trial.REST_DISTANCE``; a push moves it centimetres a sample)."""


def _position(pose: Any) -> np.ndarray:
    return np.array([pose.position.x, pose.position.y, pose.position.z], dtype=float)


def trial_samples(states: Iterable[Any]) -> dict[int, tuple[np.ndarray, np.ndarray]]:
    """Per trial id the stamps (T,) int ns and object positions (T, 3) metres of its ``af_msgs/WorldState``
    messages, in tick order (trial id 0, between trials, is left out)."""
    by_trial: dict[int, list[tuple[int, int, np.ndarray]]] = defaultdict(list)
    for state in states:
        if int(state.trial_id):
            by_trial[int(state.trial_id)].append(
                (int(state.tick), stamps.to_ns(state.header.stamp), _position(state.object_pose))
            )
    samples = {}
    for trial_id, rows in by_trial.items():
        rows.sort(key=lambda row: row[0])
        samples[trial_id] = (np.array([r[1] for r in rows], dtype=np.int64), np.stack([r[2] for r in rows]))
    return samples


def contact_index(positions: np.ndarray, threshold: float = MOTION_THRESHOLD) -> int | None:
    """The first sample of ``positions`` (T, 3) metres farther than ``threshold`` from the first one; None when
    the object never moved."""
    moved = np.linalg.norm(np.asarray(positions) - positions[0], axis=1) > threshold
    return int(np.argmax(moved)) if moved.any() else None


def times_before_contact(
    windows: Iterable[Any], samples: Mapping[int, tuple[np.ndarray, np.ndarray]], length: int
) -> dict[tuple[int, int, str], np.ndarray]:
    """Seconds before contact (length,) of each window's prediction after 1 .. ``length`` samples, by (trial id,
    viewpoint, source), from ``af_msgs/FrameWindow`` messages and :func:`trial_samples`; NaN after a sample past
    the recorded ones. A window of a trial without world states or whose object never moved has none."""
    contact: dict[int, int | None] = {t: contact_index(positions) for t, (_, positions) in samples.items()}
    found = {}
    for window in windows:
        trial_id = int(window.trial_id)
        index = contact.get(trial_id)
        if index is None or len(window.hand) != length:  # the full windows (prefix windows share their entry)
            continue
        stamp_ns = samples[trial_id][0]
        sample = int(window.entry_index) + np.arange(length)
        inside = sample < len(stamp_ns)
        times = np.full(length, np.nan)
        times[inside] = (stamp_ns[index] - stamp_ns[sample[inside]]) * 1e-9
        found[(trial_id, int(window.viewpoint_deg), str(window.source))] = times
    return found


def from_bags(bag_dirs: Iterable[str | Path], length: int) -> dict[tuple[int, int, str], np.ndarray]:
    """:func:`times_before_contact` of every window recorded in ``bag_dirs`` (with the world states of the sim)."""
    from af_bag.reader import read_messages

    windows, states = [], []
    for bag_dir in bag_dirs:
        for topic, message, _ in read_messages(bag_dir, [f"{topics.NAMESPACE}/observer_*/window", topics.WORLD_STATE]):
            (states if topic == topics.WORLD_STATE else windows).append(message)
    return times_before_contact(windows, trial_samples(states), length)
