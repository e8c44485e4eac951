"""Run the thesis's experiment through the live graph and write its results and report.

For each study of the profile: the graph (sim in lockstep, per observer a camera, a depth detector and a
simulator detector, the transformer and the recorder) records training trials from the actor's viewpoint and
test trials from every observer; an AF and an EF ensemble per perception source are trained on the actor's view
and evaluated from every viewpoint. The cameras model a Kinect-like depth sensor by default (--sensor ideal: the
exact rendered depth); the depth detector is the model detector by default (--perception thesis: the thesis's
closest point per colour blob; both: every chunk recorded once per mode, the two side by side in the report).
Writes DIR/results.json, DIR/report.md and DIR/report.html and prints the headline table. Interrupted
(Ctrl-C), it keeps every finished stage: the same command resumes the run.

Profiles: quick (the README's main job), single (chapter V), multi (chapter VI), thesis (both at full size).
The options after --profile change a profile's sizes (a smaller run to try things, or a test).

The stages run as tasks on Dask distributed: by default on a local cluster of --workers processes (started and
stopped by the command, on 127.0.0.1 only), or with --scheduler on an existing cluster (docs/experiment.md).

Examples:
  af experiment --profile quick
  af experiment --profile quick --out /tmp/tiny --train-trials 2 --test-trials 1 --observers 0,180 --epochs 50
  af experiment --profile quick --out out/quick-both --perception both
  af experiment --profile multi --workers 16
  af experiment --profile thesis --scheduler tcp://127.0.0.1:8786
"""

from __future__ import annotations

import argparse
import signal
import sys

from af_core import topics
from af_core.arguments import int_in, int_list, name_list, output_dir
from af_core.cli import UsageError

HELP = "run the experiment through the live graph (profiles quick, single, multi, thesis) and write the report"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from af_experiment.experiment import DEFAULT_PERCEPTION, FRAMES, PROFILES, SOURCES
    from af_perception.names import DEFAULT_SENSOR, PERCEPTIONS, SENSORS
    from af_predictor.names import FRAME_KINDS

    listing = "; ".join(f"{p.name}: {p.summary}" for p in PROFILES.values())
    parser.add_argument("--profile", choices=list(PROFILES), default="quick", help=f"what to run ({listing})")
    parser.add_argument("--out", metavar="DIR", help="experiment directory (default out/<profile>); rerun to resume it")
    parser.add_argument("--train-trials", type=int_in(1), help="training trials per action and object")
    parser.add_argument("--test-trials", type=int_in(1), help="test trials per action and object")
    parser.add_argument("--chunk-trials", type=int_in(1), help="trials per action and object in one bag")
    parser.add_argument("--seeds", type=int_list, help="ensemble seeds, comma-separated")
    parser.add_argument("--epochs", type=int_in(1), help="training epochs")
    parser.add_argument("--observers", help="test viewpoints: 'all' or degrees like 0,90,180 (must include 0)")
    parser.add_argument("--actions", type=name_list, help="comma-separated subset of the studies' actions")
    parser.add_argument("--objects", type=name_list, help="comma-separated subset of the studies' objects")
    parser.add_argument(
        "--sources", type=name_list, default=SOURCES, help="perception sources, comma-separated (default sim,depth)"
    )
    parser.add_argument(
        "--perception",
        choices=[*PERCEPTIONS, "both"],
        default=DEFAULT_PERCEPTION,
        help="the depth detectors: model (shape priors, the gripper model; the default), thesis (the thesis's "
        "closest point per colour blob on images down-sampled by 8) or both (each chunk recorded once per mode; "
        "runs 'depth' and 'depth-thesis' side by side)",
    )
    parser.add_argument(
        "--sensor",
        choices=SENSORS,
        default=DEFAULT_SENSOR,
        help="the cameras' depth sensor: kinect (the default: axial noise growing with the square of the depth, "
        "disparity steps, holes at edges and in the projector's shadow) or ideal (the exact rendered depth)",
    )
    parser.add_argument(
        "--frames",
        type=name_list,
        default=FRAMES,
        help=f"frame kinds to train and evaluate, comma-separated, of {','.join(FRAME_KINDS)} (default "
        f"{','.join(FRAMES)}: the thesis's; the others are baselines, docs/predictor.md)",
    )
    parser.add_argument(
        "--early",
        action="store_true",
        help="also train and evaluate the early-recognition ensembles (predictions after 1..4 samples past the "
        "vicinity entry; about 5 times the training time)",
    )
    parser.add_argument(
        "--hand-model",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="the depth detectors' gripper model fit about the wrist (default on; --no-hand-model: the green "
        "points' median, 6-8 cm off)",
    )
    parser.add_argument("--seed", type=int_in(0), help="trial draws: the trial with id t uses seed + t - 1 (default 1)")
    cluster = parser.add_argument_group("where the stages run (Dask distributed)")
    cluster.add_argument(
        "--workers",
        type=int_in(1),
        help="worker processes of the local cluster (default: one per core, at most one per graph stage; the plan "
        "says how many)",
    )
    cluster.add_argument(
        "--scheduler",
        metavar="tcp://HOST:PORT",
        help="run on the existing Dask cluster of this scheduler instead of a local one (its workers need the "
        "project installed; docs/experiment.md)",
    )
    cluster.add_argument(
        "--retries",
        type=int_in(0),
        help="how often a failed stage is run again, on another worker where there is one (default 2)",
    )
    cluster.add_argument(
        "--dashboard", action="store_true", help="serve the local cluster's Dask dashboard on 127.0.0.1 (needs bokeh)"
    )


