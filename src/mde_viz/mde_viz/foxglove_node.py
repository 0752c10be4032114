"""`foxglove` node: the graph's topics over the Foxglove WebSocket protocol (foxglove-sdk).

Every topic of the graph (but `exclude_topics`) is advertised as a channel with encoding `cdr` and
its ROS 2 schema (`ros2msg`, the installed .msg definitions: ros2msg.py), so Foxglove decodes
images, camera info, markers, frames, world states, transitions and the planner's feedback as they
are. A topic is subscribed on the ROS side only while some client subscribes to its channel, and
the CDR bytes go through as they are (raw subscriptions: nothing is deserialised). With no client
connected the node only looks for new topics every `discovery_period_s`.

Parameters: `host` (default 127.0.0.1: only this machine), `port` (8765; 0 picks a free one, logged),
`exclude_topics`, `discovery_period_s`. A port already in use is logged as an error and the node
goes on without a server (the rest of the graph does not depend on it).
"""
from __future__ import annotations

import threading
import time
from typing import Any

import foxglove
from foxglove import Channel, Schema
from foxglove.websocket import ServerListener
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

from .ros2msg import SchemaError, schema_text


def _import_type(type_name: str) -> Any:
    """The rclpy message class of 'pkg/msg/Name' (or 'pkg/action/Name_FeedbackMessage')."""
    import importlib
    pkg, kind, name = type_name.split('/')
    module = importlib.import_module(f'{pkg}.{kind}')
    if kind == 'action' and '_' in name:
        action, part = name.split('_', 1)
        return getattr(getattr(module, action).Impl, part)
    return getattr(module, name)


class _Listener(ServerListener):
    """Counts the clients of each channel; the ROS side follows in the executor (a guard condition)."""

    def __init__(self, node: FoxgloveNode) -> None:
        self.node = node

    def on_subscribe(self, client: Any, channel: Any) -> None:
        self.node.client_subscribed(channel.topic, +1)

    def on_unsubscribe(self, client: Any, channel: Any) -> None:
        self.node.client_subscribed(channel.topic, -1)


class FoxgloveNode(Node):
    def __init__(self) -> None:
        super().__init__('foxglove')
        p = self.declare_parameter
        self.host = str(p('host', '127.0.0.1').value)
        self.port = int(p('port', 8765).value)
        self.exclude = set(p('exclude_topics', ['/parameter_events', '/rosout']).value)
        period = float(p('discovery_period_s', 2.0).value)
        self.lock = threading.Lock()
        self.channels: dict[str, Channel] = {}
        self.types: dict[str, str] = {}
        self.watchers: dict[str, int] = {}      # topic -> subscribed clients
        self.subs: dict[str, Any] = {}         # topic -> raw ROS subscription
        self.latched: dict[str, bytes] = {}    # last message of a transient-local topic, for late clients
        self.forwarded = 0
        self.refused: set[str] = set()
        self.server = None
        self.wake = self.create_guard_condition(self.sync_subscriptions)
        try:
            self.server = foxglove.start_server(name='mde', host=self.host, port=self.port,
                                                server_listener=_Listener(self))
        except Exception as exc:
            self.get_logger().warn(f'cannot start the Foxglove server on {self.host}:{self.port}: {exc} '
                                    '(is the port taken? set the parameter `port`): going on without it')
            return
        self.get_logger().info(f'Foxglove WebSocket server on ws://{self.host}:{self.server.port}')
        self.discover()
        self.create_timer(period, self.discover)

    # --- channels -------------------------------------------------------------------------------
    def discover(self) -> None:
        for topic, types in self.get_topic_names_and_types():
            if topic in self.channels or topic in self.exclude or topic in self.refused or not types:
                continue
            type_name = types[0]
            try:
                text = schema_text(type_name)
                _import_type(type_name)
            except (SchemaError, ImportError, AttributeError, ValueError) as exc:
                self.refused.add(topic)
                self.get_logger().warn(f'not serving {topic} ({type_name}): {exc}')
                continue
            self.types[topic] = type_name
            self.channels[topic] = Channel(topic, message_encoding='cdr',
                                           schema=Schema(name=type_name, encoding='ros2msg', data=text.encode()))

    def client_subscribed(self, topic: str, delta: int) -> None:
        """Called from the server's thread."""
        with self.lock:
            self.watchers[topic] = max(0, self.watchers.get(topic, 0) + delta)
        self.wake.trigger()

    def sync_subscriptions(self) -> None:
        with self.lock:
            wanted = {t for t, n in self.watchers.items() if n > 0}
        for topic in wanted - set(self.subs):
            self.subs[topic] = self.create_subscription(_import_type(self.types[topic]), topic,
                                                        lambda data, t=topic: self.forward(t, data),
                                                        self._qos(topic), raw=True)
        for topic in wanted & set(self.subs):
            cached = self.latched.get(topic)
            if cached is not None:   # a client that came after the latched message
                self.channels[topic].log(cached, log_time=time.time_ns())
        for topic in set(self.subs) - wanted:
            self.destroy_subscription(self.subs.pop(topic))

    def _qos(self, topic: str) -> QoSProfile:
        """What the publishers offer: best effort if any is, transient local if all are (latched)."""
        pubs = self.get_publishers_info_by_topic(topic)
        best_effort = any(i.qos_profile.reliability == ReliabilityPolicy.BEST_EFFORT for i in pubs)
        latched = bool(pubs) and all(i.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL for i in pubs)
        return QoSProfile(depth=1 if latched else 5,
                          reliability=ReliabilityPolicy.BEST_EFFORT if best_effort else ReliabilityPolicy.RELIABLE,
                          durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)

    def forward(self, topic: str, data: bytes) -> None:
        channel = self.channels.get(topic)
        if channel is None:
            return
        sub = self.subs.get(topic)
        if sub is not None and sub.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL:
            self.latched[topic] = data
        channel.log(data, log_time=time.time_ns())
        self.forwarded += 1

    def close(self) -> None:
        if self.server is not None:
            self.server.stop()
            self.server = None


def main() -> int:
    from mde_core.ros_runtime import run
    return run(FoxgloveNode, threads=2)
