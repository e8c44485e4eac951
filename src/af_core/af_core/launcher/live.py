"""The live view of a running graph: what it shows (:class:`LiveState`) and the launcher's own rclpy node that
gathers it and counts subscribers for readiness (:class:`LiveWatch`)."""

from __future__ import annotations

import time
from collections import defaultdict
from dataclasses import dataclass, field

from af_core import topics
from af_core.launcher.graph import WATCH_NODE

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
    final: dict[tuple[int, str, int], tuple[int, bool]] = field(default_factory=dict)
    """Per (viewpoint, frame kind, trial) the samples seen by its prediction from the most samples and whether it
    was right: what the running accuracy counts (an early prediction is refined by the next)."""
    seen: set[tuple[int, str, int, int]] = field(default_factory=set)
    shared: set[str] = field(default_factory=set)
    """Frame kinds predicted twice for the same trial, observer and samples seen: two models of one frame share a
    column."""

    def on_prediction(
        self, viewpoint: int, trial_id: int, frame: str, action: str, confidence: float, samples: int = 0
    ) -> None:
        """A prediction from ``samples`` window samples (``Prediction.samples_seen``): the newest is shown."""
        key = (viewpoint, frame, trial_id, samples)
        if key in self.seen:
            self.shared.add(frame)
            return  # counted once: the column cannot tell two models of one frame apart
        self.seen.add(key)
        true = self.truth.get(trial_id, "?")
        self.last[(viewpoint, frame)] = (trial_id, action, confidence, true)
        best = self.final.get((viewpoint, frame, trial_id))
        if true != "?" and (best is None or samples > best[0]):
            self.final[(viewpoint, frame, trial_id)] = (samples, true == action)

    def counted(self, key: tuple[int, str]) -> tuple[int, int]:
        """Right and all trials the running accuracy of (viewpoint, frame kind) counts."""
        verdicts = [right for (v, f, _), (_, right) in self.final.items() if (v, f) == key]
        return sum(verdicts), len(verdicts)

    def frames(self) -> list[str]:
        """The frame kinds predicted so far, AF first."""
        kinds = {frame for _, frame in self.last}
        return sorted(kinds, key=lambda k: (FRAME_ORDER.index(k) if k in FRAME_ORDER else len(FRAME_ORDER), k))

    def _accuracy(self, key: tuple[int, str]) -> str:
        correct, total = self.counted(key)
        return f"{correct / total:.2f} ({correct}/{total})" if total else "-"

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

    def __init__(self, viewpoints: list[int], predictions: bool, domain: int, ros_arguments: list[str] | None = None):
        """``domain``: the graph's ROS domain; ``ros_arguments``: its namespace and remapping rules (``-r ...``),
        so that the watch's relative topic names land where the graph's nodes publish."""
        import rclpy
        import rclpy.executors
        from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
        from rclpy.signals import SignalHandlerOptions

        from af_msgs.msg import FrameWindow, Prediction, TrialEvent

        self.context = rclpy.Context()
        args = ["af_launcher", "--ros-args", *ros_arguments] if ros_arguments else []
        rclpy.init(args=args, context=self.context, domain_id=domain, signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node(WATCH_NODE, context=self.context)
        self.executor = rclpy.executors.SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.state = LiveState(viewpoints, predictions)
        self.first_prediction: float | None = None
        self.first_window: float | None = None
        latched = QoSProfile(
            depth=100, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL
        )
        reliable = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
        self.node.create_subscription(TrialEvent, topics.relative(topics.TRIAL_EVENTS), self._on_event, latched)
        for k in viewpoints:
            self.node.create_subscription(
                FrameWindow,
                topics.relative(topics.observer_topic(k, "window")),
                lambda m, k=k: self._on_window(k, m),
                reliable,
            )
            if predictions:
                self.node.create_subscription(
                    Prediction,
                    topics.relative(topics.observer_topic(k, "prediction")),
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
        self.state.on_prediction(
            viewpoint, int(msg.trial_id), msg.frame_kind, msg.action, float(msg.confidence), int(msg.samples_seen)
        )

    def subscribers(self, topic: str, nodes: frozenset[str]) -> int:
        """Subscriptions to ``topic`` of the nodes named ``nodes`` and of this watch node: another program's
        subscriber (a probe, a user's tool) must not make the graph look ready before its own nodes are."""
        ours, namespace = nodes | {self.node.get_name()}, self.node.get_namespace()
        infos = self.node.get_subscriptions_info_by_topic(topic)
        # A node of the same name in another namespace (another graph, /robot2) is not ours either.
        return sum(info.node_name in ours and info.node_namespace == namespace for info in infos)

    def spin(self, seconds: float) -> None:
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=min(0.05, max(0.0, deadline - time.monotonic())))

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        self.context.try_shutdown()
