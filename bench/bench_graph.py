"""Benchmark: the experiment's lockstep test graph against rendering and detecting the same frames without ROS.

The graph is the one ``af experiment`` runs for a chunk of test trials (the description of
``af_experiment.experiment.graph_description``): the sim node in lockstep with twelve observer cameras, a depth and
a simulator-source detector per observer, the transformer and the recorder, started by the launcher in this process
as the experiment's tasks start it, in a ROS domain of its own on the loopback profile. Its running rate is taken
from the sim node's own log lines (the schedule's start and its "schedule done: N trials, T ticks, M missing
frames"), so start-up is reported apart.

Then the same recorded world states (the bag's ``/af/world_state``) are rendered and detected from every observer
in plain processes, as many as this machine has cores (``--processes``): what the cameras and detectors cost
without the graph. Printed: view-ticks per second for both, the graph's start-up and missing frames, and last
their ratio (goal >= 0.75). With ``--json`` the last line is one JSON object with ``graph_view_ticks_per_s``,
``bare_view_ticks_per_s`` and ``ratio``.

Also printed: the graph's CPU seconds by process kind (sampled from its processes every second).

With ``--perception thesis`` the depth detectors are the thesis's (closest point per blob), with ``--sensor ideal``
the cameras give the exact depth (defaults: the experiment's, model and kinect).

    .venv/bin/python bench/bench_graph.py [--trials 1] [--objects sphere] [--processes 2] [--compose observer]
        [--perception model|thesis] [--sensor kinect|ideal] [--json]
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import os
import re
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np
import psutil

from af_core import ros_env, topics
from af_experiment.experiment import (
    DEFAULT_PERCEPTION,
    MULTI_FIXED,
    PROFILES,
    SOURCES,
    GraphStage,
    graph_description,
    run_graph_in_process,
    with_overrides,
)
from af_perception.names import DEFAULT_SENSOR, PERCEPTIONS, SENSORS

_SIM_LINE = re.compile(r"\[sim_node\] \[INFO\] \[(?P<stamp>\d+\.\d+)\] \[sim_node\]: (?P<text>.*)")
_DONE = re.compile(r"schedule done: (?P<trials>\d+) trials, (?P<ticks>\d+) ticks, (?P<missing>\d+) missing frames")
START_DELAY_S = 2.0
"""The sim node's wait between its schedule line and the first tick (``start_delay`` in graph_description)."""


def process_kind(process: psutil.Process) -> str:
    """What a process of the graph runs, for the CPU table: its node kind, ``sim_detector`` for a simulator-source
    detector, or ``container`` (an observer's nodes in one process)."""
    line = " ".join(process.cmdline())
    if "af_core.container" in line:
        return "container"
    match = re.search(r"__node:=(\w+)", line)
    name = match.group(1) if match else "?"
    return "sim_detector" if name.startswith("sim_detector") else re.sub(r"_(m?\d+)$", "", name)


def cpu_by_kind(launcher: int) -> tuple[dict[int, tuple[str, float]], threading.Event]:
    """Sample the CPU seconds (user + system) of the children of the process ``launcher`` (a PID) every second until
    the returned event is set; the dictionary maps each child's PID to its kind and last sampled CPU seconds."""
    seen: dict[int, tuple[str, float]] = {}
    stop = threading.Event()

    def sample() -> None:
        while not stop.wait(1.0):
            try:
                children = psutil.Process(launcher).children()
            except psutil.NoSuchProcess:
                return
            for child in children:
                try:
                    times = child.cpu_times()
                    kind = seen[child.pid][0] if child.pid in seen else process_kind(child)
                    seen[child.pid] = (kind, times.user + times.system)
                except psutil.Error:
                    continue

    threading.Thread(target=sample, daemon=True).start()
    return seen, stop


