"""Run the node graph end to end on a small profile and report AF against EF from every viewpoint.

Starts, each as its own process in a ROS domain of its own: one detector per observer (simulator source:
ground truth through each observer's frame), the transformer, the recorder and the sim node, which runs the
multi-object study in the fixed setting (--trials-per-combination trials of each action and object). When the
schedule is done the graph is stopped and the recorded bag is the data set: the actor's view (0 degrees) of
the training split trains an AF and an EF ensemble (`af train`), and both are evaluated from every viewpoint
(`af eval`). Prints the headline table and writes DIR/report.md with the per-viewpoint accuracy.

This is the small profile of the experiment: few trials, few seeds, few epochs. Its figures show the effect,
not the thesis's numbers."""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

from af_core import ros_env, topics
from af_core.cli import UsageError
from af_core.processes import ProcessGroup

HELP = "run the graph end to end on a small profile, train on the actor's view, evaluate AF and EF everywhere"

ACTOR = 0
STUDY_ACTIONS = 5  # push, move_away, bring_to_mouth, bring_left, bring_right
STUDY_OBJECTS = 3  # vertical_cylinder, sphere, horizontal_cylinder


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", default="out/demo", help="output directory (default out/demo)")
    parser.add_argument("--trials-per-combination", type=int, default=16, help="trials per action and object (16)")
    parser.add_argument("--observers", default="all", help="viewpoints, 'all' or degrees like 0,90,180 (all)")
    parser.add_argument("--epochs", type=int, default=2000, help="training epochs (2000)")
    parser.add_argument("--seeds", default="7,13,26,32,48", help="ensemble seeds (the thesis's first five)")
    parser.add_argument("--seed", type=int, default=1, help="seed of the trial schedule (1)")


def _executable(package: str, name: str) -> str:
    path = Path(sys.prefix) / "lib" / package / name
    if not path.exists():
        raise UsageError(f"node executable {path} is missing: run ./dev setup")
    return str(path)


class GraphWatch:
    """An rclpy node in this process that counts what the graph publishes (readiness and progress)."""

    def __init__(self, viewpoints: list[int]):
        import rclpy
        from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

        from af_msgs.msg import FrameWindow, TrialEvent

        rclpy.init(args=[])
        self.node = rclpy.create_node("af_demo_watch")
        self.ended_trials: set[int] = set()
        self.windows = 0
        latched = QoSProfile(
            depth=100, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL
        )
        self.node.create_subscription(TrialEvent, topics.TRIAL_EVENTS, self._on_event, latched)
        for viewpoint in viewpoints:
            self.node.create_subscription(FrameWindow, topics.observer_topic(viewpoint, "window"), self._on_window, 100)

    def _on_event(self, msg) -> None:
        if msg.event == msg.END:
            self.ended_trials.add(msg.trial_id)

    def _on_window(self, msg) -> None:
        self.windows += 1

    def subscribers(self, topic: str) -> int:
        return self.node.count_subscribers(topic)

    def spin_until(self, predicate, timeout: float) -> bool:
        import rclpy

        deadline = time.monotonic() + timeout
        while not predicate():
            if time.monotonic() > deadline:
                return False
            rclpy.spin_once(self.node, timeout_sec=0.05)
        return True

    def close(self) -> None:
        import rclpy

        self.node.destroy_node()
        rclpy.try_shutdown()


