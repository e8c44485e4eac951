"""Benchmark (not a test): training speed at the thesis's sizes, and the predictor node's latency.

Training: one study's four models (sources sim/depth x frames af/ef) at the thesis's multi-object size (12,000
samples, 18 -> 12, 10 seeds, batch 64, 16-16-16, Adam, 5000 epochs). Timed, in the same run, a few epochs of

- ``autograd``: the previous trainer (the ensemble's ``nn.Module`` forward, autograd backward, ``torch.optim.Adam``;
  kept here only to measure it), one model;
- ``per model``: :func:`af_predictor.train.train_ensemble`, the hand-written step, one model of 10 members;
- ``study stack``: :func:`af_predictor.train.train_study`, the four models as one stack of 40 members, which is
  what ``af experiment`` runs.

Each is timed per epoch after a warm-up epoch; the median epoch, the best of ``--rounds`` rounds of all three,
is extrapolated to 5000 epochs (four models one after the other for the first two). Prints seed-batches per
second (optimiser steps x members per second) and the minutes for one study at thesis size, by wall time and
(in brackets) by this process's CPU time.

Latency: a predictor node process with a 10-seed model; this process publishes FrameWindow messages at a
steady rate and measures, on the same clock, the time from publish to the Prediction arriving (p50, p99).

Run: .venv/bin/python bench/bench_predictor.py [--epochs 3] [--rounds 2] [--windows 300] [--rate 50] [--threads 1]
     [--profile] [--json]   (with --json the last line is one JSON object)
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import torch

from af_core import ros_env
from af_predictor.layout import study_layout
from af_predictor.model import Ensemble, MinMaxScaler, configure_torch
from af_predictor.modelfile import PredictorModel, save_model
from af_predictor.train import TrainConfig, shuffle_generators, train_ensemble, train_study

THESIS_EPOCHS = 5000
THESIS_SAMPLES = 12_000
STUDY_MODELS = 4


def thesis_sized_data(seed: int = 0, n: int = THESIS_SAMPLES) -> tuple[np.ndarray, np.ndarray]:
    """A learnable stand-in with the multi-object layout: X (n, 18), Y (n, 12)."""
    rng = np.random.default_rng(seed)
    X = np.concatenate([rng.normal(size=(n, 15)), np.eye(3)[rng.integers(0, 3, n)]], axis=1)
    Y = np.concatenate([np.tanh(X[:, :3]), np.eye(5)[rng.integers(0, 5, n)], X[:, 3:7]], axis=1)
    return X, Y


def autograd_training(X: np.ndarray, Y: np.ndarray, config: TrainConfig, on_epoch: Callable[[int], None]) -> None:
    """The previous trainer, step for step: the ensemble's forward through ``torch.baddbmm``, autograd, fused
    ``torch.optim.Adam`` over the stacked parameters."""
    xs = torch.from_numpy(MinMaxScaler.fit(X).transform(X))
    ys = torch.from_numpy(MinMaxScaler.fit(Y).transform(Y))
    ensemble = Ensemble(X.shape[1], Y.shape[1], config.seeds, config.hidden)
    optimiser = torch.optim.Adam(ensemble.parameters(), lr=config.lr, fused=True)
    generators = shuffle_generators(config.seeds)
    for epoch in range(config.epochs):
        order = torch.stack([torch.randperm(len(xs), generator=g) for g in generators])
        for start in range(0, len(xs), config.batch_size):
            index = order[:, start : start + config.batch_size]
            batch_loss = ((ensemble(xs[index]) - ys[index]) ** 2).mean(dim=(1, 2))
            optimiser.zero_grad(set_to_none=True)
            batch_loss.sum().backward()
            optimiser.step()
        on_epoch(epoch)


def epoch_seconds(run: Callable[[Callable], None]) -> tuple[float, float]:
    """Median wall and CPU time of the epochs ``run(on_epoch)`` trains, the first (warm-up) left out. On a
    machine shared with other work the wall time is what this process got; its CPU time is what the epoch
    costs on an otherwise idle core."""
    stamps = [(time.perf_counter(), time.process_time())]
    run(lambda *_: stamps.append((time.perf_counter(), time.process_time())))
    wall, cpu = np.diff(np.array(stamps), axis=0)[1:].T
    return float(np.median(wall)), float(np.median(cpu))


def bench_training(epochs: int, rounds: int, profile: bool) -> dict[str, float]:
    datasets = [thesis_sized_data(seed) for seed in range(STUDY_MODELS)]
    X, Y = datasets[0]
    config = TrainConfig(epochs=epochs + 1)
    steps = -(-THESIS_SAMPLES // config.batch_size)
    members = len(config.seeds)
    trainers = {
        "autograd": (lambda cb: autograd_training(X, Y, config, cb), STUDY_MODELS, members),
        "per model": (lambda cb: train_ensemble(X, Y, config, cb), STUDY_MODELS, members),
        "study stack": (lambda cb: train_study(datasets, config, cb), 1, members * STUDY_MODELS),
    }
    # Round after round, each trainer's best: the load of a shared machine comes and goes within a run.
    best = {name: (np.inf, np.inf) for name in trainers}
    for _ in range(rounds):
        for name, (run, _, _) in trainers.items():
            wall_s, cpu_s = epoch_seconds(run)
            best[name] = (min(best[name][0], wall_s), min(best[name][1], cpu_s))
    timed = {name: (best[name], runs, stacked) for name, (_, runs, stacked) in trainers.items()}
    print(
        f"training one study: {STUDY_MODELS} models x {members} seeds, {THESIS_SAMPLES} samples each (18 -> 12), "
        f"batch 64, {steps} steps per epoch; median of {epochs} timed epochs, best of {rounds} rounds, "
        "wall (CPU) time:"
    )
    figures: dict[str, float] = {}
    for name, ((wall_s, cpu_s), runs, stacked) in timed.items():
        # a study epoch: the four models' epochs one after the other, or the stack's one
        wall_s, cpu_s = wall_s * runs, cpu_s * runs
        rate, cpu_rate = (steps * members * STUDY_MODELS / t for t in (wall_s, cpu_s))
        minutes, cpu_minutes = (t * THESIS_EPOCHS / 60 for t in (wall_s, cpu_s))
        print(
            f"  {name:12s} {wall_s * 1e3:6.0f} ({cpu_s * 1e3:5.0f}) ms per study epoch  {rate:6.0f} ({cpu_rate:6.0f}) "
            f"seed-batches/s  {stacked:2d} members a step  -> {minutes:6.1f} ({cpu_minutes:5.1f}) min for "
            f"{THESIS_EPOCHS} epochs"
        )
        key = name.replace(" ", "_")
        figures[f"{key}_seed_batches_per_s"] = round(rate, 1)
        figures[f"{key}_cpu_seed_batches_per_s"] = round(cpu_rate, 1)
        figures[f"{key}_study_minutes"] = round(minutes, 2)
        figures[f"{key}_study_cpu_minutes"] = round(cpu_minutes, 2)
    figures["study_thesis_size_minutes"] = figures["study_stack_study_minutes"]
    figures["study_thesis_size_cpu_minutes"] = figures["study_stack_study_cpu_minutes"]
    figures["speedup"] = round(figures["autograd_study_minutes"] / figures["study_thesis_size_minutes"], 2)
    figures["cpu_speedup"] = round(figures["autograd_study_cpu_minutes"] / figures["study_thesis_size_cpu_minutes"], 2)
    print(
        f"  speed-up of the study stack over autograd: {figures['speedup']:.1f} x wall, "
        f"{figures['cpu_speedup']:.1f} x CPU"
    )
    if profile:
        from torch.profiler import profile as torch_profile

        one = TrainConfig(epochs=1)
        for name, run in (
            ("autograd, one model", lambda: autograd_training(X, Y, one, lambda _: None)),
            ("study stack", lambda: train_study(datasets, one)),
        ):
            with torch_profile() as prof:
                run()
            print(f"profile of one epoch, {name}:")
            print(prof.key_averages().table(sort_by="self_cpu_time_total", row_limit=12))
    return figures


def bench_latency(windows: int, rate: float) -> dict[str, float]:
    import rclpy
    from geometry_msgs.msg import Point
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    from af_core.processes import ProcessGroup
    from af_msgs.msg import FrameWindow, Prediction

    X, Y = thesis_sized_data()
    layout = study_layout("multi")
    X[:, :15] *= 0.05  # window-sized coordinates, metres
    trained = train_ensemble(X[:256], Y[:256], TrainConfig(epochs=1))
    model = PredictorModel.from_training(trained, layout, "af", "sim", "bench", 256, "fixed")
    with tempfile.TemporaryDirectory() as tmp, ros_env.reserve_domain() as domain:
        path = save_model(model, Path(tmp) / "bench.afmodel")
        env = {"ROS_DOMAIN_ID": str(domain)}
        with ProcessGroup(Path(tmp) / "logs") as group:
            argv = [sys.executable, "-m", "af_predictor.node", "--ros-args", "-p", f"model_path:={path}"]
            node_process = group.start("predictor", argv + ["-p", "viewpoints:=[0]"], env=env)
            context = rclpy.Context()
            rclpy.init(context=context, domain_id=domain)
            try:
                node = rclpy.create_node("bench_predictor", context=context)
                executor = SingleThreadedExecutor(context=context)
                executor.add_node(node)
                qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
                publisher = node.create_publisher(FrameWindow, "/af/observer_0/window", qos)
                sent: dict[int, float] = {}
                latency: list[float] = []

                def on_prediction(msg: Prediction) -> None:
                    latency.append(time.perf_counter() - sent[msg.trial_id])

                node.create_subscription(Prediction, "/af/observer_0/prediction", on_prediction, qos)
                deadline = time.monotonic() + 60
                while (
                    node.count_subscribers("/af/observer_0/window") == 0
                    or node.count_publishers("/af/observer_0/prediction") == 0
                ):
                    if time.monotonic() > deadline or not node_process.running():
                        raise SystemExit(f"predictor node did not come up:\n{node_process.log_tail()}")
                    executor.spin_once(timeout_sec=0.05)
                time.sleep(1.0)  # discovery settles; the first messages would measure discovery, not the node
                hand = X[0, :15].reshape(5, 3)
                for trial_id in range(1, windows + 1):
                    msg = FrameWindow(trial_id=trial_id, frame_kind="af", source="sim", object_type="vertical_cylinder")
                    msg.hand = [Point(x=float(x), y=float(y), z=float(z)) for x, y, z in hand]
                    sent[trial_id] = time.perf_counter()
                    publisher.publish(msg)
                    until = time.perf_counter() + 1.0 / rate
                    while time.perf_counter() < until:
                        executor.spin_once(timeout_sec=max(0.0, until - time.perf_counter()))
                deadline = time.monotonic() + 10
                while len(latency) < windows and time.monotonic() < deadline:
                    executor.spin_once(timeout_sec=0.05)
            finally:
                context.try_shutdown()
    ms = np.array(latency) * 1e3
    print(f"node latency, window published -> prediction received, 10 seeds, {rate:g} windows/s:")
    print(f"  received {len(ms)}/{windows}; p50 {np.percentile(ms, 50):.2f} ms, p99 {np.percentile(ms, 99):.2f} ms")
    return {f"latency_p{q}_ms": round(float(np.percentile(ms, q)), 3) for q in (50, 99)}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--epochs", type=int, default=3, help="epochs to time per trainer (extrapolated to 5000)")
    parser.add_argument("--windows", type=int, default=300, help="windows to send for the latency figure")
    parser.add_argument("--rate", type=float, default=50.0, help="windows per second")
    parser.add_argument("--threads", type=int, default=1, help="torch CPU threads (1: fair on a shared machine)")
    parser.add_argument("--rounds", type=int, default=2, help="rounds of all trainers; each trainer's best counts")
    parser.add_argument("--profile", action="store_true", help="print a torch profiler summary of one epoch")
    parser.add_argument("--json", action="store_true", help="end with one line of JSON holding the figures")
    args = parser.parse_args()
    if args.epochs < 1 or args.rounds < 1 or args.windows < 1 or not args.rate > 0:
        parser.error(f"--epochs, --rounds and --windows must be at least 1 and --rate positive, got {args}")
    configure_torch(args.threads)
    ros_env.configure()
    figures = {"threads": args.threads, **bench_training(args.epochs, args.rounds, args.profile)}
    figures.update(bench_latency(args.windows, args.rate))
    if args.json:
        print(json.dumps(figures))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
