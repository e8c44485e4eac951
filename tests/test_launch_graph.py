"""'af up' starts the real graph: a trial flows end to end, a killed node is named and restarted (or the
graph stopped), SIGINT stops everything, and nothing the launcher started is left afterwards.

The launcher runs as its own process (``.venv/bin/af up``) so that its signals are real; it is started through
the ``processes`` fixture, which stops it at teardown whatever happens. Tests kill only PIDs their launcher
started (children of its PID).
"""

from __future__ import annotations

import json
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import psutil
import pytest

from af_core import topics
from af_core.processes import wait_until
from helpers import probe_node, spin_until

AF = str(Path(sys.prefix) / "bin" / "af")
VIEWS = (0, 180)


@pytest.fixture(scope="module")
def trials(tmp_path_factory) -> Path:
    """A few simulated push and poke trials as ``af trial --json`` lines."""
    from af_sim.trial import TrialRunner, make_trial_spec

    path = tmp_path_factory.mktemp("trials") / "trials.jsonl"
    with TrialRunner() as runner, path.open("w") as handle:
        for a, action in enumerate(("push", "poke")):
            for i in range(4):
                spec = make_trial_spec(action, "vertical_cylinder", study="single", seed=100 * a + i)
                handle.write(json.dumps(runner.run(spec).to_json()) + "\n")
    return path


def train(trials: Path, path: Path, *options: str) -> Path:
    argv = [AF, "train", "--trials", str(trials), "--frame", "af", "--epochs", "30", "--seeds", "7", "--out", str(path)]
    subprocess.run([*argv, *options], check=True, capture_output=True, timeout=300)
    return path


@pytest.fixture(scope="module")
def model(trials, tmp_path_factory) -> Path:
    """A small AF model trained on :func:`trials` (it only has to predict something)."""
    return train(trials, tmp_path_factory.mktemp("model") / "model.afm")


@pytest.fixture(scope="module")
def early_model(trials, tmp_path_factory) -> Path:
    """:func:`model` with its early-recognition ensembles (``af train --early``)."""
    return train(trials, tmp_path_factory.mktemp("early") / "early.afm", "--early")


def write_config(path: Path, observers, on_node_exit: str, realtime: float = 1.0, **launcher) -> Path:
    extra = "".join(f"    {key}: {value}\n" for key, value in launcher.items())
    path.write_text(
        f"""launcher:
  ros__parameters:
    observers: {list(observers)}
    on_node_exit: {on_node_exit}
    grace_s: 3.0
    compose: none
{extra}sim_node:
  ros__parameters:
    study: single
    actions: [push, poke]
    objects: [vertical_cylinder]
    trials_per_combination: 50
    realtime_factor: {realtime}
    start_delay: 1.0
/**:
  ros__parameters:
    study: single
"""
    )
    return path


def children(pid: int) -> dict[str, psutil.Process]:
    """The launcher's node processes by ROS node name (from their ``-r __node:=NAME`` argument)."""
    found = {}
    for child in psutil.Process(pid).children():
        try:
            match = re.search(r"__node:=(\w+)", " ".join(child.cmdline()))
        except psutil.NoSuchProcess:
            continue
        if match:
            found[match.group(1)] = child
    return found


def output(launcher) -> str:
    return launcher.log_path.read_text(errors="replace")


def gone(process: psutil.Process) -> bool:
    try:
        return not process.is_running() or process.status() == psutil.STATUS_ZOMBIE
    except psutil.NoSuchProcess:
        return True


def assert_all_gone(seen: dict[int, psutil.Process]) -> None:
    alive = []
    for process in seen.values():
        try:
            if process.is_running() and process.status() != psutil.STATUS_ZOMBIE:
                alive.append(process)
        except psutil.NoSuchProcess:
            pass
    assert not alive, f"left running: {alive}"


class Counter:
    """Counts messages on the graph's topics from this test process."""

    def __init__(self, context):
        from rclpy.qos import QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
        from sensor_msgs.msg import Image

        from af_msgs.msg import Detection, FrameWindow, Prediction, WorldState

        self.node, self.executor = probe_node(context, "launch_test_counter")
        self.counts: dict[str, int] = {}
        self.first: dict[str, float] = {}
        qos = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE)
        subscribed = [(WorldState, topics.WORLD_STATE)]
        for k in VIEWS:
            subscribed += [
                (Image, topics.observer_topic(k, "color/image_raw")),
                (Detection, topics.observer_topic(k, "detections")),
                (FrameWindow, topics.observer_topic(k, "window")),
                (Prediction, topics.observer_topic(k, "prediction")),
            ]
        for kind, topic in subscribed:
            self.counts[topic] = 0
            # Cameras publish best effort (sensor data): a reliable subscription would not match them.
            profile = qos_profile_sensor_data if kind is Image else qos
            self.node.create_subscription(kind, topic, lambda msg, t=topic: self._count(t), profile)

    def _count(self, topic: str) -> None:
        self.counts[topic] += 1
        self.first.setdefault(topic, time.monotonic())

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()


