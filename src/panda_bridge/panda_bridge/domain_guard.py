"""One arm per ROS domain: a bridge refuses to start where another bridge already claims the arm.

Two graphs on one ROS_DOMAIN_ID share every name: a second graph's resets and skills would reach
the first graph's arm, and both would report success. So every bridge, from its first moment,
holds a *claim* on `~/alive`: one latched message (reliable, transient local) saying who it is
and when it started. Before a bridge offers its own action, it listens there.

Whether another bridge is alive must be told by something a dead process cannot fake and a busy
live one cannot miss. A request to the other bridge's action (what this guard did first) is
answered by that bridge's Python executor, which a loaded machine or a long callback keeps from
answering for seconds: a live bridge was taken for a dead one that way. The latched claim is sent
to a new reader from the writer's history by Fast DDS's own threads, whatever the process's Python
is doing (seen with the other bridge's main thread busy for the whole check); a killed process
sends nothing. Its participant may still be listed for a while (until its lease runs out, 20 s
with Fast DDS's defaults): a listed claim that sends nothing is that leftover.

DDS liveliness (a lease on the claim's writer, the reader's alive count) was tried as the sign of
life and dropped: with the Jazzy wheels' Fast DDS, a reader in a process whose Python had been
busy saw the other, idle bridge's writer lose liveliness, and its own.

Two bridges that start together see each other's claims: the one that started later gives way,
so one of them starts, never both.
"""
from __future__ import annotations

import dataclasses
import os
import socket
import time

import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import String

CLAIM_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)


@dataclasses.dataclass(frozen=True, order=True)
class Claim:
    """Who claims the arm: ordered by start time, so the earlier of two bridges keeps it."""
    started_ns: int
    host: str
    pid: int

    def text(self) -> str:
        return f'{self.host} {self.pid} {self.started_ns}'

    @classmethod
    def parse(cls, text: str) -> Claim | None:
        parts = text.split()
        if len(parts) != 3 or not parts[1].isdigit() or not parts[2].isdigit():
            return None   # not a bridge's claim: ignored
        return cls(int(parts[2]), parts[0], int(parts[1]))

    def describe(self) -> str:
        return f'pid {self.pid} on {self.host}, started {time.strftime("%H:%M:%S", time.localtime(self.started_ns / 1e9))}'


class ArmClaim:
    """This bridge's claim on the domain's arm, published at once and kept for the node's life."""

    def __init__(self, node: Node, topic: str = '~/alive') -> None:
        self.node = node
        self.topic = node.resolve_topic_name(topic)
        self.mine = Claim(time.time_ns(), socket.gethostname(), os.getpid())
        self._pub = node.create_publisher(String, self.topic, CLAIM_QOS)
        self._pub.publish(String(data=self.mine.text()))

    def earlier_claim(self, *, since: float, discovery_s: float = 8.0, silent_s: float = 8.0) -> Claim | bool | None:
        """Another live bridge that claimed the arm before this one: its Claim. False: another
        claim is listed but sent nothing for `silent_s` (a dead process's leftover). None: no other
        claim `discovery_s` after `since` (time.monotonic() when the node was created: discovery of
        the peers already there runs in the background meanwhile, while the backend is built; a
        participant whose start-up announcements are missed is seen at its next one, 3 s later).
        A later bridge's claim is not waited for: that bridge gives way to this one."""
        probe = rclpy.create_node(f'{self.node.get_name()}_claim_probe', context=self.node.context,
                                  start_parameter_services=False, enable_rosout=False)
        executor = SingleThreadedExecutor(context=self.node.context)
        received: list[Claim] = []

        def on_claim(msg: String) -> None:
            claim = Claim.parse(msg.data)
            if claim is not None and claim != self.mine:
                received.append(claim)
        try:
            executor.add_node(probe)
            probe.create_subscription(String, self.topic, on_claim, CLAIM_QOS)
            silent_since: float | None = None
            while True:
                executor.spin_once(timeout_sec=0.05)
                earlier = [c for c in received if c < self.mine]
                if earlier:   # sent from a live writer's history: that bridge is alive
                    return min(earlier)
                now = time.monotonic()
                # a claim listed on the domain that has sent nothing (this bridge's own is listed too)
                if self.node.count_publishers(self.topic) - 1 > len(set(received)):
                    silent_since = now if silent_since is None else silent_since
                else:
                    silent_since = None
                if now < since + discovery_s:
                    continue
                if silent_since is None:
                    return None
                if now >= silent_since + silent_s:
                    return False
        finally:
            executor.shutdown()
            probe.destroy_node()
