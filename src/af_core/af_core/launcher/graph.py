"""The graph the launcher starts, built from a :class:`~af_core.launcher.description.GraphDescription`: its nodes,
their parameters and topics, and the subscriptions the graph needs before the sim may start.

Every node gets the description's parameter sections as a ROS 2 parameter file (``--ros-args --params-file FILE``),
followed by a generated file of its own that holds what the launcher decides (the viewpoint of a detector, the
model of the predictor, ...): ROS applies the later file last, so the same files work with ``ros2 run`` in a
standard ROS 2 installation.
Nothing here imports rclpy: ``af graph`` and the validation run without ROS.
"""

from __future__ import annotations

import dataclasses
import random
import sys
from collections import defaultdict
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from af_core import names, topics
from af_core.declaration import NodeKind, ParameterError, Topic, Topics, node_kinds
from af_core.launcher import config
from af_core.launcher.config import ConfigError
from af_core.launcher.description import GraphDescription

CLOCKED_KINDS = frozenset({"sim", "camera", "detector", "transformer", "predictor", "recorder", "foxglove"})
"""The node kinds that run on the sim's clock (``use_sim_time``; the sim publishes ``/clock``): every one, so that
whatever a node stamps from its own clock (diagnostics, static frames, log times) is on the time base of the header
stamps, the detectors included (they stamp with their input's stamps, but a graph on one clock is what ROS tools
and users expect). A node on sim time takes every /clock message (measured: 1.3 % -> 5.5 % of a core for an idle
transformer with /clock at 32 Hz)."""


@dataclass(frozen=True)
class NodeSpec:
    """One node of the graph as it will be started."""

    name: str
    kind: str
    viewpoint: int | None
    overrides: dict[str, Any]
    """What the launcher decides for this node: its own parameter file."""
    parameters: dict[str, Any] = field(default_factory=dict)
    """Everything the node gets: the configuration's matching sections, then the overrides."""
    namespace: str = names.ROOT
    """The node's namespace (``-r __ns:=``; launcher setting ``namespace``)."""
    rules: tuple[names.Rule, ...] = ()
    """The graph's remapping rules (``-r``; launcher setting ``remap``), in their order (rcl applies the first that
    matches); a node-specific one applies to its node only."""

    @property
    def declaration(self) -> NodeKind:
        return node_kinds()[self.kind]

    @property
    def executable(self) -> Path:
        return self.declaration.path()

    def argv(self, config_path: Path, override_path: Path) -> list[str]:
        argv = [str(self.executable), "--ros-args", "-r", f"__node:={self.name}"]
        argv += names.ros_arguments(self.namespace, tuple(r for r in self.rules if r.applies_to(self.name)))
        return [*argv, "--params-file", str(config_path), "--params-file", str(override_path)]

    @property
    def full_name(self) -> str:
        """The node's fully qualified name (``/robot1/sim_node``): what a parameter file's section must name."""
        return names.resolve(self.name, self.namespace)

    def topics(self) -> Topics:
        """The node's topics as the graph has them: its declared names in its namespace, remapped by its rules."""
        declared = self.declaration.topics(self.parameters)

        def placed(topic: Topic) -> Topic:
            if declared.records is not None:  # its patterns, not a topic (PATTERN_PARAMETERS)
                return Topic(names.resolve_patterns(topic.name, self.namespace), topic.type)
            return Topic(names.remap(topic.name, self.name, self.namespace, self.rules), topic.type)

        return dataclasses.replace(
            declared,
            publishes=tuple(map(placed, declared.publishes)),
            subscribes=tuple(map(placed, declared.subscribes)),
        )


CONTAINER_MODULE = "af_core.container"
COMPOSABLE_KINDS = ("camera", "detector")
"""Node kinds that ``compose: observer`` runs together, per observer, in one process."""


@dataclass(frozen=True)
class ProcessSpec:
    """One process of the graph: a node in its own executable, or a container of several nodes of one observer
    (separate rclpy nodes spun by one executor, :mod:`af_core.container`), supervised as one."""

    name: str
    nodes: tuple[NodeSpec, ...]

    @property
    def container(self) -> bool:
        return len(self.nodes) > 1

    def argv(self, config_path: Path, override_paths: list[Path]) -> list[str]:
        """The command line, with each node's own parameter file (``override_paths``, as ``nodes``) after the
        configuration; a container's nodes name themselves, so it has no ``__node`` remap."""
        if not self.container:
            return self.nodes[0].argv(config_path, override_paths[0])
        members = [f"{node.kind}:{node.name}" for node in self.nodes]
        # One namespace and one list of rules per graph: those for any member, in their order.
        first = self.nodes[0]
        rules = tuple(r for r in first.rules if any(r.applies_to(node.name) for node in self.nodes))
        placing = names.ros_arguments(first.namespace, rules)
        files = [arg for path in (config_path, *override_paths) for arg in ("--params-file", str(path))]
        return [sys.executable, "-m", CONTAINER_MODULE, *members, "--ros-args", *placing, *files]