def run_graph(out: Path, viewpoints: list[int], per_combination: int, seed: int, env: dict) -> Path:
    """Run the graph until the sim node's schedule is done; returns the recorded bag directory."""
    from tqdm import tqdm

    bag = out / "bag"
    n_trials = STUDY_ACTIONS * STUDY_OBJECTS * per_combination
    expected_windows = 2 * len(viewpoints) * n_trials  # an AF and an EF window per observer and trial
    os.environ.update(env)
    watch = GraphWatch(viewpoints)
    try:
        with ProcessGroup(out / "logs", env=env) as group:
            for viewpoint in viewpoints:
                name = f"detector_{topics.observer_name(viewpoint).removeprefix('observer_')}"
                group.start(
                    name,
                    [
                        _executable("af_perception", "detector_node"),
                        "--ros-args",
                        "-r",
                        f"__node:={name}",
                        "-p",
                        f"viewpoint_deg:={viewpoint}",
                        "-p",
                        "source:=sim",
                        "-p",
                        "study:=multi",
                    ],
                )
            group.start(
                "transformer",
                [_executable("af_frame", "transformer_node"), "--ros-args", "-p", f"viewpoints:={viewpoints}"],
            )
            group.start("recorder", [str(Path(sys.prefix) / "bin" / "af"), "record", "-o", str(bag)])
            # Ready when every detector listens to the world state, and the transformer and the recorder
            # listen to every observer's detections (the recorder subscribes to topics once they appear).
            ready = watch.spin_until(
                lambda: (
                    watch.subscribers(topics.WORLD_STATE) >= len(viewpoints)
                    and all(watch.subscribers(topics.observer_topic(v, "detections")) >= 2 for v in viewpoints)
                    and all(watch.subscribers(topics.observer_topic(v, "window")) >= 2 for v in viewpoints)
                ),
                timeout=120,
            )
            if not ready:
                raise RuntimeError(f"the graph did not come up within 120 s; logs in {out / 'logs'}")
            # The sim node's world state is volatile: its start delay lets every detector match it first.
            sim = group.start(
                "sim",
                [
                    _executable("af_sim", "sim_node"),
                    "--ros-args",
                    "-p",
                    "study:=multi",
                    "-p",
                    "setting:=fixed",
                    "-p",
                    f"trials_per_combination:={per_combination}",
                    "-p",
                    f"seed:={seed}",
                    "-p",
                    "on_done:=exit",
                    "-p",
                    "realtime_factor:=0.0",
                    "-p",
                    "start_delay:=2.0",
                ],
            )
            with tqdm(total=n_trials, desc="trials", unit="trial") as bar:
                while sim.running():
                    watch.spin_until(lambda: not sim.running(), timeout=0.5)
                    bar.update(len(watch.ended_trials) - bar.n)
                watch.spin_until(lambda: len(watch.ended_trials) >= n_trials, timeout=5)
                bar.update(len(watch.ended_trials) - bar.n)
            if sim.popen.returncode != 0:
                raise RuntimeError(f"the sim node exited with {sim.popen.returncode}:\n{sim.log_tail()}")
            # The last windows follow the last END by the transformer's grace period.
            watch.spin_until(lambda: watch.windows >= expected_windows, timeout=30)
            watch.spin_until(lambda: False, timeout=1.0)  # let the recorder take the last ones
        print(
            f"graph: {len(watch.ended_trials)} of {n_trials} trials, "
            f"{watch.windows} of {expected_windows} windows; bag {bag}"
        )
    finally:
        watch.close()
    return bag


def _af(*args: str) -> None:
    """Run an ``af`` command as a user would; a failure ends the demo with its exit code in the message."""
    code = subprocess.run([str(Path(sys.prefix) / "bin" / "af"), *args]).returncode
    if code != 0:
        raise RuntimeError(f"'af {' '.join(args)}' failed with exit code {code}")


def headline(results: dict) -> list[float]:
    """Accuracy per report viewpoint (13, -180..180), averaged over the objects and actions that have one."""
    cells = [results["accuracy"][o][a]["mean"] for o in results["objects"] for a in results["actions"]]
    per_view = []
    for i in range(len(topics.REPORT_AXIS_DEG)):
        values = [c[i] for c in cells if c[i] is not None]
        per_view.append(sum(values) / len(values) if values else float("nan"))
    return per_view


