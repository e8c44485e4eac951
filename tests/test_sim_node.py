"""The sim node as a process: clock, world states and trial events with ground truth; lockstep with cameras."""

from __future__ import annotations

import time

import numpy as np
from rclpy.qos import qos_profile_sensor_data
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import CameraInfo

from af_core import stamps, topics
from af_msgs.msg import Detection, TrialEvent, WorldState
from af_sim import trial as trials
from af_sim.sim_node import EVENT_QOS, STATE_QOS, schedule
from helpers import PYTHON, probe_node, spin_until


def start_sim(processes, **params):
    args = []
    for name, value in {
        "study": "single",
        "actions": "[push]",
        "objects": "[vertical_cylinder]",
        "start_delay": 3.0,
        # The probe subscribes after the sim starts: without this the first ticks could go out before it matched
        # (and a volatile subscription drops what was published before its own side of the match: start_delay).
        "wait_for_topics": "[/af/world_state, /af/trial_events]",
        "wait_for_counts": "[1, 1]",
        **params,
    }.items():
        args += ["-p", f"{name}:={value}"]
    return processes.start("sim_node", [PYTHON, "-m", "af_sim.sim_node", "--ros-args", *args])


class Probe:
    """Subscribes to the sim node's outputs in the test process."""

    def __init__(self, context, echo_viewpoint: int | None = None, echo_source: str | None = None):
        self.node, self.executor = probe_node(context, "sim_probe")
        self.clocks, self.states, self.events = [], [], []
        self.node.create_subscription(Clock, topics.CLOCK, self.clocks.append, STATE_QOS)
        self.node.create_subscription(TrialEvent, topics.TRIAL_EVENTS, self.events.append, EVENT_QOS)
        self.node.create_subscription(WorldState, topics.WORLD_STATE, self.on_state, STATE_QOS)
        self.echo = None
        self.echo_source = echo_source  # set: acknowledge with a Detection of this source, else a CameraInfo
        if echo_viewpoint is not None:
            kind, suffix = (CameraInfo, "camera_info") if echo_source is None else (Detection, "detections")
            self.echo = self.node.create_publisher(
                kind, topics.observer_topic(echo_viewpoint, suffix), qos_profile_sensor_data
            )

    def on_state(self, msg: WorldState) -> None:
        self.states.append(msg)
        if self.echo is not None:
            ack = CameraInfo() if self.echo_source is None else Detection(source=self.echo_source)
            ack.header = msg.header
            self.echo.publish(ack)

    def ended(self) -> bool:
        return any(e.event == TrialEvent.END for e in self.events)


def test_one_trial_schedule_publishes_clock_states_and_events(processes, rclpy_context):
    sim = start_sim(processes, seed=5)
    probe = Probe(rclpy_context)
    assert spin_until(probe.executor, probe.ended, timeout=60), sim.log_tail()
    start = next(e for e in probe.events if e.event == TrialEvent.START)
    end = next(e for e in probe.events if e.event == TrialEvent.END)
    assert start.action == end.action == "push" and start.object_type == "vertical_cylinder"
    assert start.trial_id == end.trial_id == 1 and start.seed == end.seed == 5
    assert -105 <= end.action_angle_deg <= -75 and end.sample_period == 1 / 16
    assert abs(end.object_initial_pose.position.x - 0.47) < 1e-9
    assert end.effect.x > 0.03  # a push moves the cylinder away from the robot
    assert abs(end.object_final_pose.position.x - end.object_initial_pose.position.x - end.effect.x) < 1e-9
    assert stamps.to_seconds(end.end_stamp) > 1.25
    assert probe.clocks and probe.states
    ticks = [s.tick for s in probe.states]
    assert ticks == sorted(ticks) and probe.states[-1].trial_id == 1
    assert len(probe.states[-1].joint_names) == len(probe.states[-1].joint_positions) > 9
    assert probe.states[-1].header.frame_id == "world"
    assert sim.running(), "on_done defaults to idle"