def spin_until_it_ends(launcher, executor, node) -> None:
    """Spin the probe ``node`` while ``launcher`` runs and a moment after (what is still in flight), then shut the
    probe down (also when spinning fails)."""
    try:
        while launcher.running():
            executor.spin_once(timeout_sec=0.05)
        for _ in range(40):
            executor.spin_once(timeout_sec=0.05)
    finally:
        executor.shutdown()
        node.destroy_node()


def test_full_graph_restarts_a_killed_detector_and_stops_cleanly_on_sigint(tmp_path, processes, rclpy_context, model):
    config = write_config(tmp_path / "graph.yaml", VIEWS, "restart")
    counter = Counter(rclpy_context)
    started = time.monotonic()
    argv = [AF, "up", str(config), "--source", "depth", "--lockstep", "--model", str(model), "--log-dir", str(tmp_path)]
    launcher = processes.start("launcher", argv)
    seen: dict[int, psutil.Process] = {}
    try:
        # A trial flows end to end: world state, images, detections, windows and a prediction on every observer.
        assert spin_until(counter.executor, lambda: all(counter.counts.values()), timeout=150), (
            counter.counts,
            output(launcher),
        )
        first_prediction = min(v for t, v in counter.first.items() if t.endswith("/prediction")) - started
        ready = re.search(r"graph ready in ([\d.]+) s", output(launcher))
        print(f"graph ready {ready.group(1)} s; first prediction {first_prediction:.1f} s after 'af up'")
        nodes = children(launcher.pid)
        expected = {"camera_0", "camera_180", "detector_0", "detector_180", "af_transformer", "af_predictor"}
        assert set(nodes) == {*expected, "sim_node"}, nodes
        seen.update({p.pid: p for p in nodes.values()})
        assert wait_until(lambda: "[live] observer_180 AF: trial" in output(launcher), timeout=30), output(launcher)
        assert "[detector_180] " in output(launcher) and (tmp_path / "logs" / "detector_180.log").stat().st_size > 0

        victim = nodes["detector_180"]
        victim.send_signal(signal.SIGKILL)
        restarted = "restarted detector_180 (pid "
        assert wait_until(lambda: restarted in output(launcher), timeout=30), output(launcher)[-3000:]
        text = output(launcher)
        assert f"detector_180 (pid {victim.pid}) died: killed by SIGKILL; last lines:" in text
        fresh = children(launcher.pid)["detector_180"]
        assert fresh.pid != victim.pid
        seen[fresh.pid] = fresh
        detections = topics.observer_topic(180, "detections")
        before = counter.counts[detections]
        assert spin_until(counter.executor, lambda: counter.counts[detections] > before + 5, timeout=60), (
            "no detections again"
        )
        seen.update({p.pid: p for p in children(launcher.pid).values()})
    finally:
        counter.close()
    launcher.popen.send_signal(signal.SIGINT)
    code = launcher.popen.wait(timeout=60)
    text = output(launcher)
    assert "SIGINT: stopping the graph" in text, text[-3000:]
    order = [m.group(1) for m in re.finditer(r"stopping (\w+) \(pid", text)]
    newest_first = [
        "sim_node",
        "af_predictor",
        "af_transformer",
        "detector_180",
        "detector_0",
        "camera_180",
        "camera_0",
    ]
    assert order == newest_first, order
    assert code == 1, "a node died during the run: the exit code says so"
    assert_all_gone(seen)


def test_stop_on_node_exit_stops_the_graph_and_names_the_node(tmp_path, processes):
    config = write_config(tmp_path / "graph.yaml", (0,), "stop")
    launcher = processes.start("launcher", [AF, "up", str(config), "--log-dir", str(tmp_path)])
    assert wait_until(lambda: "[live] observer_0: " in output(launcher), timeout=150), output(launcher)
    nodes = children(launcher.pid)
    assert set(nodes) == {"detector_0", "af_transformer", "sim_node"}, nodes
    nodes["af_transformer"].send_signal(signal.SIGKILL)
    code = launcher.popen.wait(timeout=60)
    text = output(launcher)
    assert f"af_transformer (pid {nodes['af_transformer'].pid}) died: killed by SIGKILL" in text, text[-3000:]
    assert "on_node_exit=stop: stopping the graph" in text
    assert code == 1
    assert_all_gone({p.pid: p for p in nodes.values()})


