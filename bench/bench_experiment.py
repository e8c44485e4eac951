"""Benchmark (not a test): training-graph stages of af experiment on a local Dask cluster of 1 and of 2 workers.

Each stage is one graph of the actor's camera with both detectors (the experiment's training graph, lockstep),
recording its chunk of trials into a bag, run as the experiment runs it (``af_experiment.tasks.record_graph`` on
the cluster's workers). The same stages run once per worker count, in this one run; the table shows the wall time
of the stages (the cluster's start not included: it is shown on its own), trials per second and the speed-up of
each worker count over one worker. With --json the last line is one JSON object with the same figures.

Run: .venv/bin/python bench/bench_experiment.py [--stages 4] [--trials 4] [--workers 1,2] [--json]
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

from af_core import ros_env
from af_core.arguments import int_in, int_list
from af_experiment.cluster import open_cluster
from af_experiment.experiment import PROFILES, plan, run_graph_in_process, with_overrides
from af_experiment.stages import share
from af_experiment.tasks import GraphJob, record_graph


def measure(workers: int, stages: int, trials: int, root: Path) -> dict:
    """Seconds for ``stages`` training-graph stages of ``trials`` trials per action and object on ``workers``."""
    profile = with_overrides(
        PROFILES["quick"], train_trials=stages * trials, chunk_trials=trials, actions=("push", "bring_left"),
        objects=("sphere",),
    )  # fmt: skip
    graphs = [stage for stage in plan(profile).graphs if stage.split == "train"]
    out = root / f"workers-{workers}"
    out.mkdir()
    began = time.monotonic()
    with open_cluster(workers, None, False) as cluster:
        started = time.monotonic() - began
        storage = share(out)
        jobs = [GraphJob(profile, stage, storage, run_graph_in_process) for stage in graphs]
        began = time.monotonic()
        results = cluster.client.gather(cluster.client.map(record_graph, jobs, pure=False))
        seconds = time.monotonic() - began
    total = sum(stage.per_combination * profile.combinations(stage.study) for stage in graphs)
    return {
        "workers": workers,
        "stages": len(graphs),
        "trials": total,
        "cluster_start_s": round(started, 2),
        "seconds": round(seconds, 2),
        "trials_per_s": round(total / seconds, 3),
        "stage_s": [round(r.seconds, 1) for r in results],
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--stages", type=int_in(1), default=4, help="training-graph stages per worker count")
    parser.add_argument("--trials", type=int_in(1), default=4, help="trials per action and object in a stage")
    parser.add_argument("--workers", type=int_list, default=[1, 2], help="worker counts, the first the baseline")
    parser.add_argument("--json", action="store_true", help="one JSON object as the last line")
    args = parser.parse_args(argv)
    ros_env.configure()
    rows = []
    with tempfile.TemporaryDirectory(prefix="bench-experiment-") as tmp:
        for workers in args.workers:
            rows.append(measure(workers, args.stages, args.trials, Path(tmp)))
            print(f"  {workers} worker(s): {rows[-1]['seconds']} s", file=sys.stderr, flush=True)
    base = rows[0]["trials_per_s"]
    heads = ("workers", 8), ("stages", 7), ("trials", 7), ("cluster start s", 16), ("stages s", 9), ("trials/s", 9)
    print(" ".join(f"{head:>{width}}" for head, width in (*heads, ("ratio", 6))))
    for row in rows:
        row["ratio"] = round(row["trials_per_s"] / base, 2)
        print(
            f"{row['workers']:>8} {row['stages']:>7} {row['trials']:>7} {row['cluster_start_s']:>16} "
            f"{row['seconds']:>9} {row['trials_per_s']:>9} {row['ratio']:>6}"
        )
    if args.json:
        print(json.dumps({"rows": rows}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
