"""Every af_msgs type published by a node in one process arrives intact at a node in another."""

import json

from af_core.sockets import non_loopback_sockets
from helpers import PYTHON


def test_af_msgs_round_trip_between_processes(processes, tmp_path):
    out = tmp_path / "received.json"
    listener = processes.start(
        "listener", [PYTHON, "-m", "af_core.smoke", "listener", "--count", "10", "--timeout", "60", "--out", str(out)]
    )
    talker = processes.start(
        "talker", [PYTHON, "-m", "af_core.smoke", "talker", "--count", "10", "--period", "0.02", "--timeout", "60"]
    )
    assert talker.popen.wait(timeout=90) == 0, talker.log_tail()
    assert listener.popen.wait(timeout=90) == 0, listener.log_tail()
    result = json.loads(out.read_text())
    assert set(result) == {"trial_event", "world_state", "detection", "window", "prediction"}
    for name, stats in result.items():
        assert stats["type"].startswith("af_msgs/msg/"), name
        assert stats["received"] == stats["expected"] == 10, (name, stats)
        assert stats["intact"] == 10, (name, stats)


def test_smoke_processes_stay_on_loopback(processes, tmp_path):
    listener = processes.start(
        "listener",
        [
            PYTHON,
            "-m",
            "af_core.smoke",
            "listener",
            "--count",
            "1000000",
            "--timeout",
            "60",
            "--out",
            str(tmp_path / "r.json"),
        ],
    )
    talker = processes.start(
        "talker", [PYTHON, "-m", "af_core.smoke", "talker", "--count", "1000000", "--period", "0.01", "--timeout", "60"]
    )
    from af_core.processes import wait_until
    from af_core.sockets import bound_sockets

    assert wait_until(lambda: "matched" in talker.log_tail() or len(bound_sockets(talker.pid)) >= 2, timeout=30)
    for proc in (listener, talker):
        assert proc.running(), proc.log_tail()
        assert non_loopback_sockets(proc.pid) == []


IDLE_NODE = (
    "from af_core import ros_env; ros_env.configure(); import rclpy; rclpy.init(); "
    "node = rclpy.create_node('idle'); print('up', flush=True); rclpy.spin(node)"
)


def test_late_participants_discover_each_other(processes, tmp_path):
    """Unicast discovery only announces to a range of participant ids: with six nodes already up, two more
    must still find each other (Fast DDS's default range of 4 fails this)."""
    from af_core.processes import wait_until

    idle = [processes.start(f"idle_{i}", [PYTHON, "-c", IDLE_NODE]) for i in range(6)]
    assert wait_until(lambda: all("up" in p.log_tail() for p in idle), timeout=60)
    out = tmp_path / "received.json"
    listener = processes.start(
        "listener", [PYTHON, "-m", "af_core.smoke", "listener", "--count", "3", "--timeout", "30", "--out", str(out)]
    )
    talker = processes.start("talker", [PYTHON, "-m", "af_core.smoke", "talker", "--count", "3", "--timeout", "30"])
    assert talker.popen.wait(timeout=60) == 0, talker.log_tail()
    assert listener.popen.wait(timeout=60) == 0, listener.log_tail()
    assert all(stats["intact"] == 3 for stats in json.loads(out.read_text()).values())
