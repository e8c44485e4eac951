"""What a bag holds: files, topics, types, counts, duration, and the trials its TrialEvents describe."""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path

from af_bag import qos
from af_bag.mcap_file import McapFile, Rejections
from af_bag.metadata import STORAGE, BagMetadata
from af_bag.reader import bag_root, open_bag, read_messages

TRIAL_EVENT_TYPE = "af_msgs/msg/TrialEvent"
SIM_TIME_BELOW_NS = 10 * 365 * 86400 * 10**9
"""Times below ten years after the epoch are the sim's clock (a bag recorded with use_sim_time), not dates."""


@dataclass
class Trial:
    trial_id: int
    action: str
    object_type: str
    action_angle_deg: float
    started: bool = False
    ended: bool = False


@dataclass
class BagInfo:
    bag_dir: Path
    metadata: BagMetadata
    file_sizes: dict[str, int]
    trials: list[Trial] = field(default_factory=list)
    rejected: Rejections = field(default_factory=Rejections)  # what failed its CRC in a check of every file


def bag_info(bag_dir: str | os.PathLike) -> BagInfo:
    """Read the bag's metadata, check every file (summary, data and chunk CRCs), and collect its trials
    (START/END pairs by trial id). ``bag_dir`` may also be a single ``.mcap`` file."""
    bag_dir = Path(bag_dir)
    metadata = open_bag(bag_dir)
    root = bag_root(bag_dir)
    sizes = {f.path: (root / f.path).stat().st_size for f in metadata.files}
    rejected = Rejections()
    for f in metadata.files:
        with McapFile(root / f.path) as mcap:
            rejected.add(mcap.check()[1])
    event_topics = [t.name for t in metadata.topics if t.type == TRIAL_EVENT_TYPE]
    trials: dict[int, Trial] = {}
    if event_topics:
        from af_msgs.msg import TrialEvent

        for _, event, _ in read_messages(bag_dir, event_topics):
            trial = trials.setdefault(
                event.trial_id, Trial(event.trial_id, event.action, event.object_type, event.action_angle_deg)
            )
            trial.started |= event.event == TrialEvent.START
            trial.ended |= event.event == TrialEvent.END
    return BagInfo(bag_dir, metadata, sizes, list(trials.values()), rejected)


def format_time(ns: int) -> str:
    """A bag time: seconds on the sim's clock, or the UTC date of a wall-clock time; with its nanoseconds."""
    if ns < SIM_TIME_BELOW_NS:
        return f"{ns / 1e9:.3f} s sim time ({ns} ns)"
    return f"{datetime.fromtimestamp(ns / 1e9, tz=UTC).isoformat(timespec='milliseconds')} ({ns} ns)"


def format_info(info: BagInfo, max_trials: int | None = 20) -> str:
    """The text of ``af bag info``, topics sorted by name; at most ``max_trials`` trial lines (None: all)."""
    m = info.metadata
    lines = [
        f"bag:       {info.bag_dir}",
        f"storage:   {STORAGE}",
        f"files:     {len(m.files)} ({', '.join(f'{p} {s / 1e6:.2f} MB' for p, s in info.file_sizes.items())})",
        f"messages:  {m.message_count}",
        f"duration:  {m.duration_ns / 1e9:.3f} s",
        f"start:     {format_time(m.starting_time_ns)}",
        f"end:       {format_time(m.starting_time_ns + m.duration_ns)}",
        f"rejected:  {info.rejected.describe() or '0 messages (every CRC matches)'}",
        f"topics:    {len(m.topics)}",
    ]
    ordered = sorted(m.topics, key=lambda t: t.name)
    width = max((len(t.name) for t in ordered), default=0)
    type_width = max((len(t.type) for t in ordered), default=0)
    for t in ordered:
        offered = qos.describe(qos.parse_profiles(t.offered_qos_profiles))
        lines.append(f"  {t.name:<{width}}  {t.type:<{type_width}}  {t.message_count:>8}  {offered}")
    complete = sum(t.started and t.ended for t in info.trials)
    lines.append(f"trials:    {len(info.trials)} ({complete} with START and END)")
    shown = info.trials if max_trials is None else info.trials[:max_trials]
    for t in shown:
        state = "START+END" if t.started and t.ended else ("START only" if t.started else "END only")
        lines.append(
            f"  trial {t.trial_id:>5}  {t.action:<15} {t.object_type:<20} {t.action_angle_deg:8.2f} deg  {state}"
        )
    if len(shown) < len(info.trials):
        lines.append(f"  ... {len(info.trials) - len(shown)} more (--all-trials lists every trial)")
    return "\n".join(lines)
