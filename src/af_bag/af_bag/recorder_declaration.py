"""The recorder node's parameters and topics (ROS-free; the ``recorder`` node kind in ``af.nodes``).

The recorder subscribes to whatever appears that its patterns choose: :func:`chooser` is that choice, for the
node and for the launcher's readiness alike."""

from __future__ import annotations

from collections.abc import Callable

from af_bag.writer import DEFAULT_CHUNK_SIZE
from af_core import names, topics
from af_core.declaration import Check, NodeKind, Parameter, Topic, Topics, Values, above, at_least

TAKE_BATCH = 64
"""Messages a callback takes after its own from the same subscription (bounded, so timers and other topics
still get their turn); parameter ``take_batch``."""
IMAGE_TYPES = frozenset({"sensor_msgs/msg/Image", "sensor_msgs/msg/CompressedImage"})


def chooser(values: Values, namespace: str = names.ROOT) -> Callable[[str, str], bool]:
    """Whether the recorder with these parameters, in ``namespace``, records the topic ``(name, type)``: its
    relative patterns (``af/*``) are in its namespace."""
    from af_bag.reader import topic_matcher

    wanted = topic_matcher(names.resolve_patterns(values["topics"], namespace))
    exclude = names.resolve_patterns(values["exclude"], namespace)
    unwanted = topic_matcher(exclude) if exclude else lambda name: False
    images = values["images"]
    return lambda name, type_name: wanted(name) and not unwanted(name) and (images or type_name not in IMAGE_TYPES)


def _topics(values: Values) -> Topics:
    what = "every type, as topics appear" + (" (images too)" if values["images"] else " (no images)")
    return Topics((), (Topic(values["topics"], what),), records=chooser(values))


RECORDER = NodeKind(
    name="recorder",
    package="af_bag",
    executable="recorder_node",
    node_name="af_recorder",
    parameters=(
        Parameter("output", str, "", "bag directory to create (default: af_<date>-<time>)"),
        Parameter(
            "topics",
            str,
            topics.RECORDED_BY_DEFAULT,
            "comma-separated topic patterns (relative ones in the node's namespace)",
            Check(lambda text: bool(text.strip()), "at least one pattern"),
        ),
        Parameter("exclude", str, "", "comma-separated topic patterns never recorded"),
        Parameter("images", bool, False, "also record sensor_msgs Image topics that match"),
        Parameter(
            "image_trials",
            int,
            0,
            "with images: record them during the first N trials only, then unsubscribe (0: every trial)",
            at_least(0),
        ),
        Parameter("discovery_period", float, 0.5, "seconds between looks for new topics", above(0.0)),
        Parameter("depth", int, 1000, "subscription history depth per topic", at_least(1)),
        Parameter("max_bag_size_mb", float, 0.0, "start a new file past this size, MB (0: never)", at_least(0.0)),
        Parameter("split_on_trial", bool, False, "start a new file at every TrialEvent START"),
        Parameter("max_queue_mb", float, 256.0, "bound of the writer queue, MB; beyond it messages drop", above(0.0)),
        Parameter("flush_period", float, 0.5, "seconds between flushes to disk (what SIGKILL loses)", above(0.0)),
        Parameter("chunk_size_kb", int, DEFAULT_CHUNK_SIZE // 1024, "mcap chunk size, KiB", at_least(1)),
        Parameter("duration", float, 0.0, "stop after this many seconds (0: until SIGINT/SIGTERM)", at_least(0.0)),
        Parameter(
            "take_batch",
            int,
            TAKE_BATCH,
            "messages a callback also takes when more wait (0: one per executor round)",
            at_least(0),
        ),
    ),
    topics_of=_topics,
)
