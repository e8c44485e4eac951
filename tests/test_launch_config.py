"""The launcher's configuration: validation before anything starts, 'af graph', and the parameter tables."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

from af_core import launcher
from af_core.declaration import Topic
from af_core.launcher import config, supervision

AF = str(Path(sys.prefix) / "bin" / "af")


def _graph(config: Path | None, options: dict) -> launcher.Graph:
    """The graph 'af up CONFIG' starts with these options."""
    return launcher.build_graph(launcher.GraphDescription.from_file(config, options))


def _af(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([AF, *args], capture_output=True, text=True, timeout=60)


@pytest.mark.parametrize(
    ("yaml_text", "message"),
    [
        ("detectr_0:\n  ros__parameters:\n    source: sim\n", "unknown node 'detectr_0'"),
        ("detector_0:\n  ros__parameters:\n    viewpoint: 30\n", "unknown parameter 'viewpoint'"),
        ("detector_45:\n  ros__parameters:\n    source: sim\n", "unknown observer in node 'detector_45'"),
        ("launcher:\n  ros__parameters:\n    observers: [0, 45]\n", "unknown observer in 'observers'"),
        ("launcher:\n  ros__parameters:\n    on_exit: stop\n", "unknown parameter 'on_exit'"),
        ("/**:\n  ros__parameters:\n    no_such_parameter: 1\n", "unknown parameter 'no_such_parameter'"),
        ("sim_node:\n  study: multi\n", "'sim_node': expected exactly 'ros__parameters:'"),
        # Values of the wrong type or outside their check, as the node itself would refuse them.
        ("sim_node:\n  ros__parameters:\n    seed: '7'\n", "bad parameter 'seed': expected an integer, got '7'"),
        ("/**:\n  ros__parameters:\n    study: mult\n", "bad parameter 'study': must be one of"),
        ("sim_node:\n  ros__parameters:\n    realtime_factor: 1\n", "bad parameter 'realtime_factor'"),
        (
            "launcher:\n  ros__parameters:\n    heartbeat_timeout_s: -1.0\n",
            "bad parameter 'heartbeat_timeout_s': must be a number >= 0",
        ),
        ("launcher:\n  ros__parameters:\n    foxglove: true\n", "bad parameter 'foxglove': expected an integer"),
        ("launcher:\n  ros__parameters:\n    foxglove: 70000\n", "'foxglove': must be a port 1..65535"),
        ("launcher:\n  ros__parameters:\n    grace_s: fast\n", "launcher: bad parameter 'grace_s': expected a float"),
        ("af_foxglove_bridge:\n  ros__parameters:\n    port: 70000\n", "bad parameter 'port': must be a port"),
    ],
)
def test_bad_config_is_refused_before_anything_starts(tmp_path, yaml_text, message):
    config = tmp_path / "graph.yaml"
    config.write_text(yaml_text)
    result = _af("up", str(config), "--log-dir", str(tmp_path / "run"))
    assert result.returncode == 2, (result.stdout, result.stderr)
    assert message in result.stderr and "Traceback" not in result.stderr, result.stderr
    assert not (tmp_path / "run").exists(), "nothing may start (no logs, no parameter files)"


@pytest.mark.parametrize(
    ("settings", "sections", "message"),
    [
        ({"observer": [0]}, {}, "unknown parameter 'observer' of 'launcher': expected some of observers, source"),
        ({"trials": "2"}, {}, "launcher: bad parameter 'trials': expected an integer, got '2'"),
        ({"source": "camera"}, {}, "launcher: bad parameter 'source': must be one of sim, depth, both"),
        ({"model": ["a.afm", "b.afm", "c.afm"]}, {}, "'model': must be at most 2 model files"),
        ({"observers": [0, 45]}, {}, "unknown observer in 'observers'"),
        ({}, {"sim": {"seed": 1}}, "unknown node 'sim'"),
        ({}, {"sim_node": {"sed": 1}}, "unknown parameter 'sed' of node 'sim_node'"),
        ({}, {"sim_node": {"seed": 1.5}}, "config key 'sim_node': bad parameter 'seed': expected an integer"),
        ({}, {"/**": {"study": "mult"}}, "config key '/**': bad parameter 'study': must be one of"),
    ],
)
def test_a_graph_description_refuses_a_bad_key_or_type_naming_it(settings, sections, message):
    with pytest.raises(launcher.ConfigError) as error:
        launcher.GraphDescription(settings, sections)
    assert message in str(error.value), str(error.value)


def test_a_graph_description_holds_every_setting_in_its_table_s_type():
    import pickle

    description = launcher.GraphDescription({"grace_s": 5, "observers": "0,-180", "model": "af.afm,ef.afm"})
    settings = description.settings
    assert settings["grace_s"] == 5.0 and type(settings["grace_s"]) is float  # a file's whole seconds
    assert settings["observers"] == [0, 180] and settings["model"] == ["af.afm", "ef.afm"]
    assert set(settings) == set(config.LAUNCHER) and settings["compose"] == "observer"  # the defaults filled in
    assert pickle.loads(pickle.dumps(description)) == description  # a task or a child process can receive it


def test_bad_observer_option_is_refused_by_up_and_graph(tmp_path):
    for command in ("up", "graph"):
        result = _af(command, "--observers", "0,45", "--log-dir", str(tmp_path / "run"))
        assert result.returncode == 2 and "unknown observer in 'observers'" in result.stderr, result.stderr
    assert not (tmp_path / "run").exists()


def test_af_graph_prints_nodes_parameters_topics_and_types():
    result = _af("graph", "--observers", "0,-90", "--source", "depth", "--lockstep")
    assert result.returncode == 0, result.stderr
    out = result.stdout
    for node in ("camera_0", "camera_m90", "detector_0", "detector_m90", "af_transformer", "sim_node"):
        assert re.search(rf"^{node}  \(", out, re.M), node
    assert "af_predictor" not in out and "af_recorder" not in out
    assert "pub   /af/observer_m90/detections  [af_msgs/msg/Detection]" in out
    assert "sub   /af/observer_m90/color/image_raw  [sensor_msgs/msg/Image]" in out
    assert "pub   /af/trial_events  [af_msgs/msg/TrialEvent]" in out
    assert "param viewpoint_deg = -90" in out and "param lockstep_cameras = [0, -90]" in out
    assert "/lib/af_perception/detector_node" in out
    # In lockstep the depth detectors, the end of the perception pipeline, acknowledge each tick.
    assert "param lockstep_ack = 'detections'" in out
    assert re.search(r"^sim_node .*?sub   /af/observer_m90/detections", out, re.M | re.S)


def test_source_both_runs_a_sim_and_a_depth_detector_per_observer_on_one_topic(tmp_path):
    graph = _graph(None, {"observers": "0,90", "source": "both", "lockstep": True})
    detectors = {n.name: n.parameters for n in graph.nodes if n.kind == "detector"}
    assert set(detectors) == {"detector_0", "sim_detector_0", "detector_90", "sim_detector_90"}
    assert detectors["sim_detector_90"]["source"] == "sim" and detectors["detector_90"]["source"] == "depth"
    assert [n.name for n in graph.nodes if n.kind == "camera"] == ["camera_0", "camera_90"]
    detections = Topic("/af/observer_90/detections", "af_msgs/msg/Detection")
    publishers = [n.name for n in graph.nodes if detections in n.topics().publishes]
    assert publishers == ["sim_detector_90", "detector_90"]
    model = tmp_path / "m.afm"
    model.write_bytes(b"x")
    graph = _graph(None, {"observers": "0", "source": "both", "model": str(model)})
    predictor = next(n for n in graph.nodes if n.kind == "predictor")
    assert predictor.parameters["window_source"] == "model"  # it predicts the windows of its model's source
    with pytest.raises(launcher.ConfigError, match="source depth or both"):
        _graph(None, {"observers": "0", "source": "sim", "lockstep": True})


def test_the_default_config_is_valid_and_the_sim_node_starts_last(tmp_path):
    graph = _graph(None, {"model": None})
    names = [n.name for n in graph.nodes]
    assert names[-1] == "sim_node" and len([n for n in names if n.startswith("detector_")]) == 12
    sim = graph.nodes[-1].parameters
    assert sim["study"] == "multi" and sim["realtime_factor"] == 1.0 and sim["seed"] > 0
    model = tmp_path / "m.afm"
    model.write_bytes(b"x")
    graph = _graph(None, {"model": str(model), "record": str(tmp_path / "bag"), "observers": "0"})
    assert [n.name for n in graph.nodes] == ["detector_0", "af_transformer", "af_predictor", "af_recorder", "sim_node"]


def test_a_model_that_recognises_early_turns_on_the_transformer_s_prefix_windows_unless_configured(tmp_path):
    from af_predictor.modelfile import save_model
    from af_predictor.modelheader import prefix_lengths
    from helpers import toy_model

    model = toy_model(epochs=5, seeds=(7,))[0]
    plain = save_model(model, tmp_path / "plain.afm")
    model.prefixes = {k: toy_model(epochs=5, seeds=(7,))[0] for k in (1, 2)}
    early = save_model(model, tmp_path / "early.afm")
    assert prefix_lengths(plain) == [] and prefix_lengths(early) == [1, 2]

    def transformer(models: str, config: Path | None = None) -> dict:
        graph = _graph(config, {"model": models, "observers": "0"})
        return next(n for n in graph.nodes if n.kind == "transformer").parameters

    assert "prefix_windows" not in transformer(str(plain))
    assert transformer(str(early))["prefix_windows"] is True
    assert transformer(f"{plain},{early}")["prefix_windows"] is True  # either model asks for them
    off = tmp_path / "off.yaml"
    off.write_text("af_transformer:\n  ros__parameters:\n    prefix_windows: false\n")
    assert transformer(str(early), off)["prefix_windows"] is False  # the user's word wins
    off.write_text("/**:\n  ros__parameters:\n    prefix_windows: false\n")
    assert transformer(str(early), off)["prefix_windows"] is False  # in a wildcard section too
    shown = _af("graph", "--observers", "0", "--model", str(early)).stdout
    assert "param prefix_windows = True" in shown


def test_each_node_is_supervised_by_its_own_policy(tmp_path):
    graph = _graph(None, {"observers": "0", "record": str(tmp_path / "bag"), "trials": 1})
    policies = {node.name: supervision.node_policy(node, graph.settings) for node in graph.nodes}
    assert {name: p.respawn for name, p in policies.items()} == {
        "detector_0": 3,
        "af_transformer": 3,
        "af_recorder": 0,  # a bag cannot be continued: a recording that ended early stops the graph
        "sim_node": 3,
    }
    assert {name for name, p in policies.items() if p.done_on_success} == {"sim_node"}
    assert {(p.heartbeat_timeout_s, p.first_heartbeat_s) for p in policies.values()} == {(30.0, 120.0)}
    stop = _graph(None, {"observers": "0", "on_node_exit": "stop"})
    assert {supervision.node_policy(node, stop.settings).respawn for node in stop.nodes} == {0}


def test_start_up_times_out_only_when_no_further_subscription_comes_up():
    progress = supervision.StartupProgress(timeout_s=2.0)
    # Forty nodes on a loaded machine: one more subscription matched every 1.5 s, 60 s in all, never stalled.
    assert not any(progress.stalled(matched, 1.5 * matched) for matched in range(40))
    assert not progress.stalled(39, 58.5 + 1.9)
    # A hung node: nothing more comes up, and 2 s after the last match the start-up has stalled.
    assert progress.stalled(39, 58.5 + 2.0)


def test_readiness_counts_the_subscriptions_each_node_declares_for_its_parameters(tmp_path):
    from af_core.launcher.graph import own_subscriptions, readiness

    def world_state_subscribers(config_text: str) -> tuple[int, dict]:
        config = tmp_path / "graph.yaml"
        config.write_text(config_text)
        record = tmp_path / f"bag{len(list(tmp_path.iterdir()))}"
        graph = _graph(config, {"observers": "0,90", "source": "depth", "record": str(record)})
        need = readiness(graph.nodes[:-1], own_subscriptions(graph.settings, graph.viewpoints))
        sim = graph.sim.parameters
        return need["/af/world_state"], dict(zip(sim["wait_for_topics"], sim["wait_for_counts"], strict=True))

    # Two cameras and two depth detectors that take the object's shape from the world state.
    assert world_state_subscribers("")[0] == 4
    # A fixed shape: the detectors no longer subscribe, and the graph waits for the cameras only.
    need, sim_waits = world_state_subscribers("/**:\n  ros__parameters:\n    object_shape: sphere\n")
    assert need == 2
    # The sim waits for those and the recorder on what only it publishes, before its first trial.
    assert sim_waits["/af/world_state"] == 3 and sim_waits["/clock"] == 1 and sim_waits["/af/trial_events"] == 3


def test_the_foxglove_bridge_starts_before_the_sim_and_is_awaited_like_the_recorder():
    from af_core.launcher.graph import own_subscriptions, readiness

    def needs(graph) -> tuple[dict, dict]:
        sim = graph.sim.parameters
        waits = dict(zip(sim.get("wait_for_topics", []), sim.get("wait_for_counts", []), strict=True))
        return readiness(graph.nodes[:-1], own_subscriptions(graph.settings, graph.viewpoints)), waits

    plain = _graph(None, {"observers": "0"})
    graph = _graph(None, {"observers": "0", "foxglove": 9000, "foxglove_host": "127.0.0.2"})
    assert [n.name for n in graph.nodes] == ["detector_0", "af_transformer", "af_foxglove_bridge", "sim_node"]
    assert graph.nodes[2].parameters == {"host": "127.0.0.2", "port": 9000, "use_sim_time": True}
    (need, waits), (plain_need, plain_waits) = needs(graph), needs(plain)
    # It subscribes to what appears that its patterns choose, never to a topic named like the patterns.
    assert need["/af/observer_0/detections"] == plain_need["/af/observer_0/detections"] + 1
    assert not [topic for topic in need if "," in topic or "*" in topic]
    # The sim waits for it on what only the sim publishes; /clock is not served.
    assert waits["/af/world_state"] == plain_waits["/af/world_state"] + 1
    assert waits["/tf"] == 1 and "/tf" not in plain_waits
    assert waits.get("/clock") == plain_waits.get("/clock")


def test_every_node_kind_runs_on_the_sim_clock_the_detectors_too(tmp_path):
    model = tmp_path / "m.afm"
    model.write_bytes(b"x")
    options = {"observers": "0", "source": "both", "model": str(model), "record": str(tmp_path / "bag")}
    graph = _graph(None, {**options, "foxglove": 9000})
    assert {n.name: n.parameters.get("use_sim_time", False) for n in graph.nodes} == {
        "camera_0": True,
        "sim_detector_0": True,
        "detector_0": True,
        "af_transformer": True,
        "af_predictor": True,
        "af_recorder": True,
        "af_foxglove_bridge": True,
        "sim_node": True,
    }
    # Also in the file each detector gets (the launcher's overrides), in its container and in its own process.
    assert all(n.overrides["use_sim_time"] is True for n in graph.nodes)


def test_a_namespace_and_remapping_rules_reach_every_node_and_the_readiness(tmp_path):
    from af_core.launcher.graph import own_subscriptions, readiness

    model = tmp_path / "m.afm"
    model.write_bytes(b"x")
    rules = ["af/observer_0/prediction:=af/recognised", "af_transformer:/tf_static:=static_elsewhere"]
    options = {"observers": "0", "model": str(model), "record": str(tmp_path / "bag"), "compose": "none"}
    graph = _graph(None, {**options, "namespace": "/robot1/", "remap": rules})
    by_name = {node.name: node for node in graph.nodes}
    argv = by_name["af_predictor"].argv(Path("c.yaml"), Path("o.yaml"))
    assert argv[1:9] == [
        "--ros-args",
        "-r",
        "__node:=af_predictor",
        "-r",
        "__ns:=/robot1",
        "-r",
        "af/observer_0/prediction:=af/recognised",
        "--params-file",
    ]
    # A node-specific rule goes to its node only; the recorder gets no rules (it subscribes to discovered names).
    assert "af_transformer:/tf_static:=static_elsewhere" in by_name["af_transformer"].argv(Path("c"), Path("o"))
    assert by_name["af_recorder"].rules == () and by_name["af_recorder"].namespace == "/robot1"
    assert "af_transformer:/tf_static:=static_elsewhere" not in argv
    assert by_name["af_recorder"].parameters["topics"].startswith("/robot1/af/*,/tf,")
    predictor = by_name["af_predictor"].topics()
    assert [t.name for t in predictor.subscribes] == ["/robot1/af/observer_0/window"]
    assert [t.name for t in predictor.publishes] == ["/robot1/af/recognised", "/diagnostics"]
    need = readiness(graph.nodes[:-1], own_subscriptions(graph.settings, graph.viewpoints))
    assert need["/robot1/af/recognised"] == 2  # the recorder's and the launcher's live watch
    assert need["/robot1/af/observer_0/window"] == 3 and not [t for t in need if t.startswith("/af/")]
    waits = dict(zip(graph.sim.parameters["wait_for_topics"], graph.sim.parameters["wait_for_counts"], strict=True))
    assert waits["/robot1/af/trial_events"] == 3 and waits["/tf"] == 1 and "/af/trial_events" not in waits
    # The parameter file's sections apply in the namespace: a copy names the nodes' full names.
    config = tmp_path / "graph.yaml"
    config.write_text("sim_node:\n  ros__parameters:\n    study: single\n/**:\n  ros__parameters:\n    study: single\n")
    graph = _graph(config, {"observers": "0", "namespace": "/robot1"})
    placed = graph.description.write(tmp_path / "params" / "graph.yaml", graph.settings["namespace"])
    assert placed.read_text().splitlines()[0] == "/robot1/sim_node:"
    assert "/**:" in placed.read_text()
    plain = _graph(config, {}).description.write(tmp_path / "plain.yaml")
    assert plain.read_text().splitlines()[0] == "sim_node:"  # the root namespace: the sections as they are
    overrides = supervision.write_overrides(graph.sim, tmp_path / "params")
    assert overrides.read_text().startswith("/robot1/sim_node:")
    text = launcher.describe(graph)
    assert "namespace: /robot1; remap: none" in text and "\n/robot1/sim_node  (sim: " in text


def test_a_container_gets_the_namespace_once_and_the_rules_of_its_members():
    rules = ["/tf:=tf", "camera_0:af/observer_0/camera_info:=info", "af_transformer:/tf_static:=x"]
    graph = _graph(None, {"observers": "0", "source": "both", "namespace": "/robot1", "remap": rules})
    container = graph.processes[0]
    assert [n.name for n in container.nodes] == ["camera_0", "sim_detector_0", "detector_0"]
    argv = container.argv(Path("/c.yaml"), [Path(f"/{n.name}.yaml") for n in container.nodes])
    placing = argv[argv.index("--ros-args") + 1 : argv.index("--params-file")]
    assert placing == ["-r", "__ns:=/robot1", "-r", "/tf:=tf", "-r", "camera_0:af/observer_0/camera_info:=info"]
    camera = {t.name for t in container.nodes[0].topics().publishes}
    assert {"/robot1/info", "/robot1/tf", "/tf_static"} <= camera
    # camera_0's rule is its own: the depth detector still listens where the camera published before.
    assert "/robot1/af/observer_0/camera_info" in {t.name for t in container.nodes[2].topics().subscribes}


@pytest.mark.parametrize(
    ("options", "message"),
    [
        ({"namespace": "robot1"}, "launcher parameter 'namespace': bad namespace 'robot1': expected an absolute"),
        ({"remap": ["/af/world_state"]}, "launcher parameter 'remap': bad remapping rule '/af/world_state'"),
        ({"remap": ["__ns:=/x"]}, "__ns and __node are the launcher's"),
        ({"remap": ["detector_90:/a:=/b"]}, "names node 'detector_90', which the graph does not have"),
        ({"remap": [3]}, "bad parameter 'remap': expected a list of strings, got [3]"),
    ],
)
def test_bad_namespaces_and_rules_are_refused_naming_them(options, message):
    with pytest.raises(launcher.ConfigError, match=re.escape(message)):
        _graph(None, {"observers": "0", **options})


def test_bad_namespace_option_exits_2_naming_it(tmp_path):
    result = _af("graph", "--observers", "0", "--namespace", "robot 1")
    assert result.returncode == 2 and "bad namespace 'robot 1'" in result.stderr, result.stderr
    result = _af("graph", "--observers", "0", "--namespace", "/robot1", "-r", "/tf:=tf")
    assert result.returncode == 0 and "namespace: /robot1; remap: /tf:=tf" in result.stdout, result.stderr
    assert "  pub   /robot1/tf  [tf2_msgs/msg/TFMessage]" in result.stdout


def test_the_parameter_file_holds_the_namespace_and_the_rules_and_the_command_line_replaces_them(tmp_path):
    from af_core import names

    config = tmp_path / "graph.yaml"
    config.write_text("launcher:\n  ros__parameters:\n    namespace: /lab\n    remap: ['/tf:=tf', 'af/a:=af/b']\n")
    graph = _graph(config, {"observers": "0"})
    assert graph.settings["namespace"] == "/lab"
    assert graph.settings["remap"] == ["/tf:=tf", "af/a:=af/b"]
    assert launcher.config.rules(graph.settings) == (names.Rule("/tf", "tf"), names.Rule("af/a", "af/b"))
    graph = _graph(config, {"observers": "0", "namespace": "/", "remap": ["/tf_static:=s"]})
    assert graph.settings["namespace"] == "/" and graph.settings["remap"] == ["/tf_static:=s"]
    assert "__ns:=" not in " ".join(graph.sim.argv(Path("c"), Path("o")))
