"""The predictor node as a separate process: predictions for good windows only, counted drops, alive after bad
input, and a clear exit code 2 for a model file that does not load."""

from __future__ import annotations

import math
import re
import time
from functools import partial

import numpy as np
import pytest

from af_core import topics
from af_core.processes import wait_until
from af_predictor.modelfile import save_model
from helpers import PYTHON, probe_node, spin_until, toy_model


@pytest.fixture(scope="module")
def model_and_data():
    return toy_model(epochs=200, seeds=(7, 13))


def node_argv(model_path, *params: str) -> list[str]:
    args = [PYTHON, "-m", "af_predictor.node", "--ros-args", "-p", f"model_path:={model_path}"]
    for param in params:
        args += ["-p", param]
    return args


def window_message(
    trial_id: int, viewpoint: int, hand: np.ndarray, kind="ef", object_type="vertical_cylinder", source="sim"
):
    from geometry_msgs.msg import Point

    from af_msgs.msg import FrameWindow

    msg = FrameWindow(
        trial_id=trial_id,
        viewpoint_deg=viewpoint,
        frame_kind=kind,
        source=source,
        object_type=object_type,
        hand=[Point(x=float(x), y=float(y), z=float(z)) for x, y, z in hand],
        sample_period=1 / 16,
    )
    msg.header.frame_id = topics.observer_name(viewpoint)
    msg.header.stamp.sec = trial_id
    msg.x_axis.x = msg.y_axis.y = msg.z_axis.z = 1.0
    return msg


def test_node_predicts_good_windows_and_counts_bad_ones(processes, rclpy_context, model_and_data, tmp_path):
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    from af_msgs.msg import FrameWindow, Prediction

    model, data = model_and_data
    path = save_model(model, tmp_path / "toy.afmodel")
    node_process = processes.start(
        "predictor", node_argv(path, "viewpoints:=[0, 90]", "summary_period_s:=0.3", "window_source:=model")
    )

    node, executor = probe_node(rclpy_context, "predictor_test")
    qos = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE)
    received: list[Prediction] = []
    counts: dict[str, int] = {}
    diagnostics_seen = []

    def on_diagnostics(msg: DiagnosticArray) -> None:
        for status in msg.status:
            if status.name.startswith("af_predictor"):
                diagnostics_seen.append(status.level)
                counts.update({kv.key: int(kv.value) for kv in status.values})

    publishers = {k: node.create_publisher(FrameWindow, topics.observer_topic(k, "window"), qos) for k in (0, 90)}
    for k in (0, 90):
        node.create_subscription(Prediction, topics.observer_topic(k, "prediction"), received.append, qos)
    node.create_subscription(DiagnosticArray, "/diagnostics", on_diagnostics, qos)

    spin = partial(spin_until, executor)

    matched = lambda: all(p.get_subscription_count() > 0 for p in publishers.values()) and diagnostics_seen  # noqa: E731
    assert spin(matched, 60), node_process.log_tail()

    train = data.training()
    push = train.X[train.action == "push"][0, :15].reshape(5, 3)
    poke = train.X[train.action == "poke"][0, :15].reshape(5, 3)
    nan = push.copy()
    nan[2, 1] = math.nan
    sent = [
        (0, window_message(1, 0, push)),
        (0, window_message(2, 0, nan)),
        (0, window_message(3, 0, push, kind="af")),
        (90, window_message(4, 90, push, object_type="cube")),
        (90, window_message(5, 90, push[:4])),
        (90, window_message(6, 90, poke)),
        (0, window_message(8, 0, push, source="depth")),  # the model's source is sim: skipped
    ]
    for k, msg in sent:
        publishers[k].publish(msg)
    expected = {"predictions_published": 2, "non_finite": 1, "other_frame_kind": 1, "unknown_object": 1}
    expected["other_source"] = 1
    expected["wrong_length"] = 1
    assert spin(lambda: len(received) >= 2 and counts == expected, 30), (counts, node_process.log_tail())
    assert node_process.running(), node_process.log_tail()

    by_trial = {p.trial_id: p for p in received}
    assert sorted(by_trial) == [1, 6]
    first, second = by_trial[1], by_trial[6]
    assert (first.action, second.action) == ("push", "poke")
    assert second.viewpoint_deg == 90 and second.header.frame_id == "observer_90" and second.header.stamp.sec == 6
    assert list(first.action_names) == list(model.layout.actions) and len(first.action_scores) == 4
    assert first.frame_kind == "ef" and first.object_type == "vertical_cylinder"
    assert 0.5 <= first.confidence <= 1.0 and first.angle_std_deg >= 0.0 and not first.out_of_range
    assert abs(first.object_position.z - 1.08) < 0.05

    # Still serving after the bad input; an input far outside the training range is flagged, not refused.
    publishers[0].publish(window_message(7, 0, push + [0.0, 0.0, 2.0]))
    assert spin(lambda: any(p.trial_id == 7 for p in received), 30), node_process.log_tail()
    assert next(p for p in received if p.trial_id == 7).out_of_range
    # The rejection is logged, throttled per call site: the first rejected window to arrive (the two observers'
    # topics may interleave) names its trial. The whole log, since count lines follow.
    assert re.search(r"no prediction for trial [245] ", node_process.log_path.read_text()), node_process.log_tail()
    executor.shutdown()
    node.destroy_node()


