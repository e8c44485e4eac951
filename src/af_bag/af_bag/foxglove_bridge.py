"""The Foxglove bridge node: serves the running graph to the Foxglove app over Foxglove's WebSocket protocol.

Topics are chosen by name pattern (default: everything under /af/, /tf, /tf_static, /robot_description, camera
images included) and discovered from the graph every ``discovery_period`` seconds, as the recorder does. Each
becomes a Foxglove channel with ``message_encoding: cdr`` and a ``ros2msg`` schema holding the type's full
definition (the same text a bag's schema holds), so the app decodes ``af_msgs`` without a ROS installation.
Messages are forwarded as the CDR bytes received (``raw=True``), with the node's clock as log time (the sim
time with ``use_sim_time``, like the header stamps). The latched topics (transient local: /tf_static,
/robot_description) are sent again to a client that subscribes after they arrived.

The server binds ``host`` (default 127.0.0.1: only this machine; another address is the user's choice and
exposes the graph to whoever reaches it) on ``port`` (default 8765, Foxglove's own; 0: any free port, logged).

Run: ``af up --foxglove [PORT]`` starts it with the graph; alone:
``.venv/lib/af_bag/foxglove_bridge --ros-args -p port:=8765``; then open ``ws://127.0.0.1:8765`` in Foxglove
(Open connection > Foxglove WebSocket) and load ``docs/foxglove-layout.json``.
"""

from __future__ import annotations

import threading
from collections.abc import Sequence
from typing import Any

from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy

from af_bag import qos
from af_bag.errors import BagError
from af_bag.foxglove_declaration import FOXGLOVE, chooser
from af_bag.schema import message_class, message_definition, type_hash
from af_core import names
from af_core.node import declare_parameters, run, steady_timer

TICK_S = 0.2
"""Seconds between the server's time broadcasts (and the re-sending of latched topics to new subscribers)."""
DEPTH = 10
"""Subscription history per topic: a viewer wants the newest, not every message."""


class FoxgloveBridge(Node):
    def __init__(self, overrides: Sequence[Parameter] = ()):
        super().__init__(FOXGLOVE.node_name, parameter_overrides=list(overrides))
        values = declare_parameters(self, FOXGLOVE)
        host, port, self.include = values["host"], values["port"], values["topics"]
        import foxglove

        self._foxglove = foxglove
        self._wanted = chooser(values, self.get_namespace())
        self.include = names.resolve_patterns(self.include, self.get_namespace())  # as it is served, for the log
        self._served: dict[str, Any] = {}
        self._subscribed: dict[str, Any] = {}
        self._skipped: set[str] = set()
        self._latched: dict[str, list[bytes]] = {}  # transient-local topics: what a late client still gets
        self._resend: set[str] = set()
        self._lock = threading.Lock()  # on_subscribe runs on the server's thread
        try:
            self.server = foxglove.start_server(
                name="af mirror",
                host=host,
                port=port,
                capabilities=[foxglove.Capability.Time],
                server_listener=_listener(self),
            )
        except Exception as error:  # the SDK raises its own error for a port in use or an address not here
            raise ValueError(f"cannot serve Foxglove on {host}:{port}: {error}") from None
        self.get_logger().info(f"Foxglove WebSocket server on ws://{host}:{self.server.port} serving {self.include!r}")
        self.discover()
        steady_timer(self, values["discovery_period"], self.discover)
        steady_timer(self, TICK_S, self._tick)

    def discover(self) -> None:
        """Advertise and subscribe every new matching topic that has a publisher (its QoS decides ours)."""
        for name, types in self.get_topic_names_and_types():
            if name in self._subscribed or name in self._skipped or not self._wanted(name, types[0]):
                continue
            if len(types) != 1:
                self._skip(name, f"it has several types {types}")
                continue
            offered = [p.qos_profile for p in self.get_publishers_info_by_topic(name)]
            if not offered:
                continue
            try:
                msg_type = message_class(types[0])
                schema = self._foxglove.Schema(
                    name=types[0], encoding="ros2msg", data=message_definition(types[0]).encode()
                )
            except BagError as error:
                self._skip(name, str(error))
                continue
            latched = all(p.durability == DurabilityPolicy.TRANSIENT_LOCAL for p in offered)
            metadata = {"topic_type_hash": type_hash(types[0])}
            self._served[name] = self._foxglove.Channel(name, message_encoding="cdr", schema=schema, metadata=metadata)
            if latched:
                self._latched[name] = []
            self._subscribed[name] = self.create_subscription(
                msg_type, name, self._callback_for(name), qos.recording_profile(offered, DEPTH), raw=True
            )
            self.get_logger().info(f"serving {name} [{types[0]}]")

    def _callback_for(self, topic: str):
        channel = self._served[topic]
        latched = self._latched.get(topic)
        clock = self.get_clock()

        def callback(data: bytes) -> None:
            if latched is not None:
                with self._lock:
                    latched.append(data)  # one message per publisher: a few, never a stream
            if channel.has_sinks():
                channel.log(data, log_time=clock.now().nanoseconds)

        return callback

    def on_subscribe(self, topic: str) -> None:
        with self._lock:
            if topic in self._latched:
                self._resend.add(topic)

    def _tick(self) -> None:
        """Tell the clients the graph's time (Foxglove's current time: the sim time with ``use_sim_time``) and
        send the latched topics to their new subscribers."""
        now = self.get_clock().now().nanoseconds
        self.server.broadcast_time(now)
        with self._lock:
            pending = [(topic, list(self._latched[topic])) for topic in self._resend]
            self._resend.clear()
        for topic, messages in pending:
            for data in messages:
                self._served[topic].log(data, log_time=now)

    def _skip(self, name: str, why: str) -> None:
        self._skipped.add(name)
        self.get_logger().warn(f"not serving {name}: {why}")

    def destroy_node(self) -> None:
        self.server.stop()
        super().destroy_node()


def _listener(bridge: FoxgloveBridge) -> Any:
    """Foxglove server callbacks (on the server's thread): a new subscriber of a latched topic gets it again.
    The SDK calls every method of its ``ServerListener`` protocol, so the listener derives from it."""
    from foxglove.websocket import ServerListener

    class Listener(ServerListener):
        def on_subscribe(self, client: Any, channel: Any) -> None:
            bridge.on_subscribe(channel.topic)

    return Listener()


def main(args: Sequence[str] | None = None) -> int:
    return run(FoxgloveBridge, args)


if __name__ == "__main__":
    raise SystemExit(main())
