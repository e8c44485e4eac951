"""The predictor node's parameters and topics (ROS-free; the ``predictor`` node kind in ``af.nodes``)."""

from __future__ import annotations

from af_core import topics
from af_core.declaration import (
    Check,
    NodeKind,
    Parameter,
    Topic,
    Topics,
    Values,
    above,
    at_least,
    one_of,
    viewpoint_list,
)

RANGE_MARGIN = 0.05
"""Fraction of each input's training span allowed beyond its training min/max before a window is flagged."""


def _topics(values: Values) -> Topics:
    views = values["viewpoints"]
    publishes = [
        Topic(topics.relative(topics.observer_topic(k, "prediction")), "af_msgs/msg/Prediction") for k in views
    ]
    publishes.append(Topic(topics.DIAGNOSTICS, "diagnostic_msgs/msg/DiagnosticArray"))
    subscribes = tuple(
        Topic(topics.relative(topics.observer_topic(k, "window")), "af_msgs/msg/FrameWindow") for k in views
    )
    return Topics(tuple(publishes), subscribes)


def _implies(values: Values) -> dict[str, Values]:
    """A model with early-recognition ensembles predicts from the windows of fewer samples too: the transformer
    must publish them. A file that cannot be read implies nothing here: the predictor refuses it at start-up."""
    from af_predictor.modelheader import ModelFileError, prefix_lengths

    try:
        early = bool(values["model_path"]) and bool(prefix_lengths(values["model_path"]))
    except ModelFileError:
        return {}
    return {"transformer": {"prefix_windows": True}} if early else {}


PREDICTOR = NodeKind(
    name="predictor",
    package="af_predictor",
    executable="predictor_node",
    node_name="af_predictor",
    parameters=(
        Parameter(
            "model_path",
            str,
            "",
            "Model file written by 'af train' (required).",
            Check(bool, "the model file written by 'af train' (required)"),
        ),
        Parameter(
            "viewpoints", list[int], list(topics.VIEWPOINTS_DEG), "Observer viewpoints, degrees.", viewpoint_list()
        ),
        Parameter("strict_frame_kind", bool, False, "Reject (warn on) windows of the other frame kind."),
        Parameter(
            "range_margin",
            float,
            RANGE_MARGIN,
            "Slack beyond the training range, of its span.",
            Check(lambda margin: margin >= 0 and margin < float("inf"), "a finite number >= 0"),
        ),
        Parameter(
            "window_source",
            str,
            "",
            "Predict only windows of this source: sim, depth or model (the model's); '': all.",
            one_of("", "sim", "depth", "model"),
        ),
        Parameter("queue_depth", int, 50, "Reliable keep-last depth of subscriptions and publishers.", at_least(1)),
        Parameter("summary_period_s", float, 10.0, "Period of the count log line and /diagnostics, s.", above(0.0)),
    ),
    topics_of=_topics,
    implies=_implies,
)
