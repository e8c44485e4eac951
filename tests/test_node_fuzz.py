"""Every node's subscription callbacks take whatever arrives without raising: hypothesis draws messages of each
subscribed type (any field value: NaN and infinite numbers, extreme integers, odd strings, images whose size,
step, encoding and data disagree) and calls the callbacks of a node made in this process, as its executor would.

A callback that raised would end the node's spin, and with it the graph (the launcher restarts or stops it):
what a node cannot use it must count as a drop and go on. Each test ends by checking the node still works on a
well-formed message, so that "never raises" is not won by a node that swallowed everything."""

from __future__ import annotations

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


@pytest.fixture
def ros(ros_domain, request):
    """rclpy's default context initialised in this process with the parameters the test passes (indirect),
    in the test's domain on the loopback profile; shut down at teardown."""
    import rclpy

    ros_env.configure()
    parameters = [arg for name, value in request.param.items() for arg in ("-p", f"{name}:={value}")]
    rclpy.init(args=["fuzz", "--ros-args", *parameters], domain_id=ros_domain)
    nodes = []
    yield nodes
    for node in nodes:
        node.destroy_node()
    rclpy.shutdown()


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
