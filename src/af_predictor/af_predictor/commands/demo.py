"""Run the node graph end to end on a small profile and report AF against EF from every viewpoint.

Starts the graph with `af up` in a ROS domain of its own: one detector per observer (simulator source: ground
truth through each observer's frame), the transformer, the recorder and the sim node, which runs the
multi-object study in the fixed setting (--trials-per-combination trials of each action and object). When the
schedule is done the graph stops and the recorded bag is the data set: the actor's view (0 degrees) of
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


def graph_config(viewpoints: list[int], per_combination: int, seed: int, log_dir: Path) -> str:
    """The ROS 2 parameter file of the demo's graph (see docs/launch.md): reproducible, as fast as it runs."""
    observers = ", ".join(str(v) for v in viewpoints)
    return f"""# af demo: the multi-object study, fixed setting, simulator-provided positions, as fast as possible
launcher:
  ros__parameters:
    observers: [{observers}]
    source: sim
    on_node_exit: stop
    random_seed: false
    trials: {per_combination}
    log_dir: {log_dir}
sim_node:
  ros__parameters:
    study: multi
    setting: fixed
    seed: {seed}
    realtime_factor: 0.0
    start_delay: 1.0
/**:
  ros__parameters:
    study: multi
"""


def run_graph(out: Path, viewpoints: list[int], per_combination: int, seed: int) -> Path:
    """Run the graph with ``af up`` until its schedule is done; returns the recorded bag directory."""
    bag = out / "bag"
    config = out / "graph.yaml"
    config.write_text(graph_config(viewpoints, per_combination, seed, out))
    n_trials = STUDY_ACTIONS * STUDY_OBJECTS * per_combination
    print(f"graph: {n_trials} trials, observers {viewpoints}; node logs in {out / 'logs'}", flush=True)
    _af("up", str(config), "--record", str(bag))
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
        os.environ["ROS_DOMAIN_ID"] = str(domain)  # af up and its nodes run in this domain
        bag = run_graph(out, viewpoints, args.trials_per_combination, args.seed)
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
