"""The launcher: one YAML parameter file, one command, the whole graph (``af up``, ``af graph``).

The configuration is a standard ROS 2 parameter file (``<node_name>: {ros__parameters: {...}}``, the node
name optionally with a leading ``/``, or the wildcards ``/**`` and ``/*``). Every node gets the same file with
``--ros-args --params-file FILE``, followed by a generated file of its own that holds what the command line
decides (the viewpoint of a detector, the model of the predictor, ...): ROS applies the later file last, so
the same configuration works with ``ros2 run`` in a standard ROS 2 installation. The key ``launcher`` holds
the launcher's own settings (no node has that name, so ROS ignores it).

Nothing here imports rclpy at module level: ``af graph`` and the validation run without ROS.
"""

from __future__ import annotations

import fnmatch
import os
import random
import re
import signal
import sys
import threading
import time
from collections import defaultdict
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

from af_core import topics
from af_core.processes import Policy

LAUNCHER_KEY = "launcher"
COMMON_PARAMETERS = frozenset({"use_sim_time"})
"""Declared by every rclpy node."""


@dataclass(frozen=True)
class NodeKind:
    """One kind of node: where its executable lives, its ROS node name and the parameters it declares."""

    kind: str
    package: str
    executable: str
    parameters: frozenset[str]
    source: str
    """The module (relative to ``src/``) whose ``declare(`` calls the parameter table mirrors (tested)."""

    def path(self) -> Path:
        return Path(sys.prefix) / "lib" / self.package / self.executable


NODE_KINDS: dict[str, NodeKind] = {
    k.kind: k
    for k in (
        NodeKind(
            "sim",
            "af_sim",
            "sim_node",
            frozenset(
                "study setting actions objects trials_per_combination seed first_trial_id shuffle on_done "
                "lockstep_cameras lockstep_ack camera_timeout realtime_factor start_delay wait_for_subscribers".split()
            ),
            "af_sim/af_sim/sim_node.py",
        ),
        NodeKind(
            "camera",
            "af_perception",
            "camera_node",
            frozenset(
                "viewpoint_deg downsample study setting world_state_topic follow_head sensor sensor_seed".split()
            ),
            "af_perception/af_perception/camera_node.py",
        ),
        NodeKind(
            "detector",
            "af_perception",
            "detector_node",
            frozenset(
                "viewpoint_deg source color_topic depth_topic camera_info_topic detections_topic world_state_topic "
                "frame_id camera_pose camera_pose_topic red_hsv green_hsv object_shape object_radius object_length "
                "hand_offset hand_model hand_wrist wrist_hsv object_memory depth_scale sync_tolerance study "
                "setting min_blob_pixels perception".split()
            ),
            "af_perception/af_perception/detector_node.py",
        ),
        NodeKind(
            "transformer",
            "af_frame",
            "transformer_node",
            frozenset(
                "viewpoints window_length vicinity max_gap max_filled min_speed object_samples end_grace_s "
                "unknown_trial_timeout_s max_open_trials queue_depth marker_length summary_period_s".split()
            ),
            "af_frame/af_frame/transformer_node.py",
        ),
        NodeKind(
            "predictor",
            "af_predictor",
            "predictor_node",
            frozenset(
                "model_path viewpoints strict_frame_kind window_source range_margin queue_depth "
                "summary_period_s".split()
            ),
            "af_predictor/af_predictor/node.py",
        ),
        NodeKind(
            "recorder",
            "af_bag",
            "recorder_node",
            frozenset(
                "output topics exclude images discovery_period depth max_bag_size_mb split_on_trial max_queue_mb "
                "flush_period chunk_size_kb duration take_batch".split()
            ),
            "af_bag/af_bag/recorder_node.py",
        ),
        NodeKind(
            "foxglove",
            "af_bag",
            "foxglove_bridge",
            frozenset("host port topics discovery_period".split()),
            "af_bag/af_bag/foxglove_bridge.py",
        ),
    )
}

FIXED_NAMES = {
    "sim": "sim_node",
    "transformer": "af_transformer",
    "predictor": "af_predictor",
    "recorder": "af_recorder",
    "foxglove": "af_foxglove_bridge",
}
"""ROS node names of the single nodes (the names the nodes give themselves); per-observer nodes are
``camera_<k>`` and ``detector_<k>`` with ``k`` as in the topic names (``detector_m90``)."""
SECOND_PREDICTOR = "af_predictor_2"
"""The node name of the second model's predictor (``af up --model AF --model EF``); both publish on each
observer's ``prediction`` topic, and the messages say their frame kind."""
MAX_MODELS = 2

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
    "foxglove_host": "127.0.0.1",
}
"""The launcher's settings (``launcher: {ros__parameters: ...}``); the ``af up`` options override them."""

IMAGE = "sensor_msgs/msg/Image"
TF_TYPE = "tf2_msgs/msg/TFMessage"
SOURCES = ("sim", "depth", "both")
"""Detector sources of a graph: ground truth, depth cameras, or both side by side (one detector of each)."""
EXIT_STARTUP = 3
"""Exit code of a graph whose subscriptions stopped coming up for ``ready_timeout_s`` (the sim never started):
a node hung or died at start-up. Starting the same graph again is safe (``af experiment`` does, once)."""
DRAIN_S = 2.5
"""Seconds the launcher keeps listening after the sim's schedule is done, before it stops the graph."""


