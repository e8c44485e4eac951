"""The transformer node's parameters and topics (ROS-free; the ``transformer`` node kind in ``af.nodes``)."""

from __future__ import annotations

from af_core import topics
from af_core.declaration import NodeKind, Parameter, Topic, Topics, Values, above, viewpoint_list
from af_frame.settings import WindowSettings

WINDOWS = WindowSettings()
"""The window settings' defaults (checked by :class:`WindowSettings` itself)."""


def _topics(values: Values) -> Topics:
    views = values["viewpoints"]
    publishes = [Topic(topics.relative(topics.observer_topic(k, "window")), "af_msgs/msg/FrameWindow") for k in views]
    publishes += [
        Topic(topics.relative(topics.observer_topic(k, "action_frame_markers")), "visualization_msgs/msg/MarkerArray")
        for k in views
    ]
    publishes.append(Topic(topics.DIAGNOSTICS, "diagnostic_msgs/msg/DiagnosticArray"))
    subscribes = [
        Topic(topics.relative(topics.observer_topic(k, "detections")), "af_msgs/msg/Detection") for k in views
    ]
    subscribes.append(Topic(topics.relative(topics.TRIAL_EVENTS), "af_msgs/msg/TrialEvent"))
    return Topics(tuple(publishes), tuple(subscribes))


TRANSFORMER = NodeKind(
    name="transformer",
    package="af_frame",
    executable="transformer_node",
    node_name="af_transformer",
    parameters=(
        Parameter(
            "viewpoints",
            list[int],
            list(topics.VIEWPOINTS_DEG),
            "Observer viewpoints to transform, degrees.",
            viewpoint_list(),
        ),
        Parameter("window_length", int, WINDOWS.length, "Hand samples per window (thesis: 5)."),
        Parameter("vicinity", float, WINDOWS.vicinity, "Radius around the object whose entry starts a window, m."),
        Parameter("max_gap", int, WINDOWS.max_gap, "Longest run of missing samples filled by interpolation."),
        Parameter("max_filled", int, WINDOWS.max_filled, "Most interpolated samples one window may hold."),
        Parameter("min_speed", float, WINDOWS.min_speed, "Smallest horizontal entry speed for an AF, m/s."),
        Parameter("object_samples", int, 5, "First visible object samples whose median is the frame origin."),
        Parameter("end_grace_s", float, 0.5, "Wait after a trial END for detections in flight, s."),
        Parameter("unknown_trial_timeout_s", float, 5.0, "Drop detections of a trial no event announced after, s."),
        Parameter("max_open_trials", int, 4, "Trials buffered at once; the oldest is ended."),
        Parameter(
            "prefix_windows",
            bool,
            False,
            "Also publish the windows of 1..window_length-1 samples as they arrive (early recognition).",
        ),
        Parameter("queue_depth", int, 100, "Reliable keep-last depth of the subscriptions.", above(0)),
        Parameter("marker_length", float, 0.10, "Length of the action-frame marker arrows, m.", above(0.0)),
        Parameter("summary_period_s", float, 10.0, "Period of the count log line and /diagnostics, s.", above(0.0)),
    ),
    topics_of=_topics,
)
