"""The Foxglove bridge's parameters and topics (ROS-free; the ``foxglove`` node kind in ``af.nodes``).

Like the recorder, the bridge subscribes to whatever appears that its patterns choose (images included): the
``records`` choice of its topics is that choice, for the node and for the launcher's readiness alike."""

from __future__ import annotations

from collections.abc import Callable

from af_core import names, topics
from af_core.declaration import Check, NodeKind, Parameter, Topic, Topics, Values, above


def address(values: Values) -> str:
    """``ws://HOST:PORT`` of a bridge with these parameters."""
    return f"ws://{values['host']}:{values['port']}"


def chooser(values: Values, namespace: str = names.ROOT) -> Callable[[str, str], bool]:
    """Whether the bridge with these parameters, in ``namespace``, serves the topic ``(name, type)``: by name, any
    type; its relative patterns (``af/*``) are in its namespace."""
    from af_bag.reader import topic_matcher

    wanted = topic_matcher(names.resolve_patterns(values["topics"], namespace))
    return lambda name, type_name: wanted(name)


def _topics(values: Values) -> Topics:
    what = "every type, as topics appear, to Foxglove on " + address(values)
    return Topics((), (Topic(values["topics"], what),), records=chooser(values))


FOXGLOVE = NodeKind(
    name="foxglove",
    package="af_bag",
    executable="foxglove_bridge",
    node_name="af_foxglove_bridge",
    parameters=(
        Parameter(
            "host",
            str,
            topics.FOXGLOVE_HOST,
            "address the WebSocket server binds (127.0.0.1: this machine only)",
            Check(lambda text: bool(text.strip()), "an address like 127.0.0.1"),
        ),
        Parameter(
            "port",
            int,
            topics.FOXGLOVE_PORT,
            "WebSocket port (0: any free port)",
            Check(lambda port: 0 <= port <= 65535, "a port 0..65535"),
        ),
        Parameter(
            "topics",
            str,
            topics.SERVED_TO_FOXGLOVE,
            "comma-separated topic patterns served",
            Check(lambda text: bool(text.strip()), "at least one pattern"),
        ),
        Parameter("discovery_period", float, 0.5, "seconds between looks for new topics", above(0.0)),
    ),
    topics_of=_topics,
)