def test_sigterm_stops_a_running_graph_cleanly_with_exit_code_0(tmp_path, processes):
    config = write_config(tmp_path / "graph.yaml", (0,), "stop")
    launcher = processes.start("launcher", [AF, "up", str(config), "--log-dir", str(tmp_path)])
    windows = re.compile(r"\[live\] observer_0: [1-9]\d* windows")
    assert wait_until(lambda: windows.search(output(launcher)), timeout=150), output(launcher)
    nodes = children(launcher.pid)
    launcher.popen.send_signal(signal.SIGTERM)
    code = launcher.popen.wait(timeout=60)
    text = output(launcher)
    assert "SIGTERM: stopping the graph" in text and "did not end cleanly" not in text, text[-3000:]
    assert code == 0, text[-3000:]
    assert_all_gone({p.pid: p for p in nodes.values()})


def test_a_graph_that_does_not_come_up_stops_with_its_own_exit_code(tmp_path, processes):
    from af_core.launcher import EXIT_STARTUP

    # No node is ready within 0.2 s: the sim is never started and the graph is stopped.
    config = write_config(tmp_path / "graph.yaml", (0,), "stop", ready_timeout_s=0.2)
    launcher = processes.start("launcher", [AF, "up", str(config), "--log-dir", str(tmp_path)])
    code = launcher.popen.wait(timeout=60)
    text = output(launcher)
    assert code == EXIT_STARTUP, text[-3000:]
    assert "the graph did not come up" in text and "started sim_node" not in text, text[-3000:]


def test_a_finished_schedule_stops_the_graph_with_exit_code_zero(tmp_path, processes):
    config = write_config(tmp_path / "graph.yaml", (0,), "stop", realtime=0.0)
    launcher = processes.start("launcher", [AF, "up", str(config), "--trials", "1", "--log-dir", str(tmp_path)])
    code = launcher.popen.wait(timeout=150)
    text = output(launcher)
    assert code == 0, text[-3000:]
    assert "the sim's schedule is done: stopping the graph" in text and "[live] observer_0: 4 windows" in text, text
    assert "stopped 3 nodes" in text


def test_a_namespaced_graph_with_a_remapped_topic_comes_up_ready_records_and_predicts(tmp_path, processes, model):
    """``namespace`` in the parameter file and ``-r`` on the command line: the nodes start in /robot1 (the
    file's ``sim_node`` section still applies to its node), the readiness and the live watch follow the moved
    names, and the recorder records the namespace's topics, the remapped one under its new name."""
    from af_bag.reader import open_bag, read_messages

    config = write_config(tmp_path / "graph.yaml", (0,), "stop", realtime=0.0, namespace="/robot1")
    bag = tmp_path / "bag"
    rule = "af/observer_0/prediction:=af/recognised"
    argv = [AF, "up", str(config), "-r", rule, "--model", str(model), "--trials", "1", "--record", str(bag)]
    launcher = processes.start("launcher", [*argv, "--log-dir", str(tmp_path)])
    code = launcher.popen.wait(timeout=240)
    text = output(launcher)
    assert code == 0, text[-3000:]
    assert "graph ready in" in text and "schedule done: 2 trials" in text, text[-3000:]  # push and poke: the file's
    assert re.search(r"observer_0 AF: trial \d+ recognised", text), text[-3000:]  # via /robot1/af/recognised
    recorded = {t.name: t for t in open_bag(bag).topics}
    assert {"/robot1/af/trial_events", "/robot1/af/world_state", "/robot1/af/recognised", "/tf", "/clock"} <= set(
        recorded
    ), sorted(recorded)
    assert not [name for name in recorded if name.startswith("/af/") or name.endswith("/prediction")], sorted(recorded)
    assert recorded["/robot1/af/recognised"].type == "af_msgs/msg/Prediction"
    predictions = [msg for _, msg, _ in read_messages(bag, "/robot1/af/recognised")]
    events = [msg for _, msg, _ in read_messages(bag, "/robot1/af/trial_events")]
    # The first trial's prediction comes while the second runs; the last one may land after the recorder stopped
    # (the launcher stops the newest node, the recorder, first once the schedule is done).
    trial_ids = [e.trial_id for e in events if e.event == e.START]
    predicted = {p.trial_id for p in predictions}
    assert len(events) == 4 and trial_ids[0] in predicted and predicted <= set(trial_ids), predictions


