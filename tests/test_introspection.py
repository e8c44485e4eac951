"""'af topic list|echo|hz' and 'af node list' look at a running graph as 'ros2 topic' and 'ros2 node' do: a
talker in this process (the test's own ROS domain, loopback profile) and the commands as subprocesses."""

from __future__ import annotations

import re
import subprocess
import sys
import threading
from pathlib import Path

import pytest

AF = str(Path(sys.prefix) / "bin" / "af")
TOPIC = "/af/test/chatter"
RATE_HZ = 20.0


@pytest.fixture
def talker(rclpy_context):
    """``std_msgs/String`` on /af/test/chatter at 20 Hz from a node named af_test_talker, and a latched
    ``/robot_description`` (transient local) published once."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import DurabilityPolicy, QoSProfile
    from std_msgs.msg import String

    node = rclpy.create_node("af_test_talker", context=rclpy_context)
    chatter = node.create_publisher(String, TOPIC, 10)
    latched = node.create_publisher(
        String, "/robot_description", QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL)
    )
    latched.publish(String(data="<robot name='test'/>"))
    count = [0]

    def tick() -> None:
        count[0] += 1
        chatter.publish(String(data=f"hello {count[0]}"))

    node.create_timer(1.0 / RATE_HZ, tick)
    executor = SingleThreadedExecutor(context=rclpy_context)
    executor.add_node(node)
    thread = threading.Thread(target=executor.spin, daemon=True)
    thread.start()
    yield node
    executor.shutdown()
    thread.join(timeout=5)
    node.destroy_node()


def af(*args: str, timeout: float = 60) -> subprocess.CompletedProcess:
    return subprocess.run([AF, *args], capture_output=True, text=True, timeout=timeout)


def topic_list(*options: str, attempts: int = 3):
    """``af topic list OPTIONS``, asked again (up to ``attempts`` times) while the talker's topic is missing: on the
    2-core machine under load, discovery can take longer than the spin time (CI once listed only the command's own
    topics)."""
    for _ in range(attempts):
        result = af("topic", "list", *options, "--spin-time", "3")
        if result.returncode != 0 or TOPIC in result.stdout:
            break
    return result


def test_topic_list_shows_the_graphs_topics_sorted_with_types(talker):
    plain = topic_list()
    assert plain.returncode == 0, plain.stderr
    names = plain.stdout.split()
    assert TOPIC in names and "/robot_description" in names and names == sorted(names)
    typed = topic_list("-t")
    assert f"{TOPIC} [std_msgs/msg/String]" in typed.stdout.splitlines()


def test_node_list_shows_the_talker(talker):
    result = af("node", "list", "--spin-time", "3")
    assert result.returncode == 0, result.stderr
    assert "/af_test_talker" in result.stdout.splitlines()
    assert "/af_introspect" not in result.stdout


def test_topic_echo_prints_yaml_messages_and_gets_latched_ones(talker):
    result = af("topic", "echo", TOPIC, "--count", "3", "--timeout", "30")
    assert result.returncode == 0, result.stderr
    blocks = [b.strip() for b in result.stdout.split("---") if b.strip()]
    assert len(blocks) == 3 and all(re.fullmatch(r"data: hello \d+", b) for b in blocks), result.stdout
    latched = af("topic", "echo", "/robot_description", "--once", "--timeout", "30")
    assert latched.stdout.strip() == "data: <robot name='test'/>\n---", latched.stdout


def test_topic_hz_measures_the_rate(talker):
    result = af("topic", "hz", TOPIC, "--duration", "4", "--timeout", "30")
    assert result.returncode == 0, result.stderr
    rates = [float(x) for x in re.findall(r"average rate: ([\d.]+)", result.stdout)]
    assert rates, result.stdout
    assert 0.5 * RATE_HZ < rates[-1] < 1.5 * RATE_HZ, result.stdout
    assert re.search(r"\tmin: [\d.]+s max: [\d.]+s std dev: [\d.]+s window: \d+", result.stdout)


def test_echo_of_a_topic_nobody_publishes_gives_up_after_its_timeout():
    result = af("topic", "echo", "/af/nobody", "--timeout", "1")
    assert result.returncode == 1
    assert "does not appear to be published yet" in result.stderr and "no publisher of /af/nobody" in result.stderr
