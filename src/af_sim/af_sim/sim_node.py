"""The simulation node: runs a schedule of trials and publishes every recorded sample and trial event.

Publishes (all stamped with simulation time, frame ``world``):

- ``/clock`` (rosgraph_msgs/Clock) at every tick and at each trial's end;
- ``/af/world_state`` (af_msgs/WorldState), ``/af/joint_states`` (sensor_msgs/JointState),
  ``/af/gripper_pose`` and ``/af/object_pose`` (geometry_msgs/PoseStamped) at every tick (one recorded
  sample: 16 Hz for push and poke, 10 Hz otherwise);
- ``/af/trial_events`` (af_msgs/TrialEvent, reliable, transient local, keep last 100): START before a
  trial's first tick, END with the ground truth (final pose, effect, grasped) after the object settled;
- ``/robot_description`` (std_msgs/String, transient local): the URDF of :func:`af_sim.robot.urdf`, once;
- ``/tf_static`` (tf2_msgs/TFMessage, transient local): ``world`` -> ``base_link`` and every fixed joint, once;
- ``/tf``: every revolute and prismatic joint (parent link -> child link) and ``world`` -> ``object`` at every
  tick, with the tick's stamp (:mod:`af_sim.tf_tree`; what robot_state_publisher would publish from the joints).

Simulation time runs on across trials: each trial starts where the previous one ended (settling included).

Lockstep contract (parameter ``lockstep_cameras``, viewpoints in degrees like ``[0, 30]``; empty = free run): after
publishing a tick whose WorldState has ``header.stamp`` S, the node waits until every listed viewpoint has
acknowledged S. With ``lockstep_ack`` ``camera_info`` (default) the acknowledgement is a ``sensor_msgs/CameraInfo``
on ``/af/observer_<k>/camera_info`` with ``header.stamp`` exactly S (a camera node publishes the CameraInfo of the
frame it rendered for a tick, after its images). With ``detections`` it is an ``af_msgs/Detection`` of stamp S
from a depth detector on ``/af/observer_<k>/detections`` (simulator-source detections acknowledge nothing): the
whole perception pipeline then runs in step, so a detector slower than its camera loses no frame.
If a viewpoint has not answered within ``camera_timeout`` seconds (wall time), its frame counts as missing
(logged, counted in ``missing_frames``) and the node goes on. The physics of the next tick (or, after a trial's
last tick, its settling) is computed right after a tick is published, so it runs while the cameras render
that tick; the results are the same as stepping after the acknowledgement. In free run the node publishes in
real time scaled by ``realtime_factor`` (0: as fast as possible).

Start: a message published before a subscription has matched is lost to it, so with ``wait_for_topics`` and
``wait_for_counts`` (``["/af/world_state", "/af/trial_events"]`` and ``[2, 3]``) the first trial waits until those
publishers have matched that many subscriptions, and then ``start_delay`` more seconds: the subscriber's side of a
match can come later, and a volatile subscription drops what was published before it. The launcher sets them from
the graph it starts. Parameters and topics: :mod:`af_sim.sim_declaration`.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import rclpy
from builtin_interfaces.msg import Time
from geometry_msgs.msg import Pose, PoseStamped
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import CameraInfo, JointState
from std_msgs.msg import String

from af_core import node as af_node
from af_core import stamps, topics
from af_core.tf import LATCHED_QOS, TF_QOS, transform_stamped
from af_msgs.msg import Detection, TrialEvent, WorldState
from af_sim import robot, tf_tree
from af_sim import trial as trials
from af_sim.sim_declaration import GRIPPER_POSE, OBJECT_POSE, SIM
from tf2_msgs.msg import TFMessage

EVENT_QOS = QoSProfile(
    depth=100,
    history=HistoryPolicy.KEEP_LAST,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)
STATE_QOS = QoSProfile(depth=50, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE)
POLL_PERIOD = 0.002
"""Seconds between checks whether the next tick is due (real time reached or all cameras answered)."""
WAIT_LOG_PERIOD = 10.0
"""Seconds between the warnings while the node waits for subscribers."""


def pose(position, orientation) -> Pose:
    """A Pose from a position (3,) and an x, y, z, w quaternion (4,)."""
    msg = Pose()
    msg.position.x, msg.position.y, msg.position.z = (float(v) for v in position)
    q = msg.orientation
    q.x, q.y, q.z, q.w = (float(v) for v in orientation)
    return msg


def study_subset(names: list[str], accepted: tuple[str, ...], what: str) -> list[str]:
    """``names``, each one of the study's (``accepted``); raises ``ValueError`` naming the others."""
    bad = [name for name in names if name not in accepted]
    if bad:
        raise ValueError(f"bad {what} {', '.join(bad)}: the study has {', '.join(accepted)}")
    return names


