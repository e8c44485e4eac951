"""Every node's subscription callbacks take whatever arrives without raising: hypothesis draws messages of each
subscribed type (any field value: NaN and infinite numbers, extreme integers, odd strings, images whose size,
step, encoding and data disagree) and calls the callbacks of a node made in this process, as its executor would.

A callback that raised would end the node's spin, and with it the graph (the launcher restarts or stops it):
what a node cannot use it must count as a drop and go on. Each test ends by checking the node still works on a
well-formed message, so that "never raises" is not won by a node that swallowed everything."""

from __future__ import annotations

import contextlib
import importlib
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from af_core import ros_env, topics

FUZZ = settings(
    max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture]
)
INTEGER_RANGES = {
    "int8": (-(2**7), 2**7 - 1), "uint8": (0, 2**8 - 1), "int16": (-(2**15), 2**15 - 1), "uint16": (0, 2**16 - 1),
    "int32": (-(2**31), 2**31 - 1), "uint32": (0, 2**32 - 1), "int64": (-(2**63), 2**63 - 1),
    "uint64": (0, 2**64 - 1), "octet": (0, 255), "char": (0, 255),
}  # fmt: skip
ENCODINGS = st.sampled_from(["rgb8", "bgr8", "rgba8", "mono8", "32FC1", "16UC1", "64FC1", "", "jpeg", "rgb8\0x"])


def basic(name: str) -> st.SearchStrategy:
    if name == "boolean":
        return st.booleans()
    if name in ("float", "double"):
        return st.floats(allow_nan=True, allow_infinity=True, width=32 if name == "float" else 64)
    low, high = INTEGER_RANGES[name]
    # Mostly small values (sizes, counts, ids a node may use), sometimes the extremes of the type.
    return st.one_of(st.integers(max(low, -3), min(high, 64)), st.sampled_from([low, high]), st.integers(low, high))


def field_strategy(slot) -> st.SearchStrategy:
    """A strategy for one field of a ROS 2 message, from its rosidl type."""
    from rosidl_parser import definition as d

    if isinstance(slot, d.BasicType):
        return basic(slot.typename)
    if isinstance(slot, d.AbstractString):
        return st.text(max_size=12)
    if isinstance(slot, d.NamespacedType):
        module = importlib.import_module(".".join(slot.namespaces))
        return message(getattr(module, slot.name))
    if isinstance(slot, d.Array):
        return st.lists(field_strategy(slot.value_type), min_size=slot.size, max_size=slot.size)
    if isinstance(slot, d.AbstractSequence):
        size = slot.maximum_size if isinstance(slot, d.BoundedSequence) else 24
        return st.lists(field_strategy(slot.value_type), max_size=size)
    raise TypeError(f"no strategy for the rosidl type {slot!r}")


def message(cls, **fixed: st.SearchStrategy) -> st.SearchStrategy:
    """Messages of ``cls`` with every field drawn (``fixed`` overrides the strategy of a field by name)."""
    names = list(cls.get_fields_and_field_types())
    fields = {name: fixed.get(name, field_strategy(slot)) for name, slot in zip(names, cls.SLOT_TYPES, strict=True)}
    return st.builds(lambda **values: cls(**values), **fields)


def image(stamp) -> st.SearchStrategy:
    """Images of the given stamp whose size, step, encoding and data agree sometimes and often do not."""
    from sensor_msgs.msg import Image

    @st.composite
    def draw(draw_) -> Image:
        height, width = draw_(st.integers(0, 24)), draw_(st.integers(0, 24))
        encoding = draw_(ENCODINGS)
        channels = {"rgb8": 3, "bgr8": 3, "rgba8": 4, "mono8": 1, "32FC1": 4, "16UC1": 2, "64FC1": 8}.get(encoding, 1)
        consistent = draw_(st.booleans())
        step = width * channels if consistent else draw_(basic("uint32"))
        size = height * width * channels if consistent else draw_(st.integers(0, 3000))
        data = draw_(st.binary(min_size=size, max_size=size))
        msg = Image(height=height, width=width, encoding=encoding, step=step, data=data)
        msg.is_bigendian = draw_(st.integers(0, 1))
        msg.header.stamp = stamp
        msg.header.frame_id = "observer_30_optical"
        return msg

    return draw()


