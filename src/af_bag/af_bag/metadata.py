"""``metadata.yaml`` of a rosbag2 directory: what it holds, how it is written and read back (version 8, Jazzy).

Readers such as rosbags take a bag's topics, types and counts from this file, so it must list every topic
with ``topics_with_message_count`` and every storage file in ``relative_file_paths`` and ``files``.
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass, field
from pathlib import Path

import yaml

from af_bag.errors import BagError
from af_core.files import write_atomic

VERSION = 8
STORAGE = "mcap"
FILE_NAME = "metadata.yaml"
ROS_DISTRO = "jazzy"
MAX_BYTES = 4 * 1024 * 1024
"""The largest metadata.yaml read (a bag of 10,000 files needs about 2 MB): the YAML parser is slow."""
MAX_NESTING = 32
"""The deepest ``[``/``{`` nesting read: rosbag2 writes 2 levels, and the parser's time grows with the square of it."""


class _NoAliasLoader(yaml.SafeLoader):
    """The safe loader without aliases: ``*ref`` can make a few hundred bytes expand to gigabytes."""

    def compose_node(self, parent, index):  # type: ignore[no-untyped-def]
        if self.check_event(yaml.AliasEvent):
            mark = self.peek_event().start_mark
            raise yaml.YAMLError(f"aliases are not allowed (line {mark.line + 1})")
        return super().compose_node(parent, index)


@dataclass
class TopicInfo:
    name: str
    type: str
    offered_qos_profiles: str = ""
    type_description_hash: str = ""
    message_count: int = 0
    serialization_format: str = "cdr"


@dataclass
class FileInfo:
    path: str
    starting_time_ns: int = 0
    duration_ns: int = 0
    message_count: int = 0


@dataclass
class BagMetadata:
    topics: list[TopicInfo] = field(default_factory=list)
    files: list[FileInfo] = field(default_factory=list)
    custom_data: dict[str, str] = field(default_factory=dict)

    @property
    def message_count(self) -> int:
        return sum(f.message_count for f in self.files)

    @property
    def starting_time_ns(self) -> int:
        starts = [f.starting_time_ns for f in self.files if f.message_count]
        return min(starts) if starts else 0

    @property
    def duration_ns(self) -> int:
        ends = [f.starting_time_ns + f.duration_ns for f in self.files if f.message_count]
        return max(ends) - self.starting_time_ns if ends else 0

    def topic(self, name: str) -> TopicInfo:
        return next(t for t in self.topics if t.name == name)

    def to_dict(self) -> dict:
        return {
            "rosbag2_bagfile_information": {
                "version": VERSION,
                "storage_identifier": STORAGE,
                "duration": {"nanoseconds": self.duration_ns},
                "starting_time": {"nanoseconds_since_epoch": self.starting_time_ns},
                "message_count": self.message_count,
                "topics_with_message_count": [
                    {
                        "topic_metadata": {
                            "name": t.name,
                            "type": t.type,
                            "serialization_format": t.serialization_format,
                            "offered_qos_profiles": t.offered_qos_profiles,
                            "type_description_hash": t.type_description_hash,
                        },
                        "message_count": t.message_count,
                    }
                    for t in self.topics
                ],
                "compression_format": "",
                "compression_mode": "",
                "relative_file_paths": [f.path for f in self.files],
                "files": [
                    {
                        "path": f.path,
                        "starting_time": {"nanoseconds_since_epoch": f.starting_time_ns},
                        "duration": {"nanoseconds": f.duration_ns},
                        "message_count": f.message_count,
                    }
                    for f in self.files
                ],
                "custom_data": dict(self.custom_data),
                "ros_distro": ROS_DISTRO,
            }
        }


def dump(metadata: BagMetadata) -> str:
    return yaml.safe_dump(metadata.to_dict(), sort_keys=False, width=1000)


def write(bag_dir: str | os.PathLike, metadata: BagMetadata) -> Path:
    """Write ``metadata.yaml`` atomically (a crash leaves the old file or the new one, never half of one)."""
    return write_atomic(Path(bag_dir) / FILE_NAME, dump(metadata))


def read(bag_dir: str | os.PathLike) -> BagMetadata:
    """Parse ``metadata.yaml``; raises :class:`BagError` naming the file and the problem."""
    bag_dir = Path(bag_dir)
    path = bag_dir / FILE_NAME
    if not bag_dir.is_dir():
        raise BagError(f"{bag_dir}: not a bag directory (expected a directory with {FILE_NAME} and .mcap files)")
    if not path.is_file():
        hint = " (an interrupted recording? run 'af bag repair' on it)" if any(bag_dir.glob("*.mcap")) else ""
        raise BagError(f"{path}: missing; a rosbag2 directory needs {FILE_NAME}{hint}")
    if path.stat().st_size > MAX_BYTES:
        raise BagError(f"{path}: {path.stat().st_size} bytes, more than the {MAX_BYTES} a metadata.yaml may have")
    try:
        text = path.read_bytes()
        if _nesting(text) > MAX_NESTING:
            raise BagError(f"{path}: brackets nested deeper than {MAX_NESTING} levels; not rosbag2 metadata")
        info = yaml.load(text, Loader=_NoAliasLoader)["rosbag2_bagfile_information"]
        if info.get("storage_identifier") != STORAGE:
            raise BagError(f"{path}: storage_identifier is {info.get('storage_identifier')!r}, expected 'mcap'")
        topics = [
            TopicInfo(
                name=_text(t["topic_metadata"]["name"], "topic name"),
                type=_text(t["topic_metadata"]["type"], "topic type"),
                serialization_format=_text(t["topic_metadata"].get("serialization_format", "cdr"), "format"),
                offered_qos_profiles=_text(t["topic_metadata"].get("offered_qos_profiles", ""), "QoS profiles"),
                type_description_hash=_text(t["topic_metadata"].get("type_description_hash", ""), "type hash"),
                message_count=_count(t.get("message_count", 0), "message_count"),
            )
            for t in info.get("topics_with_message_count") or []
        ]
        files = [
            FileInfo(
                path=f["path"],
                starting_time_ns=_count(f["starting_time"]["nanoseconds_since_epoch"], "starting_time"),
                duration_ns=_count(f["duration"]["nanoseconds"], "duration"),
                message_count=_count(f["message_count"], "message_count"),
            )
            for f in info.get("files") or []
        ]
        if not files:  # version 4 and older list only relative_file_paths
            files = [FileInfo(path=p) for p in info["relative_file_paths"]]
        custom = {str(k): str(v) for k, v in (info.get("custom_data") or {}).items()}
    except BagError:
        raise
    except (yaml.YAMLError, KeyError, TypeError, ValueError, AttributeError, RecursionError, OverflowError) as error:
        reason = str(error).splitlines()[0] if str(error) else type(error).__name__
        reason = f"missing key {error}" if isinstance(error, KeyError) else reason
        raise BagError(f"{path}: not rosbag2 metadata ({reason})") from None
    for f in files:
        storage_path(bag_dir, f.path, path)
    return BagMetadata(topics=topics, files=files, custom_data=custom)


def _text(value: object, what: str) -> str:
    if not isinstance(value, str):
        raise TypeError(f"{what} is {value!r}, expected text")
    return value


def _count(value: object, what: str) -> int:
    """A non-negative integer field (``int`` or its decimal text)."""
    number = int(value) if isinstance(value, int | str) and not isinstance(value, bool) else -1
    if number < 0:
        raise ValueError(f"{what} is {value!r}, expected a whole number >= 0")
    return number


def _nesting(text: bytes) -> int:
    """The deepest nesting of flow brackets in ``text`` (quotes ignored: an overestimate is safe here)."""
    depth = deepest = 0
    for bracket in re.sub(rb"[^\[\]{}]", b"", text):
        depth = depth + 1 if bracket in b"[{" else max(depth - 1, 0)
        deepest = max(deepest, depth)
    return deepest


def storage_path(bag_dir: Path, name: object, listed_in: Path) -> Path:
    """``bag_dir / name`` for a storage file that metadata lists, confined to the bag directory: a plain relative
    name (no ``..``, not absolute) whose real path, symlinks followed, lies inside it; raises :class:`BagError`."""
    if not isinstance(name, str) or not name or "\0" in name:
        raise BagError(f"{listed_in}: storage file name {name!r} is not a file name")
    relative = Path(name)
    if relative.is_absolute() or ".." in relative.parts:
        raise BagError(f"{listed_in}: storage file {name!r} is outside the bag directory (expected a name in it)")
    path = bag_dir / relative
    if not path.resolve().is_relative_to(bag_dir.resolve()):
        raise BagError(f"{listed_in}: storage file {name!r} leads outside the bag directory (a symlink?)")
    if not path.is_file():
        raise BagError(f"{path}: listed in {listed_in} but missing")
    return path
