"""'af bag info' (topics sorted, start and end, QoS, storage id; a single .mcap file too) and 'af bag export'
(one table per topic, one row per message, flattened fields), on a bag written here without ROS nodes."""

from __future__ import annotations

import csv
import json

import pytest
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import serialize_message

from af_bag import qos
from af_bag.export import flatten
from af_bag.writer import BagWriter
from af_core import cli
from af_core.messages import type_name
from af_core.smoke import sample_messages

ROUNDS = 30
START_NS = 2_000_000_000  # a bag on the sim's clock: 2 s after the sim started


@pytest.fixture
def bag(tmp_path):
    from geometry_msgs.msg import TransformStamped

    from tf2_msgs.msg import TFMessage

    path = tmp_path / "run1"
    latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
    with BagWriter(path) as writer:
        # Added in reverse order: info sorts them.
        writer.add_topic("/tf_static", "tf2_msgs/msg/TFMessage", qos.profiles_to_yaml([latched, latched]))
        frames = [TransformStamped(child_frame_id=f"frame_{i}") for i in range(3)]
        writer.write("/tf_static", serialize_message(TFMessage(transforms=frames)), START_NS)
        for index in range(ROUNDS):
            for name, msg in sorted(sample_messages(index, START_NS + index * 62_500_000).items(), reverse=True):
                writer.add_topic(f"/af/smoke/{name}", type_name(msg), qos.profiles_to_yaml([QoSProfile(depth=100)]))
                writer.write(f"/af/smoke/{name}", serialize_message(msg), START_NS + index * 62_500_000)
    return path


def test_info_sorts_topics_and_gives_storage_start_end_and_qos(bag, capsys):
    assert cli.main(["bag", "info", str(bag)]) == 0
    out = capsys.readouterr().out
    assert "storage:   mcap" in out
    assert "start:     2.000 s sim time (2000000000 ns)" in out
    end_ns = START_NS + (ROUNDS - 1) * 62_500_000
    assert f"end:       {end_ns / 1e9:.3f} s sim time ({end_ns} ns)" in out
    listed = [line.split()[0] for line in out.splitlines() if line.startswith("  /")]
    assert listed == sorted(listed) and listed[0] == "/af/smoke/detection" and listed[-1] == "/tf_static"
    tf_line = next(line for line in out.splitlines() if line.startswith("  /tf_static"))
    assert "reliable, transient local, keep last 1 x 2" in tf_line
    assert "reliable, volatile, keep last 100" in next(line for line in out.splitlines() if "/detection" in line)


def test_info_reads_a_single_mcap_file(bag, capsys):
    assert cli.main(["bag", "info", str(bag)]) == 0
    of_dir = capsys.readouterr().out
    single = next(bag.glob("*.mcap"))
    assert cli.main(["bag", "info", str(single)]) == 0
    of_file = capsys.readouterr().out
    assert f"bag:       {single}" in of_file
    # Everything but the first line agrees: the file's summary holds what metadata.yaml holds.
    assert of_dir.splitlines()[1:] == of_file.splitlines()[1:]


def test_export_writes_one_flat_row_per_message(bag, tmp_path, capsys):
    out = tmp_path / "tables"
    argv = ["bag", "export", str(bag), "--topics", "/af/smoke/world_state,/tf_static", "--out", str(out)]
    assert cli.main([*argv, "--no-progress"]) == 0
    assert "2 table(s), 31 rows" in capsys.readouterr().out
    assert sorted(p.name for p in out.iterdir()) == ["af.smoke.world_state.csv", "tf_static.csv"]
    with (out / "af.smoke.world_state.csv").open() as handle:
        rows = list(csv.DictReader(handle))
    assert len(rows) == ROUNDS
    first = rows[0]
    assert first["log_time_ns"] == str(START_NS)
    assert {"header.stamp.sec", "header.frame_id", "object_pose.position.x", "tick"} <= set(first)
    assert [int(r["tick"]) for r in rows] == [msg["tick"] for msg in _world_state_ticks()]
    with (out / "tf_static.csv").open() as handle:
        (tf_row,) = list(csv.DictReader(handle))
    assert [t["child_frame_id"] for t in json.loads(tf_row["transforms"])] == ["frame_0", "frame_1", "frame_2"]


def _world_state_ticks() -> list[dict]:
    from af_core.messages import to_dict

    return [to_dict(sample_messages(i, START_NS + i * 62_500_000)["world_state"]) for i in range(ROUNDS)]


def test_flatten_expands_nested_and_fixed_arrays_and_keeps_sequences_whole():
    from af_msgs.msg import FrameWindow

    window = FrameWindow()
    row = flatten(window)
    assert "header.stamp.nanosec" in row
    fields = window.get_fields_and_field_types()
    fixed = [name for name, kind in fields.items() if kind.endswith("]") and "sequence" not in kind]
    sequences = [name for name, kind in fields.items() if kind.startswith("sequence")]
    for name in fixed:
        assert f"{name}.0" in row or f"{name}.0.x" in row, name
    for name in sequences:
        assert isinstance(json.loads(row[name]), list), name
    assert all(isinstance(v, (bool, int, float, str)) for v in row.values())


def test_export_parquet_holds_the_csv_rows_with_their_types(bag, tmp_path, capsys):
    import pyarrow.parquet as pq

    topics = "/af/smoke/world_state,/tf_static"
    for fmt in ("csv", "parquet"):
        argv = ["bag", "export", str(bag), "--topics", topics, "--format", fmt, "--out", str(tmp_path / fmt)]
        assert cli.main([*argv, "--no-progress"]) == 0
        assert "2 table(s), 31 rows" in capsys.readouterr().out, fmt
    table = pq.read_table(tmp_path / "parquet" / "af.smoke.world_state.parquet")
    with (tmp_path / "csv" / "af.smoke.world_state.csv").open() as handle:
        rows = list(csv.DictReader(handle))
    assert table.num_rows == len(rows) == ROUNDS and table.column_names == list(rows[0])
    assert table.column("tick").to_pylist() == [int(r["tick"]) for r in rows]  # integers, not text
    assert table.column("object_pose.position.x").to_pylist() == [float(r["object_pose.position.x"]) for r in rows]
    assert table.column("log_time_ns").to_pylist()[0] == START_NS