def agreeing_frame(stamp) -> st.SearchStrategy:
    """A colour image, a depth image and camera info that agree on size and encoding, with any pixel values
    (depth NaN, infinite or negative too) and any or plausible intrinsics: what gets past the checks into the
    detector itself."""
    from sensor_msgs.msg import CameraInfo, Image

    @st.composite
    def draw(draw_):
        height, width = draw_(st.integers(1, 24)), draw_(st.integers(1, 24))
        rgb = draw_(st.binary(min_size=height * width * 3, max_size=height * width * 3))
        depth = draw_(st.lists(st.floats(width=32), min_size=height * width, max_size=height * width))
        color = Image(height=height, width=width, encoding="rgb8", step=width * 3, data=rgb)
        deep = Image(height=height, width=width, encoding="32FC1", step=width * 4,
                     data=np.asarray(depth, dtype="<f4").tobytes())  # fmt: skip
        if draw_(st.booleans(), label="plausible intrinsics"):
            f = draw_(st.floats(1.0, 500.0))
            k = [f, 0.0, width / 2, 0.0, f, height / 2, 0.0, 0.0, 1.0]
        else:
            k = draw_(st.lists(basic("double"), min_size=9, max_size=9))
        info = CameraInfo(height=height, width=width, k=k)
        for msg in (color, deep):
            msg.header.stamp = stamp
        return color, deep, info

    return draw()


@contextlib.contextmanager
def initialised(domain: int, parameters: dict):
    """rclpy's default context initialised in this process with ``parameters`` (node parameters for every node
    made in it), in ``domain`` on the loopback profile; yields a list the test appends its nodes to, destroyed and
    the context shut down at the end."""
    import rclpy

    ros_env.configure()
    args = [arg for name, value in parameters.items() for arg in ("-p", f"{name}:={value}")]
    rclpy.init(args=["fuzz", "--ros-args", *args], domain_id=domain)
    nodes = []
    try:
        yield nodes
    finally:
        for node in nodes:
            node.destroy_node()
        rclpy.shutdown()


@pytest.fixture
def ros(ros_domain, request):
    """:func:`initialised` with the parameters the test passes (indirect)."""
    with initialised(ros_domain, request.param) as nodes:
        yield nodes


def stamp_strategy():
    from builtin_interfaces.msg import Time

    return message(Time)


@pytest.mark.parametrize("ros", [{"summary_period_s": 60.0}], indirect=True)
def test_the_transformer_takes_any_detection_and_trial_event(ros):
    from af_frame.transformer_node import TransformerNode
    from af_msgs.msg import Detection, TrialEvent

    node = TransformerNode()
    ros.append(node)

    @FUZZ
    @given(
        viewpoint=st.sampled_from(node.viewpoints),
        detection=message(Detection),
        event=message(TrialEvent, event=st.sampled_from([0, 1, 2, 255])),
    )
    def check(viewpoint, detection, event):
        node._on_trial_event(event)
        node._on_detection(viewpoint, detection)

    check()
    # Still working: a well-formed trial start is taken as one (an open trial).
    start = TrialEvent(event=TrialEvent.START, trial_id=424242, study="multi", setting="fixed", sample_period=0.1)
    start.action, start.object_type = "push", "sphere"
    node._on_trial_event(start)
    assert 424242 in node.assembler.open_trials


