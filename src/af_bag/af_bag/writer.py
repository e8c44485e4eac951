"""A rosbag2 directory writer: ``metadata.yaml`` plus ``<name>_<i>.mcap`` files with the ros2 mcap profile.

Messages are serialized CDR bytes; nothing is deserialised. Each file is chunked (small chunks, so a process
killed mid-recording loses at most the chunk being filled) and can be split by size or on request (a new
trial), as ``ros2 bag record --max-bag-size`` does: every file carries all schemas and channels it uses.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from importlib.metadata import version
from pathlib import Path
from typing import BinaryIO

from mcap.writer import CompressionType, Writer

from af_bag import metadata as bag_metadata
from af_bag import schema
from af_bag.errors import BagError
from af_bag.metadata import BagMetadata, FileInfo, TopicInfo

PROFILE = "ros2"
LIBRARY = f"af_bag {version('af_bag')}; mcap {version('mcap')}"
DEFAULT_CHUNK_SIZE = 64 * 1024
"""Bytes per chunk. rosbag2 uses about 768 KiB; smaller chunks bound what a SIGKILL can lose."""


@dataclass
class _OpenFile:
    """The storage file being written, with what has been registered and counted in it."""

    path: Path
    stream: BinaryIO
    mcap: Writer
    schema_ids: dict[str, int] = field(default_factory=dict)
    channel_ids: dict[str, int] = field(default_factory=dict)
    info: FileInfo = None  # type: ignore[assignment]
    end_ns: int = 0


class BagWriter:
    """Write one rosbag2 bag directory.

    ``bag_dir`` must not exist yet or be empty. ``max_bag_size`` (bytes, 0 = never) starts a new file once the
    current one has grown past it. :meth:`close` finishes the last file (summary and index) and writes
    ``metadata.yaml``; until then ``metadata.yaml`` does not exist, so a killed recording is recognisable and
    ``af bag repair`` can complete it.
    """

    def __init__(
        self,
        bag_dir: str | os.PathLike,
        *,
        max_bag_size: int = 0,
        chunk_size: int = DEFAULT_CHUNK_SIZE,
        custom_data: dict[str, str] | None = None,
    ):
        self.bag_dir = Path(bag_dir)
        if self.bag_dir.exists() and (not self.bag_dir.is_dir() or any(self.bag_dir.iterdir())):
            raise BagError(f"{self.bag_dir}: already exists; choose a new bag directory")
        if max_bag_size < 0 or chunk_size <= 0:
            raise BagError(f"bad sizes for {self.bag_dir}: max_bag_size {max_bag_size}, chunk_size {chunk_size}")
        self.bag_dir.mkdir(parents=True, exist_ok=True)
        self.name = self.bag_dir.name
        self.max_bag_size = max_bag_size
        self.chunk_size = chunk_size
        self.metadata = BagMetadata(custom_data=dict(custom_data or {}))
        self._topics: dict[str, TopicInfo] = {}
        self._file: _OpenFile | None = None
        self._open_next_file()

    def add_topic(self, name: str, type_name: str, offered_qos_profiles: str = "") -> None:
        """Declare a topic before its first message; raises :class:`BagError` for a type with no definition."""
        if name in self._topics:
            if self._topics[name].type != type_name:
                raise BagError(f"topic {name} is already recorded as {self._topics[name].type}, not {type_name}")
            return
        schema.message_definition(type_name)  # fail here, not on the first message
        topic = TopicInfo(name, type_name, offered_qos_profiles, schema.type_hash(type_name))
        self._topics[name] = topic
        self.metadata.topics.append(topic)

    @property
    def topics(self) -> dict[str, TopicInfo]:
        return dict(self._topics)

    def write(self, topic: str, data: bytes, log_time_ns: int, publish_time_ns: int = 0, sequence: int = 0) -> None:
        """Append one serialized message of a declared topic. ``sequence`` is the publisher's (64 bits in DDS);
        an mcap message holds its low 32 bits (a counter that wraps, as the mcap specification allows)."""
        current = self._file
        assert current is not None, "write after close"
        channel_id = current.channel_ids.get(topic)
        if channel_id is None:
            channel_id = self._register(current, self._topics[topic])
        current.mcap.add_message(channel_id, log_time_ns, data, publish_time_ns or log_time_ns, sequence & 0xFFFFFFFF)
        info = current.info
        if info.message_count == 0:
            info.starting_time_ns = log_time_ns
        info.starting_time_ns = min(info.starting_time_ns, log_time_ns)
        current.end_ns = max(current.end_ns, log_time_ns)
        info.duration_ns = current.end_ns - info.starting_time_ns
        info.message_count += 1
        self._topics[topic].message_count += 1
        if self.max_bag_size and current.stream.tell() >= self.max_bag_size:
            self.split()

    def split(self) -> None:
        """Finish the current file and continue in ``<name>_<i+1>.mcap`` (no-op while the current one is empty)."""
        if self._file is not None and self._file.info.message_count == 0:
            return
        self._finish_file()
        self._open_next_file()

    def flush(self) -> None:
        """Write the chunk in progress and hand everything to the OS: it survives a SIGKILL from here on."""
        if self._file is not None:
            self._file.mcap.flush()

    def close(self) -> BagMetadata:
        """Finish the last file and write ``metadata.yaml``; returns the bag's metadata."""
        if self._file is not None:
            empty_extra = self._file.info.message_count == 0 and len(self.metadata.files) > 1
            self._finish_file()
            if empty_extra:  # a split right before the end leaves an empty file: drop it like rosbag2
                dropped = self.metadata.files.pop()
                (self.bag_dir / dropped.path).unlink()
            bag_metadata.write(self.bag_dir, self.metadata)
        return self.metadata

    def abandon(self) -> None:
        """Close the current file without finishing it (after a write failed): what reached the disk stays, for
        :func:`af_bag.repair.repair` to complete."""
        current, self._file = self._file, None
        if current is not None:
            try:
                current.stream.close()
            except OSError:
                pass  # the buffered tail that could not be written is lost either way

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(self, *exc_info) -> None:
        self.close()

    def _open_next_file(self) -> None:
        path = self.bag_dir / f"{self.name}_{len(self.metadata.files)}.mcap"
        stream = open(path, "wb")
        writer = Writer(stream, chunk_size=self.chunk_size, compression=CompressionType.NONE, enable_data_crcs=True)
        writer.start(profile=PROFILE, library=LIBRARY)
        info = FileInfo(path=path.name)
        self.metadata.files.append(info)
        self._file = _OpenFile(path=path, stream=stream, mcap=writer, info=info)

    def _register(self, current: _OpenFile, topic: TopicInfo) -> int:
        schema_id = current.schema_ids.get(topic.type)
        if schema_id is None:
            definition = schema.message_definition(topic.type).encode()
            schema_id = current.mcap.register_schema(topic.type, "ros2msg", definition)
            current.schema_ids[topic.type] = schema_id
        channel_metadata = {"offered_qos_profiles": topic.offered_qos_profiles}
        if topic.type_description_hash:
            channel_metadata["topic_type_hash"] = topic.type_description_hash
        channel_id = current.mcap.register_channel(topic.name, "cdr", schema_id, channel_metadata)
        current.channel_ids[topic.name] = channel_id
        return channel_id

    def _finish_file(self) -> None:
        current, self._file = self._file, None
        assert current is not None
        # rosbag2 stores its metadata in each file too, so a lone .mcap still says what it is.
        current.mcap.add_metadata("rosbag2", {"serialized_metadata": bag_metadata.dump(self.metadata)})
        current.mcap.finish()
        current.stream.close()
