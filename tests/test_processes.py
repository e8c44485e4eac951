"""ProcessGroup.stop: SIGINT to every process before waiting for any, then SIGTERM and SIGKILL to those left."""

from __future__ import annotations

import sys
import time

from af_core.processes import ProcessGroup

# Prints when it got SIGINT, takes `linger` seconds to finish, prints when it ends; ignores SIGTERM if told to.
CHILD = """
import signal, sys, time
linger, stubborn = float(sys.argv[1]), sys.argv[2] == "stubborn"
def on_int(*_):
    print("sigint", time.monotonic(), flush=True)
    if stubborn:
        return
    time.sleep(linger)
    print("exit", time.monotonic(), flush=True)
    sys.exit(0)
signal.signal(signal.SIGINT, on_int)
if stubborn:
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
print("ready", flush=True)
while True:
    time.sleep(0.05)
"""


def _events(group: ProcessGroup, name: str) -> dict[str, float]:
    lines = (group.log_dir / f"{name}.log").read_text().split()
    return {lines[i]: float(lines[i + 1]) for i in range(len(lines)) if lines[i] in ("sigint", "exit")}


def _started(group: ProcessGroup, names) -> None:
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline:
        if all("ready" in (group.log_dir / f"{n}.log").read_text() for n in names):
            return
        time.sleep(0.05)
    raise AssertionError("the children did not start")


def test_every_process_gets_sigint_before_the_group_waits_for_any(tmp_path):
    group = ProcessGroup(tmp_path, grace=5.0)
    names = ["first", "second", "third"]
    for name in names:
        group.start(name, [sys.executable, "-c", CHILD, "0.5", "polite"])
    _started(group, names)
    codes = group.stop()
    assert codes == {"third": 0, "second": 0, "first": 0} and list(codes) == names[::-1]  # newest first
    events = {name: _events(group, name) for name in names}
    # One by one, the oldest would get its SIGINT only after the newest had exited.
    assert max(e["sigint"] for e in events.values()) < min(e["exit"] for e in events.values()), events


def test_a_process_that_ignores_sigint_and_sigterm_is_killed(tmp_path):
    group = ProcessGroup(tmp_path, grace=0.5)
    stubborn = group.start("stubborn", [sys.executable, "-c", CHILD, "0", "stubborn"])
    group.start("polite", [sys.executable, "-c", CHILD, "0", "polite"])
    _started(group, ["stubborn", "polite"])
    codes = group.stop()
    assert codes == {"polite": 0, "stubborn": -9}
    assert "sigint" in _events(group, "stubborn") and not stubborn.running()