@pytest.mark.parametrize(
    "ros",
    [{"viewpoint_deg": 30, "source": "depth", "hand_model": False, "camera_pose_topic": "/af/observer_30/camera_pose"}],
    indirect=True,
)
def test_the_depth_detector_takes_any_images_camera_info_and_pose(ros):
    from geometry_msgs.msg import PoseStamped
    from sensor_msgs.msg import CameraInfo

    from af_perception.detector_node import DetectorNode

    node = DetectorNode()
    ros.append(node)
    published = []
    node.pub.publish = published.append  # what reaches the topic, without a subscriber

    @FUZZ
    @given(data=st.data())
    def check(data):
        stamp = data.draw(stamp_strategy())
        if data.draw(st.booleans(), label="agreeing"):
            color, depth, info = data.draw(agreeing_frame(stamp))
        else:
            color, depth = data.draw(image(stamp)), data.draw(image(stamp))
            info = data.draw(message(CameraInfo, width=st.integers(0, 24), height=st.integers(0, 24)))
        info.header.stamp = stamp
        pose = data.draw(message(PoseStamped))
        if data.draw(st.booleans(), label="a usable pose"):
            pose.pose.position.x, pose.pose.position.y, pose.pose.position.z = 1.0, 0.0, 1.2
            pose.pose.orientation.x = pose.pose.orientation.y = pose.pose.orientation.z = 0.0
            pose.pose.orientation.w = 1.0
        pose.header.stamp = stamp
        node.on_info(info)
        node.on_pose(pose)
        node.on_color(color)
        node.on_depth(depth)

    check()
    assert sum(node.drops.values()) > 0  # the fuzzed inputs were counted, not silently used
    # Still working: a well-formed frame (agreeing images, intrinsics and pose of one fresh stamp) is detected
    # in. Drawn examples alone do not show it: none of the 40 may happen to agree on all four.
    from builtin_interfaces.msg import Time
    from sensor_msgs.msg import Image

    stamp = Time(sec=2_000_000_000, nanosec=5)
    height, width = 12, 16
    color = Image(height=height, width=width, encoding="rgb8", step=width * 3, data=bytes(height * width * 3))
    depth = Image(height=height, width=width, encoding="32FC1", step=width * 4,
                  data=np.full(height * width, 1.5, dtype="<f4").tobytes())  # fmt: skip
    info = CameraInfo(height=height, width=width, k=[20.0, 0.0, width / 2, 0.0, 20.0, height / 2, 0.0, 0.0, 1.0])
    pose = PoseStamped()
    pose.pose.position.x, pose.pose.position.z, pose.pose.orientation.w = 1.0, 1.2, 1.0
    for msg in (color, depth, info, pose):
        msg.header.stamp = stamp
    published.clear()
    node.on_info(info)
    node.on_pose(pose)
    node.on_color(color)
    node.on_depth(depth)
    assert [p.header.stamp for p in published][-1:] == [stamp]


@pytest.mark.parametrize("ros", [{"viewpoint_deg": 30, "source": "sim"}], indirect=True)
def test_the_simulator_detector_takes_any_world_state(ros):
    from af_msgs.msg import WorldState
    from af_perception.detector_node import DetectorNode

    node = DetectorNode()
    ros.append(node)
    published = []
    node.pub.publish = published.append

    @FUZZ
    @given(state=message(WorldState))
    def check(state):
        node.on_world_state(state)

    check()
    state = WorldState(tick=1, trial_id=1, object_type="sphere")
    state.header.stamp.sec = 5
    published.clear()
    node.on_world_state(state)
    assert len(published) == 1 and published[0].viewpoint_deg == 30 and math.isfinite(published[0].hand.x)


@pytest.mark.parametrize("ros", [{"viewpoint_deg": 60}], indirect=True)
def test_the_camera_takes_any_world_state(ros):
    from af_msgs.msg import WorldState
    from af_perception.camera_node import CameraNode

    node = CameraNode()
    ros.append(node)

    @FUZZ
    @given(state=message(WorldState, joint_names=st.lists(st.sampled_from(["", "torso_yaw", "x" * 40]), max_size=4)))
    def check(state):
        node.on_world_state(state)

    check()
    assert node.dropped > 0


@pytest.mark.parametrize("ros", [{"lockstep_cameras": "[30]"}], indirect=True)
def test_the_sim_takes_any_acknowledgement(ros):
    from sensor_msgs.msg import CameraInfo

    from af_msgs.msg import Detection
    from af_sim.sim_node import SimNode

    node = SimNode()
    ros.append(node)

    @FUZZ
    @given(ack=st.one_of(message(Detection), message(CameraInfo)))
    def check(ack):
        node._on_ack(30, ack)

    check()
    assert node.acknowledged[30]


@pytest.fixture(scope="module")
def toy_model_file(tmp_path_factory):
    from af_predictor.modelfile import save_model
    from helpers import toy_model

    model, data = toy_model(epochs=50, seeds=(7,))
    return save_model(model, tmp_path_factory.mktemp("model") / "toy.afmodel"), data


