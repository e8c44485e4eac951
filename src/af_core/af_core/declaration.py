"""What each kind of node declares, once: its parameters and its topics (a function of its parameters).

A node package holds one ROS-free declaration module per node kind (``af_sim.sim_declaration``, ...) with a
:class:`NodeKind` and registers it in the ``af.nodes`` entry-point group of its ``setup.py``, as it registers its
commands in ``af.commands``. The node declares its ROS parameters from that table
(:func:`af_core.node.declare_parameters`); the launcher validates a graph file against it, ``af graph`` prints
its topics and the launcher's readiness counts the subscriptions it names. Nothing here imports rclpy.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from functools import cache
from importlib.metadata import entry_points
from pathlib import Path
from typing import Any

from af_core import topics

ENTRY_POINTS = "af.nodes"
COMMON_PARAMETERS = frozenset({"use_sim_time", "start_type_description_service"})
"""Declared by every rclpy node itself."""

Values = Mapping[str, Any]


class ParameterError(ValueError):
    """A parameter value of the wrong type or outside its check; the message names the parameter."""


@dataclass(frozen=True)
class Check:
    """A rule a parameter's value must follow: ``test(value)`` is true, said in words as ``expected``."""

    test: Callable[[Any], bool]
    expected: str
    """What the value must be, completing "must be ...": ``">= 1"``, ``"one of sim, depth"``."""


def one_of(*choices: str) -> Check:
    return Check(lambda value: value in choices, "one of " + ", ".join(repr(c) if not c else c for c in choices))


def at_least(low: float) -> Check:
    return Check(lambda value: value >= low, f">= {low}")


def above(low: float) -> Check:
    return Check(lambda value: math.isfinite(value) and value > low, f"a finite number > {low}")


def distinct_names(accepted: tuple[str, ...]) -> Check:
    """At least one name, none twice, each one of ``accepted``."""
    return Check(
        lambda names: bool(names) and len(set(names)) == len(names) and set(names) <= set(accepted),
        f"distinct names from {', '.join(accepted)}",
    )


def viewpoint_list(empty: bool = False) -> Check:
    """Distinct viewpoints in degrees (``[0, 30, -90]``); ``empty``: none is allowed too."""
    return Check(
        lambda values: (empty or bool(values)) and topics.distinct_viewpoints(values),
        f"{'' if empty else 'at least one of the '}distinct viewpoints from {sorted(topics.VIEWPOINTS_DEG)}",
    )


@dataclass(frozen=True)
class Parameter:
    """One ROS parameter of a node kind."""

    name: str
    type: Any
    """bool, int, float, str, or ``list[...]`` of one of them (a ROS array)."""
    default: Any
    """The value, or a function of the parameters declared before this one (a detector's topics follow its
    viewpoint)."""
    description: str
    check: Check | None = None
    read_only: bool = True
    """Nodes read their parameters once, at start: setting one later is refused rather than ignored. Not for a
    list whose default is empty: rclpy sets such a parameter after declaring it by its type."""

    def __post_init__(self) -> None:
        if self.read_only and self.default == []:
            raise TypeError(f"parameter {self.name!r}: a list with an empty default cannot be read-only in rclpy")

    @property
    def element(self) -> type | None:
        """The element type of a list parameter, else None."""
        args = getattr(self.type, "__args__", None)
        return args[0] if args else None

    def default_for(self, earlier: Values) -> Any:
        return self.default(earlier) if callable(self.default) else self.default

    def value(self, given: Any) -> Any:
        """``given`` as this parameter's value (a list for a ROS array); raises ParameterError naming the
        parameter when its type is not this parameter's (as ROS refuses it) or it fails the check."""
        element = self.element
        if element is None:
            ok = _is(given, self.type)
        else:
            ok = isinstance(given, (list, tuple)) and all(_is(item, element) for item in given)
            given = list(given) if ok else given
        if not ok:
            raise ParameterError(f"bad parameter {self.name!r}: expected {_type_name(self.type)}, got {given!r}")
        if self.check is not None and not self.check.test(given):
            raise ParameterError(f"bad parameter {self.name!r}: must be {self.check.expected}, got {given!r}")
        return given


def resolve(parameters: tuple[Parameter, ...], given: Values) -> dict[str, Any]:
    """Every parameter's value: the given one (checked) or the default; raises ParameterError naming the first
    bad one. Names ``given`` holds beyond ``parameters`` are the caller's to refuse."""
    values: dict[str, Any] = {}
    for parameter in parameters:
        if parameter.name in given:
            values[parameter.name] = parameter.value(given[parameter.name])
        else:
            values[parameter.name] = parameter.default_for(values)
    return values


def _is(value: Any, kind: type) -> bool:
    # ROS keeps bool apart from int and int apart from float: an override of another type is refused.
    return type(value) is kind


def _type_name(kind: Any) -> str:
    args = getattr(kind, "__args__", None)
    if args:
        return "a list of " + {bool: "bools", int: "integers", float: "floats", str: "strings"}[args[0]]
    return {bool: "a bool", int: "an integer", float: "a float (with a decimal point)", str: "a string"}[kind]


@dataclass(frozen=True)
class Topic:
    name: str
    type: str


@dataclass(frozen=True)
class Topics:
    """What one node publishes and subscribes to, given its parameters."""

    publishes: tuple[Topic, ...]
    subscribes: tuple[Topic, ...]
    records: Callable[[str, str], bool] | None = None
    """A node that subscribes to whatever appears (the recorder): whether it subscribes to ``(topic, type)``."""


@dataclass(frozen=True)
class NodeKind:
    """One kind of node: its executable, the name it gives itself, its parameters and its topics."""

    name: str
    package: str
    executable: str
    node_name: str
    parameters: tuple[Parameter, ...]
    topics_of: Callable[[Values], Topics] = field(repr=False)
    """The node's topics from its full parameter values (:meth:`resolve`)."""
    node_class: str = ""
    """``module:Class`` of the rclpy node, made with its node name as the only argument, for a node kind that
    runs in a container with others (:mod:`af_core.container`); empty: only in its own executable."""
    implies: Callable[[Values], Mapping[str, Values]] | None = field(default=None, repr=False)
    """What a node of this kind, with these full parameter values, needs of the graph's nodes of other kinds: by
    kind, parameters the launcher gives them where the configuration leaves them unset (a predictor whose model
    recognises early asks the transformer for prefix windows); None: nothing."""

    def path(self) -> Path:
        """Where ``./dev setup`` installs the executable (``ros2 run`` looks there too)."""
        return Path(sys.prefix) / "lib" / self.package / self.executable

    def names(self) -> frozenset[str]:
        """Every parameter the node declares, the ones rclpy declares itself included."""
        return frozenset(p.name for p in self.parameters) | COMMON_PARAMETERS

    def resolve(self, given: Values) -> dict[str, Any]:
        """Every parameter's value: the given one (checked) or the default; raises ParameterError naming the
        first bad one."""
        return resolve(self.parameters, given)

    def topics(self, given: Values) -> Topics:
        return self.topics_of(self.resolve(given))


@cache
def node_kinds() -> dict[str, NodeKind]:
    """Every installed node kind by name, from the ``af.nodes`` entry points."""
    kinds = {}
    for point in sorted(entry_points(group=ENTRY_POINTS), key=lambda p: p.name):
        kind = point.load()
        if not isinstance(kind, NodeKind) or kind.name != point.name:
            raise TypeError(f"entry point {point.name} = {point.value}: expected the NodeKind named {point.name!r}")
        kinds[kind.name] = kind
    return kinds
