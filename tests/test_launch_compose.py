"""``launcher: compose: observer``: each observer's camera and detectors in one process (a container), the same
graph otherwise: the same trials and detections recorded, a killed container restarted as a node would be, DDS
on loopback only. The launcher runs as its own process (``.venv/bin/af up``) through the ``processes`` fixture."""

from __future__ import annotations

import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import psutil
import pytest

from af_core import topics
from af_core.launcher import GraphDescription, build_graph, describe
from af_core.launcher.config import ConfigError
from af_core.processes import wait_until
from af_core.sockets import non_loopback_sockets

AF = str(Path(sys.prefix) / "bin" / "af")
VIEWS = (0, 180)


def write_config(path: Path, compose: str, trials: int = 1, **launcher) -> Path:
    extra = "".join(f"    {key}: {value}\n" for key, value in launcher.items())
    path.write_text(
        f"""launcher:
  ros__parameters:
    observers: {list(VIEWS)}
    source: both
    lockstep: true
    compose: {compose}
    random_seed: false
    trials: {trials}
    grace_s: 3.0
{extra}sim_node:
  ros__parameters:
    study: single
    actions: [push, poke]
    objects: [vertical_cylinder]
    seed: 11
    realtime_factor: 0.0
    start_delay: 1.0
/**:
  ros__parameters:
    study: single
"""
    )
    return path


def test_compose_observer_puts_each_observers_camera_and_detectors_in_one_process(tmp_path):
    graph = build_graph(GraphDescription.from_file(write_config(tmp_path / "graph.yaml", "observer"), {}))
    plain = build_graph(GraphDescription.from_file(write_config(tmp_path / "plain.yaml", "none"), {}))
    assert [n.name for n in graph.nodes] == [n.name for n in plain.nodes], "the same nodes, parameters and topics"
    assert [(p.name, [n.name for n in p.nodes]) for p in graph.processes] == [
        ("observer_0", ["camera_0", "sim_detector_0", "detector_0"]),
        ("observer_180", ["camera_180", "sim_detector_180", "detector_180"]),
        ("af_transformer", ["af_transformer"]),
        ("sim_node", ["sim_node"]),
    ]
    assert [p.name for p in plain.processes] == [n.name for n in plain.nodes]
    container = graph.processes[0]
    argv = container.argv(Path("/c.yaml"), [Path(f"/{n.name}.yaml") for n in container.nodes])
    assert argv[:3] == [sys.executable, "-m", "af_core.container"] and "camera:camera_0" in argv
    assert "__node" not in " ".join(argv), "a container's nodes name themselves"
    assert argv.count("--params-file") == 4
    text = describe(graph)
    assert "process observer_0 (python -m af_core.container): camera_0, sim_detector_0, detector_0" in text, text
    assert "detector_0  (detector: " in text and ", in process observer_0)" in text
    with pytest.raises(ConfigError, match="bad parameter 'compose': must be one of none, observer, got 'all'"):
        build_graph(GraphDescription.from_file(write_config(tmp_path / "bad.yaml", "all"), {}))


def test_a_container_refuses_a_member_it_cannot_make():
    done = subprocess.run([sys.executable, "-m", "af_core.container", "sim:sim_node"], capture_output=True, text=True)
    assert done.returncode == 2 and "bad container member 'sim:sim_node'" in done.stderr, done.stderr


def recorded(bag: Path) -> tuple[list[tuple[int, str, str]], dict[tuple, np.ndarray]]:
    """The bag's trial starts (trial, action, object) and every detection's hand and object by
    (trial, tick, viewpoint, source)."""
    from af_bag.reader import read_messages
    from af_msgs.msg import TrialEvent

    names = [topics.TRIAL_EVENTS, *(topics.observer_topic(k, "detections") for k in VIEWS)]
    trials, detections = [], {}
    for topic, msg, _ in read_messages(bag, names):
        if topic == topics.TRIAL_EVENTS:
            if msg.event == TrialEvent.START:
                trials.append((msg.trial_id, msg.action, msg.object_type))
        else:
            key = (msg.trial_id, msg.tick, msg.viewpoint_deg, msg.source)
            assert key not in detections, f"detection {key} twice"
            detections[key] = np.array([msg.hand.x, msg.hand.y, msg.hand.z, msg.object.x, msg.object.y, msg.object.z])
    return trials, detections


def test_a_composed_graph_records_the_same_trials_and_detections(tmp_path, processes):
    runs = {}
    for compose in ("none", "observer"):
        config = write_config(tmp_path / f"{compose}.yaml", compose, on_node_exit="stop")
        bag = tmp_path / f"bag_{compose}"
        argv = [AF, "up", str(config), "--record", str(bag), "--log-dir", str(tmp_path / compose)]
        launcher = processes.start(f"launcher_{compose}", argv)
        code = launcher.popen.wait(timeout=400)
        text = launcher.log_path.read_text(errors="replace")
        assert code == 0, text[-3000:]
        assert "schedule done: 2 trials, 42 ticks, 0 missing frames" in text, text[-3000:]
        runs[compose] = recorded(bag)
    assert "started observer_0 (camera_0, sim_detector_0, detector_0)" in text, text[:3000]
    (trials, plain), (composed_trials, composed) = runs["none"], runs["observer"]
    assert composed_trials == trials and len(trials) == 2
    assert sorted(composed) == sorted(plain) and len(plain) == 2 * 42 * len(VIEWS)
    for key, values in plain.items():
        np.testing.assert_allclose(composed[key], values, atol=1e-6, err_msg=str(key))


def test_a_killed_container_is_restarted_and_binds_only_loopback(tmp_path, processes):
    config = write_config(tmp_path / "graph.yaml", "observer", trials=0, on_node_exit="restart")
    launcher = processes.start("launcher", [AF, "up", str(config), "--log-dir", str(tmp_path)])

    def containers() -> list[psutil.Process]:
        try:
            found = psutil.Process(launcher.pid).children()
            return [p for p in found if "af_core.container" in " ".join(p.cmdline()) and " camera:camera_0" in
                    " " + " ".join(p.cmdline())]  # fmt: skip
        except psutil.Error:
            return []

    try:
        assert wait_until(lambda: "starting the sim" in launcher.log_path.read_text(errors="replace"), 300)
        (first,) = containers()
        assert non_loopback_sockets(first.pid) == [], "a container's DDS participant binds loopback only"
        first.send_signal(signal.SIGKILL)
        assert wait_until(lambda: "restarted observer_0" in launcher.log_path.read_text(errors="replace"), 120)
        assert wait_until(lambda: [p.pid for p in containers()] not in ([], [first.pid]), 30)
    finally:
        launcher.popen.send_signal(signal.SIGINT)
        code = launcher.popen.wait(timeout=120)
    text = launcher.log_path.read_text(errors="replace")
    assert f"observer_0 (pid {first.pid}) died: killed by SIGKILL" in text, text[-3000:]
    assert code == 1, "a node died during the run"
