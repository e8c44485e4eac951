"""af_bag's pieces without a graph: schema text, size splits, the bounded queue, QoS choice, repair."""

from __future__ import annotations

import os
import shutil

import pytest
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import serialize_message
from rosbags.highlevel import AnyReader

from af_bag import qos, reader, repair, schema
from af_bag.buffer import WriteBuffer
from af_bag.errors import BagError
from af_bag.recording import Recording
from af_bag.writer import BagWriter
from af_core.messages import type_name
from af_core.smoke import sample_messages


def test_definition_lists_every_nested_type_once_after_the_type_itself():
    text = schema.message_definition("af_msgs/msg/TrialEvent")
    sections = text.split("=" * 80 + "\n")
    assert sections[0] == schema.msg_text("af_msgs/msg/TrialEvent")
    headers = [s.splitlines()[0] for s in sections[1:]]
    assert headers == [
        "MSG: std_msgs/Header",
        "MSG: builtin_interfaces/Time",
        "MSG: geometry_msgs/Pose",
        "MSG: geometry_msgs/Point",
        "MSG: geometry_msgs/Quaternion",
        "MSG: geometry_msgs/Vector3",
    ]
    assert schema.nested_types("sensor_msgs/msg/Image") == ["std_msgs/msg/Header"]
    assert schema.type_hash("af_msgs/msg/Detection").startswith("RIHS01_")


def test_unknown_types_are_bag_errors():
    with pytest.raises(BagError, match="nope_msgs"):
        schema.message_definition("nope_msgs/msg/Thing")
    with pytest.raises(BagError, match="expected pkg/msg/Type"):
        schema.split_type_name("not a type")


def write_rounds(writer: BagWriter, rounds: int) -> None:
    for index in range(rounds):
        for name, msg in sample_messages(index, index).items():
            writer.add_topic(f"/af/smoke/{name}", type_name(msg))
            writer.write(f"/af/smoke/{name}", serialize_message(msg), 1_000 + index)


def test_size_split_lists_every_file_and_rosbags_reads_them_all(tmp_path):
    bag = tmp_path / "split"
    with BagWriter(bag, max_bag_size=40_000, chunk_size=8_192) as writer:
        write_rounds(writer, 500)
    info = reader.open_bag(bag)
    assert len(info.files) > 3
    assert [f.path for f in info.files] == [f"split_{i}.mcap" for i in range(len(info.files))]
    assert sorted(p.name for p in bag.glob("*.mcap")) == sorted(f.path for f in info.files)
    assert info.message_count == 2500 and all(t.message_count == 500 for t in info.topics)
    with AnyReader([bag]) as bag_reader:
        times = [timestamp for _, timestamp, _ in bag_reader.messages()]
    assert len(times) == 2500 and times == sorted(times)
    assert [msg.trial_id for _, msg, _ in reader.read_messages(bag, "/af/smoke/detection")] == list(range(500))


def test_full_queue_drops_and_counts_instead_of_blocking(tmp_path):
    buffer = WriteBuffer(max_bytes=100)
    assert buffer.put("/a", 60, "first") and not buffer.put("/a", 60, "second")
    assert buffer.dropped["/a"] == 1 and buffer.get(0.0) == ("/a", "first")

    data = serialize_message(sample_messages(0, 0)["detection"])
    recording = Recording(BagWriter(tmp_path / "burst"), max_queue_bytes=4 * len(data), flush_period=0.1)
    recording.add_topic("/af/burst", "af_msgs/msg/Detection")
    accepted = sum(recording.submit("/af/burst", data, 1_000 + i) for i in range(20_000))
    summary = recording.stop()
    assert summary.dropped["/af/burst"] == 20_000 - accepted > 0
    assert summary.recorded == accepted == reader.open_bag(tmp_path / "burst").message_count


def test_recording_profile_follows_the_publishers():
    latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
    best_effort = QoSProfile(depth=5, reliability=ReliabilityPolicy.BEST_EFFORT)
    chosen = qos.recording_profile([latched], depth=100)
    assert chosen.reliability == ReliabilityPolicy.RELIABLE and chosen.durability == DurabilityPolicy.TRANSIENT_LOCAL
    mixed = qos.recording_profile([latched, best_effort], depth=100)
    assert mixed.reliability == ReliabilityPolicy.BEST_EFFORT and mixed.durability == DurabilityPolicy.VOLATILE
    stored = qos.parse_profiles(qos.profiles_to_yaml([latched]))
    assert qos.replay_profile(stored, 10).durability == DurabilityPolicy.TRANSIENT_LOCAL


@pytest.mark.parametrize("fraction", [0.97, 0.6, 0.2])
def test_repair_keeps_every_readable_message_of_a_truncated_file(tmp_path, fraction):
    bag = tmp_path / "cut"
    with BagWriter(bag, chunk_size=4_096) as writer:
        write_rounds(writer, 400)
    path = bag / "cut_0.mcap"
    shutil.copy(path, tmp_path / "whole.mcap")
    (bag / "metadata.yaml").unlink()
    os.truncate(path, int(path.stat().st_size * fraction))
    with pytest.raises(BagError, match="af bag repair"):
        reader.open_bag(bag)

    report = repair.repair(bag)
    assert [f.status for f in report.files] == ["repaired"]
    kept = report.metadata.message_count
    # Cutting 3 % removes only summary and index: every message is still there.
    assert kept == 2000 if fraction > 0.9 else 0 < kept < 2000
    with AnyReader([bag]) as bag_reader:
        assert sum(1 for _ in bag_reader.messages()) == kept
    # What survived is exactly the beginning of the recording, per topic.
    for name in sample_messages(0, 0):
        ids = [msg.trial_id for _, msg, _ in reader.read_messages(bag, f"/af/smoke/{name}")]
        assert ids == list(range(len(ids)))
    assert repair.repair(bag).files[0].status == "complete"


def test_a_sequence_number_past_32_bits_is_written_as_its_low_32_bits(tmp_path):
    """DDS counts a publisher's messages in 64 bits, an mcap message in 32: the counter wraps instead of failing the
    recording (the node fuzz test found a recorder that stopped on the first such number)."""
    from mcap.reader import make_reader

    bag = tmp_path / "wrap"
    with BagWriter(bag) as writer:
        writer.add_topic("/af/smoke/detection", "af_msgs/msg/Detection")
        data = serialize_message(sample_messages(0, 0)["detection"])
        for sequence in (2**32 - 1, 2**32 + 5, 2**64 - 1):
            writer.write("/af/smoke/detection", data, 1_000, sequence=sequence)
    with (bag / "wrap_0.mcap").open("rb") as stream:
        sequences = [message.sequence for _, _, message in make_reader(stream).iter_messages()]
    assert sequences == [2**32 - 1, 5, 2**32 - 1]
