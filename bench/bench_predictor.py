"""Benchmark (not a test): ensemble training speed against a per-seed loop, and the predictor node's latency.

Training: the thesis's settings (10 seeds, batch 64, 16-16-16, Adam) on a data set of the thesis's size
(3200 x 15 -> 11), trained as one vectorised ensemble and, in the same run, seed after seed as plain
``nn.Sequential`` networks (:func:`af_predictor.train.train_reference`). A few epochs are timed and
extrapolated to the thesis's 4000 (after a warm-up epoch of each); prints both and the ratio.

Latency: a predictor node process with a 10-seed model; this process publishes FrameWindow messages at a
steady rate and measures, on the same clock, the time from publish to the Prediction arriving (p50, p99).

Run: .venv/bin/python bench/bench_predictor.py [--epochs 5] [--windows 300] [--rate 50] [--threads 1]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from af_core import ros_env
from af_predictor.layout import study_layout
from af_predictor.model import configure_torch
from af_predictor.modelfile import PredictorModel, save_model
from af_predictor.train import TrainConfig, train_ensemble, train_reference

THESIS_EPOCHS = 4000


def thesis_sized_data(seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    X = rng.normal(size=(3200, 15))
    Y = np.concatenate([np.tanh(X[:, :3]), np.eye(4)[rng.integers(0, 4, 3200)], X[:, 3:7]], axis=1)
    return X, Y


def bench_training(epochs: int) -> None:
    X, Y = thesis_sized_data()
    config = TrainConfig(epochs=epochs)
    # Warm-up: the first optimiser steps of a process pay a one-time set-up of about a second.
    warm = train_ensemble(X[:640], Y[:640], TrainConfig(epochs=1))
    train_reference(warm.x_scaler.transform(X[:640]), warm.y_scaler.transform(Y[:640]), 7, TrainConfig(epochs=1))
    started = time.perf_counter()
    trained = train_ensemble(X, Y, config)
    ensemble_s = time.perf_counter() - started
    xs, ys = trained.x_scaler.transform(X), trained.y_scaler.transform(Y)
    started = time.perf_counter()
    for seed in config.seeds:
        train_reference(xs, ys, seed, config)
    loop_s = time.perf_counter() - started
    scale = THESIS_EPOCHS / epochs
    print(f"training, {len(config.seeds)} seeds, {len(X)} x 15 -> 11, batch 64, {epochs} epochs timed:")
    print(f"  ensemble     {ensemble_s / epochs * 1e3:7.1f} ms/epoch -> {ensemble_s * scale / 60:6.1f} min for 4000")
    print(f"  per-seed     {loop_s / epochs * 1e3:7.1f} ms/epoch -> {loop_s * scale / 60:6.1f} min for 4000")
    print(f"  speed-up     {loop_s / ensemble_s:7.1f} x")


def bench_latency(windows: int, rate: float) -> None:
    import rclpy
    from geometry_msgs.msg import Point
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    from af_core.processes import ProcessGroup
    from af_msgs.msg import FrameWindow, Prediction

    X, Y = thesis_sized_data()
    layout = study_layout("single")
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


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--epochs", type=int, default=5, help="epochs to time (extrapolated to 4000)")
    parser.add_argument("--windows", type=int, default=300, help="windows to send for the latency figure")
    parser.add_argument("--rate", type=float, default=50.0, help="windows per second")
    parser.add_argument("--threads", type=int, default=1, help="torch CPU threads (1: fair on a shared machine)")
    args = parser.parse_args()
    configure_torch(args.threads)
    ros_env.configure()
    bench_training(args.epochs)
    bench_latency(args.windows, args.rate)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