def test_depth_and_sim_detectors_in_lockstep_flow_end_to_end_to_predictions(tmp_path, processes, rclpy_context, model):
    from rclpy.qos import QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
    from sensor_msgs.msg import Image

    from af_msgs.msg import Detection, FrameWindow, Prediction

    config = write_config(tmp_path / "graph.yaml", VIEWS, "stop", realtime=0.0)
    node, executor = probe_node(rclpy_context, "launch_depth_probe")
    seen: dict[str, list] = {"images": [], "detections": [], "windows": [], "predictions": []}
    qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
    for k in VIEWS:
        node.create_subscription(
            Image, topics.observer_topic(k, "color/image_raw"), seen["images"].append, qos_profile_sensor_data
        )
        node.create_subscription(Detection, topics.observer_topic(k, "detections"), seen["detections"].append, qos)
        node.create_subscription(FrameWindow, topics.observer_topic(k, "window"), seen["windows"].append, qos)
        node.create_subscription(Prediction, topics.observer_topic(k, "prediction"), seen["predictions"].append, qos)
    argv = [AF, "up", str(config), "--source", "both", "--lockstep", "--trials", "1", "--model", str(model)]
    launcher = processes.start("launcher", [*argv, "--log-dir", str(tmp_path)])
    spin_until_it_ends(launcher, executor, node)
    text = output(launcher)
    assert launcher.popen.returncode == 0, text[-3000:]
    assert "schedule done: 2 trials, 42 ticks, 0 missing frames" in text, text[-3000:]
    # Images from both cameras; from each observer a depth and a sim detection of every tick (lockstep: none lost).
    assert {msg.header.frame_id for msg in seen["images"]} >= {"observer_0_optical", "observer_180_optical"}
    per_source = {(d.viewpoint_deg, d.source): 0 for d in seen["detections"]}
    for d in seen["detections"]:
        per_source[(d.viewpoint_deg, d.source)] += 1
    assert per_source == {(k, s): 42 for k in VIEWS for s in ("sim", "depth")}, per_source
    # Windows of both sources; predictions only of the model's source (sim) and kind (af), one per such window.
    assert {(w.source, w.frame_kind) for w in seen["windows"]} == {
        (s, f) for s in ("sim", "depth") for f in ("af", "ef")
    }
    modelled = {(w.trial_id, w.viewpoint_deg) for w in seen["windows"] if (w.source, w.frame_kind) == ("sim", "af")}
    assert {(p.trial_id, p.viewpoint_deg) for p in seen["predictions"]} == modelled and len(modelled) == 4


def test_a_hung_node_is_restarted_and_a_sigkilled_launcher_takes_its_nodes_with_it(tmp_path, processes):
    config = write_config(tmp_path / "graph.yaml", (0,), "restart", heartbeat_timeout_s=3.0)
    bag = tmp_path / "bag"
    launcher = processes.start("launcher", [AF, "up", str(config), "--record", str(bag), "--log-dir", str(tmp_path)])
    assert wait_until(lambda: "[live] observer_0: " in output(launcher), timeout=150), output(launcher)
    nodes = children(launcher.pid)
    assert set(nodes) == {"detector_0", "af_transformer", "af_recorder", "sim_node"}, nodes
    seen = {p.pid: p for p in nodes.values()}
    victim = nodes["detector_0"]
    victim.send_signal(signal.SIGSTOP)  # hung: alive, but its executor no longer runs
    try:
        assert wait_until(lambda: "restarted detector_0 (pid " in output(launcher), timeout=30), output(launcher)
    finally:
        if not gone(victim):
            victim.kill()
    assert f"detector_0 (pid {victim.pid}) hung: no heartbeat for " in output(launcher)
    assert gone(victim)
    seen.update({p.pid: p for p in children(launcher.pid).values()})
    assert len(seen) == 5

    launcher.popen.send_signal(signal.SIGKILL)
    launcher.popen.wait(timeout=10)
    killed = time.monotonic()
    try:
        assert wait_until(lambda: all(gone(p) for p in seen.values()), timeout=30)
        print(f"every node of the SIGKILLed launcher gone {time.monotonic() - killed:.1f} s later")
    finally:
        for process in seen.values():
            if not gone(process):
                process.kill()
    assert (bag / "metadata.yaml").is_file(), "the recorder stopped itself cleanly: its bag is complete"


