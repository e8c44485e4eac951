"""The transformer node as a process: one trial seen by two observers, with bad input mixed in."""

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Point
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from visualization_msgs.msg import MarkerArray

from af_core import stamps, topics
from af_frame import frame_windows, observer_views
from af_frame.synthetic import reach_trajectory
from af_msgs.msg import Detection, FrameWindow, TrialEvent
from helpers import PYTHON, probe_node, spin_until

PIVOT = np.array([0.47, 0.0, 1.08])
PERIOD = 1 / 16
TRIAL = 5
FIRST_TICK = 1000
VIEWPOINTS = (0, 180)
QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100, reliability=ReliabilityPolicy.RELIABLE)


def detection(viewpoint, index, hand, obj, *, trial=TRIAL, hand_visible=True):
    msg = Detection(tick=FIRST_TICK + index, trial_id=trial, viewpoint_deg=viewpoint, source="sim")
    msg.header.frame_id = topics.observer_name(viewpoint)
    msg.header.stamp = stamps.from_ns(int(index * PERIOD * 1e9))
    msg.hand, msg.hand_visible = Point(x=hand[0], y=hand[1], z=hand[2]), hand_visible
    msg.object, msg.object_visible = Point(x=obj[0], y=obj[1], z=obj[2]), True
    return msg


def trial_event(event):
    msg = TrialEvent(event=event, trial_id=TRIAL, action="push", object_type="vertical_cylinder")
    msg.sample_period = PERIOD
    msg.object_initial_pose.position = Point(x=PIVOT[0], y=PIVOT[1], z=PIVOT[2])
    return msg


def detections_of_one_trial(views, entry):
    """Detections per observer in publication order: a NaN hand inside the window for both observers (marked
    visible for observer 0, occluded for 180), and observer 180's samples entry + 1 and entry + 3 swapped."""
    messages = {}
    for viewpoint, view in views.items():
        hand = view.hand.copy()
        hand[entry + 2] = np.nan
        order = list(range(len(hand)))
        if viewpoint == 180:
            order[entry + 1], order[entry + 3] = order[entry + 3], order[entry + 1]
        messages[viewpoint] = [
            detection(viewpoint, i, hand[i], view.obj, hand_visible=not (viewpoint == 180 and i == entry + 2))
            for i in order
        ]
    return messages


def test_transformer_node_publishes_af_windows_equal_across_observers(processes, rclpy_context):
    transformer = processes.start(
        "transformer",
        [
            PYTHON,
            "-m",
            "af_frame.transformer_node",
            "--ros-args",
            "-p",
            "viewpoints:=[0, 180]",
            "-p",
            "unknown_trial_timeout_s:=1.0",
            "-p",
            "summary_period_s:=0.5",
            "-p",
            "end_grace_s:=0.2",
        ],
    )
    node, executor = probe_node(rclpy_context, "frame_node_test")
    windows: dict[tuple[int, str], FrameWindow] = {}
    markers: dict[int, MarkerArray] = {}
    diagnostics: list[dict[str, int]] = []
    for k in VIEWPOINTS:
        node.create_subscription(
            FrameWindow,
            topics.observer_topic(k, "window"),
            lambda m: windows.__setitem__((m.viewpoint_deg, m.frame_kind), m),
            QOS,
        )
        node.create_subscription(
            MarkerArray, topics.observer_topic(k, "action_frame_markers"), lambda m, k=k: markers.__setitem__(k, m), QOS
        )
    node.create_subscription(
        DiagnosticArray,
        "/diagnostics",
        lambda m: diagnostics.append({v.key: int(v.value) for s in m.status for v in s.values}),
        QOS,
    )
    events = node.create_publisher(TrialEvent, topics.TRIAL_EVENTS, QOS)
    publishers = {k: node.create_publisher(Detection, topics.observer_topic(k, "detections"), QOS) for k in VIEWPOINTS}
    to_match = [events, *publishers.values()]
    assert spin_until(executor, lambda: all(p.get_subscription_count() > 0 for p in to_match), 30.0, transformer), (
        transformer.log_tail()
    )

    hand = reach_trajectory(PIVOT, -30.0)
    views = observer_views(hand, PIVOT, VIEWPOINTS)
    entry = frame_windows(hand, PIVOT, PERIOD).af.entry_index
    events.publish(trial_event(TrialEvent.START))
    for viewpoint, messages in detections_of_one_trial(views, entry).items():
        for msg in messages:
            publishers[viewpoint].publish(msg)
    publishers[0].publish(detection(90, 3, hand[3], PIVOT))  # an observer that is not observer_0
    publishers[0].publish(detection(0, 3, hand[3], PIVOT, trial=999))  # a trial nobody announced
    events.publish(trial_event(TrialEvent.END))

    wanted = {(k, kind) for k in VIEWPOINTS for kind in ("af", "ef")}
    assert spin_until(executor, lambda: wanted <= set(windows) and len(markers) == 2, 30.0, transformer), (
        transformer.log_tail()
    )
    bad_input = ("nan_position", "hand_occluded", "out_of_order", "viewpoint_mismatch", "unknown_trial")
    assert spin_until(
        executor, lambda: diagnostics and all(diagnostics[-1].get(c) for c in bad_input), 30.0, transformer
    ), transformer.log_tail()

    af = {k: np.array([[p.x, p.y, p.z] for p in windows[(k, "af")].hand]) for k in VIEWPOINTS}
    ef = {k: np.array([[p.x, p.y, p.z] for p in windows[(k, "ef")].hand]) for k in VIEWPOINTS}
    np.testing.assert_allclose(af[180], af[0], rtol=0, atol=1e-6)
    assert np.linalg.norm(ef[180] - ef[0], axis=1).min() > 0.01
    np.testing.assert_allclose(ef[180], ef[0] * [-1.0, -1.0, 1.0], atol=1e-6)  # observer 180: x, y flipped
    gappy = views[0].hand.copy()
    gappy[entry + 2] = np.nan
    np.testing.assert_allclose(af[0], frame_windows(gappy, views[0].obj, PERIOD).af.points, atol=1e-9)
    for (k, kind), msg in windows.items():
        assert (msg.trial_id, msg.viewpoint_deg, msg.source, msg.object_type) == (TRIAL, k, "sim", "vertical_cylinder")
        assert (msg.entry_index, msg.missing_samples, msg.sample_period) == (entry, 1, PERIOD), (k, kind)
        assert msg.header.frame_id == topics.observer_name(k) and len(msg.hand) == 5
        np.testing.assert_allclose([msg.origin.x, msg.origin.y, msg.origin.z], views[k].obj, atol=1e-9)
        axes = np.array([[a.x, a.y, a.z] for a in (msg.x_axis, msg.y_axis, msg.z_axis)])
        np.testing.assert_allclose(axes @ axes.T, np.eye(3), atol=1e-9)
        if kind == "ef":
            np.testing.assert_allclose(axes, np.eye(3), atol=1e-12)
    for k, array in markers.items():
        colours = [(m.color.r, m.color.g, m.color.b) for m in array.markers]
        assert colours == [(1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0)], k
        assert {m.header.frame_id for m in array.markers} == {topics.observer_name(k)}
    assert diagnostics[-1]["windows_published"] == 2
    assert transformer.running(), transformer.log_tail()
    node.destroy_node()


