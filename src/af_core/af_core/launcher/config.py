"""The graph's configuration: a ROS 2 parameter file, read and checked against the node kinds' declarations.

The file is a standard ROS 2 parameter file (``<node_name>: {ros__parameters: {...}}``, the node name optionally
with a leading ``/``, or the wildcards ``/**`` and ``/*``). The key ``launcher`` holds the launcher's own settings
(no node has that name, so ROS ignores it). Every parameter of a node section must be one that a node it names
declares (:mod:`af_core.declaration`), of the declared type and within its check.
"""

from __future__ import annotations

import fnmatch
import re
from collections.abc import Mapping
from importlib import resources
from pathlib import Path
from typing import Any

from af_core import names, topics
from af_core.declaration import (
    COMMON_PARAMETERS,
    Check,
    NodeKind,
    Parameter,
    ParameterError,
    above,
    at_least,
    node_kinds,
    one_of,
    resolve,
    viewpoint_list,
)

LAUNCHER_KEY = "launcher"
MAX_CONFIG_BYTES = 1 << 20
"""A parameter file is a few kB; a larger one is refused unread."""
SOURCES = ("sim", "depth", "both")
"""Detector sources of a graph: ground truth, depth cameras, or both side by side (one detector of each)."""
SINGLE_KINDS = ("sim", "transformer", "predictor", "recorder", "foxglove")
"""Node kinds of which a graph has one, named as the nodes name themselves; per-observer nodes are
``camera_<k>``, ``detector_<k>`` and ``sim_detector_<k>`` with ``k`` as in the topic names (``detector_m90``)."""
SECOND_PREDICTOR = "af_predictor_2"
"""The node name of the second model's predictor (``af up --model AF --model EF``); both publish on each
observer's ``prediction`` topic, and the messages say their frame kind."""
COMPOSE = ("none", "observer")
"""Processes of a graph: one per node, or one per observer for its camera and detectors (a container)."""
PER_OBSERVER = {"camera": "camera", "detector": "detector", "sim_detector": "detector"}
"""Name prefix of the per-observer nodes and their kind."""

MAX_MODELS = 2

LAUNCHER_PARAMETERS: tuple[Parameter, ...] = (
    Parameter(
        "observers",
        list[int],
        list(topics.VIEWPOINTS_DEG),
        "viewpoints in degrees: 'all' or a list like [0, 90, 180] in a file, 0,30,-90 on the command line",
        viewpoint_list(),
    ),
    Parameter("source", str, "sim", "detector input: sim ground truth, depth cameras or both", one_of(*SOURCES)),
    Parameter(
        "model",
        list[str],
        [],
        "model files (an AF and an EF model at most); a file may also give one path or a pair 'af.afm,ef.afm'",
        Check(lambda paths: len(paths) <= MAX_MODELS, f"at most {MAX_MODELS} model files (an AF and an EF model)"),
        read_only=False,
    ),
    Parameter("record", str, "", "record the graph into this new bag directory; empty: no recorder"),
    Parameter("lockstep", bool, False, "the sim waits for every depth detector at each tick"),
    Parameter("trials", int, 0, "trials per action and object, then stop; 0: until stopped", at_least(0)),
    Parameter("on_node_exit", str, "restart", "what a dying node does to the graph", one_of("restart", "stop")),
    Parameter("max_restarts", int, 3, "restarts of a node before the graph stops", at_least(0)),
    Parameter("grace_s", float, 5.0, "seconds of each step of stopping a node (SIGINT, SIGTERM, SIGKILL)", above(0)),
    Parameter("ready_timeout_s", float, 120.0, "seconds without a further subscription before giving up", above(0)),
    Parameter(
        "heartbeat_timeout_s",
        float,
        30.0,
        "seconds a node may be silent before it counts as hung; 0: off",
        Check(lambda value: 0 <= value < float("inf"), "a number >= 0 (0: off)"),
    ),
    Parameter("random_seed", bool, True, "draw the sim's seed at start-up"),
    Parameter("log_dir", str, "out/up", "directory of logs/ and params/"),
    Parameter("view_period_s", float, 1.0, "seconds between redraws of the live view", above(0)),
    Parameter(
        "foxglove",
        int,
        0,
        "serve the graph to the Foxglove app on this WebSocket port; 0: no Foxglove bridge",
        Check(lambda port: 0 <= port <= 65535, "a port 1..65535 (0: no Foxglove bridge)"),
    ),
    Parameter(
        "foxglove_host",
        str,
        topics.FOXGLOVE_HOST,
        "the address the Foxglove bridge binds",
        Check(lambda host: bool(host.strip()), "an address like 127.0.0.1"),
    ),
    Parameter(
        "compose", str, "observer", "processes: one per observer's camera and detectors, or per node", one_of(*COMPOSE)
    ),
    Parameter(
        "namespace",
        str,
        names.ROOT,
        "every node's namespace (-r __ns:=), as ros2 launch's namespace=; / the root",
    ),
    Parameter(
        "remap",
        list[str],
        [],
        "remapping rules [NODE:]FROM:=TO (ros2 run --ros-args -r), for every node or the one named",
        read_only=False,
    ),
)
"""The launcher's settings (``launcher: {ros__parameters: ...}`` of a parameter file, the ``af up`` options), checked
as the nodes' parameters are (:mod:`af_core.declaration`)."""
LAUNCHER = {parameter.name: parameter for parameter in LAUNCHER_PARAMETERS}