@pytest.mark.parametrize(
    ("content", "params", "message"),
    [
        (b"\x80\x04 not a model", (), "not an af_predictor model file"),
        (None, (), "cannot read model file"),
        (b"", ("viewpoints:=[0, 45]",), "bad parameter 'viewpoints'"),
    ],
)
def test_node_exits_with_code_2_naming_a_bad_model_or_parameter(processes, tmp_path, content, params, message):
    path = tmp_path / "model.afmodel"
    if content is not None:
        path.write_bytes(content)
    process = processes.start("predictor", node_argv(path, *params))
    assert wait_until(lambda: not process.running(), timeout=60)
    assert process.popen.returncode == 2, process.log_tail()
    assert message in process.log_tail()


SLOW_SUBSCRIBER = """
import sys, time
import rclpy
from rclpy.qos import QoSProfile, ReliabilityPolicy
from af_msgs.msg import Prediction

rclpy.init()
node = rclpy.create_node("slow_subscriber")
taken = [0]

def slow(msg):
    taken[0] += 1
    print(f"taken {taken[0]}", flush=True)
    time.sleep(0.5)  # a consumer that cannot keep up (a GUI, a logger on a slow disk)

node.create_subscription(Prediction, sys.argv[1], slow, QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))
try:
    rclpy.spin(node)
except KeyboardInterrupt:
    pass
"""


def test_a_slow_subscriber_holds_back_neither_the_predictor_nor_its_other_subscribers(
    processes, rclpy_context, model_and_data, tmp_path
):
    """The predictions are reliable with a bounded history (keep last): a subscriber that takes 0.5 s a message
    loses the oldest ones it has not taken, while the predictor publishes at the rate the windows come and a
    subscriber that keeps up receives every prediction."""
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    from af_msgs.msg import FrameWindow, Prediction

    model, data = model_and_data
    path = save_model(model, tmp_path / "toy.afmodel")
    topic = topics.observer_topic(0, "prediction")
    predictor = processes.start("predictor", node_argv(path, "viewpoints:=[0]", "window_source:=model"))
    slow = processes.start("slow_subscriber", [PYTHON, "-c", SLOW_SUBSCRIBER, topic])
    node, executor = probe_node(rclpy_context, "predictor_fast")
    received: list[int] = []
    qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
    windows = node.create_publisher(FrameWindow, topics.observer_topic(0, "window"), qos)
    predictions = node.create_subscription(Prediction, topic, lambda msg: received.append(msg.trial_id), qos)
    spin = partial(spin_until, executor)
    # Both subscribers of the predictions matched (the predictor's publisher counts them), and the window topic.
    assert spin(lambda: windows.get_subscription_count() > 0 and node.count_subscribers(topic) == 2, 60), (
        predictor.log_tail() + slow.log_tail()
    )
    train = data.training()
    push = train.X[train.action == "push"][0, :15].reshape(5, 3)
    sent = 150
    began = time.monotonic()
    for trial in range(1, sent + 1):
        windows.publish(window_message(trial, 0, push))
        spin(lambda: False, 0.02)  # 50 windows a second, about what twelve observers give at the sim's rate
    assert spin(lambda: len(received) >= sent, 60), (len(received), predictor.log_tail())
    took = time.monotonic() - began
    assert sorted(received) == list(range(1, sent + 1))  # every prediction, once
    taken = [int(line.split()[1]) for line in slow.log_path.read_text().split("\n") if line.startswith("taken ")]
    # The slow one took at most one message in 0.5 s while the fast one had them all: it was behind, not in step.
    assert taken and max(taken) <= took / 0.5 + 2 < sent, (taken[-1:], took)
    assert predictor.running() and slow.running()
    node.destroy_subscription(predictions)
    executor.shutdown()
    node.destroy_node()
