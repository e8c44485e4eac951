"""The node kinds' declarations: one table of parameters and topics per kind, what each node declares in ROS."""

from __future__ import annotations

import array
import subprocess

import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor

from af_bag import recorder_declaration
from af_core import names
from af_core.declaration import ParameterError, Topic, node_kinds
from af_core.processes import wait_until
from helpers import PYTHON

KINDS = ("camera", "detector", "foxglove", "predictor", "recorder", "sim", "transformer")


def test_every_node_kind_is_registered_with_its_executable():
    kinds = node_kinds()
    assert sorted(kinds) == list(KINDS)
    for kind in kinds.values():
        assert kind.path().exists(), kind.path()
        assert len({p.name for p in kind.parameters}) == len(kind.parameters), kind.name


def test_the_declarations_load_without_ros_or_heavy_libraries():
    # af graph and the launcher's validation read every table: they must stay light and ROS-free.
    code = (
        "import sys\nfrom af_core.declaration import node_kinds\n"
        "kinds = node_kinds()\nfor kind in kinds.values(): kind.topics({'model_path': 'm'})\n"
        "print(sorted(m for m in ('rclpy', 'cv2', 'pybullet', 'torch', 'numba') if m in sys.modules))"
    )
    out = subprocess.run([PYTHON, "-c", code], capture_output=True, text=True, timeout=60)
    assert out.stdout.strip() == "[]", out.stdout + out.stderr


@pytest.mark.parametrize(
    ("kind", "name", "value", "message"),
    [
        ("sim", "seed", "7", "bad parameter 'seed': expected an integer, got '7'"),
        ("sim", "shuffle", 1, "bad parameter 'shuffle': expected a bool, got 1"),
        ("sim", "realtime_factor", 1, "bad parameter 'realtime_factor': expected a float"),
        ("sim", "lockstep_cameras", "0,30", "bad parameter 'lockstep_cameras': expected a list of integers"),
        ("sim", "lockstep_cameras", [0, 45], "bad parameter 'lockstep_cameras': must be distinct viewpoints"),
        ("sim", "on_done", "stop", "bad parameter 'on_done': must be one of idle, exit, got 'stop'"),
        ("detector", "red_hsv", [0, 1, 2], "bad parameter 'red_hsv': must be 6 numbers per HSV band"),
        ("transformer", "viewpoints", [], "bad parameter 'viewpoints': must be at least one of the distinct"),
        ("recorder", "depth", 0, "bad parameter 'depth': must be >= 1, got 0"),
        ("foxglove", "port", 70000, "bad parameter 'port': must be a port 0..65535, got 70000"),
        ("foxglove", "host", " ", "bad parameter 'host': must be an address like 127.0.0.1"),
        ("foxglove", "discovery_period", 0.0, "bad parameter 'discovery_period': must be a finite number > 0.0"),
    ],
)
def test_a_value_of_the_wrong_type_or_out_of_bounds_is_refused_naming_it(kind, name, value, message):
    with pytest.raises(ParameterError) as error:
        node_kinds()[kind].resolve({"model_path": "m", name: value} if kind == "predictor" else {name: value})
    assert message in str(error.value)


def test_topics_are_a_function_of_the_parameters():
    detector, sim, camera, recorder = (node_kinds()[k] for k in ("detector", "sim", "camera", "recorder"))
    # The graph's own topics are relative (the node's namespace moves them), as the node creates them.
    depth = detector.topics({"viewpoint_deg": -90})
    assert Topic("af/observer_m90/color/image_raw", "sensor_msgs/msg/Image") in depth.subscribes
    assert depth.publishes == (Topic("af/observer_m90/detections", "af_msgs/msg/Detection"),)
    ground_truth = detector.topics({"viewpoint_deg": -90, "source": "sim"})
    assert ground_truth.subscribes == (Topic("af/world_state", "af_msgs/msg/WorldState"),)
    fixed_shape = detector.topics({"viewpoint_deg": 30, "object_shape": "sphere", "camera_pose_topic": "/pose"})
    assert [t.name for t in fixed_shape.subscribes] == [
        "af/observer_30/color/image_raw",
        "af/observer_30/depth/image_raw",
        "af/observer_30/camera_info",
        "/pose",
    ]
    assert sim.topics({}).subscribes == ()
    acks = sim.topics({"lockstep_cameras": [0, 180], "lockstep_ack": "detections"}).subscribes
    assert [t.name for t in acks] == ["af/observer_0/detections", "af/observer_180/detections"]
    assert Topic("/tf", "tf2_msgs/msg/TFMessage") in camera.topics({}).publishes
    assert Topic("/tf", "tf2_msgs/msg/TFMessage") not in camera.topics({"viewpoint_deg": 30}).publishes
    records = recorder.topics({"exclude": "/af/joint_states"}).records
    assert records("/af/world_state", "af_msgs/msg/WorldState") and records("/tf", "tf2_msgs/msg/TFMessage")
    assert not records("/af/joint_states", "sensor_msgs/msg/JointState")
    assert not records("/af/observer_0/color/image_raw", "sensor_msgs/msg/Image")
    assert recorder.topics({"images": True}).records("/af/observer_0/color/image_raw", "sensor_msgs/msg/Image")
    # Relative patterns are in the node's namespace.
    namespaced = recorder_declaration.chooser(recorder.resolve({}), "/robot1")
    assert namespaced("/robot1/af/world_state", "af_msgs/msg/WorldState")
    assert namespaced("/tf", "tf2_msgs/msg/TFMessage")
    assert not namespaced("/af/world_state", "af_msgs/msg/WorldState")
    # The bridge subscribes by pattern too, images included, and says where it serves.
    bridge = node_kinds()["foxglove"].topics({"port": 9000})
    assert bridge.publishes == () and bridge.subscribes[0].type.endswith("to Foxglove on ws://127.0.0.1:9000")
    assert bridge.records("/af/observer_0/color/image_raw", "sensor_msgs/msg/Image")
    assert bridge.records("/tf_static", "tf2_msgs/msg/TFMessage") and not bridge.records(
        "/clock", "rosgraph_msgs/msg/Clock"
    )


