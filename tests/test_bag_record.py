"""A real graph run recorded by the recorder node in its own process, read back by independent readers
(rosbags, mcap + mcap_ros2) and by af_bag's reader, and what survives SIGINT, SIGTERM and SIGKILL."""

from __future__ import annotations

import dataclasses
import signal
import subprocess
import time
from pathlib import Path
from typing import Any

import pytest
from mcap.reader import make_reader
from mcap.stream_reader import StreamReader
from mcap_ros2.decoder import DecoderFactory
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore

from af_bag import reader
from af_core.messages import same_data, to_dict
from af_core.processes import wait_until
from af_core.smoke import SMOKE_TOPIC_PREFIX, sample_messages
from helpers import PYTHON

AF = str(Path(PYTHON).parent / "af")
NAMES = list(sample_messages(0, 0))
TOPICS = {f"{SMOKE_TOPIC_PREFIX}/{name}": name for name in NAMES}
TYPES = {
    "trial_event": "af_msgs/msg/TrialEvent",
    "world_state": "af_msgs/msg/WorldState",
    "detection": "af_msgs/msg/Detection",
    "window": "af_msgs/msg/FrameWindow",
    "prediction": "af_msgs/msg/Prediction",
}


def plain(value: Any) -> Any:
    """Any reader's message object as plain data (rosbags dataclasses, mcap_ros2 dynamic classes, numpy)."""
    if dataclasses.is_dataclass(value):
        # rosbags classes also carry the type name and the constants (upper case); fields are lower case.
        names = [f.name for f in dataclasses.fields(value) if f.name != "__msgtype__" and not f.name.isupper()]
        return {name: plain(getattr(value, name)) for name in names}
    if hasattr(value, "__slots__") and not isinstance(value, (int, float, str, bytes)):
        return {name: plain(getattr(value, name)) for name in value.__slots__}
    if hasattr(value, "tolist"):
        return plain(value.tolist())
    if isinstance(value, (list, tuple)):
        return [plain(v) for v in value]
    return value


def expected(name: str, index: int, stamp: dict) -> dict:
    """What message ``index`` of smoke type ``name`` holds; the talker stamps with wall time, so take its stamp."""
    values = plain(to_dict(sample_messages(index, 0)[name]))
    values["header"]["stamp"] = stamp
    return values


def start_recorder(processes, bag: Path, name: str = "recorder", *params: str):
    args = [PYTHON, "-m", "af_bag.recorder_node", "--ros-args", "-p", f"output:={bag}"]
    for param in params:
        args += ["-p", param]
    return processes.start(name, args)


def start_talker(processes, count: int, period: float):
    return processes.start(
        "talker",
        [PYTHON, "-m", "af_core.smoke", "talker", "--count", str(count), "--period", str(period), "--timeout", "60"],
    )


def file_size(path: Path) -> int:
    return path.stat().st_size if path.exists() else 0


def stream_messages(path: Path) -> list:
    """Every message a streaming reader gets from a possibly truncated file, up to the first bad record."""
    messages = []
    with open(path, "rb") as stream:
        try:
            for record in StreamReader(stream).records:
                if type(record).__name__ == "Message":
                    messages.append(record)
        except Exception:  # the truncated tail of a killed recording
            pass
    return messages


