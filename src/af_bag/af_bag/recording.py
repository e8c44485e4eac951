"""One recording in progress: serialized messages go through a bounded queue to a writer thread.

No rclpy here (the recorder node is the adapter): the node declares topics and hands over each message's
bytes; this class splits files on a new trial when asked, flushes regularly so a killed process loses at most
``flush_period`` seconds of data, and finishes the bag when stopped.
"""

from __future__ import annotations

import threading
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field

from af_bag.buffer import WriteBuffer
from af_bag.errors import BagError
from af_bag.metadata import BagMetadata
from af_bag.writer import BagWriter


@dataclass
class RecordingSummary:
    metadata: BagMetadata
    dropped: Counter[str] = field(default_factory=Counter)
    lost_in_transport: Counter[str] = field(default_factory=Counter)
    peak_queue_bytes: int = 0
    error: str = ""  # non-empty: the recording failed (the recorder exits 1)
    malformed: Counter[str] = field(default_factory=Counter)  # not written: a message the writer could not parse

    @property
    def recorded(self) -> int:
        return self.metadata.message_count

    @property
    def failed(self) -> bool:
        return bool(self.error)


class Recording:
    """Feed with :meth:`submit` from any thread; :meth:`stop` drains the queue and writes ``metadata.yaml``.

    ``is_trial_start(topic, data)`` says whether a message starts a new trial; when given, a new storage file
    begins at every trial start (after the first file has messages).
    """

    def __init__(
        self,
        writer: BagWriter,
        *,
        max_queue_bytes: int,
        flush_period: float,
        is_trial_start: Callable[[str, bytes], bool] | None = None,
    ):
        self.writer = writer
        self.buffer = WriteBuffer(max_queue_bytes)
        self.flush_period = flush_period
        self.is_trial_start = is_trial_start
        self.lost_in_transport: Counter[str] = Counter()
        self.malformed: Counter[str] = Counter()
        self._handed_over: Counter[str] = Counter()  # given to the writer when it failed (beyond its own counts)
        self.error = ""
        self._thread = threading.Thread(target=self._write_loop, name="bag-writer", daemon=True)
        self._thread.start()

    def add_topic(self, name: str, type_name: str, offered_qos_profiles: str = "") -> None:
        self.writer.add_topic(name, type_name, offered_qos_profiles)

    def submit(self, topic: str, data: bytes, log_time_ns: int, publish_time_ns: int = 0, sequence: int = 0) -> bool:
        """Queue one message for writing; False if it was dropped (queue full or writer failed)."""
        return self.buffer.put(topic, len(data), (data, log_time_ns, publish_time_ns, sequence))

    def report_lost(self, topic: str, count: int) -> None:
        """Count messages lost before they reached the recorder (middleware event or sequence gap)."""
        self.lost_in_transport[topic] += count

    def stop(self) -> RecordingSummary:
        """Drain the queue and finish the bag. After a write failure (a full disk) the bag is completed from what
        reached the disk (:func:`af_bag.repair.repair`) when that can still be written, and the summary's
        ``error`` says what happened either way."""
        self.buffer.close()
        self._thread.join()
        metadata = self.writer.metadata
        if not self.error:
            try:
                metadata = self.writer.close()
            except OSError as error:
                self.error = f"finishing {self.writer.bag_dir} failed: {error}"
        if self.error:
            metadata = self._keep_what_reached_the_disk()
        return RecordingSummary(
            metadata, self.buffer.dropped, self.lost_in_transport, self.buffer.peak_bytes, self.error, self.malformed
        )

    def _keep_what_reached_the_disk(self) -> BagMetadata:
        from af_bag.repair import repair

        self.writer.abandon()
        try:
            metadata = repair(self.writer.bag_dir).metadata
        except BagError as error:
            self.error += f"; metadata.yaml not written ({error}); run 'af bag repair {self.writer.bag_dir}' later"
            return self.writer.metadata
        # What the writer took but did not get to the disk (the chunk in progress) is lost: count it.
        self._handed_over.update({name: topic.message_count for name, topic in self.writer.topics.items()})
        kept = {topic.name: topic.message_count for topic in metadata.topics}
        for name, count in self._handed_over.items():
            self.buffer.dropped[name] += max(count - kept.get(name, 0), 0)
        self.error += f"; kept {metadata.message_count} messages that reached the disk, metadata.yaml written"
        return metadata

    def _fail(self, error: Exception, topic: str | None) -> None:
        """Stop writing after ``error``: what is queued and what arrives from now on is dropped and counted; the
        message being written (on ``topic``) and the chunk in progress are counted once the salvage shows what
        reached the disk."""
        self.error = f"writing {self.writer.bag_dir} failed: {error}"
        self.buffer.close()
        if topic is not None:
            self._handed_over[topic] += 1
        while (item := self.buffer.get(timeout=0)) is not None:
            self.buffer.dropped[item[0]] += 1

    def _write_loop(self) -> None:
        last_flush = time.monotonic()
        unflushed = False
        while True:
            item = self.buffer.get(timeout=self.flush_period)
            if item is not None:
                topic, (data, log_time, publish_time, sequence) = item
                try:
                    starts_trial = self.is_trial_start is not None and self.is_trial_start(topic, data)
                except Exception:  # a malformed message (bad CDR): count it, keep the writer going
                    self.malformed[topic] += 1
                    continue
                try:
                    if starts_trial:
                        self.writer.split()
                    self.writer.write(topic, data, log_time, publish_time, sequence)
                except Exception as error:  # disk full, file removed: stop writing, keep counting drops
                    self._fail(error, topic)
                    return
                unflushed = True
            elif self.buffer.closed:
                return
            if unflushed and time.monotonic() - last_flush >= self.flush_period:
                try:
                    self.writer.flush()
                except Exception as error:
                    self._fail(error, None)
                    return
                last_flush, unflushed = time.monotonic(), False
