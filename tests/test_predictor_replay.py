"""A recorded bag replayed into the predictor node gives the predictions the offline library (the one
``af eval`` uses) computes from the same bag's windows."""

from __future__ import annotations

from functools import partial
from pathlib import Path

import numpy as np

from af_bag.reader import read_messages
from af_core import cli, topics
from af_core.processes import wait_until
from af_predictor.modelfile import load_model
from af_predictor.predict import predict_window
from helpers import PYTHON, probe_node, spin_until, trial_dicts, write_bag

VIEWPOINTS = (0, 90, 180, -90)


def test_replayed_bag_gives_the_offline_predictions(processes, rclpy_context, tmp_path):
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    from af_msgs.msg import Prediction

    bag, model_path = tmp_path / "bag", tmp_path / "af.afmodel"
    write_bag(bag, trial_dicts())
    train = ["train", "--bags", str(bag), "--frame", "af", "--out", str(model_path), "--epochs", "30"]
    assert cli.main([*train, "--seeds", "7,13", "--batch-size", "8"]) == 0
    model = load_model(model_path)

    node, executor = probe_node(rclpy_context, "replay_test")
    received: dict[tuple[int, int], Prediction] = {}
    qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
    for k in VIEWPOINTS:
        node.create_subscription(
            Prediction,
            topics.observer_topic(k, "prediction"),
            lambda m: received.update({(m.trial_id, m.viewpoint_deg): m}),
            qos,
        )

    spin = partial(spin_until, executor)

    viewpoints = ", ".join(str(k) for k in VIEWPOINTS)
    predictor = processes.start(
        "predictor",
        [
            PYTHON,
            "-m",
            "af_predictor.node",
            "--ros-args",
            "-p",
            f"model_path:={model_path}",
            "-p",
            f"viewpoints:=[{viewpoints}]",
        ],
    )
    window_topics = [topics.observer_topic(k, "window") for k in VIEWPOINTS]
    assert spin(lambda: all(node.count_subscribers(t) >= 1 for t in window_topics), 60), predictor.log_tail()
    replay = processes.start(
        "replay",
        [
            str(Path(PYTHON).parent / "af"),
            "replay",
            str(bag),
            "--rate",
            "0",
            "--topics",
            ",".join(window_topics),
            "--no-progress",
        ],
    )
    expected = {
        (m.trial_id, m.viewpoint_deg): m for t, m, _ in read_messages(bag, window_topics) if m.frame_kind == "af"
    }
    assert expected, "the bag holds AF windows of the replayed observers"
    assert spin(lambda: set(received) >= set(expected), 60), (sorted(received), replay.log_tail())
    assert wait_until(lambda: not replay.running(), 30) and replay.popen.returncode == 0, replay.log_tail()

    for key, window in expected.items():
        hand = np.array([[p.x, p.y, p.z] for p in window.hand])
        offline = predict_window(model, hand, window.object_type)
        live = received[key]
        assert live.action == offline.action, key
        np.testing.assert_allclose(live.action_scores, offline.action_scores, atol=1e-5)
        np.testing.assert_allclose(live.angle_deg, offline.angle_deg, atol=1e-4)
        np.testing.assert_allclose([live.effect.x, live.effect.y, live.effect.z], offline.effect, atol=1e-6)
    executor.shutdown()
    node.destroy_node()
