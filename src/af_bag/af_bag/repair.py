"""Complete a bag whose recorder died (SIGKILL, power loss): rebuild each file's summary and index, and
``metadata.yaml``, from whatever a streaming reader can still read.

Complete files (summary, data and every chunk passing their CRCs) are kept as they are. Any other file is read
record by record (:meth:`af_bag.mcap_file.McapFile.stream`): chunks that fail their CRC are skipped and counted,
reading goes on past them, and stops at a truncated end; what was read is written to a new, complete file that
replaces it, and the original is kept beside it as ``<file>.orig``. ``metadata.yaml`` is then rebuilt from the
files themselves. A failure while writing (a full disk) removes the partial new file and changes nothing.
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass, field
from pathlib import Path

from mcap.records import Channel, Message, Schema
from mcap.writer import CompressionType, Writer

from af_bag import metadata as bag_metadata
from af_bag.errors import BagError
from af_bag.mcap_file import McapFile, Rejections
from af_bag.metadata import BagMetadata, FileInfo, TopicInfo
from af_bag.writer import DEFAULT_CHUNK_SIZE, LIBRARY, PROFILE


@dataclass
class FileReport:
    path: str
    status: str  # "complete" (kept) or "repaired" (rewritten from the readable part)
    message_count: int
    problem: str = ""  # why the original was not complete
    rejected: Rejections = field(default_factory=Rejections)  # what failed its checks and was left out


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


def _scan_complete(mcap: McapFile) -> tuple[_Scan | None, str, Rejections]:
    """The scan of a complete file from its summary after a full check (summary, data and chunk CRCs), or None
    and why it is not complete."""
    summary, rejected, problem = mcap.check()
    if summary is None or summary.statistics is None or problem:
        return None, problem or "no statistics in its summary", rejected
    scan = _Scan()
    scan.schemas, scan.channels = dict(summary.schemas), dict(summary.channels)
    stats = summary.statistics
    for channel_id, count in stats.channel_message_counts.items():
        scan.counts[channel_id] = count
    scan.start, scan.end = stats.message_start_time, stats.message_end_time
    return scan, "", rejected


def _salvage(mcap: McapFile, out: Path) -> tuple[_Scan, str, Rejections]:
    """Copy every readable record of ``mcap`` into a complete file ``out``; returns the scan, the problem and what
    was rejected on the way (chunks that failed their CRC are skipped and counted, reading goes on past them)."""
    path = mcap.path
    header = mcap.header()
    if header.profile != PROFILE:
        raise BagError(f"{path}: mcap profile is {header.profile!r}, expected {PROFILE!r}")
    scan = _Scan()
    rejected = Rejections()
    with open(out, "wb") as target:
        writer = Writer(target, chunk_size=DEFAULT_CHUNK_SIZE, compression=CompressionType.NONE, enable_data_crcs=True)
        writer.start(profile=PROFILE, library=LIBRARY)
        schema_ids: dict[int, int] = {}
        channel_ids: dict[int, int] = {}
        for record in mcap.stream(rejected):
            if isinstance(record, Schema) and record.id not in schema_ids:
                scan.schemas[record.id] = record
                schema_ids[record.id] = writer.register_schema(record.name, record.encoding, record.data)
            elif isinstance(record, Channel) and record.id not in channel_ids and record.schema_id in schema_ids:
                scan.channels[record.id] = record
                channel_ids[record.id] = writer.register_channel(
                    record.topic, record.message_encoding, schema_ids[record.schema_id], record.metadata
                )
            elif isinstance(record, Message):
                if record.channel_id not in channel_ids:  # its channel was in a chunk that failed
                    rejected.messages += 1
                    continue
                writer.add_message(
                    channel_ids[record.channel_id], record.log_time, record.data, record.publish_time, record.sequence
                )
                scan.add(record.channel_id, record.log_time)
        writer.finish()
    return scan, mcap.end_problem, rejected


def _replace_with_salvage(mcap: McapFile, problem: str) -> tuple[_Scan, str, Rejections]:
    """Salvage ``mcap`` into a new file that takes its place; the original stays beside it as ``.orig``.

    On any failure (a full disk) the partial new file is removed and the original left untouched.
    """
    path = mcap.path
    fixed = path.with_suffix(".mcap.repairing")
    try:
        scan, tail, rejected = _salvage(mcap, fixed)
        os.replace(path, path.with_suffix(".mcap.orig"))
        os.replace(fixed, path)
    except OSError as error:
        fixed.unlink(missing_ok=True)
        why = error.strerror or error
        raise BagError(f"{path}: repair failed writing {fixed.name} ({why}); nothing changed") from None
    except BaseException:
        fixed.unlink(missing_ok=True)
        raise
    if tail and tail != problem:
        problem = tail if problem.startswith(("no footer", "no summary")) else f"{problem}; {tail}"
    return scan, problem, rejected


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
        if not path.resolve().is_relative_to(bag_dir.resolve()):
            raise BagError(f"{path}: leads outside the bag directory (a symlink?); refusing to repair it")
        with McapFile(path) as mcap:
            scan, problem, rejected = _scan_complete(mcap)
            if scan is not None:
                status = "complete"
            else:
                scan, problem, rejected = _replace_with_salvage(mcap, problem)
                status = "repaired"
        info = _add_file(result, topics, scan, path)
        reports.append(FileReport(path.name, status, info.message_count, problem, rejected))
    bag_metadata.write(bag_dir, result)
    return RepairReport(bag_dir, reports, result)


def _add_file(result: BagMetadata, topics: dict[str, TopicInfo], scan: _Scan, path: Path) -> FileInfo:
    """Add one file's topics (type from the schema, QoS and hash from the channel metadata) and counts."""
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
    return info


def file_metadata(path: str | os.PathLike) -> BagMetadata:
    """The metadata of one complete ``.mcap`` file read on its own (no metadata.yaml), from its summary after a
    full check; raises :class:`BagError` for a file that is not complete."""
    path = Path(path)
    with McapFile(path) as mcap:
        scan, problem, _ = _scan_complete(mcap)
    if scan is None:
        raise BagError(f"{path}: not a complete mcap file ({problem}); copy it into a directory and run af bag repair")
    result = BagMetadata()
    _add_file(result, {}, scan, path)
    return result