@dataclass(frozen=True)
class Graph:
    """A graph ready to start: its description, the nodes in start order (the sim last) and the processes that run
    them (``launcher: compose``)."""

    description: GraphDescription
    nodes: list[NodeSpec]
    processes: list[ProcessSpec] = field(default_factory=list)

    @property
    def settings(self) -> Mapping[str, Any]:
        return self.description.settings

    @property
    def viewpoints(self) -> list[int]:
        return list(self.settings["observers"])

    @property
    def sim(self) -> NodeSpec:
        return self.nodes[-1]


def processes(nodes: list[NodeSpec], compose: str) -> list[ProcessSpec]:
    """The processes of ``nodes`` (start order kept, a container where its first node stands): one per node with
    ``compose: none``; with ``observer`` the cameras and detectors of each observer share one, ``observer_<k>``."""
    groups: dict[str, list[NodeSpec]] = {}
    for node in nodes:
        together = compose == "observer" and node.kind in COMPOSABLE_KINDS and node.viewpoint is not None
        key = f"observer_{config.observer_suffix(node.viewpoint)}" if together else node.name
        groups.setdefault(key, []).append(node)
    return [ProcessSpec(key if len(group) > 1 else group[0].name, tuple(group)) for key, group in groups.items()]


WATCH_NODE = "af_launcher_watch"
"""The node name of the launcher's live watch; it is in the graph's namespace and gets the graph-wide rules."""


def watch_rules(settings: Mapping[str, Any]) -> tuple[names.Rule, ...]:
    """The remapping rules the launcher's watch node gets: those for every node and those naming it."""
    return tuple(rule for rule in config.rules(settings) if rule.applies_to(WATCH_NODE))


def own_subscriptions(settings: Mapping[str, Any], viewpoints: list[int]) -> dict[str, int]:
    """The launcher's own subscriptions (its live view), as the graph names them: windows, predictions with a
    model, trial events."""
    own = [topics.observer_topic(k, "window") for k in viewpoints]
    if settings["model"]:
        own += [topics.observer_topic(k, "prediction") for k in viewpoints]
    own.append(topics.TRIAL_EVENTS)
    rules = watch_rules(settings)
    return {names.remap(topics.relative(t), WATCH_NODE, settings["namespace"], rules): 1 for t in own}


def readiness(nodes: list[NodeSpec], own: dict[str, int]) -> dict[str, int]:
    """Subscribers each topic needs: every node's fixed subscriptions, the subscriptions of nodes that subscribe to
    what appears (the recorder) to what the nodes publish, and the launcher's own (``own``)."""
    need: dict[str, int] = defaultdict(int, own)
    declared = [node.topics() for node in nodes]
    published: dict[str, str] = {}
    for node_topics in declared:
        if node_topics.records is None:
            for topic in node_topics.subscribes:
                need[topic.name] += 1
        published.update((t.name, t.type) for t in node_topics.publishes)
    for node_topics in declared:
        if node_topics.records is not None:
            for name, type_name in published.items():
                if node_topics.records(name, type_name):
                    need[name] += 1
    return dict(need)