class ConfigError(ValueError):
    """A configuration the launcher refuses; the message names the bad key."""


def default_config_path() -> Path:
    return Path(str(resources.files("af_core") / "data" / "graph.yaml"))


def observer_suffix(viewpoint: int) -> str:
    return topics.observer_name(viewpoint).removeprefix("observer_")


def fixed_names() -> dict[str, str]:
    """The node name of each single node kind (``sim_node``, ``af_transformer``, ...)."""
    kinds = node_kinds()
    return {kind: kinds[kind].node_name for kind in SINGLE_KINDS}


def classify(name: str) -> tuple[str, int | None]:
    """The kind (and viewpoint) of a node name; raises ConfigError naming the unknown node or observer."""
    for kind, fixed in fixed_names().items():
        if name == fixed:
            return kind, None
    if name == SECOND_PREDICTOR:
        return "predictor", None
    match = re.fullmatch(rf"({'|'.join(PER_OBSERVER)})_(m?\d+)", name)
    if match:
        try:
            viewpoint = topics.parse_observer_name(f"observer_{match.group(2)}")
        except ValueError:
            viewpoint = None
        if viewpoint is None or observer_suffix(viewpoint) != match.group(2) or viewpoint not in topics.VIEWPOINTS_DEG:
            suffixes = ", ".join(map(observer_suffix, topics.VIEWPOINTS_DEG))
            raise ConfigError(f"unknown observer in node {name!r}: observers are {suffixes}")
        return PER_OBSERVER[match.group(1)], viewpoint
    known = [*fixed_names().values(), SECOND_PREDICTOR, *(f"{p}_<k>" for p in PER_OBSERVER), LAUNCHER_KEY, "/**", "/*"]
    raise ConfigError(f"unknown node {name!r}: expected one of {', '.join(known)}")


def key_matches(key: str, name: str) -> bool:
    """Whether a parameter-file node key applies to the node ``/name`` (root namespace)."""
    pattern = "/" + key.strip("/")
    if pattern in ("/**", "/*"):
        return True
    return fnmatch.fnmatchcase("/" + name, pattern.replace("/**/", "/*").replace("/**", "/*"))