def _frames(args: argparse.Namespace) -> tuple[str, ...]:
    """The --frames in the order of ``af_predictor.names.FRAME_KINDS``, or UsageError naming a bad one."""
    from af_predictor.names import FRAME_KINDS

    bad = [f for f in args.frames if f not in FRAME_KINDS]
    if bad or not args.frames:
        raise UsageError(f"--frames: expected a comma-separated subset of {', '.join(FRAME_KINDS)}, got {args.frames}")
    return tuple(f for f in FRAME_KINDS if f in args.frames)


def _profile(args: argparse.Namespace):
    from af_experiment.experiment import PROFILES, SOURCES, with_overrides

    bad = [s for s in args.sources if s not in SOURCES]
    if bad or not args.sources:
        raise UsageError(f"--sources: expected a comma-separated subset of {', '.join(SOURCES)}, got {args.sources}")
    try:
        observers = tuple(topics.parse_viewpoints(args.observers)) if args.observers else None
        return with_overrides(
            PROFILES[args.profile],
            train_trials=args.train_trials,
            test_trials=args.test_trials,
            chunk_trials=args.chunk_trials,
            seeds=args.seeds,
            epochs=args.epochs,
            observers=observers,
            actions=args.actions,
            objects=args.objects,
            hand_model=args.hand_model,
            seed=args.seed,
            sensor=args.sensor,
        )
    except ValueError as error:
        raise UsageError(str(error)) from None


def _interrupt(_signum, _frame) -> None:
    raise KeyboardInterrupt


def run(args: argparse.Namespace) -> int:
    from af_experiment.cluster import check_scheduler, default_workers, open_cluster
    from af_experiment.experiment import (
        SOURCES,
        Experiment,
        ExperimentError,
        Interrupted,
        estimate_seconds,
        run_sources,
    )
    from af_experiment.report import collect_runs, headline_table, write_report
    from af_experiment.stages import RETRIES, run_stages

    profile = _profile(args)
    sources = run_sources([s for s in SOURCES if s in args.sources], args.perception)
    if args.scheduler is not None:
        check_scheduler(args.scheduler)
        if args.workers is not None or args.dashboard:
            raise UsageError("--workers and --dashboard are for the local cluster: drop them with --scheduler")
    frames = _frames(args)
    out = output_dir(args.out or f"out/{profile.name}", "--out")
    experiment = Experiment(profile, out, sources, frames, early=args.early)
    graphs, models = experiment.plan.graphs, experiment.plan.models
    trials = sum(s.per_combination * profile.combinations(s.study) for s in graphs)
    workers, why = (args.workers, "--workers") if args.workers else default_workers(experiment.plan)
    print(
        f"af experiment {profile.name}: {profile.summary}\n"
        f"  {len(graphs)} graph runs ({trials} trials; {profile.sensor} sensor), {len(models)} models "
        f"({', '.join(sources)}; "
        f"{', '.join(frames)}); "
        f"estimated {estimate_seconds(profile, sources, frames) / 60:.0f} minutes on a 2-core machine; writing {out}",
        flush=True,
    )
    # SIGTERM between stages ends the run like Ctrl-C.
    previous = signal.signal(signal.SIGTERM, _interrupt)
    try:
        with open_cluster(workers, args.scheduler, args.dashboard) as cluster:
            place = cluster.description if args.scheduler else f"{cluster.description} ({why})"
            print(f"  running on {place}", flush=True)
            experiment.check_profile()
            retries = RETRIES if args.retries is None else args.retries
            run_stages(experiment, cluster.client, retries)
        print("writing the report", flush=True)
        results = write_report(experiment, collect_runs(experiment), experiment.stage_seconds() / 60)
    except (Interrupted, KeyboardInterrupt) as stop:
        what = stop if isinstance(stop, Interrupted) else "interrupted"
        print(f"af experiment: {what}: finished stages are kept in {out}; the same command resumes", file=sys.stderr)
        return 130
    except ExperimentError as error:
        print(f"af experiment: {error}", file=sys.stderr)
        return 1
    finally:
        signal.signal(signal.SIGTERM, previous)
    print("\n".join(headline_table(results["runs"])))
    print(f"report: {out / 'report.md'} ({out / 'report.html'}); results: {out / 'results.json'}")
    return 0