def test_lockstep_advances_with_a_camera_that_echoes_camera_info(processes, rclpy_context):
    sim = start_sim(processes, lockstep_cameras="[0]", camera_timeout=5.0, seed=3)
    probe = Probe(rclpy_context, echo_viewpoint=0)
    assert spin_until(probe.executor, probe.ended, timeout=60), sim.log_tail()
    # In lockstep no tick is lost: every world state of the trial arrived, in order.
    assert [s.tick for s in probe.states] == list(range(1, 22))
    assert spin_until(probe.executor, lambda: "0 missing frames" in sim.log_tail(), timeout=10), sim.log_tail()
    # The node steps the physics ahead while it waits for the camera: the numbers are the trial runner's.
    (spec,) = schedule("single", "", ["push"], ["vertical_cylinder"], 1, 3)
    with trials.TrialRunner() as runner:
        expected = runner.run(spec)
    published = np.array([[getattr(s.gripper_pose.position, a) for a in "xyz"] for s in probe.states])
    assert np.array_equal(published, expected.hand)
    end = next(e for e in probe.events if e.event == TrialEvent.END)
    assert np.array_equal([end.effect.x, end.effect.y, end.effect.z], expected.effect)


def test_lockstep_on_detections_counts_depth_detections_only(processes, rclpy_context):
    sim = start_sim(processes, lockstep_cameras="[0]", lockstep_ack="detections", camera_timeout=5.0, on_done="exit")
    probe = Probe(rclpy_context, echo_viewpoint=0, echo_source="depth")
    assert spin_until(probe.executor, probe.ended, timeout=60), sim.log_tail()
    assert [s.tick for s in probe.states] == list(range(1, 22))
    assert sim.popen.wait(timeout=30) == 0 and "0 missing frames" in sim.log_tail(), sim.log_tail()
    probe.node.destroy_node()
    # Simulator-source detections do not depend on rendering: they acknowledge nothing.
    sim = start_sim(processes, lockstep_cameras="[0]", lockstep_ack="detections", camera_timeout=0.2, on_done="exit")
    probe = Probe(rclpy_context, echo_viewpoint=0, echo_source="sim")
    assert spin_until(probe.executor, probe.ended, timeout=60), sim.log_tail()
    assert sim.popen.wait(timeout=30) == 0 and "21 missing frames" in sim.log_tail(), sim.log_tail()


def test_lockstep_without_cameras_times_out_instead_of_hanging(processes, rclpy_context):
    sim = start_sim(processes, lockstep_cameras="[30]", camera_timeout=0.1, on_done="exit")
    probe = Probe(rclpy_context)
    assert spin_until(probe.executor, probe.ended, timeout=60), sim.log_tail()
    assert sim.popen.wait(timeout=30) == 0
    assert "21 missing frames" in sim.log_tail(), sim.log_tail()


def test_bad_parameter_exits_2_with_a_message(processes):
    sim = start_sim(processes, actions="[poke, wave]")
    assert sim.popen.wait(timeout=60) == 2
    assert "wave" in sim.log_tail() and "push, poke, move_away, bring_to_mouth" in sim.log_tail()


def test_shuffled_schedule_holds_the_same_trials_in_a_seeded_order():
    from af_sim.sim_node import schedule

    combos = (["push", "move_away"], ["sphere", "vertical_cylinder"])
    plain = schedule("multi", "fixed", *combos, 3, seed=5)
    shuffled = schedule("multi", "fixed", *combos, 3, seed=5, shuffle=True)
    assert shuffled == schedule("multi", "fixed", *combos, 3, seed=5, shuffle=True)
    assert shuffled != plain and sorted(shuffled, key=lambda spec: spec.seed) == plain
    assert [spec.action for spec in shuffled[:6]] != ["push"] * 6


def test_awaited_subscribers_hold_the_first_trial_until_they_match(processes, rclpy_context):
    sim = start_sim(
        processes, start_delay=2.0, realtime_factor=0.0, wait_for_topics="[/af/world_state]", wait_for_counts="[1]"
    )
    time.sleep(6.0)  # far past start-up: without a subscriber the sim must still be waiting
    probe = Probe(rclpy_context)
    assert spin_until(probe.executor, probe.ended, timeout=60), sim.log_tail()
    # The whole trial arrived, although the sim runs as fast as it can and the probe came late.
    assert [s.tick for s in probe.states] == list(range(1, 22)), sim.log_tail()


def test_awaited_subscribers_on_a_topic_the_sim_does_not_publish_exit_2(processes):
    sim = start_sim(processes, wait_for_topics="[/af/detections]", wait_for_counts="[1]")
    assert sim.popen.wait(timeout=60) == 2
    assert "bad parameter 'wait_for_topics'" in sim.log_tail(), sim.log_tail()
    assert "/af/detections" in sim.log_tail() and "/af/world_state" in sim.log_tail(), sim.log_tail()
