"""A bag replayed by ``af replay`` into the graph: a subscriber in another process receives every message
of every af_msgs type, intact and in order."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

from rclpy.serialization import serialize_message

from af_bag.writer import BagWriter
from af_core.smoke import SMOKE_TOPIC_PREFIX, sample_messages
from helpers import PYTHON, write_smoke_bag

AF = str(Path(PYTHON).parent / "af")


def test_replay_as_fast_as_possible_delivers_every_message_in_order(processes, tmp_path):
    count = 300
    bag = tmp_path / "smoke"
    write_smoke_bag(bag, count)
    out = tmp_path / "received.json"
    listener = processes.start(
        "listener",
        [PYTHON, "-m", "af_core.smoke", "listener", "--count", str(count), "--timeout", "90", "--out", str(out)],
    )
    replay = processes.start("replay", [AF, "replay", str(bag), "--rate", "0", "--wait", "60", "--no-progress"])
    assert replay.popen.wait(timeout=120) == 0, replay.log_tail()
    assert listener.popen.wait(timeout=120) == 0, listener.log_tail()
    # The listener compares message i of each type with sample_messages(i): intact means complete and in order.
    for name, stats in json.loads(out.read_text()).items():
        assert stats["received"] == stats["intact"] == count, (name, stats)
    summary = replay.log_tail(40)
    assert f"replayed {bag}: {5 * count} messages on 5 topics, 1 pass(es)" in summary
    assert "no subscriber matched" not in summary and "timed out" not in summary


def test_replay_selects_topics_and_publishes_the_recorded_clock(tmp_path):
    bag = tmp_path / "smoke"
    write_smoke_bag(bag, 20, period_ns=10_000_000)
    result = subprocess.run(
        [AF, "replay", str(bag), "--rate", "4", "--clock", "--topics", "*/detection,*/window", "--wait", "0.2"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert result.returncode == 0, result.stderr
    assert f"replayed {bag}: 40 messages on 2 topics" in result.stdout
    assert f"  {SMOKE_TOPIC_PREFIX}/detection [af_msgs/msg/Detection]: 20" in result.stdout
    assert "  /clock [rosgraph_msgs/msg/Clock]: 20" in result.stdout
    assert "trial_event" not in result.stdout


def test_replay_with_clock_publishes_the_recorded_sim_clock(rclpy_context, tmp_path):
    """A default recording holds the sim's /clock: --clock replays it, even when --topics leaves it out, and makes
    no second clock from the log times; a bag without /clock gets one made from them."""
    import rclpy
    from builtin_interfaces.msg import Time
    from rosgraph_msgs.msg import Clock

    from af_bag.replay import Replayer

    detections = f"{SMOKE_TOPIC_PREFIX}/detection"
    with BagWriter(tmp_path / "with_clock") as writer:
        writer.add_topic("/clock", "rosgraph_msgs/msg/Clock")
        writer.add_topic(detections, "af_msgs/msg/Detection")
        for index in range(3):
            log_time = 1_700_000_000_000_000_000 + index
            writer.write("/clock", serialize_message(Clock(clock=Time(sec=index))), log_time)
            writer.write(detections, serialize_message(sample_messages(index, log_time)["detection"]), log_time)
    write_smoke_bag(tmp_path / "without_clock", 2)
    node = rclpy.create_node("replay_probe", context=rclpy_context)
    try:
        clocked = Replayer(node, tmp_path / "with_clock", topics=detections, clock=True)
        assert set(clocked.publishers) == {"/clock", detections} and clocked.clock_publisher is None
        assert set(Replayer(node, tmp_path / "with_clock", topics=detections).publishers) == {detections}
        assert Replayer(node, tmp_path / "without_clock", clock=True).clock_publisher is not None
    finally:
        node.destroy_node()