MAX_CONFIG_BYTES = 1 << 20
"""A parameter file is a few kB; a larger one is refused unread."""


class ConfigError(ValueError):
    """A configuration the launcher refuses; the message names the bad key."""


def topic_table(kind: str, viewpoint: int | None, params: dict, viewpoints: list[int]) -> tuple[list, list]:
    """(publications, subscriptions) of one node as ``(topic, type)`` pairs, from its kind and parameters."""
    ot = topics.observer_topic
    if kind == "sim":
        pubs = [
            (topics.CLOCK, "rosgraph_msgs/msg/Clock"),
            (topics.WORLD_STATE, "af_msgs/msg/WorldState"),
            (topics.JOINT_STATES, "sensor_msgs/msg/JointState"),
            (f"{topics.NAMESPACE}/gripper_pose", "geometry_msgs/msg/PoseStamped"),
            (f"{topics.NAMESPACE}/object_pose", "geometry_msgs/msg/PoseStamped"),
            (topics.TRIAL_EVENTS, "af_msgs/msg/TrialEvent"),
            (topics.ROBOT_DESCRIPTION, "std_msgs/msg/String"),
            (topics.TF, TF_TYPE),
            (topics.TF_STATIC, TF_TYPE),
        ]
        cameras = params.get("lockstep_cameras", "")
        cameras = topics.parse_viewpoints(cameras) if isinstance(cameras, str) and cameras.strip() else cameras
        cameras = [cameras] if isinstance(cameras, int) else list(cameras or [])
        if params.get("lockstep_ack", "camera_info") == "detections":
            return pubs, [(ot(k, "detections"), "af_msgs/msg/Detection") for k in cameras]
        return pubs, [(ot(k, "camera_info"), "sensor_msgs/msg/CameraInfo") for k in cameras]
    if kind == "camera":
        pubs = [(ot(viewpoint, "color/image_raw"), IMAGE), (ot(viewpoint, "depth/image_raw"), IMAGE)]
        pubs.append((ot(viewpoint, "camera_pose"), "geometry_msgs/msg/PoseStamped"))
        pubs.append((ot(viewpoint, "camera_info"), "sensor_msgs/msg/CameraInfo"))
        pubs.append((topics.TF_STATIC, TF_TYPE))
        if viewpoint == topics.ACTOR_VIEWPOINT and params.get("follow_head", True):
            pubs.append((topics.TF, TF_TYPE))
        return pubs, [(params.get("world_state_topic", topics.WORLD_STATE), "af_msgs/msg/WorldState")]
    if kind == "detector":
        source = params.get("source", "depth")
        subs = []
        if source == "sim" or params.get("object_shape", "auto") == "auto":
            subs.append((params.get("world_state_topic", topics.WORLD_STATE), "af_msgs/msg/WorldState"))
        if source == "depth":
            subs += [
                (params.get("color_topic", ot(viewpoint, "color/image_raw")), IMAGE),
                (params.get("depth_topic", ot(viewpoint, "depth/image_raw")), IMAGE),
                (params.get("camera_info_topic", ot(viewpoint, "camera_info")), "sensor_msgs/msg/CameraInfo"),
            ]
            if params.get("camera_pose_topic"):
                subs.append((params["camera_pose_topic"], "geometry_msgs/msg/PoseStamped"))
        return [(params.get("detections_topic", ot(viewpoint, "detections")), "af_msgs/msg/Detection")], subs
    if kind == "transformer":
        views = params.get("viewpoints", viewpoints)
        pubs = [(ot(k, "window"), "af_msgs/msg/FrameWindow") for k in views]
        pubs += [(ot(k, "action_frame_markers"), "visualization_msgs/msg/MarkerArray") for k in views]
        pubs.append(("/diagnostics", "diagnostic_msgs/msg/DiagnosticArray"))
        subs = [(ot(k, "detections"), "af_msgs/msg/Detection") for k in views]
        return pubs, [*subs, (topics.TRIAL_EVENTS, "af_msgs/msg/TrialEvent")]
    if kind == "predictor":
        views = params.get("viewpoints", viewpoints)
        pubs = [(ot(k, "prediction"), "af_msgs/msg/Prediction") for k in views]
        pubs.append(("/diagnostics", "diagnostic_msgs/msg/DiagnosticArray"))
        return pubs, [(ot(k, "window"), "af_msgs/msg/FrameWindow") for k in views]
    if kind == "recorder":
        patterns = params.get("topics", topics.RECORDED_BY_DEFAULT)
        images = " (images too)" if params.get("images") else " (no images)"
        return [], [(patterns, "every type, as topics appear" + images)]
    if kind == "foxglove":
        patterns = params.get("topics", topics.SERVED_TO_FOXGLOVE)
        return [], [(patterns, "every type, as topics appear, to Foxglove on " + foxglove_address(params))]
    raise KeyError(kind)


