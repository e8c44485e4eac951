"""Process discipline without ROS: a child stops itself when its launcher is SIGKILLed (the lifeline), a child that
stops beating is killed and restarted or reported by its policy, and exit codes are reported as they are."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import psutil
import pytest

from af_core.lifeline import ENV
from af_core.processes import Ended, Policy, ProcessGroup, wait_until

CHILD = """
import signal, sys, time
from af_core import lifeline
# A background job of a non-interactive shell inherits SIGINT ignored; a node's rclpy installs its own handler.
signal.signal(signal.SIGINT, signal.default_int_handler)
held = lifeline.hold()
print("held", held is not None, flush=True)
period = float(sys.argv[1])
try:
    while True:
        if period and held is not None:
            held.beat()
        time.sleep(period or 1.0)
except KeyboardInterrupt:
    print("stopped by SIGINT", flush=True)
"""

PARENT = f"""
import sys, time
from af_core.processes import ProcessGroup
group = ProcessGroup(sys.argv[1], grace=5.0)  # SIGINT must be answered before SIGTERM, even under load
child = group.start("child", [sys.executable, "-c", {CHILD!r}, "0"])
print("child", child.pid, flush=True)
time.sleep(600)
"""


def gone(pid: int) -> bool:
    try:
        return psutil.Process(pid).status() == psutil.STATUS_ZOMBIE
    except psutil.NoSuchProcess:
        return True


def child(group: ProcessGroup, name: str, period: float, policy: Policy):
    process = group.start(name, [sys.executable, "-c", CHILD, str(period)], policy=policy)
    assert wait_until(lambda: "held True" in process.log_tail(), timeout=30), process.log_tail()
    return process


def supervise_until(group: ProcessGroup, timeout: float) -> list[Ended]:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if found := group.supervise():
            return found
        time.sleep(0.05)
    return []


def test_a_child_stops_itself_when_its_launcher_is_sigkilled(processes, tmp_path):
    parent = processes.start("parent", [sys.executable, "-c", PARENT, str(tmp_path / "children")])
    assert wait_until(lambda: "child " in parent.log_tail(), timeout=30), parent.log_tail()
    pid = int(parent.log_tail().split("child ")[1].split()[0])
    log = tmp_path / "children" / "child.log"
    try:
        assert wait_until(lambda: "held True" in log.read_text(), timeout=30)
        parent.popen.send_signal(signal.SIGKILL)
        parent.popen.wait(timeout=10)
        assert wait_until(lambda: gone(pid), timeout=30), "the child outlived its launcher"
        text = log.read_text()
        # It stopped the way its launcher would have stopped it: SIGINT first, so it could clean up.
        assert f"launcher (pid {parent.pid}) is gone: stopping" in text and "stopped by SIGINT" in text, text
    finally:
        if not gone(pid):
            os.kill(pid, signal.SIGKILL)


def test_a_child_that_stops_beating_is_killed_and_restarted_by_its_policy(tmp_path):
    with ProcessGroup(tmp_path / "logs", grace=1.0) as group:
        beating = child(group, "beating", 0.1, Policy(respawn=1, heartbeat_timeout_s=1.0))
        assert wait_until(lambda: beating.lifeline.read_beats() is not None, timeout=10)
        assert group.supervise() == []
        os.kill(beating.pid, signal.SIGSTOP)  # hung: alive, but its loop no longer runs
        (ended,) = supervise_until(group, timeout=10)
        assert ended.process is beating and ended.reason.startswith("hung: no heartbeat for ")
        assert ended.reason.endswith("s (killed with SIGKILL)") and beating.popen.returncode == -signal.SIGKILL
        fresh = ended.restarted
        assert fresh is not None and fresh.pid != beating.pid and fresh.restarts == 1 and fresh.running()
        assert wait_until(lambda: fresh.lifeline.read_beats() is not None, timeout=10)
        os.kill(fresh.pid, signal.SIGSTOP)
        (ended,) = supervise_until(group, timeout=10)
        assert ended.process is fresh and ended.restarted is None, "respawn=1: one restart, then the caller stops"
        assert group.supervise() == [], "an ended process is reported once"

        # A child that never beats is hung once its first heartbeat is overdue.
        silent = child(group, "silent", 0.0, Policy(heartbeat_timeout_s=1.0, first_heartbeat_s=1.5))
        (ended,) = supervise_until(group, timeout=10)
        assert ended.process is silent and ended.reason.startswith("hung: no heartbeat for ")
        assert time.monotonic() - silent.started_at >= 1.5


@pytest.mark.parametrize(
    ("code", "policy", "done"),
    [(0, Policy(done_on_success=True), True), (0, Policy(), False), (1, Policy(done_on_success=True), False)],
    ids=["success-is-done", "success-not-expected", "failure"],
)
def test_an_ended_child_is_reported_with_its_exit_code_and_its_policy(tmp_path, code, policy, done):
    with ProcessGroup(tmp_path / "logs", grace=1.0) as group:
        process = group.start("once", [sys.executable, "-c", f"raise SystemExit({code})"], policy=policy)
        (ended,) = supervise_until(group, timeout=30)
        assert (ended.process, ended.reason, ended.done, ended.restarted) == (process, f"exit code {code}", done, None)


def test_a_lifeline_is_not_inherited_and_a_stale_variable_is_ignored(tmp_path):
    grandchild = f"import os; print('grandchild sees', os.environ.get({ENV!r}))"
    script = f"""