FAKE_RECORDER = """#!{python}
import os, signal, sys, threading, time
from af_bag import recorder_node

def fail_when_told():  # a recording that fails mid-run: the real recorder stops, then exits 1
    while not os.path.exists(os.environ["AF_TEST_FAIL_RECORDING"]):
        time.sleep(0.1)
    os.kill(os.getpid(), signal.SIGINT)

threading.Thread(target=fail_when_told, daemon=True).start()
recorder_node.main()
print("fake recorder: the recording failed", flush=True)
sys.exit(1)
"""

WITH_FAKE_RECORDER = """
import sys
from pathlib import Path
from af_core import cli, launcher
fake, real = Path(sys.argv.pop(1)), launcher.NodeSpec.executable
launcher.NodeSpec.executable = property(lambda node: fake if node.kind == "recorder" else real.fget(node))
sys.exit(cli.main(sys.argv[1:]))
"""


def test_a_recording_that_fails_stops_the_graph_with_exit_code_1(tmp_path, processes):
    fake = tmp_path / "fake_recorder"
    fake.write_text(FAKE_RECORDER.format(python=sys.executable))
    fake.chmod(0o755)
    trigger = tmp_path / "fail-now"
    config = write_config(tmp_path / "graph.yaml", (0,), "restart")
    argv = [sys.executable, "-c", WITH_FAKE_RECORDER, str(fake), "up", str(config), "--record", str(tmp_path / "bag")]
    env = {"AF_TEST_FAIL_RECORDING": str(trigger)}
    launcher = processes.start("launcher", [*argv, "--log-dir", str(tmp_path)], env=env)
    assert wait_until(lambda: "[live] observer_0: " in output(launcher), timeout=150), output(launcher)
    nodes = children(launcher.pid)
    assert "af_recorder" in nodes, nodes
    trigger.touch()
    code = launcher.popen.wait(timeout=60)
    text = output(launcher)
    assert f"af_recorder (pid {nodes['af_recorder'].pid}) died: exit code 1" in text, text[-3000:]
    assert "af_recorder is never restarted (a recording cannot be continued): stopping the graph" in text
    assert "restarted af_recorder" not in text
    assert code == 1, "a recording that failed fails the graph"
    assert_all_gone({p.pid: p for p in nodes.values()})


def test_the_predictor_publishes_a_refined_prediction_at_every_sample_past_the_vicinity_entry(
    tmp_path, processes, rclpy_context, early_model
):
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    from af_core.stamps import to_ns
    from af_msgs.msg import FrameWindow, Prediction

    config = write_config(tmp_path / "graph.yaml", VIEWS, "stop", realtime=0.0)
    config.write_text(config.read_text() + "af_transformer:\n  ros__parameters:\n    prefix_windows: true\n")
    node, executor = probe_node(rclpy_context, "launch_early_probe")
    seen: dict[str, list] = {"windows": [], "predictions": []}
    qos = QoSProfile(depth=200, reliability=ReliabilityPolicy.RELIABLE)
    for k in VIEWS:
        node.create_subscription(FrameWindow, topics.observer_topic(k, "window"), seen["windows"].append, qos)
        node.create_subscription(Prediction, topics.observer_topic(k, "prediction"), seen["predictions"].append, qos)
    argv = [AF, "up", str(config), "--source", "sim", "--trials", "1", "--model", str(early_model)]
    launcher = processes.start("launcher", [*argv, "--log-dir", str(tmp_path)])
    spin_until_it_ends(launcher, executor, node)
    text = output(launcher)
    assert launcher.popen.returncode == 0, text[-3000:]
    # Per trial and observer, in the order they arrived: a prediction after 1, 2, 3, 4 samples and the full window's.
    full = {(w.trial_id, w.viewpoint_deg): w for w in seen["windows"] if w.frame_kind == "af" and len(w.hand) == 5}
    assert len(full) == 2 * len(VIEWS), full.keys()
    for (trial_id, viewpoint), window in full.items():
        got = [p for p in seen["predictions"] if (p.trial_id, p.viewpoint_deg) == (trial_id, viewpoint)]
        assert [p.samples_seen for p in got] == [1, 2, 3, 4, 5], [p.samples_seen for p in got]
        # Each rests on the samples up to the k-th past the entry: its stamp is that sample's, one sample period
        # apart, the last the full window's. (Stamps, not the probe's world states: the sim does not wait for a
        # foreign subscriber, and under load the probe missed a trial's first states.)
        stamps = [to_ns(p.header.stamp) for p in got]
        period = round(window.sample_period * 1e9)
        assert stamps[-1] == to_ns(window.header.stamp), (stamps, to_ns(window.header.stamp))
        steps = np.diff(stamps)
        assert np.all(np.abs(steps - period) <= 1000), (stamps, period)  # within 1 us: the stamps' rounding
