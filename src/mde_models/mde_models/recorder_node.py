"""Transition recorder node: `/mde/transitions` into a rosbag2 directory with MCAP storage.

Parameters: `bag_dir` (where bags go, default `bags`), `bag_name` (default
`transitions_<UTC time>`), `topic`. Each message is written as it arrives, as the serialized
bytes that came over DDS, and is on disk before the next one is taken (`bags.TransitionBagWriter`
closes a chunk per message): a recorder killed with SIGKILL loses at most the message it was
writing, and `mde_models.bags.repair_bag` (or `./mde train --repair`) closes the bag afterwards.
A clean stop (SIGINT/SIGTERM) closes it itself.
"""
from __future__ import annotations

import datetime
import pathlib
import threading

from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

from mde_interfaces.msg import Transition

from .bags import MSGTYPE, TOPIC, BagError, TransitionBagWriter


class TransitionRecorder(Node):
    def __init__(self) -> None:
        super().__init__('transition_recorder')
        bag_dir = pathlib.Path(self.declare_parameter('bag_dir', 'bags').value)
        name = self.declare_parameter('bag_name', '').value or \
            'transitions_' + datetime.datetime.now(datetime.timezone.utc).strftime('%Y%m%d_%H%M%S')
        topic = self.declare_parameter('topic', TOPIC).value
        self.path = bag_dir / name
        try:
            self.bag = TransitionBagWriter(self.path, topic=topic, msgtype=MSGTYPE)
        except BagError as exc:
            raise SystemExit(f'transition_recorder: {exc}') from None
        self._lock = threading.Lock()
        qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST)
        self.create_subscription(Transition, topic, self.on_transition, qos, raw=True)
        self.get_logger().info(f'recording {topic} into {self.path}')

    def on_transition(self, data: bytes) -> None:
        with self._lock:
            if self.bag is None:
                return
            self.bag.write(data, self.get_clock().now().nanoseconds)
            self.get_logger().info(f'recorded {self.bag.count} transitions')

    def close(self) -> None:
        with self._lock:
            if self.bag is not None:
                self.bag.close()
                self.get_logger().info(f'closed {self.path} ({self.bag.count} transitions)')
                self.bag = None


def main() -> int:
    from .ros_runtime import run
    return run(TransitionRecorder, threads=1)
