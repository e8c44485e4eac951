"""What a bag holds: files, topics, types, counts, duration, and the trials its TrialEvents describe."""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path

from af_bag.mcap_file import McapFile, Rejections
from af_bag.metadata import BagMetadata
from af_bag.reader import open_bag, read_messages

TRIAL_EVENT_TYPE = "af_msgs/msg/TrialEvent"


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
    (START/END pairs by trial id)."""
    bag_dir = Path(bag_dir)
    metadata = open_bag(bag_dir)
    sizes = {f.path: (bag_dir / f.path).stat().st_size for f in metadata.files}
    rejected = Rejections()
    for f in metadata.files:
        with McapFile(bag_dir / f.path) as mcap:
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


def format_info(info: BagInfo, max_trials: int | None = 20) -> str:
    """The text of ``af bag info``; at most ``max_trials`` trial lines (None: all)."""
    m = info.metadata
    start = datetime.fromtimestamp(m.starting_time_ns / 1e9, tz=UTC).isoformat(timespec="milliseconds")
    lines = [
        f"bag:       {info.bag_dir}",
        f"files:     {len(m.files)} ({', '.join(f'{p} {s / 1e6:.2f} MB' for p, s in info.file_sizes.items())})",
        f"messages:  {m.message_count}",
        f"duration:  {m.duration_ns / 1e9:.3f} s",
        f"start:     {start} ({m.starting_time_ns} ns)",
        f"rejected:  {info.rejected.describe() or '0 messages (every CRC matches)'}",
        f"topics:    {len(m.topics)}",
    ]
    width = max((len(t.name) for t in m.topics), default=0)
    type_width = max((len(t.type) for t in m.topics), default=0)
    for t in m.topics:
        lines.append(f"  {t.name:<{width}}  {t.type:<{type_width}}  {t.message_count:>8}")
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
