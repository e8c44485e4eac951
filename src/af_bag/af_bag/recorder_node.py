"""The recorder node: records topics of the running graph into a rosbag2-compatible mcap bag.

Topics are chosen by name pattern (default: everything under /af/ except images, and /tf, /tf_static,
/robot_description, /clock, /diagnostics) and discovered from the graph
every ``discovery_period`` seconds; each is subscribed with the QoS its publishers offer (reliable and
transient-local where they all are, so latched trial events arrive) and ``raw=True``: callbacks only queue the
serialized bytes for the writer thread. SIGINT and SIGTERM finish the bag (summary, index, metadata.yaml). A
write that fails (a full disk) stops the recording: what reached the disk is completed into a valid bag where
that can still be written, and the process exits 1.

Run: ``af record`` or ``ros2 run af_bag recorder_node --ros-args -p output:=bags/run1``.
"""

from __future__ import annotations

from collections.abc import Sequence
from datetime import datetime
from typing import Any

from rclpy.node import Node
from rclpy.parameter import Parameter

from af_bag import qos
from af_bag.errors import BagError
from af_bag.info import TRIAL_EVENT_TYPE
from af_bag.recorder_declaration import IMAGE_TYPES, RECORDER, chooser
from af_bag.recording import Recording, RecordingSummary
from af_bag.schema import message_class
from af_bag.writer import BagWriter
from af_core import names
from af_core import topics as af_topics
from af_core.node import declare_parameters, run, steady_timer


def default_output() -> str:
    """``af_YYYY_MM_DD-HH_MM_SS`` in the current directory, like rosbag2's default name."""
    return datetime.now().strftime("af_%Y_%m_%d-%H_%M_%S")


def trial_start_detector(trial_topic: str):
    """A predicate telling whether a serialized message on ``trial_topic`` is a TrialEvent START."""
    from rclpy.serialization import deserialize_message

    from af_msgs.msg import TrialEvent

    def is_trial_start(topic: str, data: bytes) -> bool:
        return topic == trial_topic and deserialize_message(data, TrialEvent).event == TrialEvent.START

    return is_trial_start