def run_graph(stage: GraphStage, profile, out: Path, compose: str) -> dict:
    """Run ``stage``'s graph, recording (``launcher: compose`` as given); returns its wall, start-up and running
    seconds, ticks and missing frames, from the sim node's log lines, and its processes' CPU seconds by kind (sampled
    each second: the last second of each process is missed)."""
    from af_core.launcher import GraphDescription

    bag, log = out / "bag", out / "launcher.log"
    described = graph_description(profile, stage, out / "logs", bag)
    description = GraphDescription({**described.settings, "compose": compose}, described.sections)
    with ros_env.reserve_domain() as domain:
        began = time.time()
        seen, stop = cpu_by_kind(os.getpid())
        code = run_graph_in_process(description, log, domain)
        stop.set()
        wall = time.time() - began
    lines = [m for m in map(_SIM_LINE.search, log.read_text().splitlines()) if m]
    if code != 0 and not any(_DONE.search(m["text"]) for m in lines):
        raise SystemExit(f"bench_graph: the graph failed with exit code {code}; log: {log}")
    if code != 0:  # the schedule ran: its figures stand; a node that overran its grace at the stop is said
        print(f"warning: the graph ended with exit code {code} after the schedule (log: {log})")
    scheduled = next(float(m["stamp"]) for m in lines if "lockstep with cameras" in m["text"])
    finished = next((float(m["stamp"]), _DONE.search(m["text"])) for m in lines if _DONE.search(m["text"]))
    done_at, counts = finished
    return {
        "wall_s": wall,
        "start_up_s": scheduled - began,
        "running_s": done_at - scheduled - START_DELAY_S,
        "ticks": int(counts["ticks"]),
        "missing_frames": int(counts["missing"]),
        "bag": str(bag),
        "cpu_s": {kind: sum(cpu for k, cpu in seen.values() if k == kind) for kind in {k for k, _ in seen.values()}},
        "processes": len(seen),
    }


def world_states(bag: Path) -> list[tuple[list[str], list[float], str, tuple[np.ndarray, np.ndarray]]]:
    """The trials' recorded world states of ``bag``: (joint names, joint positions, object type, object pose)."""
    from af_bag.reader import read_messages

    states = []
    for _, m, _ in read_messages(bag, [topics.WORLD_STATE]):
        if m.trial_id:
            p, q = m.object_pose.position, m.object_pose.orientation
            pose = (np.array([p.x, p.y, p.z]), np.array([q.x, q.y, q.z, q.w]))
            states.append((list(m.joint_names), list(m.joint_positions), m.object_type, pose))
    return states


def render_and_detect(args: tuple[list, tuple[int, ...], str, str, bool, str, str]) -> tuple[int, float]:
    """Render and detect ``states`` from every observer as the camera and depth detector nodes do; returns the
    views done and the seconds they took (the scene's construction not counted, as the graph's start-up is not)."""
    from af_perception import camera as camera_model
    from af_perception.observer_detector import ObserverDetector, hand_target
    from af_perception.render import Renderer
    from af_perception.scene import SimScene
    from af_perception.sensor import measure, sensor_rng

    states, observers, study, setting, hand_model, perception, sensor = args
    with SimScene(study, setting) as scene:
        camera = camera_model.kinect(camera_model.DEFAULT_DOWNSAMPLE)
        renderer = Renderer(scene.client, camera)
        detectors = {vp: ObserverDetector(study, perception, hand_target(model=hand_model)) for vp in observers}
        began = time.perf_counter()
        for tick, (names, positions, object_type, pose) in enumerate(states):
            scene.apply(names, positions, object_type, pose)
            for vp in observers:
                in_world, in_observer = scene.camera_poses(vp)
                image = renderer.render(in_world)
                depth = measure(image.depth, camera, sensor, sensor_rng(0, 0, tick, vp))
                detectors[vp].detect(image.rgb, depth, camera, in_observer, 0.1 * tick, object_type=object_type)
        return len(states) * len(observers), time.perf_counter() - began


