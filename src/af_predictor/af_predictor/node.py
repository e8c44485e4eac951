"""The predictor node: every observer's windows in, the ensemble's predictions out.

Subscribes ``/af/observer_<k>/window`` (af_msgs/FrameWindow) for the configured viewpoints and publishes
``/af/observer_<k>/prediction`` (af_msgs/Prediction): per-action scores, the recognised action with the
fraction of members voting for it, the action angle, effect and initial object position as ensemble means
with their ensemble spread, ``out_of_range`` when the input lies outside what training saw, and
``samples_seen``, the window samples the prediction rests on. A model trained with ``--early`` predicts from
the transformer's prefix windows too (``prefix_windows``): a refined prediction of the trial after each sample
past the vicinity entry, each by the ensemble of its length, the last from the full window. Counts go
to the log (one line per change) and to ``/diagnostics``.

The transformer publishes an AF and an EF window per trial; a model uses one kind, so windows of the other
kind are normal traffic: counted as ``other_frame_kind`` and skipped. With ``strict_frame_kind`` true they are
counted as rejected and warned about instead (for graphs that should only carry the model's kind). With
``window_source`` set (sim, depth, or model: the model's own; ``af up`` sets model in a graph with both sources)
windows of the other source are counted as ``other_source`` and skipped. Bad
windows (NaN, wrong length, unknown object type) are logged (throttled), counted, and get no prediction.
A model file that does not load stops the node at start-up with exit code 2.

Run it with ``ros2 run af_predictor predictor_node --ros-args -p model_path:=af_sim.afmodel``.
"""

from __future__ import annotations

from collections import Counter

import numpy as np
from geometry_msgs.msg import Point, Vector3
from rclpy.node import Node

from af_core import node as af_node
from af_core import topics
from af_core.diagnostics import CountReport
from af_core.node import reliable_qos
from af_frame.errors import FrameError
from af_msgs.msg import FrameWindow, Prediction
from af_predictor.dataset import WindowError
from af_predictor.kinds import kind, window_in
from af_predictor.model import configure_torch
from af_predictor.modelfile import load_model
from af_predictor.predict import EnsemblePrediction, predict_window
from af_predictor.predictor_declaration import PREDICTOR

INFORMATION_COUNTS = frozenset({"predictions_published", "other_frame_kind", "other_source", "out_of_range"})
"""Counts that describe normal traffic; every other count is a rejected window."""
THROTTLE_S = 5.0


def _vector(xyz: np.ndarray, kind=Vector3):
    return kind(x=float(xyz[0]), y=float(xyz[1]), z=float(xyz[2]))


def prediction_message(window: FrameWindow, actions: tuple[str, ...], p: EnsemblePrediction) -> Prediction:
    """The Prediction of ``window``: its header, trial, viewpoint, kind and object, and the ensemble's answer."""
    return Prediction(
        header=window.header,
        trial_id=window.trial_id,
        viewpoint_deg=window.viewpoint_deg,
        frame_kind=window.frame_kind,
        object_type=window.object_type,
        samples_seen=len(window.hand),
        action_names=list(actions),
        action_scores=[float(s) for s in p.action_scores],
        action=p.action,
        confidence=p.confidence,
        angle_deg=p.angle_deg,
        angle_std_deg=p.angle_std_deg,
        effect=_vector(p.effect),
        effect_std=_vector(p.effect_std),
        object_position=_vector(p.object_position, Point),
        object_position_std=_vector(p.object_position_std),
        out_of_range=p.out_of_range,
    )


class PredictorNode(Node):
    """Thin adapter around :func:`af_predictor.predict.predict_window`; ``counts`` holds every count by reason."""

    def __init__(self) -> None:
        super().__init__(PREDICTOR.node_name)
        values = af_node.declare_parameters(self, PREDICTOR)
        path, self.strict, self.margin = values["model_path"], values["strict_frame_kind"], values["range_margin"]
        self.window_source, depth = values["window_source"], values["queue_depth"]
        summary_period = values["summary_period_s"]
        viewpoints = [topics.canonical_viewpoint(k) for k in values["viewpoints"]]
        configure_torch()  # one window at a time: threads only add hand-over latency
        self.model = load_model(path)  # ModelFileError is a ValueError: exit code 2 with the file and the defect
        if self.window_source == "model":
            self.window_source = self.model.source
        self.counts: Counter = Counter()
        self._prediction_publishers = {
            k: self.create_publisher(
                Prediction, topics.relative(topics.observer_topic(k, "prediction")), reliable_qos(depth)
            )
            for k in viewpoints
        }
        self._inputs = [
            self.create_subscription(
                FrameWindow,
                topics.relative(topics.observer_topic(k, "window")),
                lambda msg, k=k: self._on_window(k, msg),
                reliable_qos(depth),
            )
            for k in viewpoints
        ]
        self.report = CountReport(
            self,
            self.counts,
            name=self.get_name(),
            what="windows",
            information=INFORMATION_COUNTS,
            period=summary_period,
        )
        layout = self.model.layout
        self.get_logger().info(
            f"model {path}: {self.model.frame} frame, {self.model.source} data, {layout.study}-object study, "
            f"{self.model.ensemble.size} seeds, actions {list(layout.actions)}; viewpoints {list(viewpoints)}"
        )

    def _on_window(self, viewpoint: int, msg: FrameWindow) -> None:
        if self.window_source and msg.source != self.window_source:
            self.counts["other_source"] += 1
            return
        if msg.frame_kind != kind(self.model.frame).base:  # a baseline kind is made from its base's windows
            if self.strict:
                self.counts["rejected_frame_kind"] += 1
                self.get_logger().warning(
                    f"rejected {msg.frame_kind!r} window of trial {msg.trial_id} on {topics.observer_name(viewpoint)}:"
                    f" the model is {self.model.frame!r} and strict_frame_kind is set",
                    throttle_duration_sec=THROTTLE_S,
                )
            else:
                self.counts["other_frame_kind"] += 1
            return
        hand = np.array([[p.x, p.y, p.z] for p in msg.hand], dtype=float).reshape(-1, 3)
        # early recognition: a window of fewer samples (transformer prefix_windows) goes to the ensemble of its length
        model = self.model.prefixes.get(len(hand), self.model)
        try:
            if hand.shape == (model.layout.window, 3) and np.isfinite(hand).all():  # else predict_window counts it
                hand, _ = window_in(model.frame, hand)
            prediction = predict_window(model, hand, msg.object_type, self.margin)
        except (WindowError, FrameError) as error:
            self.counts[getattr(error, "reason", "no_frame")] += 1
            self.get_logger().warning(
                f"no prediction for trial {msg.trial_id} on {topics.observer_name(viewpoint)}: {error}",
                throttle_duration_sec=THROTTLE_S,
            )
            return
        self._prediction_publishers[viewpoint].publish(prediction_message(msg, self.model.layout.actions, prediction))
        self.counts["predictions_published"] += 1
        if prediction.out_of_range:
            self.counts["out_of_range"] += 1


def main(args: list[str] | None = None) -> int:
    return af_node.run(PredictorNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