def _overrides(settings: Mapping[str, Any], viewpoints: list[int]) -> list[tuple[str, str, int | None, dict]]:
    """``(name, kind, viewpoint, overrides)`` of every node but the sim, in start order."""
    names = config.fixed_names()
    suffix = config.observer_suffix
    depth = settings["source"] in ("depth", "both")
    nodes: list[tuple[str, str, int | None, dict]] = []
    if depth:
        nodes += [(f"camera_{suffix(k)}", "camera", k, {"viewpoint_deg": k}) for k in viewpoints]
    for k in viewpoints:
        name = f"detector_{suffix(k)}"
        if settings["source"] == "both":
            # Both detectors publish on the observer's detections topic; the messages say their source.
            nodes.append((f"sim_{name}", "detector", k, {"viewpoint_deg": k, "source": "sim"}))
        if depth:
            # The camera publishes the pose it rendered from with every image (viewpoint 0 rides on the head).
            pose = topics.relative(topics.observer_topic(k, "camera_pose"))
            nodes.append((name, "detector", k, {"viewpoint_deg": k, "source": "depth", "camera_pose_topic": pose}))
        else:
            nodes.append((name, "detector", k, {"viewpoint_deg": k, "source": "sim"}))
    nodes.append((names["transformer"], "transformer", None, {"viewpoints": viewpoints}))
    for name, model in zip((names["predictor"], config.SECOND_PREDICTOR), map(Path, settings["model"]), strict=False):
        if not model.is_file():
            raise ConfigError(f"model {model} does not exist (write one with 'af train')")
        overrides = {"model_path": str(model.resolve()), "viewpoints": viewpoints}
        if settings["source"] == "both":
            # Windows of both sources arrive; the model predicts those of the source it was trained on.
            overrides["window_source"] = "model"
        nodes.append((name, "predictor", None, overrides))
    if settings["record"]:
        record = Path(settings["record"])
        if record.exists():
            raise ConfigError(f"record directory {record} exists: choose another or remove it")
        nodes.append((names["recorder"], "recorder", None, {"output": str(record.resolve())}))
    if settings["foxglove"]:
        # Started before the sim (last), so that it serves the graph from the first tick.
        bridge = {"host": settings["foxglove_host"], "port": settings["foxglove"]}
        nodes.append((names["foxglove"], "foxglove", None, bridge))
    return nodes


def _sim_overrides(settings: Mapping[str, Any], viewpoints: list[int]) -> dict[str, Any]:
    sim: dict[str, Any] = {}
    if settings["lockstep"]:
        # The depth detectors, last in the perception pipeline, acknowledge each tick: nothing waits in a queue.
        sim["lockstep_cameras"] = list(viewpoints)
        sim["lockstep_ack"] = "detections"
    if settings["trials"]:
        sim.update(trials_per_combination=settings["trials"], on_done="exit")
    return sim


def _configured(sections: Mapping[str, Mapping[str, Any]], name: str) -> dict[str, Any]:
    """What the configuration's parameter sections give node ``name``: wildcards first, then its own section (as
    ROS applies them)."""
    merged: dict[str, Any] = {}
    for key, params in sections.items():
        if "*" in key and config.key_matches(key, name):
            merged.update(params)
    for key, params in sections.items():
        if "*" not in key and key.strip("/") == name:
            merged.update(params)
    return merged


def _spec(
    sections: Mapping[str, Mapping[str, Any]], name: str, kind: str, viewpoint: int | None, overrides
) -> NodeSpec:
    merged = _configured(sections, name)
    if kind in CLOCKED_KINDS:
        overrides = {**overrides, "use_sim_time": True}
    declared = node_kinds()[kind].names()
    parameters = {k: v for k, v in {**merged, **overrides}.items() if k in declared}
    spec = NodeSpec(name, kind, viewpoint, overrides, parameters)
    try:
        spec.topics()  # every value checked against the declaration
    except ParameterError as error:
        raise ConfigError(f"node {name!r}: {error}") from None
    return spec


PATTERN_PARAMETERS = {"recorder": ("topics", "exclude"), "foxglove": ("topics",)}
"""Topic patterns of the nodes that subscribe to whatever appears: in a namespace the launcher gives them their
relative patterns resolved, so that ``af graph`` shows and the readiness counts what they will choose."""


def _implied(
    sections: Mapping[str, Mapping[str, Any]], nodes: list[tuple[str, str, int | None, dict]]
) -> list[tuple[str, str, int | None, dict]]:
    """``nodes`` (as :func:`_overrides` gives them) with what their kinds imply for the others
    (:attr:`NodeKind.implies`) added to the overrides of the nodes it names, where the configuration leaves those
    parameters unset: the user's word wins."""
    kinds = node_kinds()
    configured = {name: _configured(sections, name) for name, _, _, _ in nodes}
    implied: dict[str, dict[str, Any]] = defaultdict(dict)
    for name, kind, _, overrides in nodes:
        if kinds[kind].implies is not None:
            try:
                values = kinds[kind].resolve({**configured[name], **overrides})
            except ParameterError:
                continue  # refused with its name when the node's spec is made
            for other, parameters in kinds[kind].implies(values).items():
                implied[other].update(parameters)
    result = []
    for name, kind, viewpoint, overrides in nodes:
        unset = {key: value for key, value in implied[kind].items() if key not in configured[name]}
        result.append((name, kind, viewpoint, {**unset, **overrides}))
    return result