def test_the_predictor_takes_any_window(ros_domain, toy_model_file):
    import torch
    from geometry_msgs.msg import Point

    from af_msgs.msg import FrameWindow
    from af_predictor.node import PredictorNode

    path, data = toy_model_file
    point = message(Point)
    finite = st.builds(Point, x=st.floats(-2, 2), y=st.floats(-2, 2), z=st.floats(-2, 2))
    with initialised(ros_domain, {"model_path": path, "viewpoints": "[0, 90]", "summary_period_s": 60.0}) as nodes:
        node = PredictorNode()
        nodes.append(node)
        # The node flushes denormal floats to zero process-wide (af_predictor.model.configure_torch), under which
        # hypothesis cannot draw the subnormal floats the strategies include; the network runs either way.
        torch.set_flush_denormal(False)
        published = []
        for publisher in node._prediction_publishers.values():
            publisher.publish = published.append

        @FUZZ
        @given(
            viewpoint=st.sampled_from([0, 90]),
            window=message(
                FrameWindow,
                frame_kind=st.sampled_from(["ef", "af", "", "EF", "ef\0"]),
                source=st.sampled_from(["sim", "depth", "", "simulator"]),
                object_type=st.sampled_from(["vertical_cylinder", "sphere", "", "x" * 40]),
                # the model's length (5) with finite points reaches the network; any other length or value not
                hand=st.one_of(st.lists(finite, min_size=5, max_size=5), st.lists(point, max_size=12)),
            ),
        )
        def check(viewpoint, window):
            node._on_window(viewpoint, window)

        check()
        rejected = sum(n for reason, n in node.counts.items() if reason != "predictions_published")
        assert rejected > 0  # what it could not use was counted
        # Still working: a training window of the toy model is predicted.
        published.clear()
        window = FrameWindow(
            trial_id=1, viewpoint_deg=0, frame_kind="ef", source="sim", object_type="vertical_cylinder"
        )
        window.hand = [Point(x=float(x), y=float(y), z=float(z)) for x, y, z in data.training().X[0, :15].reshape(5, 3)]
        node._on_window(0, window)
        assert len(published) == 1 and math.isfinite(published[0].angle_deg)


@pytest.mark.parametrize("ros", [{"split_on_trial": True, "discovery_period": 60.0}], indirect=True)
def test_the_recorder_takes_any_bytes_on_its_topics(ros, tmp_path):
    """The recorder records bytes as they come; the trial events it decodes (to split its files) may be any bytes,
    with any sequence numbers and stamps: each message is kept or counted, and the bag is complete."""
    from rclpy.parameter import Parameter
    from rclpy.serialization import serialize_message

    from af_bag import metadata as bag_metadata
    from af_bag.recorder_node import RecorderNode
    from af_msgs.msg import TrialEvent

    node = RecorderNode([Parameter("output", value=str(tmp_path / "bag"))])
    ros.append(node)
    source = node.create_publisher(TrialEvent, topics.TRIAL_EVENTS, 10)  # so that discovery subscribes to it
    node.discover()
    assert topics.TRIAL_EVENTS in node._recorded
    callback = node._recorded[topics.TRIAL_EVENTS].callback
    submitted = [0]
    start = TrialEvent(event=TrialEvent.START, trial_id=1, study="multi", setting="fixed", sample_period=0.1)

    @FUZZ
    @given(
        data=st.one_of(st.binary(max_size=160), message(TrialEvent).map(serialize_message)),
        sequence=st.integers(0, 2**64 - 1),
        stamps=st.tuples(st.integers(0, 2**63 - 1), st.integers(0, 2**63 - 1)),
    )
    def check(data, sequence, stamps):
        info = {"publication_sequence_number": sequence, "source_timestamp": stamps[0], "received_timestamp": stamps[1]}
        callback(data, info)
        submitted[0] += 1

    check()
    for sequence in (1, 2):  # still working: two trial starts, two more files
        callback(serialize_message(start), {"publication_sequence_number": sequence, "source_timestamp": 1,
                                            "received_timestamp": 1})  # fmt: skip
        submitted[0] += 1
    node.destroy_publisher(source)
    node.destroy_node()
    summary = node.summary
    assert summary is not None and not summary.failed
    dropped = sum(summary.dropped.values()) + sum(summary.malformed.values())
    assert summary.recorded + dropped == submitted[0]
    assert summary.malformed[topics.TRIAL_EVENTS] > 0  # garbage on the trial topic was counted, not written
    written = bag_metadata.read(tmp_path / "bag")
    assert written.message_count == summary.recorded and len(written.files) >= 2


def test_the_strategies_draw_what_they_claim():
    """The generic strategy covers the project's messages (a type it cannot build would make the tests above
    vacuous), and draws non-finite floats and image sizes that disagree with their data."""
    from hypothesis import find

    from af_msgs.msg import Detection, FrameWindow, TrialEvent, WorldState

    for cls in (Detection, FrameWindow, TrialEvent, WorldState):
        assert isinstance(find(message(cls), lambda m: True), cls)
    assert find(message(Detection), lambda m: not np.isfinite(m.hand.x)) is not None
    from builtin_interfaces.msg import Time

    mismatched = find(image(Time()), lambda m: len(m.data) != m.step * m.height)
    assert mismatched is not None
    assert topics.WORLD_STATE  # the topics module these nodes read is importable without ROS
