"""Complete a bag whose recorder died (SIGKILL, power loss): rebuild each file's summary and index, and
``metadata.yaml``, from whatever a streaming reader can still read.

Complete files are kept as they are. A file without a valid summary is read record by record up to the first
truncated or corrupt record; everything before it is written to a new, complete file that replaces it, and the
original is kept beside it as ``<file>.orig``. ``metadata.yaml`` is then rebuilt from the files themselves.
"""

from __future__ import annotations

import os
import re
import struct
from dataclasses import dataclass
from pathlib import Path

from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap.records import Channel, Header, Message, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, Writer

from af_bag import metadata as bag_metadata
from af_bag.errors import BagError
from af_bag.metadata import BagMetadata, FileInfo, TopicInfo
from af_bag.writer import DEFAULT_CHUNK_SIZE, LIBRARY, PROFILE


@dataclass
class FileReport:
    path: str
    status: str  # "complete" (kept) or "repaired" (rewritten from the readable part)
    message_count: int
    problem: str = ""  # why the original was incomplete


@dataclass
class RepairReport:
    bag_dir: Path
    files: list[FileReport]
    metadata: BagMetadata

    @property
    def repaired(self) -> bool:
        return any(f.status == "repaired" for f in self.files)


def storage_files(bag_dir: Path) -> list[Path]:
    """The bag's ``.mcap`` files in split order (``name_0``, ``name_1``, ..., ``name_10``)."""

    def order(path: Path) -> tuple[int, str]:
        match = re.search(r"_(\d+)\.mcap$", path.name)
        return (int(match.group(1)) if match else 1 << 30, path.name)

    return sorted(bag_dir.glob("*.mcap"), key=order)


class _Scan:
    """Topics (type, QoS), counts and time range of one file, gathered from its channels and messages."""

    def __init__(self) -> None:
        self.schemas: dict[int, Schema] = {}
        self.channels: dict[int, Channel] = {}
        self.counts: dict[int, int] = {}
        self.start = self.end = 0

    def add(self, channel_id: int, log_time: int, count: int = 1) -> None:
        if not self.counts or not any(self.counts.values()):
            self.start = self.end = log_time
        self.counts[channel_id] = self.counts.get(channel_id, 0) + count
        self.start, self.end = min(self.start, log_time), max(self.end, log_time)

    def file_info(self, name: str) -> FileInfo:
        total = sum(self.counts.values())
        return FileInfo(name, self.start if total else 0, self.end - self.start if total else 0, total)


def _scan_complete(path: Path) -> _Scan | None:
    """The scan of a complete file from its summary, or None when it has none (truncated)."""
    try:
        with open(path, "rb") as stream:
            summary = make_reader(stream).get_summary()
    except (McapError, OSError, ValueError, AssertionError, struct.error):
        return None
    if summary is None or summary.statistics is None:
        return None
    scan = _Scan()
    scan.schemas, scan.channels = dict(summary.schemas), dict(summary.channels)
    stats = summary.statistics
    for channel_id, count in stats.channel_message_counts.items():
        scan.counts[channel_id] = count
    scan.start, scan.end = stats.message_start_time, stats.message_end_time
    return scan


def _salvage(path: Path, out: Path) -> tuple[_Scan, str]:
    """Copy every readable record of ``path`` into a complete file ``out``; returns the scan and the problem."""
    scan = _Scan()
    problem = "no footer"
    with open(path, "rb") as source, open(out, "wb") as target:
        writer = Writer(target, chunk_size=DEFAULT_CHUNK_SIZE, compression=CompressionType.NONE)
        started = False
        schema_ids: dict[int, int] = {}
        channel_ids: dict[int, int] = {}
        try:
            for record in StreamReader(source, validate_crcs=True).records:
                if isinstance(record, Header):
                    if record.profile != PROFILE:
                        raise BagError(f"{path}: mcap profile is {record.profile!r}, expected {PROFILE!r}")
                    writer.start(profile=PROFILE, library=LIBRARY)
                    started = True
                elif isinstance(record, Schema) and record.id not in schema_ids:
                    scan.schemas[record.id] = record
                    schema_ids[record.id] = writer.register_schema(record.name, record.encoding, record.data)
                elif isinstance(record, Channel) and record.id not in channel_ids:
                    scan.channels[record.id] = record
                    channel_ids[record.id] = writer.register_channel(
                        record.topic, record.message_encoding, schema_ids[record.schema_id], record.metadata
                    )
                elif isinstance(record, Message):
                    writer.add_message(
                        channel_ids[record.channel_id],
                        record.log_time,
                        record.data,
                        record.publish_time,
                        record.sequence,
                    )
                    scan.add(record.channel_id, record.log_time)
        except BagError:
            raise
        except (McapError, EOFError, struct.error, ValueError, KeyError, AssertionError) as error:
            kind = "truncated" if isinstance(error, EOFError) or type(error).__name__ == "EndOfFile" else "corrupt"
            problem = f"{kind} ({type(error).__name__}{': ' + str(error) if str(error) else ''})"
        if not started:
            raise BagError(f"{path}: not an mcap file (no valid header; {problem})")
        writer.finish()
    return scan, problem


def repair(bag_dir: str | os.PathLike) -> RepairReport:
    """Make ``bag_dir`` a valid bag again (idempotent); raises :class:`BagError` when nothing is recoverable."""
    bag_dir = Path(bag_dir)
    if not bag_dir.is_dir():
        raise BagError(f"{bag_dir}: not a directory (expected a bag directory with .mcap files)")
    paths = storage_files(bag_dir)
    if not paths:
        raise BagError(f"{bag_dir}: no .mcap files to repair")
    old_custom: dict[str, str] = {}
    try:
        old_custom = bag_metadata.read(bag_dir).custom_data
    except BagError:
        pass  # a killed recording has no metadata.yaml yet; that is what repair is for
    reports: list[FileReport] = []
    topics: dict[str, TopicInfo] = {}
    result = BagMetadata(custom_data=old_custom)
    for path in paths:
        scan = _scan_complete(path)
        if scan is not None:
            status, problem = "complete", ""
        else:
            fixed = path.with_suffix(".mcap.repairing")
            scan, problem = _salvage(path, fixed)
            os.replace(path, path.with_suffix(".mcap.orig"))
            os.replace(fixed, path)
            status = "repaired"
        for channel_id, channel in scan.channels.items():
            schema = scan.schemas.get(channel.schema_id)
            if schema is None:
                raise BagError(f"{path}: channel {channel.topic} has no schema, so its type is unknown")
            topic = topics.get(channel.topic)
            if topic is None:
                topic = TopicInfo(
                    name=channel.topic,
                    type=schema.name,
                    offered_qos_profiles=channel.metadata.get("offered_qos_profiles", ""),
                    type_description_hash=channel.metadata.get("topic_type_hash", ""),
                )
                topics[channel.topic] = topic
                result.topics.append(topic)
            topic.message_count += scan.counts.get(channel_id, 0)
        info = scan.file_info(path.name)
        result.files.append(info)
        reports.append(FileReport(path.name, status, info.message_count, problem))
    bag_metadata.write(bag_dir, result)
    return RepairReport(bag_dir, reports, result)