def test_a_remapped_transformer_in_a_namespace_publishes_where_it_was_sent(processes, rclpy_context):
    """``ros2 run``-style ``--ros-args -r __ns:=/robot1 -r FROM:=TO``: the node's topics move into the namespace,
    the remapped one goes where the rule sends it, and nothing is left on the root namespace's names."""
    transformer = processes.start(
        "transformer",
        [
            PYTHON,
            "-m",
            "af_frame.transformer_node",
            "--ros-args",
            "-r",
            "__ns:=/robot1",
            "-r",
            "/robot1/af/observer_0/window:=/moved/window",
            "-p",
            "viewpoints:=[0, 180]",
            "-p",
            "end_grace_s:=0.2",
        ],
    )
    node, executor = probe_node(rclpy_context, "remap_probe")
    windows: dict[str, list[FrameWindow]] = {name: [] for name in ("/moved/window", "/robot1/af/observer_180/window")}
    windows["/af/observer_0/window"] = []  # where it would publish without the rules
    for name, received in windows.items():
        node.create_subscription(FrameWindow, name, received.append, QOS)
    events = node.create_publisher(TrialEvent, "/robot1" + topics.TRIAL_EVENTS, QOS)
    publishers = {k: node.create_publisher(Detection, f"/robot1/af/observer_{k}/detections", QOS) for k in VIEWPOINTS}
    to_match = [events, *publishers.values()]
    assert spin_until(executor, lambda: all(p.get_subscription_count() > 0 for p in to_match), 30.0, transformer), (
        transformer.log_tail()
    )

    def published_by_transformer() -> set[str]:
        try:
            return {name for name, _ in node.get_publisher_names_and_types_by_node("af_transformer", "/robot1")}
        except Exception:  # rclpy raises until the node is discovered
            return set()

    moved_names = {"/moved/window", "/robot1/af/observer_180/window", "/robot1/af/observer_0/action_frame_markers"}
    assert spin_until(executor, lambda: moved_names <= published_by_transformer(), 20.0, transformer), (
        published_by_transformer()
    )
    assert not [name for name in published_by_transformer() if name.startswith("/af/")]

    hand = reach_trajectory(PIVOT, -30.0)
    views = observer_views(hand, PIVOT, VIEWPOINTS)
    entry = frame_windows(hand, PIVOT, PERIOD).af.entry_index
    events.publish(trial_event(TrialEvent.START))
    for viewpoint, messages in detections_of_one_trial(views, entry).items():
        for msg in messages:
            publishers[viewpoint].publish(msg)
    events.publish(trial_event(TrialEvent.END))
    moved, other = windows["/moved/window"], windows["/robot1/af/observer_180/window"]
    assert spin_until(executor, lambda: len(moved) == 2 and len(other) == 2, 30.0, transformer), transformer.log_tail()
    assert {(w.viewpoint_deg, w.frame_kind) for w in moved} == {(0, "af"), (0, "ef")}
    assert {(w.viewpoint_deg, w.frame_kind) for w in other} == {(180, "af"), (180, "ef")}
    assert windows["/af/observer_0/window"] == []