def load_config(path: Path) -> dict[str, dict[str, Any]]:
    """The parameter file as ``{node key: parameters}``; raises ConfigError naming a malformed key, or a file
    that is not UTF-8 YAML of at most ``MAX_CONFIG_BYTES`` without aliases or tags (docs/reliability.md)."""
    import yaml

    from af_core.untrusted import load_yaml, read_regular_file

    try:
        raw = read_regular_file(path, MAX_CONFIG_BYTES)
    except FileNotFoundError:
        raise ConfigError(f"config {path} does not exist") from None
    except OSError as error:
        raise ConfigError(f"config {path} cannot be read: {error.strerror or error}") from None
    except ValueError as error:
        raise ConfigError(f"config {path} {error}") from None
    try:
        data = load_yaml(raw.decode("utf-8"))
    except UnicodeDecodeError as error:
        raise ConfigError(f"config {path} is not UTF-8 text (byte {raw[error.start]:#04x} at {error.start})") from None
    except yaml.YAMLError as error:
        reason = " ".join(str(error).split())  # one line: the parser's message spans several
        raise ConfigError(f"config {path} is not YAML a parameter file can hold: {reason}") from None
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise ConfigError(f"config {path}: expected a mapping of node names to {{ros__parameters: ...}}")
    sections = {}
    for key, body in data.items():
        key = str(key)
        if (
            not isinstance(body, dict)
            or set(body) != {"ros__parameters"}
            or not isinstance(body["ros__parameters"], dict)
        ):
            raise ConfigError(f"config key {key!r}: expected exactly 'ros__parameters:' with a mapping under it")
        tokens = key.strip("/").split("/")
        if not all(t in ("*", "**") or re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*", t) for t in tokens):
            raise ConfigError(f"config key {key!r}: node names are letters, digits and '_' (wildcards: /**, /*)")
        sections[key] = dict(body["ros__parameters"])
    return sections


def _candidate_names() -> dict[str, str]:
    names = {fixed: kind for kind, fixed in fixed_names().items()}
    names[SECOND_PREDICTOR] = "predictor"
    for viewpoint in topics.VIEWPOINTS_DEG:
        for prefix, kind in PER_OBSERVER.items():
            names[f"{prefix}_{observer_suffix(viewpoint)}"] = kind
    return names


def _section_kinds(key: str) -> list[NodeKind]:
    """The node kinds a section applies to; raises ConfigError naming an unknown node."""
    bare = key.strip("/")
    if "*" in bare:
        names = {kind for name, kind in _candidate_names().items() if key_matches(key, name)}
    else:
        names = {classify(bare.split("/")[-1] if bare.startswith("**/") else bare)[0]}
        if "/" in bare and not bare.startswith("**/"):
            raise ConfigError(f"unknown node {key!r}: the graph's nodes live in the root namespace")
    return [node_kinds()[name] for name in sorted(names)]


def validate_sections(sections: Mapping[str, Mapping[str, Any]]) -> None:
    """Refuse, in the node sections (the launcher's settings apart), unknown nodes, unknown observers, parameters no
    matching node declares and values of the wrong type or outside their check."""
    for key, params in sections.items():
        kinds = _section_kinds(key)
        declared = set(COMMON_PARAMETERS).union(*(kind.names() for kind in kinds))
        for name, value in params.items():
            if name not in declared:
                raise ConfigError(
                    f"unknown parameter {name!r} of node {key!r}: {'/'.join(k.name for k in kinds)} nodes declare "
                    f"{', '.join(sorted(declared))}"
                )
            for kind in kinds:
                parameter = next((p for p in kind.parameters if p.name == name), None)
                try:
                    if parameter is not None:
                        parameter.value(value)
                except ParameterError as error:
                    raise ConfigError(f"config key {key!r}: {error}") from None


def _as_given(name: str, value: Any) -> Any:
    """A launcher setting in the shape its table takes, from the shapes a file and the command line write:
    ``observers`` as ``all`` or ``0,30,-90``, ``model`` as one path or a comma-separated pair, ``remap`` as one
    rule, a whole number of seconds (``grace_s: 5``)."""
    if name == "observers":
        return viewpoints(value)
    if name == "model":
        items = value if isinstance(value, (list, tuple)) else [value]
        return [part.strip() for item in items for part in str(item or "").split(",") if part.strip()]
    if name == "remap" and isinstance(value, str):
        return [value]
    if LAUNCHER[name].type is float and type(value) is int:
        return float(value)
    return value


def launcher_settings(given: Mapping[str, Any]) -> dict[str, Any]:
    """Every launcher setting: the given one (checked) or its default; raises ConfigError naming a bad one."""
    unknown = sorted(set(given) - set(LAUNCHER))
    if unknown:
        raise ConfigError(
            f"unknown parameter {unknown[0]!r} of {LAUNCHER_KEY!r}: expected some of {', '.join(LAUNCHER)}"
        )
    try:
        settings = resolve(LAUNCHER_PARAMETERS, {name: _as_given(name, value) for name, value in given.items()})
    except ParameterError as error:
        raise ConfigError(f"{LAUNCHER_KEY}: {error}") from None
    if settings["lockstep"] and settings["source"] not in ("depth", "both"):
        raise ConfigError("launcher parameter 'lockstep' needs source depth or both (cameras render each tick)")
    settings["namespace"], parsed = naming(settings["namespace"], settings["remap"])
    settings["remap"] = [str(rule) for rule in parsed]
    return settings


def rules(settings: Mapping[str, Any]) -> tuple[names.Rule, ...]:
    """The launcher's ``remap`` setting (checked by :func:`launcher_settings`) as rules."""
    return tuple(names.parse_rule(rule) for rule in settings["remap"])


def naming(namespace: str, remap: list[str]) -> tuple[str, tuple[names.Rule, ...]]:
    """The launcher's ``namespace`` (every node's, ``-r __ns:=``) and ``remap`` (rules ``[NODE:]FROM:=TO`` as
    ``ros2 run ... --ros-args -r`` takes them, given to every node, or to the one named) settings, checked;
    raises ConfigError naming the bad one."""
    try:
        checked = names.check_namespace(namespace or names.ROOT)
    except names.BadName as error:
        raise ConfigError(f"launcher parameter 'namespace': {error}") from None
    try:
        return checked, tuple(names.parse_rule(rule) for rule in remap)
    except names.BadName as error:
        raise ConfigError(f"launcher parameter 'remap': {error}") from None


def viewpoints(value: Any) -> list[int]:
    """The launcher's ``observers`` setting as viewpoints; raises ConfigError."""
    text = ",".join(str(v) for v in value) if isinstance(value, (list, tuple)) else str(value)
    try:
        return topics.parse_viewpoints(text)
    except ValueError as error:
        raise ConfigError(f"unknown observer in 'observers': {error}") from None