def _ros_type(kind) -> int:
    from rclpy.parameter import Parameter

    types = Parameter.Type
    scalar = {bool: types.BOOL, int: types.INTEGER, float: types.DOUBLE, str: types.STRING}
    arrays = {bool: types.BOOL_ARRAY, int: types.INTEGER_ARRAY, float: types.DOUBLE_ARRAY, str: types.STRING_ARRAY}
    element = getattr(kind, "__args__", None)
    return (arrays[element[0]] if element else scalar[kind]).value


def _call(node, executor, service_type, name: str, request):
    client = node.create_client(service_type, name)
    assert client.wait_for_service(timeout_sec=60), name
    future = client.call_async(request)
    executor.spin_until_future_complete(future, timeout_sec=30)
    assert future.done(), name
    return future.result()


ROS_OWN_TOPICS = frozenset({"/rosout", "/parameter_events"})
"""Topics every rclpy node has by itself."""


def _endpoints(names_and_types) -> set[tuple[str, str]]:
    return {(name, kind) for name, kinds in names_and_types if name not in ROS_OWN_TOPICS for kind in kinds}


def _given(kind: str, tmp_path) -> dict:
    """What each kind needs to start (and to stay up while it is asked)."""
    if kind == "predictor":
        from af_predictor.modelfile import save_model
        from helpers import toy_model

        path = tmp_path / "model.afm"
        save_model(toy_model(epochs=5, seeds=(7,))[0], path)
        return {"model_path": str(path)}
    given = {
        "sim": {"study": "single", "actions": ["push"], "objects": ["vertical_cylinder"], "start_delay": 60.0},
        "detector": {"source": "sim", "viewpoint_deg": -90},
        "recorder": {"output": str(tmp_path / "bag")},
        "foxglove": {"port": 0},  # any free port: tests run side by side
    }
    return given.get(kind, {})


@pytest.mark.parametrize("kind", KINDS)
def test_each_node_declares_exactly_its_table(kind, processes, rclpy_context, tmp_path):
    from rcl_interfaces.srv import DescribeParameters, GetParameters, ListParameters
    from rclpy.parameter import parameter_value_to_python

    declaration = node_kinds()[kind]
    given = _given(kind, tmp_path)
    name = f"declared_{kind}"
    argv = [str(declaration.path()), "--ros-args", "-r", f"__node:={name}"]
    for key, value in given.items():
        argv += ["-p", f"{key}:={value}"]
    node_process = processes.start(name, argv)
    probe = rclpy.create_node("declaration_probe", context=rclpy_context)
    executor = SingleThreadedExecutor(context=rclpy_context)
    executor.add_node(probe)
    try:
        assert wait_until(lambda: name in probe.get_node_names(), timeout=90), node_process.log_tail()
        listed = _call(probe, executor, ListParameters, f"/{name}/list_parameters", ListParameters.Request())
        listed_names = sorted(listed.result.names)
        assert set(listed_names) == declaration.names(), node_process.log_tail()
        table = list(declaration.parameters)
        request = DescribeParameters.Request(names=[p.name for p in table])
        described = _call(probe, executor, DescribeParameters, f"/{name}/describe_parameters", request)
        for parameter, descriptor in zip(table, described.descriptors, strict=True):
            assert descriptor.type == _ros_type(parameter.type), parameter.name
            assert descriptor.description == parameter.description, parameter.name
            assert descriptor.read_only == parameter.read_only, parameter.name
        request = GetParameters.Request(names=[p.name for p in table])
        values = _call(probe, executor, GetParameters, f"/{name}/get_parameters", request).values
        expected = declaration.resolve(given)
        for parameter, value in zip(table, values, strict=True):
            got = parameter_value_to_python(value)
            got = list(got) if isinstance(got, (tuple, array.array)) else got
            assert got == expected[parameter.name], parameter.name
        # The topics the node really has are its declaration's: readiness counts on them.
        declared = declaration.topics(given)
        publishes = {(names.resolve(t.name), t.type) for t in declared.publishes}
        subscribes = set() if declared.records else {(names.resolve(t.name), t.type) for t in declared.subscribes}
        assert wait_until(
            lambda: _endpoints(probe.get_publisher_names_and_types_by_node(name, "/")) == publishes, timeout=30
        ), (_endpoints(probe.get_publisher_names_and_types_by_node(name, "/")), publishes)
        assert wait_until(
            lambda: _endpoints(probe.get_subscriber_names_and_types_by_node(name, "/")) == subscribes, timeout=30
        ), (_endpoints(probe.get_subscriber_names_and_types_by_node(name, "/")), subscribes)
    finally:
        executor.shutdown()
        probe.destroy_node()


def test_a_node_given_a_parameter_of_the_wrong_type_exits_2_naming_it(processes):
    argv = [str(node_kinds()["transformer"].path()), "--ros-args", "-p", "queue_depth:=1.5"]
    node_process = processes.start("transformer", argv)
    assert node_process.popen.wait(timeout=60) == 2, node_process.log_tail()
    assert "bad parameter 'queue_depth'" in node_process.log_tail(), node_process.log_tail()
