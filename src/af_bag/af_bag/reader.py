"""Reading bags: the API other packages use (the predictor builds its data sets with :func:`read_messages`).

Messages come in log-time order, file after file. :func:`read_raw` yields the serialized CDR bytes;
:func:`read_messages` deserialises them into the installed rclpy message classes. Every problem with the
bag raises :class:`~af_bag.errors.BagError` naming the file.
"""

from __future__ import annotations

import fnmatch
import os
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import Any, NamedTuple

from mcap.exceptions import McapError
from mcap.reader import make_reader

from af_bag import metadata as bag_metadata
from af_bag.errors import BagError
from af_bag.metadata import BagMetadata
from af_bag.schema import message_class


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


def open_bag(bag_dir: str | os.PathLike) -> BagMetadata:
    """The bag's metadata, checked: every listed file exists and is a complete mcap file with a summary."""
    bag_dir = Path(bag_dir)
    info = bag_metadata.read(bag_dir)
    for f in info.files:
        path = bag_dir / f.path
        try:
            with open(path, "rb") as stream:
                reader = make_reader(stream)
                header = reader.get_header()
                summary = reader.get_summary()
        except (McapError, OSError, ValueError, AssertionError) as error:
            raise BagError(f"{path}: not a complete mcap file ({error}); 'af bag repair' may recover it") from None
        if summary is None:
            raise BagError(f"{path}: mcap file has no summary (truncated?); 'af bag repair' rebuilds it")
        if header.profile != "ros2":
            raise BagError(f"{path}: mcap profile is {header.profile!r}, expected 'ros2'")
    return info


def read_raw(bag_dir: str | os.PathLike, topics: Iterable[str] | str | None = None) -> Iterator[RawMessage]:
    """Yield the serialized messages of ``topics`` (names or patterns; None = all) in log-time order."""
    bag_dir = Path(bag_dir)
    info = open_bag(bag_dir)
    wanted = topic_matcher(topics)
    types = {t.name: t.type for t in info.topics if wanted(t.name)}
    for f in info.files:
        path = bag_dir / f.path
        try:
            with open(path, "rb") as stream:
                reader = make_reader(stream)
                for _, channel, message in reader.iter_messages(topics=list(types), log_time_order=True):
                    if channel.message_encoding != "cdr":
                        raise BagError(f"{path}: topic {channel.topic} is {channel.message_encoding!r}, not cdr")
                    yield RawMessage(
                        channel.topic, types[channel.topic], message.data, message.log_time, message.publish_time
                    )
        except (McapError, KeyError, ValueError, AssertionError) as error:
            if isinstance(error, BagError):
                raise
            raise BagError(f"{path}: unreadable ({type(error).__name__}: {error})") from None


def read_messages(
    bag_dir: str | os.PathLike, topics: Iterable[str] | str | None = None
) -> Iterator[tuple[str, Any, int]]:
    """Yield ``(topic, message, log_time_ns)`` with ``message`` an instance of the installed message class.

    Raises :class:`BagError` before the first message when a topic's type is not installed here.
    """
    from rclpy.serialization import deserialize_message

    info = open_bag(bag_dir)
    wanted = topic_matcher(topics)
    classes = {t.name: message_class(t.type) for t in info.topics if wanted(t.name)}
    for raw in read_raw(bag_dir, topics):
        try:
            message = deserialize_message(raw.data, classes[raw.topic])
        except Exception as error:  # rclpy raises a bare RuntimeError-like error for malformed CDR
            where = f"{bag_dir}: message on {raw.topic} at log time {raw.log_time_ns}"
            raise BagError(f"{where} is not a valid {raw.type}: {error}") from None
        yield raw.topic, message, raw.log_time_ns