@dataclass
class NodeSpec:
    """One node of the graph as it will be started."""

    name: str
    kind: str
    viewpoint: int | None
    overrides: dict[str, Any]
    parameters: dict[str, Any] = field(default_factory=dict)
    """Everything the node gets: the configuration's matching sections, then the overrides."""

    @property
    def executable(self) -> Path:
        return NODE_KINDS[self.kind].path()

    def argv(self, config_path: Path, override_path: Path) -> list[str]:
        argv = [str(self.executable), "--ros-args", "-r", f"__node:={self.name}"]
        return [*argv, "--params-file", str(config_path), "--params-file", str(override_path)]

    def topics(self, viewpoints: list[int]) -> tuple[list, list]:
        return topic_table(self.kind, self.viewpoint, self.parameters, viewpoints)


@dataclass
class Graph:
    """A validated configuration: the launcher's settings and the nodes in start order (the sim last)."""

    config_path: Path
    settings: dict[str, Any]
    viewpoints: list[int]
    nodes: list[NodeSpec]


def default_config_path() -> Path:
    return Path(str(resources.files("af_core") / "data" / "graph.yaml"))


def observer_suffix(viewpoint: int) -> str:
    return topics.observer_name(viewpoint).removeprefix("observer_")


def classify(name: str) -> tuple[str, int | None]:
    """The kind (and viewpoint) of a node name; raises ConfigError naming the unknown node or observer."""
    for kind, fixed in FIXED_NAMES.items():
        if name == fixed:
            return kind, None
    if name == SECOND_PREDICTOR:
        return "predictor", None
    match = re.fullmatch(r"(camera|detector|sim_detector)_(m?\d+)", name)
    if match:
        try:
            viewpoint = topics.parse_observer_name(f"observer_{match.group(2)}")
        except ValueError:
            viewpoint = None
        if viewpoint is None or observer_suffix(viewpoint) != match.group(2) or viewpoint not in topics.VIEWPOINTS_DEG:
            suffixes = ", ".join(map(observer_suffix, topics.VIEWPOINTS_DEG))
            raise ConfigError(f"unknown observer in node {name!r}: observers are {suffixes}")
        return match.group(1).removeprefix("sim_"), viewpoint
    known = [
        *FIXED_NAMES.values(),
        SECOND_PREDICTOR,
        "camera_<k>",
        "detector_<k>",
        "sim_detector_<k>",
        LAUNCHER_KEY,
        "/**",
        "/*",
    ]
    raise ConfigError(f"unknown node {name!r}: expected one of {', '.join(known)}")


def _key_matches(key: str, name: str) -> bool:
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


def _candidate_names() -> dict[str, tuple[str, int | None]]:
    names = {fixed: (kind, None) for kind, fixed in FIXED_NAMES.items()}
    names[SECOND_PREDICTOR] = ("predictor", None)
    for viewpoint in topics.VIEWPOINTS_DEG:
        for prefix, kind in (("camera", "camera"), ("detector", "detector"), ("sim_detector", "detector")):
            names[f"{prefix}_{observer_suffix(viewpoint)}"] = (kind, viewpoint)
    return names


def validate_sections(sections: dict[str, dict[str, Any]]) -> None:
    """Refuse unknown nodes, unknown observers and parameters no matching node declares."""
    candidates = _candidate_names()
    for key, params in sections.items():
        bare = key.strip("/")
        if bare == LAUNCHER_KEY:
            bad = sorted(set(params) - set(LAUNCHER_DEFAULTS))
            if bad:
                raise ConfigError(
                    f"unknown parameter {bad[0]!r} of {LAUNCHER_KEY!r}: expected some of {', '.join(LAUNCHER_DEFAULTS)}"
                )
            continue
        if "*" in bare:
            kinds = {kind for name, (kind, _) in candidates.items() if _key_matches(key, name)}
        else:
            kinds = {classify(bare.split("/")[-1] if bare.startswith("**/") else bare)[0]}
            if "/" in bare and not bare.startswith("**/"):
                raise ConfigError(f"unknown node {key!r}: the graph's nodes live in the root namespace")
        declared = set(COMMON_PARAMETERS).union(*(NODE_KINDS[k].parameters for k in kinds))
        for name in params:
            if name not in declared:
                raise ConfigError(
                    f"unknown parameter {name!r} of node {key!r}: {'/'.join(sorted(kinds))} nodes declare "
                    f"{', '.join(sorted(declared))}"
                )


def _settings(sections: dict[str, dict[str, Any]], cli: dict[str, Any]) -> dict[str, Any]:
    settings = dict(LAUNCHER_DEFAULTS)
    for key, params in sections.items():
        if key.strip("/") == LAUNCHER_KEY:
            settings.update(params)
    settings.update({k: v for k, v in cli.items() if v is not None})
    if settings["on_node_exit"] not in ("restart", "stop"):
        raise ConfigError(
            f"launcher parameter 'on_node_exit' must be restart or stop, got {settings['on_node_exit']!r}"
        )
    if settings["source"] not in SOURCES:
        raise ConfigError(
            f"launcher parameter 'source' must be one of {', '.join(SOURCES)}, got {settings['source']!r}"
        )
    for name in ("trials", "max_restarts"):
        if not isinstance(settings[name], int) or settings[name] < 0:
            raise ConfigError(f"launcher parameter {name!r} must be an integer >= 0, got {settings[name]!r}")
    for name in ("grace_s", "ready_timeout_s", "view_period_s"):
        if not isinstance(settings[name], (int, float)) or settings[name] <= 0:
            raise ConfigError(f"launcher parameter {name!r} must be a number > 0, got {settings[name]!r}")
    beat = settings["heartbeat_timeout_s"]
    if isinstance(beat, bool) or not isinstance(beat, (int, float)) or not 0 <= beat < float("inf"):
        raise ConfigError(f"launcher parameter 'heartbeat_timeout_s' must be a number >= 0 (0: off), got {beat!r}")
    return settings


