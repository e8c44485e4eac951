"""Topic names and viewpoints of the AF mirror graph.

Viewpoints are observer positions around the table in whole degrees, the actor at 0 and an observer every
30 degrees. Reports use the axis -180..180, on which -180 and 180 are the same observer; topics and files use
the canonical range -150..180 so that every observer has exactly one name.
"""

from __future__ import annotations

import re

NAMESPACE = "/af"
CLOCK = "/clock"
TRIAL_EVENTS = f"{NAMESPACE}/trial_events"
WORLD_STATE = f"{NAMESPACE}/world_state"
JOINT_STATES = f"{NAMESPACE}/joint_states"
TF = "/tf"
TF_STATIC = "/tf_static"
ROBOT_DESCRIPTION = "/robot_description"
DIAGNOSTICS = "/diagnostics"
STANDARD_TOPICS = frozenset({CLOCK, TF, TF_STATIC, ROBOT_DESCRIPTION, DIAGNOSTICS})
"""Topics every node names absolutely, where ROS tools look for them; the graph's own (``/af/...``) are relative
(:func:`relative`)."""
RECORDED_BY_DEFAULT = f"{NAMESPACE[1:]}/*,{TF},{TF_STATIC},{ROBOT_DESCRIPTION},{CLOCK},{DIAGNOSTICS}"
"""The recorder's default topic patterns: the graph's own topics (relative: in the recorder's namespace), TF, the
robot model, the clock, diagnostics."""
SERVED_TO_FOXGLOVE = f"{NAMESPACE[1:]}/*,{TF},{TF_STATIC},{ROBOT_DESCRIPTION}"
"""The Foxglove bridge's default topic patterns: the graph's own topics (camera images too; in the bridge's
namespace), TF, the robot model."""
FOXGLOVE_PORT = 8765
"""The Foxglove bridge's default WebSocket port (Foxglove's own default)."""
FOXGLOVE_HOST = "127.0.0.1"
"""The Foxglove bridge's default address: this machine only (another is the user's choice and exposes the graph
to whoever reaches it)."""

VIEWPOINTS_DEG: tuple[int, ...] = (0, 30, 60, 90, 120, 150, 180, -150, -120, -90, -60, -30)
"""The twelve canonical viewpoints, the actor first."""

ACTOR_VIEWPOINT = 0
"""The actor's own viewpoint: its head camera, where the predictor learns from self-observation."""

REPORT_AXIS_DEG: tuple[int, ...] = tuple(range(-180, 181, 30))
"""The thirteen points of the report axis; -180 and 180 are the same observer."""

_OBSERVER_NAME = re.compile(r"^observer_(m?)(\d+)$")


def canonical_viewpoint(viewpoint_deg: float) -> int:
    """Map any angle in degrees onto the canonical range -150..180 (``-180 -> 180``, ``390 -> 30``)."""
    wrapped = int(round(viewpoint_deg)) % 360
    return wrapped - 360 if wrapped > 180 else wrapped


def observer_name(viewpoint_deg: float) -> str:
    """``observer_<k>``, with ``m`` for minus: ``observer_0``, ``observer_m90``, ``observer_180``."""
    k = canonical_viewpoint(viewpoint_deg)
    return f"observer_m{-k}" if k < 0 else f"observer_{k}"


def parse_observer_name(name: str) -> int:
    """Inverse of :func:`observer_name`; raises ``ValueError`` naming the expected form."""
    match = _OBSERVER_NAME.match(name.strip("/").split("/")[-1])
    if not match:
        raise ValueError(f"not an observer name: {name!r} (expected observer_<k> or observer_m<k>)")
    value = int(match.group(2))
    return canonical_viewpoint(-value if match.group(1) else value)


def observer_topic(viewpoint_deg: float, leaf: str) -> str:
    """``/af/observer_<k>/<leaf>``, for example ``observer_topic(-90, "window") == "/af/observer_m90/window"``."""
    return f"{NAMESPACE}/{observer_name(viewpoint_deg)}/{leaf.strip('/')}"


def relative(topic: str) -> str:
    """The name a node gives one of the graph's own topics: ``/af/world_state`` -> ``af/world_state``, relative
    to the node's namespace, so ``--ros-args -r __ns:=/robot1`` moves it to ``/robot1/af/world_state`` (in the
    root namespace it is ``/af/world_state`` again); the standard topics (:data:`STANDARD_TOPICS`) and names
    outside ``/af/`` stay as they are."""
    return topic[1:] if topic.startswith(NAMESPACE + "/") else topic


def distinct_viewpoints(values) -> bool:
    """Whether ``values`` (degrees) name distinct viewpoints of :data:`VIEWPOINTS_DEG` (``-180`` is ``180``)."""
    canonical = [canonical_viewpoint(value) for value in values]
    return all(k in VIEWPOINTS_DEG for k in canonical) and len(set(canonical)) == len(canonical)


def parse_viewpoints(text: str) -> list[int]:
    """Parse a viewpoint list from the command line: ``all`` or comma-separated degrees (``0,30,-90``)."""
    if text.strip().lower() == "all":
        return list(VIEWPOINTS_DEG)
    try:
        values = [canonical_viewpoint(float(part)) for part in text.split(",") if part.strip()]
    except (ValueError, OverflowError):
        raise ValueError(f"bad viewpoint list {text!r}: expected 'all' or degrees like 0,30,-90") from None
    bad = [v for v in values if v not in VIEWPOINTS_DEG]
    if bad or not values:
        raise ValueError(
            f"bad viewpoint list {text!r}: viewpoints are multiples of 30 degrees, one of {sorted(VIEWPOINTS_DEG)}"
        )
    return list(dict.fromkeys(values))
