"""ROS 2 name resolution and remapping rules, as rcl applies them, without rclpy.

The launcher starts nodes in a namespace and with remapping rules (``--ros-args -r __ns:=/robot1 -r FROM:=TO``)
and needs the names those nodes' topics then have in the ROS graph: for its readiness check, the sim's awaited
subscriptions, the live watch and ``af graph``. :func:`resolve` expands a name as rcl does (a relative name joins
the node's namespace) and :func:`remap` applies the first matching rule; the nodes themselves leave both to rcl.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

ROOT = "/"
_TOKEN = r"[A-Za-z_][A-Za-z0-9_]*"
_NAMESPACE = re.compile(rf"/|(/{_TOKEN})+")
_TOPIC = re.compile(rf"/?{_TOKEN}(/{_TOKEN})*")
_NODE = re.compile(_TOKEN)


class BadName(ValueError):
    """A namespace, topic name or remapping rule that ROS would refuse; the message names it and the form."""


def check_namespace(namespace: str) -> str:
    """``namespace`` as rcl takes it (``/`` the root, ``/robot1``, ``/lab/robot1``; a trailing ``/`` dropped); raises
    BadName naming it and the expected form."""
    text = namespace.strip()
    if text.startswith("/"):
        text = text.rstrip("/") or ROOT
    if not _NAMESPACE.fullmatch(text):
        raise BadName(
            f"bad namespace {namespace!r}: expected an absolute name like /robot1 (letters, digits and '_' between '/')"
        )
    return text


def resolve(name: str, namespace: str = ROOT) -> str:
    """The fully qualified name of topic ``name`` in ``namespace``: absolute names stay, relative ones join it."""
    if name.startswith("/"):
        return name
    return f"{namespace.rstrip('/')}/{name}"


@dataclass(frozen=True)
class Rule:
    """One remapping rule ``[node:]from:=to`` (``ros2 run ... --ros-args -r``)."""

    source: str
    target: str
    node: str = ""
    """Empty: every node; else only the node of that name (rcl's ``node:from:=to``)."""

    def __str__(self) -> str:
        return f"{self.node + ':' if self.node else ''}{self.source}:={self.target}"

    def applies_to(self, node: str) -> bool:
        return not self.node or self.node == node


def parse_rule(text: str) -> Rule:
    """A remapping rule from ``[node:]from:=to`` with topic names (relative or absolute); raises BadName.

    ``__ns`` and ``__node`` are refused: the launcher names its nodes and sets the graph's namespace itself."""
    source, sep, target = text.strip().partition(":=")
    node, colon, source = source.rpartition(":") if ":" in source else ("", "", source)
    expected = "expected [NODE:]FROM:=TO with topic names like /af/world_state or af/world_state"
    if not sep or (colon and not _NODE.fullmatch(node)):
        raise BadName(f"bad remapping rule {text!r}: {expected}")
    if source.startswith("__") or target.startswith("__"):
        raise BadName(f"bad remapping rule {text!r}: __ns and __node are the launcher's (use its 'namespace')")
    for name in (source, target):
        if not _TOPIC.fullmatch(name):
            raise BadName(f"bad remapping rule {text!r}: {name!r} is not a topic name; {expected}")
    return Rule(source, target, node)


def remap(name: str, node: str, namespace: str, rules: tuple[Rule, ...]) -> str:
    """The name topic ``name`` of node ``node`` in ``namespace`` has in the graph: expanded, then the first rule
    for that node whose expanded ``from`` equals it, its ``to`` expanded in the same namespace (as rcl)."""
    full = resolve(name, namespace)
    for rule in rules:
        if rule.applies_to(node) and resolve(rule.source, namespace) == full:
            return resolve(rule.target, namespace)
    return full


def ros_arguments(namespace: str, rules: tuple[Rule, ...]) -> list[str]:
    """The ``--ros-args`` part for ``namespace`` and ``rules``: ``-r __ns:=...`` (none in the root namespace) and
    one ``-r`` per rule."""
    args = [] if namespace == ROOT else ["-r", f"__ns:={namespace}"]
    return [*args, *(arg for rule in rules for arg in ("-r", str(rule)))]


def resolve_patterns(patterns: str, namespace: str) -> str:
    """Comma-separated topic patterns (the recorder's, the Foxglove bridge's) with the relative ones joined to
    ``namespace``: ``af/*,/tf`` in ``/robot1`` is ``/robot1/af/*,/tf``."""
    return ",".join(resolve(p.strip(), namespace) for p in patterns.split(",") if p.strip())