def _viewpoints(value: Any) -> list[int]:
    text = ",".join(str(v) for v in value) if isinstance(value, (list, tuple)) else str(value)
    try:
        return topics.parse_viewpoints(text)
    except ValueError as error:
        raise ConfigError(f"unknown observer in 'observers': {error}") from None


def models(value: Any) -> list[Path]:
    """The model files of the launcher's ``model`` setting: a path, a comma-separated pair (``af.afm,ef.afm``)
    or a list; at most :data:`MAX_MODELS` (an AF and an EF model, shown side by side); raises ConfigError."""
    items = value if isinstance(value, (list, tuple)) else [value]
    paths = [Path(part.strip()) for item in items for part in str(item or "").split(",") if part.strip()]
    if len(paths) > MAX_MODELS:
        raise ConfigError(
            f"launcher parameter 'model': at most {MAX_MODELS} model files (an AF and an EF model), got {len(paths)}"
        )
    return paths


def build_graph(config_path: Path | None, cli: dict[str, Any]) -> Graph:
    """Read and validate the configuration, apply the command-line options; nothing starts."""
    config_path = Path(config_path) if config_path else default_config_path()
    sections = load_config(config_path)
    validate_sections(sections)
    settings = _settings(sections, cli)
    viewpoints = _viewpoints(settings["observers"])
    depth = settings["source"] in ("depth", "both")
    nodes: list[NodeSpec] = []
    if depth:
        for k in viewpoints:
            nodes.append(NodeSpec(f"camera_{observer_suffix(k)}", "camera", k, {"viewpoint_deg": k}))
    for k in viewpoints:
        name = f"detector_{observer_suffix(k)}"
        if settings["source"] == "both":
            # Both detectors publish on the observer's detections topic; the messages say their source.
            nodes.append(NodeSpec(f"sim_{name}", "detector", k, {"viewpoint_deg": k, "source": "sim"}))
        if depth:
            # The camera publishes the pose it rendered from with every image (viewpoint 0 rides on the head).
            overrides = {
                "viewpoint_deg": k,
                "source": "depth",
                "camera_pose_topic": topics.observer_topic(k, "camera_pose"),
            }
        else:
            overrides = {"viewpoint_deg": k, "source": "sim"}
        nodes.append(NodeSpec(name, "detector", k, overrides))
    nodes.append(NodeSpec(FIXED_NAMES["transformer"], "transformer", None, {"viewpoints": viewpoints}))
    for name, model in zip((FIXED_NAMES["predictor"], SECOND_PREDICTOR), models(settings["model"]), strict=False):
        if not model.is_file():
            raise ConfigError(f"model {model} does not exist (write one with 'af train')")
        overrides = {"model_path": str(model.resolve()), "viewpoints": viewpoints}
        if settings["source"] == "both":
            # Windows of both sources arrive; the model predicts those of the source it was trained on.
            overrides["window_source"] = "model"
        nodes.append(NodeSpec(name, "predictor", None, overrides))
    if settings["record"]:
        record = Path(settings["record"])
        if record.exists():
            raise ConfigError(f"record directory {record} exists: choose another or remove it")
        nodes.append(NodeSpec(FIXED_NAMES["recorder"], "recorder", None, {"output": str(record.resolve())}))
    sim: dict[str, Any] = {}
    if settings["lockstep"]:
        if not depth:
            raise ConfigError("launcher parameter 'lockstep' needs source depth or both (cameras render each tick)")
        # The depth detectors, last in the perception pipeline, acknowledge each tick: nothing waits in a queue.
        sim["lockstep_cameras"] = ",".join(str(k) for k in viewpoints)
        sim["lockstep_ack"] = "detections"
    if settings["trials"]:
        sim.update(trials_per_combination=settings["trials"], on_done="exit")
    nodes.append(NodeSpec(FIXED_NAMES["sim"], "sim", None, sim))
    ros_native(settings, nodes)
    for node in nodes:
        merged: dict[str, Any] = {}
        for key, params in sections.items():  # wildcards first, then the node's own section (as ROS does)
            if "*" in key and _key_matches(key, node.name):
                merged.update(params)
        for key, params in sections.items():
            if "*" not in key and key.strip("/") == node.name:
                merged.update(params)
        declared = NODE_KINDS[node.kind].parameters | COMMON_PARAMETERS
        node.parameters = {k: v for k, v in {**merged, **node.overrides}.items() if k in declared}
    sim_node = nodes[-1]
    if settings["random_seed"] and "seed" not in sim_node.overrides:
        sim_node.overrides["seed"] = sim_node.parameters["seed"] = random.SystemRandom().randrange(1, 2**31 - 1)
    return Graph(config_path.resolve(), settings, viewpoints, nodes)