def run_pipeline(args: argparse.Namespace, out: Path, viewpoints: list[int]) -> dict[str, list[float]]:
    """Graph run, then training and evaluation of both frames; the per-viewpoint accuracy of each."""
    with ros_env.reserve_domain() as domain:
        env = ros_env.configure(dict(os.environ, ROS_DOMAIN_ID=str(domain)))
        bag = run_graph(out, viewpoints, args.trials_per_combination, args.seed, env)
    _af("bag", "info", str(bag))
    per_frame = {}
    for frame in ("af", "ef"):
        model = out / f"model_{frame}.afm"
        train = ["--bags", str(bag), "--frame", frame, "--source", "sim", "--out", str(model)]
        _af("train", *train, "--epochs", str(args.epochs), "--seeds", args.seeds)
        _af("eval", "--model", str(model), "--bags", str(bag), "--out", str(out / f"eval_{frame}"))
        per_frame[frame] = headline(json.loads((out / f"eval_{frame}" / "results.json").read_text()))
    return per_frame


def run(args: argparse.Namespace) -> int:
    if args.trials_per_combination < 3:
        raise UsageError(
            f"--trials-per-combination must be at least 3 (the first 20% of each action and object are the "
            f"test set), got {args.trials_per_combination}"
        )
    try:
        viewpoints = topics.parse_viewpoints(args.observers)
    except ValueError as error:
        raise UsageError(str(error)) from None
    if ACTOR not in viewpoints:
        raise UsageError("--observers must include the actor's viewpoint 0 (training uses it)")
    out = Path(args.out)
    if (out / "bag").exists():
        raise UsageError(f"{out / 'bag'} exists: choose another --out or remove it")
    out.mkdir(parents=True, exist_ok=True)
    started = time.monotonic()
    try:
        per_frame = run_pipeline(args, out, viewpoints)
    except RuntimeError as error:
        print(f"af demo: {error}", file=sys.stderr)
        return 1
    minutes = (time.monotonic() - started) / 60
    seen = [
        topics.REPORT_AXIS_DEG.index(v) for v in topics.REPORT_AXIS_DEG if topics.canonical_viewpoint(v) in viewpoints
    ]
    table = [
        "| frame | source | min accuracy over viewpoints | mean accuracy | at 0 deg | at 180 deg |",
        "|---|---|---:|---:|---:|---:|",
    ]
    for frame, per_view in per_frame.items():
        observed = [per_view[i] for i in seen]
        # -180 and 180 are one observer: count it once in the mean.
        distinct = [per_view[i] for i in seen if topics.REPORT_AXIS_DEG[i] != -180]
        table.append(
            f"| {frame.upper()} | sim | {min(observed):.3f} | {sum(distinct) / len(distinct):.3f} | "
            f"{per_view[topics.REPORT_AXIS_DEG.index(0)]:.3f} | {per_view[-1]:.3f} |"
        )
    axis = [topics.REPORT_AXIS_DEG[i] for i in seen]
    views = ["| viewpoint (deg) | " + " | ".join(str(v) for v in axis) + " |", "|---|" + "---:|" * len(axis)]
    views += [
        f"| {frame.upper()} | " + " | ".join(f"{per_view[i]:.2f}" for i in seen) + " |"
        for frame, per_view in per_frame.items()
    ]
    report = [
        "# AF mirror demo: the live graph, AF against EF",
        "",
        f"Multi-object study, fixed setting, {args.trials_per_combination} trials per action and object "
        f"through the live graph (sim node, {len(viewpoints)} simulator-source detectors, transformer, "
        f"recorder); trained on the actor's view (0 deg) of the training split, tested on the test split "
        f"from every observer; seeds {args.seeds}, {args.epochs} epochs; {minutes:.1f} minutes.",
        "",
        "Action accuracy averaged over actions and objects (mean over seeds):",
        "",
        *table,
        "",
        "Per viewpoint:",
        "",
        *views,
        "",
        "Per action and object: `eval_af/results.json`, `eval_ef/results.json`, figures "
        "`eval_af/results.png`, `eval_ef/results.png`. Data: `bag/`. Node logs: `logs/`.",
        "",
    ]
    (out / "report.md").write_text("\n".join(report))
    print("\n".join(table))
    print(f"report: {out / 'report.md'}")
    return 0
