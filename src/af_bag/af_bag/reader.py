"""Reading bags: the API other packages use (the predictor builds its data sets with :func:`read_messages`).

Messages come in log-time order, file after file. :func:`read_raw` gives the serialized CDR bytes;
:func:`read_messages` deserialises them into the installed rclpy message classes. Both return a
:class:`Messages` iterable whose ``rejected`` counts the chunks and messages that failed their CRC (skipped,
never returned). A bag that cannot be read at all raises :class:`~af_bag.errors.BagError` naming the file.
"""

from __future__ import annotations

import fnmatch
import os
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path
from typing import Any, NamedTuple, TypeVar

from af_bag import metadata as bag_metadata
from af_bag.errors import BagError
from af_bag.mcap_file import Corrupt, McapFile, Rejections, Summary
from af_bag.metadata import BagMetadata
from af_bag.schema import message_class

T = TypeVar("T")


class RawMessage(NamedTuple):
    topic: str
    type: str
    data: bytes
    log_time_ns: int
    publish_time_ns: int


def topic_matcher(patterns: Iterable[str] | str | None):
    """A predicate on topic names from shell-style patterns (``*`` also crosses ``/``); None matches all.

    A string is split on commas, so ``"/af/trial_events,/af/observer_*/window"`` works on a command line.
    """
    if patterns is None:
        return lambda name: True
    if isinstance(patterns, str):
        patterns = [p for p in patterns.split(",")]
    patterns = [p.strip() for p in patterns if p.strip()]
    return lambda name: any(fnmatch.fnmatchcase(name, p) for p in patterns)


def _check_file(path: Path, mcap: McapFile) -> Summary:
    """The file's summary, its profile checked; raises :class:`BagError` naming the file."""
    if mcap.header().profile != "ros2":
        raise BagError(f"{path}: mcap profile is {mcap.header().profile!r}, expected 'ros2'")
    try:
        return mcap.summary()
    except Corrupt as error:
        raise BagError(f"{path}: not a complete mcap file ({error}); 'af bag repair' may recover it") from None


def bag_root(bag: str | os.PathLike) -> Path:
    """The directory the bag's storage paths are relative to: the bag directory, or a single file's directory."""
    bag = Path(bag)
    return bag.parent if bag.is_file() else bag


def open_bag(bag_dir: str | os.PathLike) -> BagMetadata:
    """The bag's metadata, checked: every listed file exists, is mcap and has a summary whose CRC matches.
    ``bag_dir`` may also be a single ``.mcap`` file, whose metadata comes from its summary."""
    bag_dir = Path(bag_dir)
    if bag_dir.is_file():
        from af_bag.repair import file_metadata

        return file_metadata(bag_dir)
    info = bag_metadata.read(bag_dir)
    for f in info.files:
        path = bag_dir / f.path
        with McapFile(path) as mcap:
            _check_file(path, mcap)
    return info


class Messages(Iterator[T]):
    """The messages of a read, an iterator; :attr:`rejected` counts what failed its checks so far (a chunk
    whose CRC does not match is skipped, its messages counted, and reading goes on)."""

    def __init__(self, produce: Callable[[Rejections], Iterator[T]]):
        self.rejected = Rejections()
        self._iterator = produce(self.rejected)

    def __iter__(self) -> Iterator[T]:
        return self

    def __next__(self) -> T:
        return next(self._iterator)


def read_raw(bag_dir: str | os.PathLike, topics: Iterable[str] | str | None = None) -> Messages[RawMessage]:
    """The serialized messages of ``topics`` (names or patterns; None = all), in log-time order per file, of a bag
    directory or a single ``.mcap`` file."""
    info = open_bag(bag_dir)
    root = bag_root(bag_dir)
    wanted = topic_matcher(topics)
    types = {t.name: t.type for t in info.topics if wanted(t.name)}

    def produce(rejected: Rejections) -> Iterator[RawMessage]:
        for f in info.files:
            path = root / f.path
            with McapFile(path) as mcap:
                summary = _check_file(path, mcap)
                channel_ids = {i for i, c in summary.channels.items() if c.topic in types}
                for channel in summary.channels.values():
                    if channel.id in channel_ids and channel.message_encoding != "cdr":
                        raise BagError(f"{path}: topic {channel.topic} is {channel.message_encoding!r}, not cdr")
                chunks_before = rejected.chunks
                for channel, message in mcap.messages(summary, channel_ids, rejected):
                    yield RawMessage(
                        channel.topic, types[channel.topic], message.data, message.log_time, message.publish_time
                    )
                if rejected.chunks == chunks_before and not mcap.data_crc_matches(summary):
                    # The chunks read passed: the damage is elsewhere (another chunk, an index); say so, once.
                    rejected.records += 1
                    rejected.problems.append(f"{path}: data section CRC mismatch outside the chunks read")

    return Messages(produce)


def read_messages(
    bag_dir: str | os.PathLike, topics: Iterable[str] | str | None = None
) -> Messages[tuple[str, Any, int]]:
    """``(topic, message, log_time_ns)`` with ``message`` an instance of the installed message class.

    Raises :class:`BagError` before the first message when a topic's type is not installed here; the result's
    ``rejected`` counts the messages skipped because their chunk failed its CRC.
    """
    from rclpy.serialization import deserialize_message

    info = open_bag(bag_dir)
    wanted = topic_matcher(topics)
    classes = {t.name: message_class(t.type) for t in info.topics if wanted(t.name)}
    raw_messages = read_raw(bag_dir, topics)

    def produce(rejected: Rejections) -> Iterator[tuple[str, Any, int]]:
        for raw in raw_messages:
            try:
                message = deserialize_message(raw.data, classes[raw.topic])
            except Exception as error:  # rclpy raises a bare RuntimeError-like error for malformed CDR
                where = f"{bag_dir}: message on {raw.topic} at log time {raw.log_time_ns}"
                raise BagError(f"{where} is not a valid {raw.type}: {error}") from None
            yield raw.topic, message, raw.log_time_ns

    result = Messages(produce)
    result.rejected = raw_messages.rejected  # one tally: the raw read counts what it skips
    return result