CLOCKED_KINDS = frozenset({"sim", "camera", "transformer", "predictor", "recorder", "foxglove"})
"""The node kinds whose own clock reaches what they publish (diagnostics, static frames, log times): they run on
the sim's clock. A detector stamps its detections with its input's stamps and never reads its clock, so it is
left on the wall clock: each node on sim time takes every /clock message (measured: 1.3 % -> 5.5 % of a core for
an idle transformer with /clock at 32 Hz), and a graph has two detectors per observer."""


def ros_native(settings: dict[str, Any], nodes: list[NodeSpec]) -> None:
    """What makes the graph ROS-native, added to ``nodes`` (the sim last): the nodes of :data:`CLOCKED_KINDS` on
    the sim's clock (``use_sim_time``; the sim publishes ``/clock``) and, with ``foxglove`` (a port), the Foxglove
    bridge, started before the sim so that it serves the graph from the first tick."""
    port, host = settings["foxglove"], settings["foxglove_host"]
    if isinstance(port, bool) or not isinstance(port, int) or not 0 <= port <= 65535:
        raise ConfigError(
            f"launcher parameter 'foxglove' must be a port 1..65535 (0: no Foxglove bridge), got {port!r}"
        )
    if not isinstance(host, str) or not host.strip():
        raise ConfigError(f"launcher parameter 'foxglove_host' must be an address like 127.0.0.1, got {host!r}")
    if port:
        bridge = NodeSpec(FIXED_NAMES["foxglove"], "foxglove", None, {"host": host, "port": port})
        nodes.insert(len(nodes) - 1, bridge)
    for node in nodes:
        if node.kind in CLOCKED_KINDS:
            node.overrides["use_sim_time"] = True


def foxglove_address(params: dict[str, Any]) -> str:
    """``ws://HOST:PORT`` of a Foxglove bridge's parameters."""
    return f"ws://{params.get('host', '127.0.0.1')}:{params.get('port', topics.FOXGLOVE_PORT)}"


def describe(graph: Graph) -> str:
    """``af graph``: every node with its executable, parameters and topics."""
    lines = [f"config: {graph.config_path}", f"observers: {graph.viewpoints}; source: {graph.settings['source']}"]
    lines.append(f"launcher: on_node_exit={graph.settings['on_node_exit']}, grace_s={graph.settings['grace_s']}")
    for node in graph.nodes:
        lines.append("")
        lines.append(f"{node.name}  ({node.kind}: {node.executable})")
        for key in sorted(node.parameters):
            lines.append(f"  param {key} = {node.parameters[key]!r}")
        pubs, subs = node.topics(graph.viewpoints)
        lines += [f"  pub   {topic}  [{kind}]" for topic, kind in pubs]
        lines += [f"  sub   {topic}  [{kind}]" for topic, kind in subs]
    return "\n".join(lines)


def write_overrides(node: NodeSpec, directory: Path) -> Path:
    import yaml

    directory.mkdir(parents=True, exist_ok=True)
    path = directory / f"{node.name}.yaml"
    path.write_text(yaml.safe_dump({f"/{node.name}": {"ros__parameters": node.overrides}}, sort_keys=True))
    return path


# --- running -----------------------------------------------------------------------------------------------


class Console:
    """Prefixed node lines and the live table; on a TTY the table stays at the bottom, redrawn in place, and the
    nodes' routine ``[INFO]`` lines (their periodic counts) go to their log files only: warnings, errors and
    anything else a node prints still show. Into a pipe or file every line is written."""

    QUIET = ("[INFO]", "[DEBUG]")

    def __init__(self, stream=None):
        self.stream = stream or sys.stdout
        self.tty = self.stream.isatty()
        self.lock = threading.Lock()
        self.table: list[str] = []
        self.drawn = 0

    def _erase(self) -> None:
        if self.drawn:
            self.stream.write(f"\x1b[{self.drawn}F\x1b[J")
            self.drawn = 0

    def _draw(self) -> None:
        if self.table:
            self.stream.write("\n".join(self.table) + "\n")
            self.drawn = len(self.table)

    def node_line(self, name: str, line: str) -> None:
        if self.tty and line.lstrip().startswith(self.QUIET):
            return  # in logs/<name>.log already (the process group tees it there)
        self.say(f"[{name}] {line}")

    def _lost(self) -> None:
        """The console went away (a pipe whose reader, ``af experiment``, was killed): the graph must still be
        stopped, so what follows goes nowhere; the nodes' logs keep their lines."""
        self.stream, self.tty, self.drawn = open(os.devnull, "w"), False, 0

    def say(self, text: str) -> None:
        with self.lock:
            try:
                if self.tty:
                    self._erase()
                self.stream.write(text + "\n")
                if self.tty:
                    self._draw()
                self.stream.flush()
            except OSError:
                self._lost()

    def show(self, table: list[str], plain: list[str]) -> None:
        """``table`` (header and a row per observer) on a TTY; otherwise ``plain``'s lines that changed."""
        with self.lock:
            try:
                self._show(table, plain)
            except OSError:
                self._lost()

    def _show(self, table: list[str], plain: list[str]) -> None:
        if self.tty:
            self._erase()
            self.table = table
            self._draw()
        else:
            for row in plain:
                if row not in self.table:
                    self.stream.write(f"[live] {row}\n")
            self.table = plain
        self.stream.flush()


