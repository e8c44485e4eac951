"""Benchmark (not a test): the highest message rate the recorder takes with zero drops on this machine.

For af_msgs/Detection messages and, separately, 320x240 RGB-D image pairs (sensor_msgs/Image rgb8 + 32FC1), a
publisher process sends at rising rates for a few seconds each to a recorder process; a rate passes when the
bag holds every message sent and the recorder reports no drop. Prints messages/s and MB/s per step and the
highest passing rate. "Publisher limited" means the publisher itself could not reach the target rate.

Each kind runs once per recorder ``take_batch`` given (default ``0,64``: one message per executor round, as the
recorder did before, then up to 64 more taken in the same callback), so before and after come from one run.

Run: .venv/bin/python bench/bench_bag.py [--seconds 3] [--kinds detection,images] [--take-batch 0,64]
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import sys
import tempfile
import time
from pathlib import Path

from af_core import ros_env

RATES = {"detection": [1000, 1500, 2000, 3000, 4000, 6000, 8000, 12000], "images": [10, 20, 40, 80, 160, 320, 640]}
WIDTH, HEIGHT = 320, 240


def make_messages(kind: str) -> dict:
    """Topic -> one message to publish, per step of a round (a round is one detection or one RGB-D pair)."""
    if kind == "detection":
        from af_core.smoke import sample_messages

        return {"/af/observer_0/detections": sample_messages(1, 0)["detection"]}
    from sensor_msgs.msg import Image

    rgb = Image(height=HEIGHT, width=WIDTH, encoding="rgb8", step=WIDTH * 3, data=bytes(WIDTH * HEIGHT * 3))
    depth = Image(height=HEIGHT, width=WIDTH, encoding="32FC1", step=WIDTH * 4, data=bytes(WIDTH * HEIGHT * 4))
    return {"/af/observer_0/rgb": rgb, "/af/observer_0/depth": depth}


def publish(kind: str, rate: float, seconds: float) -> dict:
    """Publisher process: wait for the recorder, send ``rate`` rounds per second for ``seconds``."""
    import rclpy
    from rclpy.duration import Duration
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from rclpy.serialization import serialize_message

    rclpy.init(args=[])
    node = rclpy.create_node("bench_publisher")
    messages = make_messages(kind)
    profile = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
    publishers = {topic: node.create_publisher(type(msg), topic, profile) for topic, msg in messages.items()}
    deadline = time.monotonic() + 60
    while any(p.get_subscription_count() == 0 for p in publishers.values()):
        if time.monotonic() > deadline:
            raise SystemExit("no recorder matched within 60 s")
        time.sleep(0.02)
    time.sleep(0.5)  # the recorder's side of the match settles
    sent, total = 0, int(rate * seconds)
    start = time.monotonic()
    while sent < total:
        due = min(total, int((time.monotonic() - start) * rate) + 1)
        while sent < due:
            for topic, msg in messages.items():
                publishers[topic].publish(msg)
            sent += 1
        time.sleep(0.0005)
    elapsed = time.monotonic() - start
    for publisher in publishers.values():
        publisher.wait_for_all_acked(Duration(seconds=30))
    size = sum(len(serialize_message(msg)) for msg in messages.values())
    return {"sent": sent * len(messages), "rounds": sent, "elapsed": elapsed, "round_bytes": size}


def step(kind: str, rate: float, seconds: float, work: Path, env: dict, take_batch: int) -> dict:
    from af_bag import reader
    from af_core.processes import ProcessGroup

    bag = work / f"{kind}_{int(rate)}_{take_batch}"
    out = work / f"{kind}_{int(rate)}_{take_batch}.json"
    recorder_args = [sys.executable, "-m", "af_bag.recorder_node", "--ros-args", "-p", f"output:={bag}"]
    recorder_args += ["-p", f"images:={'true' if kind == 'images' else 'false'}", "-p", f"take_batch:={take_batch}"]
    with ProcessGroup(work / "logs", env=env) as group:
        recorder = group.start(f"recorder_{kind}_{int(rate)}", recorder_args)
        publisher = group.start(
            f"publisher_{kind}_{int(rate)}",
            [
                sys.executable,
                __file__,
                "--publish",
                kind,
                "--rate",
                str(rate),
                "--seconds",
                str(seconds),
                "--out",
                str(out),
            ],
        )
        if publisher.popen.wait(timeout=seconds + 120) != 0:
            raise RuntimeError(f"publisher failed:\n{publisher.log_tail()}")
        time.sleep(0.5)  # let the last acknowledged messages pass the recorder's queue
        recorder.popen.send_signal(signal.SIGINT)
        recorder.popen.wait(timeout=120)
    result = json.loads(out.read_text())
    result["recorded"] = reader.open_bag(bag).message_count
    result["log"] = recorder.log_tail(3)
    return result


DETECTORS_PER_OBSERVER = 2
"""Detections per observer and tick in the graph with both perception sources (``af graph --source both``:
a sim-source and a depth detector per observer, each publishing on the observer's detections topic)."""


def graph_need() -> str:
    """The Detection rate the recorder must take in the largest graph, from its topics and the fastest action."""
    from af_core import topics
    from af_sim.actions import ACTIONS

    ticks = max(action.command_rate for action in ACTIONS.values())
    rate = len(topics.VIEWPOINTS_DEG) * ticks * DETECTORS_PER_OBSERVER
    return (
        f"the graph needs {len(topics.VIEWPOINTS_DEG)} observers x {ticks:g} ticks/s x {DETECTORS_PER_OBSERVER} "
        f"Detections per tick = {rate:g} Detection msgs/s"
    )


def bench_kind(kind: str, take_batch: int, seconds: float, work: Path, env: dict) -> None:
    """Rising rates of ``kind`` until the first loss; prints one line per step and the highest passing rate."""
    from tqdm import tqdm

    unit = "msgs" if kind == "detection" else "pairs"
    best = None
    print(f"\n{kind}, take_batch {take_batch}: target {unit}/s | achieved msgs/s | MB/s | sent | recorded | result")
    for rate in tqdm(RATES[kind], desc=kind, leave=False):
        r = step(kind, rate, seconds, work, env, take_batch)
        achieved = r["rounds"] / r["elapsed"]
        msgs_per_s = r["sent"] / r["elapsed"]
        mb_per_s = achieved * r["round_bytes"] / 1e6
        lost = r["sent"] - r["recorded"]
        limited = achieved < 0.9 * rate
        verdict = f"{lost} lost" if lost else ("ok (publisher limited)" if limited else "ok")
        tqdm.write(
            f"  {rate:>8} | {msgs_per_s:>10.0f} | {mb_per_s:7.2f} | {r['sent']:>7} | {r['recorded']:>7} | {verdict}"
        )
        if lost:
            tqdm.write("    recorder: " + r["log"].splitlines()[-1])
            break
        best = (msgs_per_s, mb_per_s)
        if limited:
            break
    if best:
        print(f"{kind}, take_batch {take_batch}: highest zero-drop rate {best[0]:.0f} msgs/s = {best[1]:.2f} MB/s")
        if kind == "detection":
            print(f"{kind}: {graph_need()}")
    else:
        print(f"{kind}, take_batch {take_batch}: drops at the lowest rate tried")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seconds", type=float, default=3.0, help="seconds of publishing per rate step")
    parser.add_argument("--kinds", default="detection,images", help="comma-separated: detection, images")
    parser.add_argument(
        "--take-batch",
        default="0,64",
        help="comma-separated recorder take_batch values to compare (0: one message per executor round, as before)",
    )
    parser.add_argument("--publish", help=argparse.SUPPRESS)
    parser.add_argument("--rate", type=float, help=argparse.SUPPRESS)
    parser.add_argument("--out", help=argparse.SUPPRESS)
    args = parser.parse_args()
    ros_env.configure()
    if args.publish:  # the publisher half, in its own process
        Path(args.out).write_text(json.dumps(publish(args.publish, args.rate, args.seconds)))
        return 0

    kinds = [k.strip() for k in args.kinds.split(",") if k.strip()]
    print(f"recorder benchmark, {os.cpu_count()} CPU cores, {args.seconds:g} s per step")
    with ros_env.reserve_domain() as domain, tempfile.TemporaryDirectory(prefix="bench_bag_") as tmp:
        env = ros_env.configure(dict(os.environ, ROS_DOMAIN_ID=str(domain)))
        for kind in kinds:
            for take_batch in [int(b) for b in args.take_batch.split(",")]:
                bench_kind(kind, take_batch, args.seconds, Path(tmp), env)
    return 0


if __name__ == "__main__":
    sys.exit(main())
