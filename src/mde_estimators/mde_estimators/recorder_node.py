"""Transition recorder node: `/mde/transitions` into a rosbag2 directory with MCAP storage.

Parameters: `bag_dir` (where bags go, default `bags`), `bag_name` (default
`transitions_<UTC time>`), `topic`, `record_visuals` (default false: also record the camera images
and camera info, the perceived state, the scene and search markers and the frames, so that a
collection replays in Foxglove with the project's layout; about 2 MB a second with the default
camera rate). Each message is written as it arrives, as the serialized
bytes that came over DDS, and is on disk before the next one is taken (`bags.TransitionBagWriter`
closes a chunk per message): a recorder killed with SIGKILL loses at most the message it was
writing, and `mde_estimators.bags.repair_bag` (or `./mde train --repair`) closes the bag afterwards.
A clean stop (SIGINT/SIGTERM) closes it itself.
"""
from __future__ import annotations

import datetime
import pathlib
import threading

from mde_interfaces.msg import Transition
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from .bags import MSGTYPE, TOPIC, BagError, TransitionBagWriter

# what `record_visuals` adds: topic -> (message type, latched)
VISUAL_TOPICS = {
    '/overhead_camera/image_raw': ('sensor_msgs/msg/Image', False),
    '/overhead_camera/camera_info': ('sensor_msgs/msg/CameraInfo', False),
    '/hand_camera/image_raw': ('sensor_msgs/msg/Image', False),
    '/hand_camera/camera_info': ('sensor_msgs/msg/CameraInfo', False),
    '/perception/world_state': ('mde_interfaces/msg/WorldState', False),
    '/mde/scene': ('visualization_msgs/msg/MarkerArray', False),
    '/mde_planner/search': ('visualization_msgs/msg/MarkerArray', True),
    '/tf': ('tf2_msgs/msg/TFMessage', False),
    '/tf_static': ('tf2_msgs/msg/TFMessage', True),
}


def _msg_class(msgtype: str):
    import importlib
    pkg, _, name = msgtype.split('/')
    return getattr(importlib.import_module(f'{pkg}.msg'), name)


class TransitionRecorder(Node):
    def __init__(self) -> None:
        super().__init__('transition_recorder')
        bag_dir = pathlib.Path(self.declare_parameter('bag_dir', 'bags').value)
        name = self.declare_parameter('bag_name', '').value or \
            'transitions_' + datetime.datetime.now(datetime.UTC).strftime('%Y%m%d_%H%M%S')
        topic = self.declare_parameter('topic', TOPIC).value
        visuals = bool(self.declare_parameter('record_visuals', False).value)
        self.path = bag_dir / name
        extra = {t: kind for t, (kind, _) in VISUAL_TOPICS.items()} if visuals else {}
        try:
            self.bag: TransitionBagWriter | None = TransitionBagWriter(self.path, topic=topic, msgtype=MSGTYPE, extra_topics=extra)
        except BagError as exc:
            raise SystemExit(f'transition_recorder: {exc}') from None
        self._lock = threading.Lock()
        qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST)
        # subscribed relative to the node's namespace (an arm's /arm_0/mde/transitions under
        # `./mde up --arms`), written under the root name: every arm's bag reads the same
        self.create_subscription(Transition, topic.lstrip('/'), self.on_transition, qos, raw=True)
        for t in extra:
            latched = VISUAL_TOPICS[t][1]
            q = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST,
                           durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)
            self.create_subscription(_msg_class(extra[t]), t.lstrip('/'), lambda data, t=t: self.on_visual(t, data), q, raw=True)
        what = self.resolve_topic_name(topic.lstrip('/')) + (f' and {len(extra)} visual topics' if extra else '')
        self.get_logger().info(f'recording {what} into {self.path}')

    def on_visual(self, topic: str, data: bytes) -> None:
        with self._lock:
            if self.bag is not None:
                self.bag.write(data, self.get_clock().now().nanoseconds, topic=topic)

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
    from mde_core.ros_runtime import run
    return run(TransitionRecorder, threads=1)