import subprocess, sys
from af_core import lifeline
print("held", lifeline.hold() is not None, flush=True)
subprocess.run([sys.executable, "-c", {grandchild!r}])
"""
    with ProcessGroup(tmp_path / "logs", grace=1.0) as group:
        process = group.start("child", [sys.executable, "-c", script])
        assert process.popen.wait(timeout=30) == 0
        assert wait_until(lambda: "grandchild sees None" in process.log_tail(), timeout=5), process.log_tail()
        assert "held True" in process.log_tail()
    # A variable whose descriptor is not a socket (it outlived its lifeline) is no lifeline.
    stale = {**os.environ, ENV: f"0,{os.getpid()},1.0"}
    out = subprocess.run(
        [sys.executable, "-c", "from af_core import lifeline; print(lifeline.hold())"],
        env=stale,
        stdin=subprocess.DEVNULL,
        capture_output=True,
        text=True,
        timeout=30,
    )
    assert out.stdout.strip() == "None", out.stdout + out.stderr


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_a_node_stops_cleanly_on_sigint_and_sigterm(processes, sig):
    from af_core.declaration import node_kinds

    argv = [str(node_kinds()["transformer"].path()), "--ros-args", "-r", "__node:=af_transformer"]
    node = processes.start("transformer", argv)
    # Its heartbeat comes from its executor: once it beats, the node spins.
    assert wait_until(lambda: node.lifeline.read_beats() is not None, timeout=60), node.log_tail()
    node.popen.send_signal(sig)
    assert node.popen.wait(timeout=30) == 0, node.log_tail()


SLOW_TO_STOP = """
import signal, sys, time
signal.signal(signal.SIGINT, signal.default_int_handler)
print("ready", flush=True)
try:
    time.sleep(600)
except KeyboardInterrupt:
    print("SIGINT at", time.time(), flush=True)
    time.sleep(1.0)  # like a ROS 2 process leaving its DDS participant
    print("ended at", time.time(), flush=True)
"""


def stop_times(group: ProcessGroup, count: int, at_once: int) -> dict[str, tuple[float, float]]:
    """Start ``count`` processes that take a second to stop, stop the group ``at_once`` at a time; returns when
    each got its SIGINT and when it ended, by name (asserting every one ended cleanly, newest first)."""
    started = [group.start(f"slow_{i}", [sys.executable, "-c", SLOW_TO_STOP]) for i in range(count)]
    for process in started:
        assert wait_until(lambda p=process: "ready" in p.log_tail(), timeout=30), process.log_tail()
    group.stop_at_once = at_once
    codes = group.stop()
    assert list(codes) == [f"slow_{i}" for i in reversed(range(count))]
    assert set(codes.values()) == {0}
    times = {}
    for process in started:
        lines = dict(line.rsplit(" ", 1) for line in process.log_tail().splitlines() if " at " in line)
        times[process.name] = (float(lines["SIGINT at"]), float(lines["ended at"]))
    return times


def test_a_group_stops_several_processes_at_a_time_not_one_after_another(tmp_path):
    """With room for all, every process gets its SIGINT before the first has finished stopping."""
    times = stop_times(ProcessGroup(tmp_path, grace=20.0), 4, at_once=4)
    assert max(signalled for signalled, _ in times.values()) < min(ended for _, ended in times.values()), times


def test_a_group_stops_no_more_processes_at_a_time_than_allowed(tmp_path):
    """Two at a time: the newest two first, and each of the older two only after one of them has ended."""
    times = stop_times(ProcessGroup(tmp_path, grace=20.0), 4, at_once=2)
    newest_end = min(times["slow_3"][1], times["slow_2"][1])
    assert times["slow_1"][0] >= newest_end and times["slow_0"][0] >= newest_end, times