def test_recorded_graph_run_reads_back_with_rosbags_mcap_and_af_bag(processes, tmp_path):
    count = 40
    bag = tmp_path / "run"
    recorder = start_recorder(processes, bag)
    talker = start_talker(processes, count, 0.01)
    assert talker.popen.wait(timeout=90) == 0, talker.log_tail()
    # The talker waits for acknowledgements before it exits, so everything is in the recorder's queue now.
    recorder.popen.send_signal(signal.SIGINT)
    assert recorder.popen.wait(timeout=30) == 0, recorder.log_tail()
    assert "dropped (writer queue full): 0; lost before the recorder (sequence gaps): 0" in recorder.log_tail()

    # metadata.yaml as rosbag2 writes it
    info = reader.open_bag(bag)
    assert [f.path for f in info.files] == ["run_0.mcap"]
    assert {t.name: (t.type, t.message_count) for t in info.topics} == {
        topic: (TYPES[name], count) for topic, name in TOPICS.items()
    }
    assert all(t.offered_qos_profiles and t.type_description_hash.startswith("RIHS01_") for t in info.topics)

    # rosbags: connections from metadata.yaml, types from the bag's own schemas
    got: dict[str, list[dict]] = {name: [] for name in NAMES}
    with AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as bag_reader:
        assert {c.topic: c.msgcount for c in bag_reader.connections} == {topic: count for topic in TOPICS}
        for connection, _, data in bag_reader.messages():
            got[TOPICS[connection.topic]].append(plain(bag_reader.deserialize(data, connection.msgtype)))
    for name, messages in got.items():
        assert len(messages) == count, name
        for index, message in enumerate(messages):
            assert same_data(message, expected(name, index, message["header"]["stamp"])), (name, index, message)

    # mcap with the mcap_ros2 decoder: the ros2msg schemas alone decode every type
    decoded: dict[str, list[dict]] = {name: [] for name in NAMES}
    with open(bag / "run_0.mcap", "rb") as stream:
        mcap_reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        assert mcap_reader.get_header().profile == "ros2"
        schemas = {s.name: s for s in mcap_reader.get_summary().schemas.values()}
        assert set(schemas) == set(TYPES.values()) and all(s.encoding == "ros2msg" for s in schemas.values())
        assert "=" * 80 + "\nMSG: geometry_msgs/Point\n" in schemas["af_msgs/msg/Detection"].data.decode()
        for _, channel, message, value in mcap_reader.iter_decoded_messages(log_time_order=True):
            assert message.publish_time > 0 and message.log_time >= message.publish_time
            decoded[TOPICS[channel.topic]].append(plain(value))
    for name, messages in decoded.items():
        assert len(messages) == count, name
        assert all(same_data(m, expected(name, i, m["header"]["stamp"])) for i, m in enumerate(messages)), name

    # af_bag's own reader gives rclpy messages equal to what was published
    for name in NAMES:
        messages = [msg for _, msg, _ in reader.read_messages(bag, f"{SMOKE_TOPIC_PREFIX}/{name}")]
        assert len(messages) == count
        for index, msg in enumerate(messages):
            values = to_dict(msg)
            assert same_data(plain(values), expected(name, index, plain(values)["header"]["stamp"]))


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_stopping_the_recorder_mid_run_leaves_a_complete_bag(processes, tmp_path, sig):
    bag = tmp_path / "stopped"
    recorder = start_recorder(processes, bag)
    talker = start_talker(processes, 100_000, 0.002)
    assert wait_until(lambda: file_size(bag / "stopped_0.mcap") > 20_000, timeout=60), recorder.log_tail()
    recorder.popen.send_signal(sig)
    assert recorder.popen.wait(timeout=30) == 0, recorder.log_tail()
    assert talker.running()  # it really was mid-run

    info = reader.open_bag(bag)  # metadata.yaml, summary and index all present
    assert info.message_count > 100
    with AnyReader([bag]) as bag_reader:
        ids: dict[str, list[int]] = {}
        for connection, _, data in bag_reader.messages():
            ids.setdefault(connection.topic, []).append(bag_reader.deserialize(data, connection.msgtype).trial_id)
    assert sum(map(len, ids.values())) == info.message_count
    for topic, trial_ids in ids.items():
        assert trial_ids == list(range(len(trial_ids))), topic  # nothing missing, nothing out of order
        assert info.topic(topic).message_count == len(trial_ids)


def test_sigkill_loses_only_the_last_moments_and_repair_makes_a_valid_bag(processes, tmp_path):
    bag = tmp_path / "killed"
    recorder = start_recorder(processes, bag, "recorder", "flush_period:=0.25")
    start_talker(processes, 100_000, 0.002)
    path = bag / "killed_0.mcap"
    assert wait_until(lambda: file_size(path) > 100_000, timeout=60), recorder.log_tail()
    time.sleep(1.0)  # keep recording while flushes happen
    recorder.popen.send_signal(signal.SIGKILL)
    killed_ns = time.time_ns()
    recorder.popen.wait(timeout=10)

    assert not (bag / "metadata.yaml").exists()
    survived = stream_messages(path)
    assert len(survived) > 500
    # Flushed every 0.25 s: what is lost is at most the last flush period plus the chunk being filled.
    assert (killed_ns - max(m.log_time for m in survived)) / 1e9 < 2.0

    result = subprocess.run([AF, "bag", "repair", str(bag)], capture_output=True, text=True, timeout=60)
    assert result.returncode == 0, result.stderr
    assert "killed_0.mcap: repaired" in result.stdout
    assert (bag / "killed_0.mcap.orig").exists()

    info = reader.open_bag(bag)
    assert info.message_count == len(survived)
    with AnyReader([bag]) as bag_reader:
        assert sum(c.msgcount for c in bag_reader.connections) == len(survived)
        assert {c.topic for c in bag_reader.connections} == set(TOPICS)
        for connection, _, data in bag_reader.messages():
            message = bag_reader.deserialize(data, connection.msgtype)
            name = TOPICS[connection.topic]
            values = plain(message)
            assert same_data(values, expected(name, message.trial_id, values["header"]["stamp"]))

    again = subprocess.run([AF, "bag", "repair", str(bag)], capture_output=True, text=True, timeout=60)
    assert again.returncode == 0 and "killed_0.mcap: complete" in again.stdout  # idempotent


