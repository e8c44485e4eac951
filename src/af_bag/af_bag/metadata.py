"""``metadata.yaml`` of a rosbag2 directory: what it holds, how it is written and read back (version 8, Jazzy).

Readers such as rosbags take a bag's topics, types and counts from this file, so it must list every topic
with ``topics_with_message_count`` and every storage file in ``relative_file_paths`` and ``files``.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

import yaml

from af_bag.errors import BagError

VERSION = 8
STORAGE = "mcap"
FILE_NAME = "metadata.yaml"
ROS_DISTRO = "jazzy"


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
    path = Path(bag_dir) / FILE_NAME
    tmp = path.with_suffix(".yaml.tmp")
    tmp.write_text(dump(metadata))
    os.replace(tmp, path)
    return path


def read(bag_dir: str | os.PathLike) -> BagMetadata:
    """Parse ``metadata.yaml``; raises :class:`BagError` naming the file and the problem."""
    bag_dir = Path(bag_dir)
    path = bag_dir / FILE_NAME
    if not bag_dir.is_dir():
        raise BagError(f"{bag_dir}: not a bag directory (expected a directory with {FILE_NAME} and .mcap files)")
    if not path.is_file():
        hint = " (an interrupted recording? run 'af bag repair' on it)" if any(bag_dir.glob("*.mcap")) else ""
        raise BagError(f"{path}: missing; a rosbag2 directory needs {FILE_NAME}{hint}")
    try:
        info = yaml.safe_load(path.read_text())["rosbag2_bagfile_information"]
        if info.get("storage_identifier") != STORAGE:
            raise BagError(f"{path}: storage_identifier is {info.get('storage_identifier')!r}, expected 'mcap'")
        topics = [
            TopicInfo(
                name=t["topic_metadata"]["name"],
                type=t["topic_metadata"]["type"],
                serialization_format=t["topic_metadata"].get("serialization_format", "cdr"),
                offered_qos_profiles=t["topic_metadata"].get("offered_qos_profiles", ""),
                type_description_hash=t["topic_metadata"].get("type_description_hash", ""),
                message_count=int(t.get("message_count", 0)),
            )
            for t in info.get("topics_with_message_count") or []
        ]
        files = [
            FileInfo(
                path=f["path"],
                starting_time_ns=int(f["starting_time"]["nanoseconds_since_epoch"]),
                duration_ns=int(f["duration"]["nanoseconds"]),
                message_count=int(f["message_count"]),
            )
            for f in info.get("files") or []
        ]
        if not files:  # version 4 and older list only relative_file_paths
            files = [FileInfo(path=p) for p in info["relative_file_paths"]]
        custom = {str(k): str(v) for k, v in (info.get("custom_data") or {}).items()}
    except BagError:
        raise
    except (yaml.YAMLError, KeyError, TypeError, ValueError, AttributeError) as error:
        reason = f"missing key {error}" if isinstance(error, KeyError) else str(error).splitlines()[0]
        raise BagError(f"{path}: not rosbag2 metadata ({reason})") from None
    for f in files:
        if not (bag_dir / f.path).is_file():
            raise BagError(f"{bag_dir / f.path}: listed in {path} but missing")
    return BagMetadata(topics=topics, files=files, custom_data=custom)