FRAME_ORDER = ("af", "ef")


@dataclass
class LiveState:
    """What the live view shows: windows per observer, the true action of each trial and, per observer and frame
    kind (a column group per model: AF beside EF), the last prediction and the running accuracy."""

    viewpoints: list[int]
    predictions: bool
    truth: dict[int, str] = field(default_factory=dict)
    trials_ended: int = 0
    windows: dict[int, int] = field(default_factory=lambda: defaultdict(int))
    last: dict[tuple[int, str], tuple[int, str, float, str]] = field(default_factory=dict)
    correct: dict[tuple[int, str], int] = field(default_factory=lambda: defaultdict(int))
    total: dict[tuple[int, str], int] = field(default_factory=lambda: defaultdict(int))
    seen: set[tuple[int, str, int]] = field(default_factory=set)
    shared: set[str] = field(default_factory=set)
    """Frame kinds predicted twice for the same trial and observer: two models of one frame share a column."""

    def on_prediction(self, viewpoint: int, trial_id: int, frame: str, action: str, confidence: float) -> None:
        key = (viewpoint, frame, trial_id)
        if key in self.seen:
            self.shared.add(frame)
            return  # counted once: the column cannot tell two models of one frame apart
        self.seen.add(key)
        true = self.truth.get(trial_id, "?")
        self.last[(viewpoint, frame)] = (trial_id, action, confidence, true)
        if true != "?":
            self.total[(viewpoint, frame)] += 1
            self.correct[(viewpoint, frame)] += int(true == action)

    def frames(self) -> list[str]:
        """The frame kinds predicted so far, AF first."""
        kinds = {frame for _, frame in self.last}
        return sorted(kinds, key=lambda k: (FRAME_ORDER.index(k) if k in FRAME_ORDER else len(FRAME_ORDER), k))

    def _accuracy(self, key: tuple[int, str]) -> str:
        if not self.total[key]:
            return "-"
        return f"{self.correct[key] / self.total[key]:.2f} ({self.correct[key]}/{self.total[key]})"

    def table(self) -> list[str]:
        """The terminal table: a row per observer; with predictions the last trial and its true action, then per
        frame kind the recognised action, its confidence and the running accuracy."""
        if not self.predictions:
            head = f"{'observer':<14}{'windows':>8}   trials ended: {self.trials_ended}"
            return [head, *(f"{topics.observer_name(k):<14}{self.windows[k]:>8}" for k in self.viewpoints)]
        frames = self.frames() or [""]  # before the first prediction: one empty group
        head = f"{'observer':<14}{'trial':>6}  {'true':<14}"
        head += "".join(
            f"| {(frame.upper() + ' recognised').strip():<16}{'conf':>5}  {'accuracy':<13}" for frame in frames
        )
        rows = [head.rstrip()]
        for k in self.viewpoints:
            latest = [self.last[(k, f)] for f in frames if (k, f) in self.last]
            trial, true = max(latest)[0::3] if latest else ("-", "-")
            row = f"{topics.observer_name(k):<14}{trial!s:>6}  {true:<14}"
            for frame in frames:
                _, action, confidence, _ = self.last.get((k, frame), ("-", "-", None, "-"))
                conf = "-" if confidence is None else f"{confidence:.2f}"
                row += f"| {action:<16}{conf:>5}  {self._accuracy((k, frame)):<13}"
            rows.append(row.rstrip())
        return rows

    def plain(self) -> list[str]:
        """One self-describing line per observer and frame kind (what a log or a pipe gets instead of the table)."""
        if not self.predictions:
            return [f"{topics.observer_name(k)}: {self.windows[k]} windows" for k in self.viewpoints]
        lines = []
        for k in self.viewpoints:
            for frame in self.frames():
                if (k, frame) in self.last:
                    trial, action, confidence, true = self.last[(k, frame)]
                    lines.append(
                        f"{topics.observer_name(k)} {frame.upper()}: trial {trial} recognised {action} (confidence "
                        f"{confidence:.2f}), true {true}, accuracy {self._accuracy((k, frame))}"
                    )
        return lines