def test_split_on_trial_starts_a_file_per_trial(processes, tmp_path):
    bag = tmp_path / "trials"
    script = tmp_path / "trials.py"
    script.write_text(TRIAL_PUBLISHER)
    recorder = start_recorder(processes, bag, "recorder", "split_on_trial:=true")
    publisher = processes.start("trials", [PYTHON, str(script)])
    assert publisher.popen.wait(timeout=90) == 0, publisher.log_tail()
    recorder.popen.send_signal(signal.SIGINT)
    assert recorder.popen.wait(timeout=30) == 0, recorder.log_tail()

    info = reader.open_bag(bag)
    assert [f.path for f in info.files] == [f"trials_{i}.mcap" for i in range(3)]
    assert [f.message_count for f in info.files] == [1 + 5 + 1] * 3  # START, 5 states, END
    with AnyReader([bag]) as bag_reader:
        assert sum(1 for _ in bag_reader.messages()) == 21
    result = subprocess.run([AF, "bag", "info", str(bag)], capture_output=True, text=True, timeout=60)
    assert result.returncode == 0, result.stderr
    assert "trials:    3 (3 with START and END)" in result.stdout
    assert "trial     2  bring_left" in result.stdout and "START+END" in result.stdout


def test_image_trials_records_the_images_of_the_first_trials_only(processes, tmp_path):
    bag = tmp_path / "images"
    script = tmp_path / "trials.py"
    script.write_text(TRIAL_PUBLISHER)
    recorder = start_recorder(processes, bag, "recorder", "images:=true", "image_trials:=2")
    publisher = processes.start("trials", [PYTHON, str(script), "images"])
    assert publisher.popen.wait(timeout=90) == 0, publisher.log_tail()
    recorder.popen.send_signal(signal.SIGINT)
    assert recorder.popen.wait(timeout=30) == 0, recorder.log_tail()
    assert "recorded the images of the first 2 trial(s): no more images (1 topics)" in recorder.log_tail()

    with AnyReader([bag]) as bag_reader:
        seen: dict[str, list] = {}
        for connection, _, data in bag_reader.messages():
            message = bag_reader.deserialize(data, connection.msgtype)
            key = message.header.frame_id if connection.topic == IMAGE_TOPIC else connection.topic
            seen.setdefault(key, []).append(message)
    assert len(seen["/af/world_state"]) == 15 and len(seen["/af/trial_events"]) == 6  # every trial
    assert {key: len(found) for key, found in seen.items() if key.startswith("trial_")} == {"trial_0": 5, "trial_1": 5}
    assert seen["trial_0"][0].data.tobytes() == bytes(range(12))


IMAGE_TOPIC = "/af/observer_0/color/image_raw"
# Publishes three trials (a latched TrialEvent START, five world states, END) once the recorder listens; with the
# argument "images", also an image per world state, its frame_id naming the trial.
TRIAL_PUBLISHER = """
import sys
import time
from af_core import ros_env
ros_env.configure()
import rclpy
from rclpy.duration import Duration
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from af_msgs.msg import TrialEvent, WorldState
from sensor_msgs.msg import Image

rclpy.init()
node = rclpy.create_node("trials")
latched = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
events = node.create_publisher(TrialEvent, "/af/trial_events", latched)
states = node.create_publisher(WorldState, "/af/world_state", 100)
publishers = [events, states]
if sys.argv[1:] == ["images"]:
    images = node.create_publisher(Image, "/af/observer_0/color/image_raw", 100)
    publishers.append(images)
deadline = time.monotonic() + 60
while any(publisher.get_subscription_count() == 0 for publisher in publishers):
    assert time.monotonic() < deadline, "no recorder"
    time.sleep(0.05)
for trial in range(3):
    events.publish(TrialEvent(event=TrialEvent.START, trial_id=trial, action="bring_left", object_type="sphere"))
    time.sleep(0.05)
    for tick in range(5):
        states.publish(WorldState(tick=tick, trial_id=trial))
        if len(publishers) == 3:
            image = Image(height=2, width=2, encoding="rgb8", step=6, data=bytes(range(12)))
            image.header.frame_id = f"trial_{trial}"
            images.publish(image)
        time.sleep(0.01)
    events.publish(TrialEvent(event=TrialEvent.END, trial_id=trial, action="bring_left", object_type="sphere"))
    time.sleep(0.05)
for publisher in (events, states):
    assert publisher.wait_for_all_acked(Duration(seconds=10))
time.sleep(0.5)  # the recorder takes what is in flight
"""
