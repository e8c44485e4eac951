"""A bag's topics as tables for pandas users: one file per topic, one row per message, flattened fields.

Columns: ``log_time_ns``, then every field of the message type in definition order, nested messages flattened
with dots (``header.stamp.sec``, ``gripper_pose.position.x``) and fixed-size arrays with their index
(``hand_positions.0.x``). Variable-length arrays (``sequence<...>`` fields: joint names, a TFMessage's
transforms, image data) are one cell holding the array as JSON. The columns come from the type alone, so
every row of a topic has the same ones and the file is written as it is read.

CSV, or Parquet through ``pyarrow`` (typed columns).
"""

from __future__ import annotations

import csv
import json
import os
import re
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from af_bag.errors import BagError
from af_bag.reader import open_bag, read_messages, topic_matcher
from af_core.messages import to_dict

FORMATS = ("csv", "parquet")
_FIXED_ARRAY = re.compile(r".*\[\d+\]$")
"""A field type like ``double[3]`` or ``geometry_msgs/Point[5]`` (``sequence<double>`` is variable)."""


def _scalar(value: Any) -> Any:
    return value.item() if hasattr(value, "item") else value


def flatten(msg: Any, prefix: str = "") -> dict[str, Any]:
    """One message as a flat mapping of column name to a number, string or JSON text (see the module)."""
    row: dict[str, Any] = {}
    for name, kind in msg.get_fields_and_field_types().items():
        value, key = getattr(msg, name), f"{prefix}{name}"
        if hasattr(value, "get_fields_and_field_types"):
            row.update(flatten(value, f"{key}."))
        elif _FIXED_ARRAY.fullmatch(kind):
            for i, item in enumerate(value):
                if hasattr(item, "get_fields_and_field_types"):
                    row.update(flatten(item, f"{key}.{i}."))
                else:
                    row[f"{key}.{i}"] = _scalar(item)
        elif isinstance(value, (bool, int, float, str)):
            row[key] = value
        else:
            row[key] = json.dumps(to_dict(value))
    return row


def table_name(topic: str) -> str:
    """The file name stem of a topic's table: ``/af/observer_0/window`` -> ``af.observer_0.window``."""
    return topic.strip("/").replace("/", ".")


@dataclass
class Exported:
    topic: str
    path: Path
    rows: int


def export(
    bag: str | os.PathLike,
    out_dir: str | os.PathLike,
    topics: str | None = None,
    fmt: str = "csv",
    progress: Callable[[int], None] | None = None,
) -> list[Exported]:
    """Write one table per topic of ``bag`` (a directory or a single ``.mcap`` file) matching ``topics`` into
    ``out_dir`` (created); ``progress(n)`` is called per message. Raises :class:`BagError` for an unreadable
    bag or when no topic matches."""
    if fmt not in FORMATS:
        raise BagError(f"unknown table format {fmt!r}: expected one of {', '.join(FORMATS)}")
    metadata = open_bag(bag)
    wanted = topic_matcher(topics)
    chosen = sorted(t.name for t in metadata.topics if wanted(t.name))
    if not chosen:
        names = ", ".join(sorted(t.name for t in metadata.topics))
        raise BagError(f"{bag}: no topic matches {topics!r} (topics: {names})")
    sink = _parquet_tables if fmt == "parquet" else _csv_tables
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    return sink(read_messages(bag, chosen), out_dir, progress)


def _rows(messages, progress) -> Iterator[tuple[str, dict[str, Any]]]:
    for topic, msg, log_time_ns in messages:
        if progress is not None:
            progress(1)
        yield topic, {"log_time_ns": log_time_ns, **flatten(msg)}


def _csv_tables(messages, out_dir: Path, progress) -> list[Exported]:
    files: dict[str, tuple[Any, csv.DictWriter, Exported]] = {}
    try:
        for topic, row in _rows(messages, progress):
            if topic not in files:
                path = out_dir / f"{table_name(topic)}.csv"
                handle = path.open("w", newline="")
                writer = csv.DictWriter(handle, fieldnames=list(row))
                writer.writeheader()
                files[topic] = (handle, writer, Exported(topic, path, 0))
            _, writer, done = files[topic]
            writer.writerow(row)
            done.rows += 1
    finally:
        for handle, _, _ in files.values():
            handle.close()
    return [done for _, _, done in files.values()]


def _parquet_tables(messages, out_dir: Path, progress) -> list[Exported]:
    import pyarrow as pa
    import pyarrow.parquet as pq

    rows: dict[str, list[dict[str, Any]]] = {}
    for topic, row in _rows(messages, progress):
        rows.setdefault(topic, []).append(row)
    exported = []
    for topic, table in rows.items():
        path = out_dir / f"{table_name(topic)}.parquet"
        pq.write_table(pa.Table.from_pylist(table), path)
        exported.append(Exported(topic, path, len(table)))
    return exported