class LiveWatch:
    """An rclpy node in the launcher: readiness (subscriber counts) and the :class:`LiveState` of the graph."""

    def __init__(self, viewpoints: list[int], predictions: bool):
        import rclpy
        import rclpy.executors
        from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
        from rclpy.signals import SignalHandlerOptions

        from af_msgs.msg import FrameWindow, Prediction, TrialEvent

        self.context = rclpy.Context()
        rclpy.init(args=[], context=self.context, signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node("af_launcher_watch", context=self.context)
        self.executor = rclpy.executors.SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.state = LiveState(viewpoints, predictions)
        self.first_prediction: float | None = None
        self.first_window: float | None = None
        latched = QoSProfile(
            depth=100, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL
        )
        reliable = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
        self.node.create_subscription(TrialEvent, topics.TRIAL_EVENTS, self._on_event, latched)
        for k in viewpoints:
            self.node.create_subscription(
                FrameWindow, topics.observer_topic(k, "window"), lambda m, k=k: self._on_window(k, m), reliable
            )
            if predictions:
                self.node.create_subscription(
                    Prediction,
                    topics.observer_topic(k, "prediction"),
                    lambda m, k=k: self._on_prediction(k, m),
                    reliable,
                )

    def _on_event(self, msg) -> None:
        if msg.event == msg.START:
            self.state.truth[msg.trial_id] = msg.action
        else:
            self.state.trials_ended += 1

    def _on_window(self, viewpoint: int, msg) -> None:
        self.state.windows[viewpoint] += 1
        self.first_window = self.first_window or time.monotonic()

    def _on_prediction(self, viewpoint: int, msg) -> None:
        self.first_prediction = self.first_prediction or time.monotonic()
        self.state.on_prediction(viewpoint, int(msg.trial_id), msg.frame_kind, msg.action, float(msg.confidence))

    def subscribers(self, topic: str) -> int:
        return self.node.count_subscribers(topic)

    def spin(self, seconds: float) -> None:
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=min(0.05, max(0.0, deadline - time.monotonic())))

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        self.context.try_shutdown()


@dataclass
class StartupProgress:
    """Whether a starting graph has stalled: no further subscription matched for ``timeout_s`` seconds.

    A loaded machine brings forty nodes up slowly, one subscription after another; a hung node brings nothing more
    up. So the timeout runs from the last subscription that matched, not from the start of the graph.
    """

    timeout_s: float
    matched: int = -1
    since: float = 0.0

    def stalled(self, matched: int, now: float) -> bool:
        """``matched``: subscriptions matched so far; ``now``: seconds of a monotonic clock."""
        if matched > self.matched:
            self.matched, self.since = matched, now
        return now - self.since >= self.timeout_s


def readiness(graph: Graph, started: list[NodeSpec], own: dict[str, int]) -> dict[str, int]:
    """Subscribers each topic needs before the sim starts: every started node's subscriptions, the recorder's
    subscriptions to what the started nodes publish, and the launcher's own (``own``)."""
    need: dict[str, int] = defaultdict(int, own)
    recorder = next((n for n in started if n.kind == "recorder"), None)
    published: dict[str, str] = {}
    for node in started:
        pubs, subs = node.topics(graph.viewpoints)
        if node.kind not in ("recorder", "foxglove"):  # these subscribe to what appears, by pattern
            for topic, _ in subs:
                need[topic] += 1
        published.update(pubs)
    if recorder is not None:
        chosen = str(recorder.parameters.get("topics", topics.RECORDED_BY_DEFAULT))
        patterns = [p.strip() for p in chosen.split(",") if p.strip()]
        for topic, kind in published.items():
            if kind == IMAGE and not recorder.parameters.get("images"):
                continue
            if any(fnmatch.fnmatchcase(topic, p) for p in patterns):
                need[topic] += 1
    return dict(need)


def node_policy(node: NodeSpec, settings: dict[str, Any]) -> Policy:
    """How the launcher supervises ``node``: restarted up to ``max_restarts`` times with ``on_node_exit: restart``
    (never the recorder: its bag cannot be continued, so a recording that ended early fails the graph), killed as
    hung after ``heartbeat_timeout_s`` without a heartbeat (the first one due within ``ready_timeout_s`` of its
    start), and with ``trials`` the sim's exit code 0 is the graph's work done."""
    restart = settings["on_node_exit"] == "restart" and node.kind != "recorder"
    return Policy(
        respawn=settings["max_restarts"] if restart else 0,
        heartbeat_timeout_s=float(settings["heartbeat_timeout_s"]),
        first_heartbeat_s=float(settings["ready_timeout_s"]),
        done_on_success=node.kind == "sim" and bool(settings["trials"]),
    )


def why_not(process) -> str:
    """Why ``process`` (a :class:`af_core.processes.ManagedProcess`) is not started again."""
    if process.name == FIXED_NAMES["recorder"]:
        return f"{process.name} is never restarted (a recording cannot be continued)"
    if not process.policy.respawn:
        return "on_node_exit=stop"
    return f"max_restarts={process.policy.respawn} reached"