def _placed(spec: NodeSpec, settings: Mapping[str, Any]) -> NodeSpec:
    """``spec`` in the graph's namespace, with the remapping rules that apply to it (launcher settings
    ``namespace`` and ``remap``)."""
    namespace = settings["namespace"]
    if spec.kind not in PATTERN_PARAMETERS:
        return dataclasses.replace(spec, namespace=namespace, rules=config.rules(settings))
    # No rules for these: they subscribe to the names they discover, which are already remapped; a rule would
    # move such a subscription away from its publisher.
    values = spec.declaration.resolve(spec.parameters)
    patterns = {p: names.resolve_patterns(values[p], namespace) for p in PATTERN_PARAMETERS[spec.kind]}
    patterns = patterns if namespace != names.ROOT else {}
    overrides, parameters = {**spec.overrides, **patterns}, {**spec.parameters, **patterns}
    return dataclasses.replace(spec, overrides=overrides, parameters=parameters, namespace=namespace)


def _check_rules(settings: Mapping[str, Any], nodes: list[NodeSpec]) -> None:
    """Refuse a node-specific remapping rule that names no node of the graph."""
    known = [node.name for node in nodes]
    for rule in config.rules(settings):
        if rule.node and rule.node not in (*known, WATCH_NODE):
            raise ConfigError(
                f"launcher parameter 'remap': rule {str(rule)!r} names node {rule.node!r}, which the graph does not "
                f"have (its nodes: {', '.join(known)})"
            )


def build_graph(description: GraphDescription) -> Graph:
    """The nodes and processes of ``description``; raises ConfigError naming a model file that does not exist or a
    record directory that does. Nothing starts."""
    sections, settings = description.sections, description.settings
    viewpoints = list(settings["observers"])
    nodes = [_placed(_spec(sections, *node), settings) for node in _implied(sections, _overrides(settings, viewpoints))]
    sim = _sim_overrides(settings, viewpoints)
    if settings["random_seed"]:
        sim["seed"] = random.SystemRandom().randrange(1, 2**31 - 1)
    draft = _placed(_spec(sections, config.fixed_names()["sim"], "sim", None, sim), settings)
    # The sim also waits for its own publishers' matches, the recorder's on the topics only the sim publishes
    # included (/clock, /tf, the poses), so that a bag holds them from the first tick.
    published = {t.name for t in draft.topics().publishes}
    own = own_subscriptions(settings, viewpoints)
    awaited = sorted((t, n) for t, n in readiness([*nodes, draft], own).items() if t in published and n > 0)
    if awaited:
        sim.update(wait_for_topics=[t for t, _ in awaited], wait_for_counts=[n for _, n in awaited])
    nodes.append(_placed(_spec(sections, draft.name, "sim", None, sim), settings))
    _check_rules(settings, nodes)
    return Graph(description, nodes, processes(nodes, settings["compose"]))


def describe(graph: Graph) -> str:
    """``af graph``: every node with its executable, parameters and topics."""
    source = graph.description.source or "(made in code)"
    lines = [f"config: {source}", f"observers: {graph.viewpoints}; source: {graph.settings['source']}"]
    lines.append(
        f"launcher: on_node_exit={graph.settings['on_node_exit']}, grace_s={graph.settings['grace_s']}, "
        f"compose={graph.settings['compose']}"
    )
    if graph.settings["namespace"] != names.ROOT or graph.settings["remap"]:
        rules = ", ".join(map(str, graph.settings["remap"])) or "none"
        lines.append(f"namespace: {graph.settings['namespace']}; remap: {rules}")
    host = {node.name: process for process in graph.processes for node in process.nodes}
    for process in graph.processes:
        if process.container:
            members = ", ".join(node.name for node in process.nodes)
            lines.append(f"process {process.name} (python -m {CONTAINER_MODULE}): {members}")
    for node in graph.nodes:
        lines.append("")
        where = f", in process {host[node.name].name}" if host[node.name].container else ""
        shown = node.full_name if node.namespace != names.ROOT else node.name
        lines.append(f"{shown}  ({node.kind}: {node.executable}{where})")
        for key in sorted(node.parameters):
            lines.append(f"  param {key} = {node.parameters[key]!r}")
        node_topics = node.topics()
        lines += [f"  pub   {t.name}  [{t.type}]" for t in node_topics.publishes]
        lines += [f"  sub   {t.name}  [{t.type}]" for t in node_topics.subscribes]
    return "\n".join(lines)
