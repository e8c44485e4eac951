"""'af up --foxglove' serves the live graph over Foxglove's WebSocket protocol: a plain WebSocket client sees the
channels advertised with their ros2msg schemas, subscribes and receives the messages (CDR, on the sim's clock);
the server listens on 127.0.0.1 only; the layout in docs/ is the one the code builds.

The launcher runs as its own process through the ``processes`` fixture, which stops it whatever happens.
"""

from __future__ import annotations

import json
import socket
import struct
import sys
import time
from pathlib import Path

import psutil
import pytest

from af_bag.schema import message_definition
from af_core import stamps, topics
from af_core.processes import wait_until

AF = str(Path(sys.prefix) / "bin" / "af")
ROOT = Path(__file__).resolve().parents[1]
SUBPROTOCOL = "foxglove.sdk.v1"
MESSAGE_DATA, TIME = 0x01, 0x02
"""Opcodes of the server's binary messages."""
EXPECTED = {
    topics.WORLD_STATE: "af_msgs/msg/WorldState",
    topics.TRIAL_EVENTS: "af_msgs/msg/TrialEvent",
    topics.observer_topic(0, "detections"): "af_msgs/msg/Detection",
    topics.observer_topic(0, "window"): "af_msgs/msg/FrameWindow",
    topics.TF: "tf2_msgs/msg/TFMessage",
    topics.TF_STATIC: "tf2_msgs/msg/TFMessage",
    topics.ROBOT_DESCRIPTION: "std_msgs/msg/String",
}


def free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def write_config(path: Path) -> Path:
    path.write_text(
        """launcher:
  ros__parameters:
    observers: [0]
    grace_s: 3.0
sim_node:
  ros__parameters:
    study: single
    actions: [push]
    objects: [vertical_cylinder]
    trials_per_combination: 50
    start_delay: 1.0
/**:
  ros__parameters:
    study: single
"""
    )
    return path


def bridge_process(launcher_pid: int) -> psutil.Process | None:
    for child in psutil.Process(launcher_pid).children():
        try:
            if "__node:=af_foxglove_bridge" in " ".join(child.cmdline()):
                return child
        except psutil.NoSuchProcess:
            continue
    return None


def test_af_up_foxglove_advertises_ros2msg_channels_and_streams_them(tmp_path, processes):
    from rclpy.serialization import deserialize_message
    from std_msgs.msg import String
    from websockets.sync.client import connect

    from af_msgs.msg import WorldState

    port = free_port()
    config = write_config(tmp_path / "graph.yaml")
    launcher = processes.start("launcher", [AF, "up", str(config), "--foxglove", str(port), "--log-dir", str(tmp_path)])
    log = launcher.log_path
    assert wait_until(lambda: "Foxglove WebSocket server on ws://127.0.0.1:" in log.read_text(), timeout=120), (
        log.read_text()
    )
    bridge = bridge_process(launcher.pid)
    assert bridge is not None
    listening = [c for c in bridge.net_connections(kind="inet") if c.status == psutil.CONN_LISTEN]
    assert listening and all(c.laddr.ip == "127.0.0.1" for c in listening), listening
    assert {c.laddr.port for c in listening} == {port}

    channels: dict[str, dict] = {}
    received: dict[int, list[tuple[int, bytes]]] = {}
    times: list[int] = []
    with connect(f"ws://127.0.0.1:{port}", subprotocols=[SUBPROTOCOL], open_timeout=30) as client:
        assert client.subprotocol == SUBPROTOCOL
        first = json.loads(client.recv(timeout=30))
        assert first["op"] == "serverInfo" and "time" in first["capabilities"], first
        deadline = time.monotonic() + 120
        while set(EXPECTED) - set(channels) and time.monotonic() < deadline:
            message = client.recv(timeout=60)
            if isinstance(message, str) and json.loads(message)["op"] == "advertise":
                channels.update({c["topic"]: c for c in json.loads(message)["channels"]})
        assert set(EXPECTED) <= set(channels), sorted(channels)
        for topic, type_name in EXPECTED.items():
            channel = channels[topic]
            assert channel["encoding"] == "cdr" and channel["schemaEncoding"] == "ros2msg", channel
            assert channel["schemaName"] == type_name
            assert channel["schema"] == message_definition(type_name), topic  # the full concatenated definition
        assert "MSG: geometry_msgs/Pose" in channels[topics.WORLD_STATE]["schema"]
        assert not [t for t in channels if not (t.startswith("/af/") or t in EXPECTED)], sorted(channels)

        wanted = {1: topics.WORLD_STATE, 2: topics.ROBOT_DESCRIPTION, 3: topics.TF_STATIC}
        subscriptions = [{"id": i, "channelId": channels[t]["id"]} for i, t in wanted.items()]
        client.send(json.dumps({"op": "subscribe", "subscriptions": subscriptions}))
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and not (all(received.get(i) for i in wanted) and len(received[1]) >= 5):
            message = client.recv(timeout=30)
            if isinstance(message, bytes) and message[0] == MESSAGE_DATA:
                subscription, log_time = struct.unpack_from("<IQ", message, 1)
                received.setdefault(subscription, []).append((log_time, message[13:]))
            elif isinstance(message, bytes) and message[0] == TIME:
                times.append(struct.unpack_from("<Q", message, 1)[0])
    assert all(received.get(i) for i in wanted), {wanted[i]: len(received.get(i, [])) for i in wanted}
    # The latched robot model reaches a client that subscribed long after it was published.
    urdf = deserialize_message(received[2][0][1], String).data
    assert urdf.lstrip().startswith("<") and "<robot" in urdf
    # World states decode from the CDR bytes; their log time is the sim's clock, the time base of the stamps.
    for log_time, data in received[1]:
        state = deserialize_message(data, WorldState)
        stamp = stamps.to_ns(state.header.stamp)
        assert abs(log_time - stamp) < 1_000_000_000, (log_time, stamp)
    assert times and max(times) < 1e6 * 1e9, "the server's time is the sim's clock, not the wall clock"


def test_the_layout_in_docs_is_the_one_the_code_builds():
    from af_bag.foxglove_layout import layout

    written = json.loads((ROOT / "docs" / "foxglove-layout.json").read_text())
    assert written == layout(), "run: python -m af_bag.foxglove_layout > docs/foxglove-layout.json"
    text = json.dumps(written)
    for topic in (topics.ROBOT_DESCRIPTION, topics.observer_topic(90, "color/image_raw"), "/prediction"):
        assert topic in text


@pytest.mark.parametrize("host", ["127.0.0.1", "0.0.0.0"])
def test_af_graph_shows_the_bridge_and_where_it_listens(host, capsys):
    from af_core import cli

    assert cli.main(["graph", "--observers", "0", "--foxglove", "9000", "--foxglove-host", host]) == 0
    out = capsys.readouterr().out
    assert "af_foxglove_bridge  (foxglove:" in out
    assert f"param host = '{host}'" in out and "param port = 9000" in out
    assert f"Foxglove on ws://{host}:9000" in out
    assert "param use_sim_time = True" in out


def test_a_port_in_use_stops_the_bridge_with_exit_code_2_naming_it():
    import subprocess

    bridge = str(Path(sys.prefix) / "lib" / "af_bag" / "foxglove_bridge")
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        done = subprocess.run([bridge, "--ros-args", "-p", f"port:={port}"], capture_output=True, text=True, timeout=60)
    assert done.returncode == 2, done.stderr
    assert f"cannot serve Foxglove on 127.0.0.1:{port}" in done.stderr and "Traceback" not in done.stderr