def run_graph(graph: Graph, console: Console) -> int:
    """Start the graph, show it live, stop it on SIGINT/SIGTERM (or when the sim's schedule is done)."""
    from af_core import ros_env
    from af_core.processes import ProcessGroup, exit_reason

    settings = graph.settings
    out = Path(settings["log_dir"])
    env = ros_env.configure(dict(os.environ))
    os.environ.update(env)
    stop_requested: list[str] = []

    def on_signal(signum, _frame):
        stop_requested.append(signal.Signals(signum).name)

    previous = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    began = time.monotonic()
    unclean: list[str] = []
    group = ProcessGroup(out / "logs", env=env, grace=float(settings["grace_s"]))
    watch = LiveWatch(graph.viewpoints, predictions=bool(settings["model"]))
    try:
        console.say(f"[launcher] domain {env.get('ROS_DOMAIN_ID', '0')}, logs in {out / 'logs'}, pid {os.getpid()}")
        if console.tty:
            console.say(f"[launcher] the nodes' [INFO] lines go to {out / 'logs'} only, while the table is shown")
        own = {topics.observer_topic(k, "window"): 1 for k in graph.viewpoints}
        if settings["model"]:
            own.update({topics.observer_topic(k, "prediction"): 1 for k in graph.viewpoints})
        own[topics.TRIAL_EVENTS] = 1
        for node in graph.nodes:
            if stop_requested:
                break
            if node.kind == "sim":
                need = readiness(graph, graph.nodes[:-1], own)
                ok = False
                startup = StartupProgress(settings["ready_timeout_s"])
                while not stop_requested:
                    watch.spin(0.1)
                    matched = sum(min(watch.subscribers(t), n) for t, n in need.items())
                    if matched == sum(need.values()):
                        ok = True
                        break
                    if startup.stalled(matched, time.monotonic()):
                        break
                    dead = [p for p in group.processes if not p.running()]
                    if dead:
                        break
                if stop_requested:
                    break
                if not ok:
                    missing = [t for t, n in need.items() if watch.subscribers(t) < n]
                    dead = [f"{p.name} ({exit_reason(p.popen.returncode)})" for p in group.processes if not p.running()]
                    console.say(
                        f"[launcher] the graph did not come up: missing subscribers on {missing[:4]}; dead {dead}"
                    )
                    unclean.append("startup")
                    break
                console.say(f"[launcher] graph ready in {time.monotonic() - began:.1f} s; starting the sim")
                # The launcher's view of the graph is not the sim's: the sim also waits for its own matches,
                # the recorder's on the topics only the sim publishes included (/clock, /tf, the poses), so a
                # bag holds them from the first tick.
                published = {topic for topic, _ in node.topics(graph.viewpoints)[0]}
                awaited = readiness(graph, graph.nodes, own)
                node.overrides["wait_for_subscribers"] = ",".join(
                    f"{t}={n}" for t, n in sorted(awaited.items()) if t in published and n > 0
                )
            argv = node.argv(graph.config_path, write_overrides(node, out / "params"))
            process = group.start(node.name, argv, echo=console.node_line, policy=node_policy(node, settings))
            console.say(f"[launcher] started {node.name} (pid {process.pid})")
        last_view = 0.0
        warned: set[str] = set()
        while not stop_requested and not unclean[-1:] == ["startup"]:
            watch.spin(0.1)
            if time.monotonic() - last_view >= settings["view_period_s"]:
                console.show(watch.state.table(), watch.state.plain())
                last_view = time.monotonic()
                for frame in sorted(watch.state.shared - warned):
                    warned.add(frame)
                    console.say(
                        f"[launcher] two models predict in the {frame.upper()} frame: the table counts each trial "
                        "once (give one AF and one EF model to see them side by side)"
                    )
            finished = False
            for ended in group.supervise():
                process = ended.process
                if ended.done:
                    console.say("[launcher] the sim's schedule is done: stopping the graph")
                    # The last windows and predictions follow the last END by the transformer's grace period.
                    watch.spin(DRAIN_S)
                    finished = True
                    break
                unclean.append(process.name)
                tail = "\n".join(f"    {line}" for line in process.log_tail(8).splitlines())
                how = ended.reason if ended.reason.startswith("hung") else f"died: {ended.reason}"
                console.say(f"[launcher] {process.name} (pid {process.pid}) {how}; last lines:\n{tail}")
                if ended.restarted is not None:
                    fresh = ended.restarted
                    console.say(
                        f"[launcher] restarted {process.name} (pid {fresh.pid}, restart {fresh.restarts} "
                        f"of {fresh.policy.respawn})"
                    )
                else:
                    console.say(f"[launcher] {why_not(process)}: stopping the graph")
                    finished = True
                    break
            if finished:
                break
        if stop_requested:
            console.say(f"[launcher] {stop_requested[0]}: stopping the graph")
        console.show(watch.state.table(), watch.state.plain())
        if watch.first_prediction is not None:
            console.say(f"[launcher] first prediction {watch.first_prediction - began:.1f} s after start")
    finally:
        stopped_at = time.monotonic()
        codes = {}
        for process in reversed(group.processes):
            if process.running():
                console.say(f"[launcher] stopping {process.name} (pid {process.pid})")
        codes = group.stop()
        watch.close()
        for s, handler in previous.items():
            signal.signal(s, handler)
    bad = {name: code for name, code in codes.items() if code != 0 and name not in unclean}
    for name, code in bad.items():
        console.say(f"[launcher] {name} did not end cleanly: {exit_reason(code)}")
    console.say(f"[launcher] stopped {len(codes)} nodes in {time.monotonic() - stopped_at:.1f} s")
    if "startup" in unclean:
        return EXIT_STARTUP
    return 1 if bad or unclean else 0
