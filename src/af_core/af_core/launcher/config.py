"""The graph's configuration: a ROS 2 parameter file, read and checked against the node kinds' declarations.

The file is a standard ROS 2 parameter file (``<node_name>: {ros__parameters: {...}}``, the node name optionally
with a leading ``/``, or the wildcards ``/**`` and ``/*``). The key ``launcher`` holds the launcher's own settings
(no node has that name, so ROS ignores it). Every parameter of a node section must be one that a node it names
declares (:mod:`af_core.declaration`), of the declared type and within its check.
"""

from __future__ import annotations

import fnmatch
import re
from importlib import resources
from pathlib import Path
from typing import Any

from af_core import names, topics
from af_core.declaration import COMMON_PARAMETERS, NodeKind, ParameterError, node_kinds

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

LAUNCHER_DEFAULTS: dict[str, Any] = {
    "observers": "all",
    "source": "sim",
    "model": "",
    "record": "",
    "lockstep": False,
    "trials": 0,
    "on_node_exit": "restart",
    "max_restarts": 3,
    "grace_s": 5.0,
    "ready_timeout_s": 120.0,
    "heartbeat_timeout_s": 30.0,
    "random_seed": True,
    "log_dir": "out/up",
    "view_period_s": 1.0,
    "foxglove": 0,
    "foxglove_host": topics.FOXGLOVE_HOST,
    "compose": "observer",
    "namespace": names.ROOT,
    "remap": [],
}
"""The launcher's settings (``launcher: {ros__parameters: ...}``); the ``af up`` options override them."""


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


def validate_sections(sections: dict[str, dict[str, Any]]) -> None:
    """Refuse unknown nodes, unknown observers, parameters no matching node declares and values of the wrong type
    or outside their check."""
    for key, params in sections.items():
        if key.strip("/") == LAUNCHER_KEY:
            bad = sorted(set(params) - set(LAUNCHER_DEFAULTS))
            if bad:
                raise ConfigError(
                    f"unknown parameter {bad[0]!r} of {LAUNCHER_KEY!r}: expected some of {', '.join(LAUNCHER_DEFAULTS)}"
                )
            continue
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


def settings(sections: dict[str, dict[str, Any]], cli: dict[str, Any]) -> dict[str, Any]:
    """The launcher's settings: its defaults, the file's ``launcher`` section, then the command line (not None);
    raises ConfigError naming a bad one."""
    chosen = dict(LAUNCHER_DEFAULTS)
    for key, params in sections.items():
        if key.strip("/") == LAUNCHER_KEY:
            chosen.update(params)
    chosen.update({k: v for k, v in cli.items() if v is not None})
    if chosen["on_node_exit"] not in ("restart", "stop"):
        raise ConfigError(f"launcher parameter 'on_node_exit' must be restart or stop, got {chosen['on_node_exit']!r}")
    if chosen["compose"] not in COMPOSE:
        choices = ", ".join(COMPOSE)
        raise ConfigError(f"launcher parameter 'compose' must be one of {choices}, got {chosen['compose']!r}")
    if chosen["source"] not in SOURCES:
        raise ConfigError(f"launcher parameter 'source' must be one of {', '.join(SOURCES)}, got {chosen['source']!r}")
    for name in ("trials", "max_restarts"):
        if not isinstance(chosen[name], int) or chosen[name] < 0:
            raise ConfigError(f"launcher parameter {name!r} must be an integer >= 0, got {chosen[name]!r}")
    for name in ("grace_s", "ready_timeout_s", "view_period_s"):
        if not isinstance(chosen[name], (int, float)) or chosen[name] <= 0:
            raise ConfigError(f"launcher parameter {name!r} must be a number > 0, got {chosen[name]!r}")
    beat = chosen["heartbeat_timeout_s"]
    if isinstance(beat, bool) or not isinstance(beat, (int, float)) or not 0 <= beat < float("inf"):
        raise ConfigError(f"launcher parameter 'heartbeat_timeout_s' must be a number >= 0 (0: off), got {beat!r}")
    port, host = chosen["foxglove"], chosen["foxglove_host"]
    if isinstance(port, bool) or not isinstance(port, int) or not 0 <= port <= 65535:
        raise ConfigError(
            f"launcher parameter 'foxglove' must be a port 1..65535 (0: no Foxglove bridge), got {port!r}"
        )
    if not isinstance(host, str) or not host.strip():
        raise ConfigError(f"launcher parameter 'foxglove_host' must be an address like 127.0.0.1, got {host!r}")
    chosen["namespace"], chosen["remap"] = naming(chosen["namespace"], chosen["remap"])
    return chosen


def naming(namespace: Any, remap: Any) -> tuple[str, tuple[names.Rule, ...]]:
    """The launcher's ``namespace`` (every node's, ``-r __ns:=``) and ``remap`` (rules ``[NODE:]FROM:=TO`` as
    ``ros2 run ... --ros-args -r`` takes them, given to every node, or to the one named) settings, checked;
    raises ConfigError naming the bad one."""
    if not isinstance(namespace, str):
        raise ConfigError(f"launcher parameter 'namespace' must be a string like /robot1, got {namespace!r}")
    rules = [remap] if isinstance(remap, str) else remap
    if not isinstance(rules, (list, tuple)) or not all(isinstance(rule, str) for rule in rules):
        raise ConfigError(f"launcher parameter 'remap' must be a list of FROM:=TO strings, got {remap!r}")
    try:
        checked = names.check_namespace(namespace or names.ROOT)
    except names.BadName as error:
        raise ConfigError(f"launcher parameter 'namespace': {error}") from None
    try:
        return checked, tuple(names.parse_rule(rule) for rule in rules)
    except names.BadName as error:
        raise ConfigError(f"launcher parameter 'remap': {error}") from None


def viewpoints(value: Any) -> list[int]:
    """The launcher's ``observers`` setting as viewpoints; raises ConfigError."""
    text = ",".join(str(v) for v in value) if isinstance(value, (list, tuple)) else str(value)
    try:
        return topics.parse_viewpoints(text)
    except ValueError as error:
        raise ConfigError(f"unknown observer in 'observers': {error}") from None