def bare_rate(states: list, observers: tuple[int, ...], processes: int, stage: GraphStage, hand_model: bool) -> float:
    """View-ticks per second of :func:`render_and_detect` over ``states`` split among ``processes``, each the
    processes' views over the longest of their times (they run at once)."""
    shares = [states[i::processes] for i in range(processes)]
    study = (MULTI_FIXED.study, MULTI_FIXED.node_setting)
    jobs = [(share, observers, *study, hand_model, stage.perception, stage.sensor) for share in shares]
    with multiprocessing.get_context("spawn").Pool(processes) as pool:
        done = pool.map(render_and_detect, jobs)
    return sum(views for views, _ in done) / max(seconds for _, seconds in done)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--trials", type=int, default=1, help="trials per action and object (default 1)")
    parser.add_argument("--objects", default="sphere", help="comma-separated objects of the multi study")
    parser.add_argument("--processes", type=int, default=os.cpu_count() or 1,
                        help="processes for the bare render and detect (default: this machine's cores)")  # fmt: skip
    parser.add_argument("--compose", choices=("none", "observer"), default="observer",
                        help="launcher setting compose: per node or per observer (default observer)")  # fmt: skip
    parser.add_argument("--perception", choices=PERCEPTIONS, default=DEFAULT_PERCEPTION,
                        help=f"the depth detectors (default {DEFAULT_PERCEPTION})")  # fmt: skip
    parser.add_argument("--sensor", choices=SENSORS, default=DEFAULT_SENSOR,
                        help=f"the cameras' depth sensor (default {DEFAULT_SENSOR})")  # fmt: skip
    parser.add_argument("--keep", type=Path, help="keep the graph's bag and log in this directory")
    parser.add_argument("--json", action="store_true", help="end with one JSON object of the figures")
    args = parser.parse_args()
    if args.trials < 1 or args.processes < 1:
        parser.error("--trials and --processes must be at least 1")
    profile = with_overrides(
        PROFILES["quick"], objects=tuple(args.objects.split(",")), test_trials=args.trials, sensor=args.sensor
    )
    observers = profile.observers
    stage = GraphStage(MULTI_FIXED, "test", 0, observers, args.trials, 1, SOURCES, args.perception, args.sensor)
    trials = args.trials * profile.combinations(MULTI_FIXED)
    print(f"graph: {trials} trials, {len(observers)} observers, sources {', '.join(SOURCES)}, "
          f"{stage.perception} detector, {stage.sensor} sensor, compose {args.compose}; "
          f"bare: {args.processes} processes")  # fmt: skip
    with tempfile.TemporaryDirectory(prefix="bench_graph_") as tmp:
        out = args.keep or Path(tmp)
        out.mkdir(parents=True, exist_ok=True)
        graph = run_graph(stage, profile, out, args.compose)
        states = world_states(Path(graph["bag"]))
    if len(states) != graph["ticks"]:
        print(f"warning: the bag holds {len(states)} world states of trials, the sim node counted {graph['ticks']}")
    bare = bare_rate(states, observers, args.processes, stage, profile.hand_model)
    graph_rate = graph["ticks"] * len(observers) / graph["running_s"]
    print(f"graph: {graph['ticks']} ticks x {len(observers)} views in {graph['running_s']:.1f} s running "
          f"({graph['start_up_s']:.1f} s start-up, {graph['wall_s']:.1f} s wall): {graph_rate:.1f} view-ticks/s; "
          f"missing frames {graph['missing_frames']}")  # fmt: skip
    total = sum(graph["cpu_s"].values())
    print(f"graph CPU: {total:.0f} s in {graph['processes']} processes, by kind (s, share):")
    for kind, cpu in sorted(graph["cpu_s"].items(), key=lambda item: -item[1]):
        print(f"  {kind:<14} {cpu:8.1f}  {cpu / max(total, 1e-9):5.1%}")
    print(f"bare:  {len(states)} ticks x {len(observers)} views, {args.processes} processes: {bare:.1f} view-ticks/s")
    print(f"ratio graph / bare: {graph_rate / bare:.2f} (goal >= 0.75)")
    if args.json:
        figures = {
            "graph_view_ticks_per_s": round(graph_rate, 2),
            "bare_view_ticks_per_s": round(bare, 2),
            "ratio": round(graph_rate / bare, 3),
            "graph_start_up_s": round(graph["start_up_s"], 1),
            "missing_frames": graph["missing_frames"],
            "trials": trials,
            "processes": args.processes,
            "compose": args.compose,
            "graph_cpu_s": {kind: round(cpu, 1) for kind, cpu in graph["cpu_s"].items()},
        }
        print(json.dumps(figures))
    return 0


if __name__ == "__main__":
    sys.exit(main())