def schedule(
    study: str,
    setting: str,
    action_names: list[str],
    object_names: list[str],
    per_combination: int,
    seed: int,
    shuffle: bool = False,
) -> list[trials.TrialSpec]:
    """Every (action, object) combination ``per_combination`` times; trial ``k`` draws from seed ``seed + k``.

    ``shuffle`` runs the same trials in an order drawn from ``seed`` (a random sequence of actions for a live
    audience); each trial keeps its own draws, so a shuffled schedule holds exactly the unshuffled trials.
    """
    specs = []
    for action in action_names:
        for object_type in object_names:
            for _ in range(per_combination):
                specs.append(
                    trials.make_trial_spec(
                        action, object_type, study=study, setting=setting or None, seed=seed + len(specs)
                    )
                )
    if shuffle:
        specs = [specs[i] for i in np.random.default_rng(seed).permutation(len(specs))]
    return specs


@dataclass
class _Tick:
    """The tick awaiting camera acknowledgements."""

    stamp_ns: int
    waiting_since: float


class SimNode(Node):
    def __init__(self):
        super().__init__(SIM.node_name)
        values = af_node.declare_parameters(self, SIM)
        study, setting, seed = values["study"], values["setting"], values["seed"]
        self.first_trial_id, self.on_done = values["first_trial_id"], values["on_done"]
        self.ack = ack = values["lockstep_ack"]
        self.camera_timeout, self.realtime_factor = values["camera_timeout"], values["realtime_factor"]
        start_delay = values["start_delay"]
        if len(values["wait_for_topics"]) != len(values["wait_for_counts"]):
            raise ValueError(
                f"bad parameters 'wait_for_topics' {values['wait_for_topics']} and 'wait_for_counts' "
                f"{values['wait_for_counts']}: expected a count for each topic"
            )
        self.cameras = [topics.canonical_viewpoint(k) for k in values["lockstep_cameras"]]
        try:
            self.schedule = schedule(
                study,
                setting,
                study_subset(values["actions"], trials.STUDY_ACTIONS[study], "actions"),
                study_subset(values["objects"], trials.STUDY_OBJECTS[study], "objects"),
                values["trials_per_combination"],
                seed + self.first_trial_id - 1,
                values["shuffle"],
            )
        except trials.TrialInputError as error:
            raise ValueError(str(error)) from None

        self.clock_pub = self.create_publisher(Clock, topics.CLOCK, STATE_QOS)
        self.state_pub = self.create_publisher(WorldState, topics.relative(topics.WORLD_STATE), STATE_QOS)
        self.joint_pub = self.create_publisher(JointState, topics.relative(topics.JOINT_STATES), STATE_QOS)
        self.gripper_pub = self.create_publisher(PoseStamped, topics.relative(GRIPPER_POSE), STATE_QOS)
        self.object_pub = self.create_publisher(PoseStamped, topics.relative(OBJECT_POSE), STATE_QOS)
        self.event_pub = self.create_publisher(TrialEvent, topics.relative(topics.TRIAL_EVENTS), EVENT_QOS)
        self.tf_pub = self.create_publisher(TFMessage, topics.TF, TF_QOS)
        self.tf_static_pub = self.create_publisher(TFMessage, topics.TF_STATIC, LATCHED_QOS)
        self.description_pub = self.create_publisher(String, topics.ROBOT_DESCRIPTION, LATCHED_QOS)
        by_topic = {p.topic_name: p for p in (self.clock_pub, self.state_pub, self.joint_pub, self.gripper_pub)}
        by_topic.update({p.topic_name: p for p in (self.object_pub, self.event_pub, self.tf_pub)})
        by_topic.update({p.topic_name: p for p in (self.tf_static_pub, self.description_pub)})
        unknown = [t for t in values["wait_for_topics"] if t not in by_topic]
        if unknown:
            raise ValueError(
                f"bad parameter 'wait_for_topics': {unknown[0]} is not a topic this node publishes; "
                f"expected some of {', '.join(sorted(by_topic))}"
            )
        self.awaited = list(
            zip((by_topic[t] for t in values["wait_for_topics"]), values["wait_for_counts"], strict=True)
        )
        self.acknowledged: dict[int, set[int]] = {k: set() for k in self.cameras}
        for viewpoint in self.cameras:
            self.create_subscription(
                CameraInfo if ack == "camera_info" else Detection,
                topics.relative(topics.observer_topic(viewpoint, ack)),
                lambda msg, k=viewpoint: self._on_ack(k, msg),
                # Best effort matches the cameras' sensor-data QoS as well as reliable publishers.
                qos_profile_sensor_data,
            )

        self.runner = trials.TrialRunner()
        self.trial_index = 0
        self.execution: trials.TrialExecution | None = None
        self.prepared: trials.Sample | trials.TrialResult | None = None  # the next thing to publish
        self.trial_start = 0.0  # sim time of the current trial's first tick, s
        self.tick = 0
        self.missing_frames = 0
        self.pending: _Tick | None = None
        self.start_delay = start_delay
        self.created = time.monotonic()
        self.next_wait_log = WAIT_LOG_PERIOD
        self.wall_start: float | None = None if self.awaited else self.created + start_delay
        self.sim_time = 0.0
        self.finished = False
        self._publish_robot_model()
        mode = f"lockstep with cameras {self.cameras}" if self.cameras else "free run"
        self.get_logger().info(f"{len(self.schedule)} trials, {mode}")
        # The sim makes the clock: its own timer cannot wait for /clock (use_sim_time), so it runs on steady time.
        self.timer = af_node.steady_timer(self, POLL_PERIOD, self.on_timer)

    def _publish_robot_model(self) -> None:
        """The URDF on ``/robot_description`` and the transforms that never change on ``/tf_static``, both
        transient local so that Foxglove, RViz and the recorder get them whenever they join."""
        description = robot.urdf()
        self.tree = tf_tree.joints(description)
        self.description_pub.publish(String(data=description))
        now = stamps.from_seconds(self.sim_time)
        static = [
            tf_tree.Transform(tf_tree.WORLD_FRAME, tf_tree.root_link(self.tree), np.zeros(3), np.array([0.0, 0, 0, 1]))
        ]
        static += tf_tree.joint_transforms(self.tree, self.runner.world.link_poses(), moving=False)
        self.tf_static_pub.publish(TFMessage(transforms=[_transform(t, now) for t in static]))

    def _on_ack(self, viewpoint: int, msg: CameraInfo | Detection) -> None:
        if getattr(msg, "source", "depth") != "sim":
            self.acknowledged[viewpoint].add(stamps.to_ns(msg.header.stamp))

    def destroy_node(self):
        self.runner.close()
        return super().destroy_node()

    def on_timer(self) -> None:
        if self.wall_start is None and not self._subscribers_matched():
            return
        if self.finished or time.monotonic() < self.wall_start or not self._tick_due():
            return
        self._advance()

    def _subscribers_matched(self) -> bool:
        """Publishing before a subscription has matched loses the message: wait for the awaited ones."""
        counts = [(p.topic_name, p.get_subscription_count(), n) for p, n in self.awaited]
        short = [(topic, have, need) for topic, have, need in counts if have < need]
        if not short:
            self.wall_start = time.monotonic() + self.start_delay
            return True
        waited = time.monotonic() - self.created
        if waited >= self.next_wait_log:
            self.next_wait_log += WAIT_LOG_PERIOD
            missing = ", ".join(f"{topic} {have}/{need}" for topic, have, need in short)
            self.get_logger().warning(f"waited {waited:.0f} s for subscribers: {missing}")
        return False

    def _tick_due(self) -> bool:
        if self.pending is not None:
            if all(self.pending.stamp_ns in acks for acks in self.acknowledged.values()):
                for acks in self.acknowledged.values():
                    acks.clear()
                self.pending = None
                return True
            if time.monotonic() - self.pending.waiting_since < self.camera_timeout:
                return False
            missing = [k for k, acks in self.acknowledged.items() if self.pending.stamp_ns not in acks]
            self.missing_frames += len(missing)
            self.get_logger().warning(
                f"tick {self.tick}: no {self.ack} from viewpoints {missing} within {self.camera_timeout} s "
                f"({self.missing_frames} missing frames so far)"
            )
            for acks in self.acknowledged.values():
                acks.clear()
            self.pending = None
            return True
        if self.cameras or self.realtime_factor == 0:
            return True
        return time.monotonic() - self.wall_start >= self._next_time() / self.realtime_factor

    def _next_time(self) -> float:
        """Simulation time of the next thing to publish: a tick, a trial's END (after settling) or a START."""
        if self.execution is None:
            return self.sim_time
        if isinstance(self.prepared, trials.TrialResult):
            return self.trial_start + self.prepared.duration
        return self.trial_start + self.prepared.time

    def _prepare(self) -> None:
        """Compute what comes after the tick just published: the next sample, or the settled result after the
        last one. In lockstep this physics runs while the cameras render the published tick."""
        sample = self.execution.step()
        self.prepared = sample if sample is not None else self.execution.finish()

    def _advance(self) -> None:
        if self.execution is None:
            if self.trial_index >= len(self.schedule):
                self._done()
                return
            spec = self.schedule[self.trial_index]
            self.execution = self.runner.start(spec)
            self.trial_start = self.sim_time
            self.event_pub.publish(self._event(TrialEvent.START, spec))
            self._prepare()
        item = self.prepared
        if isinstance(item, trials.TrialResult):
            self.sim_time = self.trial_start + item.duration
            self.clock_pub.publish(Clock(clock=stamps.from_seconds(self.sim_time)))
            self.event_pub.publish(self._event(TrialEvent.END, item.spec, item))
            self.execution = self.prepared = None
            self.trial_index += 1
            return
        self.sim_time = self.trial_start + item.time
        self.tick += 1
        self._publish_sample(item)
        if self.cameras:
            self.pending = _Tick(stamps.seconds_to_ns(self.sim_time), time.monotonic())
        self._prepare()

    def _publish_sample(self, sample: trials.Sample) -> None:
        now = stamps.from_seconds(self.sim_time)
        spec = self.execution.spec
        names = list(self.runner.world.joint_names)
        self.clock_pub.publish(Clock(clock=now))
        state = WorldState(
            tick=self.tick,
            trial_id=self.first_trial_id + self.trial_index,
            object_type=spec.object_type,
            joint_names=names,
            joint_positions=[float(v) for v in sample.joint_positions],
            object_pose=pose(sample.object_position, sample.object_orientation),
            gripper_pose=pose(sample.hand_position, sample.hand_orientation),
        )
        state.header.stamp, state.header.frame_id = now, "world"
        self.state_pub.publish(state)
        joints = JointState(name=names, position=state.joint_positions)
        joints.header = state.header
        self.joint_pub.publish(joints)
        for publisher, value in ((self.gripper_pub, state.gripper_pose), (self.object_pub, state.object_pose)):
            msg = PoseStamped(pose=value)
            msg.header = state.header
            publisher.publish(msg)
        moving = tf_tree.joint_transforms(self.tree, sample.link_poses, moving=True)
        moving.append(
            tf_tree.Transform(
                tf_tree.WORLD_FRAME, tf_tree.OBJECT_FRAME, sample.object_position, sample.object_orientation
            )
        )
        self.tf_pub.publish(TFMessage(transforms=[_transform(t, now) for t in moving]))

    def _event(self, kind: int, spec: trials.TrialSpec, result: trials.TrialResult | None = None) -> TrialEvent:
        initial = pose(spec.object_position, (0.0, 0.0, 0.0, 1.0))
        if result is not None:
            initial = pose(result.object_initial, result.object_orientations[0])
        event = TrialEvent(
            event=kind,
            trial_id=self.first_trial_id + self.trial_index,
            study=spec.study,
            setting=spec.setting,
            action=spec.action,
            object_type=spec.object_type,
            action_angle_deg=spec.angle_deg,
            seed=spec.seed,
            sample_period=spec.sample_period,
            start_stamp=stamps.from_seconds(self.trial_start),
            object_initial_pose=initial,
            object_final_pose=initial,
        )
        event.header.stamp, event.header.frame_id = stamps.from_seconds(self.sim_time), "world"
        if result is not None:
            event.end_stamp = stamps.from_seconds(self.sim_time)
            event.object_final_pose = pose(result.object_final, result.object_final_orientation)
            event.effect.x, event.effect.y, event.effect.z = (float(v) for v in result.effect)
            event.grasped = bool(result.grasped)
        return event

    def _done(self) -> None:
        self.finished = True
        self.get_logger().info(
            f"schedule done: {len(self.schedule)} trials, {self.tick} ticks, {self.missing_frames} missing frames"
        )
        if self.on_done == "exit":
            self.timer.cancel()
            # Give reliable subscribers a moment to take the last END before the process ends.
            time.sleep(1.0)
            rclpy.try_shutdown(context=self.context)


def _transform(value: tf_tree.Transform, when: Time):
    return transform_stamped(value.parent, value.child, value.translation, value.rotation, when)


def main() -> int:
    return af_node.run(SimNode)


if __name__ == "__main__":
    raise SystemExit(main())