class RecorderNode(Node):
    def __init__(self, overrides: Sequence[Parameter] = ()):
        super().__init__(RECORDER.node_name, parameter_overrides=list(overrides))
        values = declare_parameters(self, RECORDER)
        self.output, self.include, self.exclude = values["output"], values["topics"], values["exclude"]
        self.images, self.depth, self.take_batch = values["images"], values["depth"], values["take_batch"]
        self.image_trials = values["image_trials"] if self.images else 0
        max_bag_mb, chunk_kb, queue_mb = values["max_bag_size_mb"], values["chunk_size_kb"], values["max_queue_mb"]
        flush_period, split_on_trial = values["flush_period"], values["split_on_trial"]
        period, duration = values["discovery_period"], values["duration"]

        # Relative patterns are in the node's namespace; the bag's metadata and the log say what they resolved to.
        self.include = names.resolve_patterns(self.include, self.get_namespace())
        self.exclude = names.resolve_patterns(self.exclude, self.get_namespace())
        self.output = self.output or default_output()
        self.trial_topic = self.resolve_topic_name(af_topics.relative(af_topics.TRIAL_EVENTS), only_expand=True)
        self._is_trial_start = trial_start_detector(self.trial_topic)
        writer = BagWriter(
            self.output,
            max_bag_size=int(max_bag_mb * 1e6),
            chunk_size=chunk_kb * 1024,
            custom_data={"recorder": "af_bag recorder_node", "topics": self.include, "exclude": self.exclude},
        )
        self.recording = Recording(
            writer,
            max_queue_bytes=int(queue_mb * 1e6),
            flush_period=flush_period,
            is_trial_start=self._is_trial_start if split_on_trial else None,
        )
        self.wanted = chooser(values, self.get_namespace())
        self._recorded: dict[str, Any] = {}
        self._image_topics: set[str] = set()
        self._images_done = False  # image_trials trials are recorded: no image topic is subscribed any more
        self._trial_starts = 0
        self._records: dict[str, Any] = {}  # topic -> its record function (the drain at the end of the images)
        if self.image_trials and not self.wanted(self.trial_topic, TRIAL_EVENT_TYPE):
            self.get_logger().warn(
                f"image_trials={self.image_trials}, but {self.trial_topic} is not recorded: the trials cannot be "
                "counted, so every trial's images are recorded"
            )
        self._publisher_counts: dict[str, int] = {}
        self._skipped: set[str] = set()
        self._reported_drops = 0
        self.summary: RecordingSummary | None = None
        self.exit_code = 0  # what the process exits with (af_core.node.run): 1 when the recording failed
        self.discover()
        steady_timer(self, period, self.discover)
        if duration > 0:
            steady_timer(self, duration, lambda: self.context.try_shutdown())
        self.get_logger().info(f"recording {self.include!r} into {self.output}")

    def discover(self) -> None:
        """Subscribe to every new matching topic that has a publisher (its QoS decides ours)."""
        for name in self._recorded:
            self._publisher_counts[name] = self.count_publishers(name)
        for name, types in self.get_topic_names_and_types():
            if name in self._recorded or name in self._skipped or not self.wanted(name, types[0]):
                continue
            if self._images_done and types[0] in IMAGE_TYPES:  # a camera that came (back) after image_trials
                continue
            if len(types) != 1:
                self._skip(name, f"it has several types {types}")
                continue
            publishers = self.get_publishers_info_by_topic(name)
            if not publishers:
                continue
            offered = [p.qos_profile for p in publishers]
            self._publisher_counts[name] = len(publishers)
            try:
                msg_type = message_class(types[0])
                self.recording.add_topic(name, types[0], qos.profiles_to_yaml(offered))
            except BagError as error:
                self._skip(name, str(error))
                continue
            if types[0] in IMAGE_TYPES:
                self._image_topics.add(name)
            self._recorded[name] = self.create_subscription(
                msg_type,
                name,
                self._callback_for(name),
                qos.recording_profile(offered, self.depth),
                raw=True,
                event_callbacks=self._events_for(name),
            )
            self.get_logger().info(f"recording {name} [{types[0]}]")
        self._report_drops()

    def _callback_for(self, topic: str):
        submit, report_lost = self.recording.submit, self.recording.report_lost
        last_sequence = [0]
        clock = self.get_clock()
        sim_time = self.get_parameter("use_sim_time").value

        counts_trials = topic == self.trial_topic and self.image_trials > 0

        def record(data: bytes, info: dict) -> None:
            if counts_trials:
                self._count_trial(data)
            sequence = info["publication_sequence_number"]
            # A reliable reader whose history overflows loses samples without any middleware event; with one
            # publisher, the gap in its sequence numbers is the count (several publishers interleave theirs).
            if last_sequence[0] and sequence > last_sequence[0] + 1 and self._publisher_counts[topic] == 1:
                report_lost(topic, sequence - last_sequence[0] - 1)
            last_sequence[0] = sequence
            # Log time is when the message arrived (rosbag2 logs receive time) on the node's clock: with use_sim_time
            # the sim's /clock, the time base of the header stamps; publish time is when it was sent (wall clock).
            received = clock.now().nanoseconds if sim_time else info["received_timestamp"]
            submit(topic, data, received, info["source_timestamp"], sequence)

        self._records[topic] = record

        def callback(data: bytes, info: dict) -> None:
            if topic not in self._recorded:  # an image taken after its subscription ended (image_trials)
                return
            record(data, info)
            # Take what else is already waiting on this topic: one executor round per message (wait set, task)
            # costs about ten times what recording it does, and bounds the rate the recorder takes.
            if not self.take_batch:
                return
            subscription = self._recorded[topic]
            with subscription.handle:
                for _ in range(self.take_batch):
                    taken = subscription.handle.take_message(subscription.msg_type, True)
                    if taken is None:
                        break
                    record(*taken)

        return callback

    def _count_trial(self, data: bytes) -> None:
        """Count a trial START; at the one past ``image_trials`` stop recording images (a malformed event is the
        writer's to count, not this one's)."""
        try:
            if not self._is_trial_start(self.trial_topic, data):
                return
        except Exception:  # bad CDR: the writer thread counts it as malformed
            return
        self._trial_starts += 1
        if self._trial_starts <= self.image_trials or self._images_done:
            return
        self._images_done = True
        for name in sorted(self._image_topics):
            # What already waits on the subscription is the last trial's (and at most a frame of the next): kept.
            subscription = self._recorded.pop(name)
            with subscription.handle:
                while (taken := subscription.handle.take_message(subscription.msg_type, True)) is not None:
                    self._records[name](*taken)
            self.destroy_subscription(subscription)
            self._skipped.add(name)
        self.get_logger().info(
            f"recorded the images of the first {self.image_trials} trial(s): no more images "
            f"({len(self._image_topics)} topics)"
        )

    def _events_for(self, topic: str):
        from rclpy.event_handler import SubscriptionEventCallbacks

        return SubscriptionEventCallbacks(
            message_lost=lambda event: self.recording.report_lost(topic, event.total_count_change)
        )

    def _skip(self, name: str, why: str) -> None:
        self._skipped.add(name)
        self.get_logger().warn(f"not recording {name}: {why}")

    def _report_drops(self) -> None:
        dropped = sum(self.recording.buffer.dropped.values()) + sum(self.recording.lost_in_transport.values())
        if dropped > self._reported_drops:
            self.get_logger().warn(f"{dropped} messages dropped so far (writer queue full or lost before the recorder)")
            self._reported_drops = dropped
        if self.recording.error:  # the disk is full or the file gone: a recording that failed ends now
            self.get_logger().error(f"{self.recording.error}; stopping")
            self.context.try_shutdown()

    def destroy_node(self) -> None:
        """Finish the bag before the node goes: this runs on SIGINT, SIGTERM and at the end of ``duration``."""
        if self.summary is None:
            for subscription in self._recorded.values():
                self.destroy_subscription(subscription)
            self.summary = self.recording.stop()
            print(format_summary(self.output, self.summary), flush=True)
            self.exit_code = 1 if self.summary.failed else 0
        super().destroy_node()


def format_summary(bag_dir: str, summary: RecordingSummary) -> str:
    """The lines printed when a recording ends: counts per topic and every kind of loss."""
    lines = [f"bag {bag_dir}: {summary.recorded} messages in {len(summary.metadata.files)} file(s)"]
    for topic in summary.metadata.topics:
        name = topic.name
        losses = summary.dropped[name] + summary.lost_in_transport[name] + summary.malformed[name]
        lost = f", {losses} dropped" if losses else ""
        lines.append(f"  {name} [{topic.type}]: {topic.message_count}{lost}")
    dropped, lost = sum(summary.dropped.values()), sum(summary.lost_in_transport.values())
    why = "writer queue full, or not on disk after the write failed" if summary.failed else "writer queue full"
    lines.append(f"dropped ({why}): {dropped}; lost before the recorder (sequence gaps): {lost}")
    if summary.malformed:
        lines.append(f"dropped (malformed, not written): {sum(summary.malformed.values())}")
    if summary.error:
        lines.append(f"error: {summary.error}")
    return "\n".join(lines)


def main(args: Sequence[str] | None = None) -> int:
    return run(RecorderNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
