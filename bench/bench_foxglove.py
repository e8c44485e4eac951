"""Benchmark (not a test): what a Foxglove client gets from 'af up --foxglove' and what the bridge costs.

Starts 'af up' with one depth observer (camera, depth detector, transformer) and the Foxglove bridge in a ROS
domain of its own, connects a WebSocket client (subprotocol foxglove.sdk.v1), subscribes to the colour images,
the world states and /tf, and counts for --seconds what arrives: messages/s and MB/s per topic, and the bridge
process's CPU time over the same window.

Run: .venv/bin/python bench/bench_foxglove.py [--seconds 10]
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import psutil

from af_core import ros_env, topics

TOPICS = (topics.observer_topic(0, "color/image_raw"), topics.WORLD_STATE, topics.TF)
CONFIG = """launcher:
  ros__parameters:
    observers: [0]
    source: depth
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


def free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def listening_bridge(launcher: subprocess.Popen, port: int) -> psutil.Process | None:
    """The bridge process once it listens on ``port``."""
    for child in psutil.Process(launcher.pid).children():
        if "__node:=af_foxglove_bridge" in " ".join(child.cmdline()):
            if any(c.status == psutil.CONN_LISTEN and c.laddr.port == port for c in child.net_connections("inet")):
                return child
    return None


def measure(port: int, seconds: float, process: psutil.Process) -> None:
    from websockets.sync.client import connect

    channels: dict[str, int] = {}
    with connect(f"ws://127.0.0.1:{port}", subprotocols=["foxglove.sdk.v1"], open_timeout=30) as client:
        deadline = time.monotonic() + 120
        while set(TOPICS) - set(channels) and time.monotonic() < deadline:
            message = client.recv(timeout=60)
            if isinstance(message, str) and json.loads(message)["op"] == "advertise":
                channels.update({c["topic"]: c["id"] for c in json.loads(message)["channels"]})
        missing = set(TOPICS) - set(channels)
        if missing:
            raise SystemExit(f"not advertised within 120 s: {sorted(missing)}")
        subscriptions = [{"id": i, "channelId": channels[t]} for i, t in enumerate(TOPICS, start=1)]
        client.send(json.dumps({"op": "subscribe", "subscriptions": subscriptions}))
        counts, sizes = [0] * len(TOPICS), [0] * len(TOPICS)
        cpu_before = sum(process.cpu_times()[:2])
        started = time.monotonic()
        while time.monotonic() - started < seconds:
            message = client.recv(timeout=30)
            if isinstance(message, bytes) and message[0] == 0x01:
                subscription = int.from_bytes(message[1:5], "little")
                counts[subscription - 1] += 1
                sizes[subscription - 1] += len(message) - 13
        elapsed = time.monotonic() - started
        cpu = sum(process.cpu_times()[:2]) - cpu_before
    print(f"received over Foxglove's WebSocket in {elapsed:.1f} s:")
    for topic, count, size in zip(TOPICS, counts, sizes, strict=True):
        print(f"  {topic:<32} {count / elapsed:8.1f} msgs/s {size / elapsed / 1e6:8.2f} MB/s")
    print(f"bridge CPU: {cpu / elapsed * 100:.0f} % of one core ({cpu:.1f} s in {elapsed:.1f} s)")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seconds", type=float, default=10.0, help="measuring window (default 10)")
    args = parser.parse_args()
    ros_env.configure()
    af = str(Path(sys.prefix) / "bin" / "af")
    port = free_port()
    with tempfile.TemporaryDirectory() as tmp, ros_env.reserve_domain() as domain:
        config = Path(tmp) / "graph.yaml"
        config.write_text(CONFIG)
        env = {**os.environ, "ROS_DOMAIN_ID": str(domain)}
        argv = [af, "up", str(config), "--foxglove", str(port), "--log-dir", tmp]
        launcher = subprocess.Popen(argv, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        try:
            deadline = time.monotonic() + 120
            process = None
            while process is None and time.monotonic() < deadline:
                time.sleep(0.5)
                process = listening_bridge(launcher, port)
            if process is None:
                raise SystemExit("the bridge did not start within 120 s")
            measure(port, args.seconds, process)
        finally:
            launcher.send_signal(signal.SIGINT)
            launcher.wait(timeout=60)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
