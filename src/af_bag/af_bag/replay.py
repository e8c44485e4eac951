"""Replay a bag into the graph: every recorded message is published again, as its serialized bytes, on its
topic with its type, keeping the recorded relative timing scaled by ``rate`` (0: as fast as subscribers take
them), optionally with ``/clock``: the recorded one (the sim's time, as a default recording holds it) or, in a
bag without one, the recorded log time.

Nothing is lost to the RELIABLE + KEEP_LAST overwrite (a writer's history replacing samples not yet
acknowledged): every publisher waits for its subscribers' acknowledgements before it has published half its
history depth since the last wait, and again at the end.
"""

from __future__ import annotations

import os
import time
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

from tqdm import tqdm

from af_bag import qos
from af_bag.errors import BagError
from af_bag.reader import open_bag, read_raw, topic_matcher
from af_bag.schema import message_class
from af_core import stamps
from af_core import topics as af_topics
from af_core.node import MATCH_SETTLE_S

DEPTH = 200
"""History depth of every replay publisher; the replayer never has more than half of it unacknowledged."""


@dataclass
class ReplaySummary:
    bag_dir: Path
    sent: Counter[str] = field(default_factory=Counter)
    types: dict[str, str] = field(default_factory=dict)
    without_subscribers: list[str] = field(default_factory=list)
    ack_timeouts: int = 0
    clock_messages: int = 0
    passes: int = 0
    wall_s: float = 0.0
    bag_duration_s: float = 0.0
    interrupted: bool = False
    rejected: str = ""  # what failed its CRC and was not sent (the first pass's count), as one line

    @property
    def total(self) -> int:
        return sum(self.sent.values())


class Replayer:
    """Publishers for the selected topics of one bag, on ``node``; :meth:`run` replays it."""

    def __init__(
        self,
        node,
        bag_dir: str | os.PathLike,
        *,
        topics: str | None = None,
        clock: bool = False,
        ack_timeout: float = 5.0,
    ):
        self.node = node
        self.bag_dir = Path(bag_dir)
        self.info = open_bag(self.bag_dir)
        wanted = topic_matcher(topics)
        # With ``clock``, a recorded /clock (the sim's time) is replayed whatever ``topics`` selects; only a bag
        # without one gets a /clock made from its log times. Never two clocks.
        recorded_clock = clock and any(t.name == af_topics.CLOCK for t in self.info.topics)
        self.topics = [t for t in self.info.topics if wanted(t.name) or (recorded_clock and t.name == af_topics.CLOCK)]
        if not self.topics:
            names = ", ".join(t.name for t in self.info.topics) or "none"
            raise BagError(f"{self.bag_dir}: no recorded topic matches {topics!r} (topics: {names})")
        for t in self.topics:
            if t.serialization_format != "cdr":
                raise BagError(f"{self.bag_dir}: topic {t.name} is {t.serialization_format!r}, only cdr replays")
        classes = {t.name: message_class(t.type) for t in self.topics}  # BagError before publishing anything
        self.publishers = {
            t.name: node.create_publisher(
                classes[t.name], t.name, qos.replay_profile(qos.parse_profiles(t.offered_qos_profiles), DEPTH)
            )
            for t in self.topics
        }
        self.clock_publisher = None
        if clock and not recorded_clock:
            from rosgraph_msgs.msg import Clock

            self.clock_publisher = node.create_publisher(Clock, af_topics.CLOCK, qos.replay_profile([], DEPTH))
        self.ack_timeout = ack_timeout
        self.summary = ReplaySummary(self.bag_dir, types={t.name: t.type for t in self.topics})
        self.summary.bag_duration_s = self.info.duration_ns / 1e9
        self._unacked: Counter[str] = Counter()

    def wait_for_subscribers(self, timeout: float) -> list[str]:
        """Wait until every publisher has matched a subscription (or ``timeout``), then ``MATCH_SETTLE_S`` for the
        subscribers' side of the match; returns the topics without a subscription."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if all(p.get_subscription_count() > 0 for p in self.publishers.values()):
                break
            time.sleep(0.02)
        missing = [name for name, p in self.publishers.items() if p.get_subscription_count() == 0]
        self.summary.without_subscribers = missing
        time.sleep(MATCH_SETTLE_S)
        return missing

    def run(self, rate: float = 1.0, loop: bool = False, progress: bool = True) -> ReplaySummary:
        """Publish the bag (again and again with ``loop``, until interrupted); returns what was sent."""
        if rate < 0:
            raise BagError(f"replay rate must be >= 0 (0: as fast as possible), got {rate}")
        started = time.monotonic()
        names = [t.name for t in self.topics]
        per_pass = sum(t.message_count for t in self.topics)
        try:
            while True:
                with tqdm(total=per_pass, unit="msg", disable=not progress, leave=False) as bar:
                    self._one_pass(names, rate, bar)
                self.summary.passes += 1
                if not loop:
                    break
        except KeyboardInterrupt:
            self.summary.interrupted = True
        finally:
            self._wait_acked(list(self.publishers))
            self.summary.wall_s = time.monotonic() - started
        return self.summary

    def _one_pass(self, names: list[str], rate: float, bar) -> None:
        from rosgraph_msgs.msg import Clock

        pass_start = time.monotonic()
        first = None
        last_clock = None
        messages = read_raw(self.bag_dir, names)
        for message in messages:
            if first is None:
                first = message.log_time_ns
            if rate > 0:
                delay = pass_start + (message.log_time_ns - first) / 1e9 / rate - time.monotonic()
                if delay > 0:
                    time.sleep(delay)
            if self.clock_publisher is not None and message.log_time_ns != last_clock:
                self.clock_publisher.publish(Clock(clock=stamps.from_ns(message.log_time_ns)))
                self.summary.clock_messages += 1
                last_clock = message.log_time_ns
            self.publishers[message.topic].publish(message.data)
            self.summary.sent[message.topic] += 1
            self._unacked[message.topic] += 1
            if self._unacked[message.topic] >= DEPTH // 2:
                self._wait_acked([message.topic])
            bar.update()
        self.summary.rejected = self.summary.rejected or messages.rejected.describe()

    def _wait_acked(self, names: list[str]) -> None:
        from rclpy.duration import Duration

        for name in names:
            if self._unacked[name] and not self.publishers[name].wait_for_all_acked(Duration(seconds=self.ack_timeout)):
                self.summary.ack_timeouts += 1
            self._unacked[name] = 0


def format_summary(summary: ReplaySummary) -> str:
    lines = [
        f"replayed {summary.bag_dir}: {summary.total} messages on {len(summary.types)} topics, "
        f"{summary.passes} pass(es) in {summary.wall_s:.2f} s (bag duration {summary.bag_duration_s:.2f} s)"
        + (", interrupted" if summary.interrupted else "")
    ]
    for name, type_name in summary.types.items():
        lines.append(f"  {name} [{type_name}]: {summary.sent[name]}")
    if summary.clock_messages:
        lines.append(f"  {af_topics.CLOCK} [rosgraph_msgs/msg/Clock]: {summary.clock_messages}")
    if summary.without_subscribers:
        lines.append(f"no subscriber matched: {', '.join(summary.without_subscribers)}")
    if summary.rejected:
        lines.append(f"not sent, rejected: {summary.rejected}")
    if summary.ack_timeouts:
        lines.append(f"warning: {summary.ack_timeouts} waits for acknowledgement timed out (slow subscriber?)")
    return "\n".join(lines)
