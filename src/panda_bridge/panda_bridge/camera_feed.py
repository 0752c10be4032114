"""The emulated cameras' frames on their topics (emulation only): `<camera>/image_raw`,
`depth/image_raw`, `camera_info` and `pose`, both cameras and the robot state of one instant under
one stamp, rendered on a thread of their own (GL contexts belong to the thread that made them) at
`camera_rate_hz` and whenever the node asks for a frame (after a reset or a skill, at a goal's
start). A real cell's cameras come from their drivers instead."""
from __future__ import annotations

import threading
import time
from collections.abc import Callable
from typing import Any

import numpy as np
from geometry_msgs.msg import PoseStamped
from mde_core.camera import CameraModel
from mde_core.geometry import quat_from_matrix
from mde_core.world import WorldState
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import CameraInfo, Image

from mde_core import ros_convert


class CameraFeed:
    """`rate_hz` is read each time round (settable at run time; 0: frames on request only);
    while `quiet()` is true no frame is rendered (a skill runs and frames during skills are off)."""

    def __init__(self, node: Node, backend: Any, cameras: list[str], robot_state_pub: Any, *, rate_hz: float,
                 quiet: Callable[[], bool]) -> None:
        self.node, self.backend, self.robot_state_pub = node, backend, robot_state_pub
        self.rate_hz = rate_hz
        self.quiet = quiet
        reliable = QoSProfile(depth=2, reliability=ReliabilityPolicy.RELIABLE)
        self.pubs = {cam: (node.create_publisher(Image, f'{cam}/image_raw', reliable),
                           node.create_publisher(Image, f'{cam}/depth/image_raw', reliable),
                           node.create_publisher(CameraInfo, f'{cam}/camera_info', reliable),
                           node.create_publisher(PoseStamped, f'{cam}/pose', reliable))
                     for cam in cameras}
        self._now = threading.Event()
        self._closing = threading.Event()
        self._thread = threading.Thread(target=self._loop, daemon=True, name='cameras')

    def start(self) -> None:
        """Rendering from now on, the first frame at once."""
        self._thread.start()
        self._now.set()

    def request(self) -> None:
        """A frame as soon as the thread is free (also wakes it to take a new rate)."""
        self._now.set()

    def close(self) -> None:
        self._closing.set()
        self._now.set()
        if self._thread.is_alive():
            self._thread.join(timeout=5.0)

    def _loop(self) -> None:
        while not self._closing.is_set():
            self._now.wait(timeout=1.0 / self.rate_hz if self.rate_hz > 0 else None)
            if self._closing.is_set():
                break
            self._now.clear()
            if self.quiet():
                # a skill runs and frames during skills are off: none now, asked for or not (an
                # event's frame asked for before the skill began, and rendered late, would show the
                # skill under way); the skill's end asks for the next one
                continue
            try:
                self.render()
            except Exception as exc:
                if not self.node.context.ok():  # shutting down: the publishers went first
                    break
                self.node.get_logger().error(f'rendering failed: {exc}')
                time.sleep(1.0)
        self.backend.close_renderers()  # GL contexts belong to this thread

    def render(self) -> None:
        """Both cameras and the robot state of one instant, published with one time stamp, so
        perception can pair each frame with where the gripper was when it was taken."""
        # stamped when the world is read, not after rendering: a frame must never carry a time
        # later than the scene it shows (a reset during rendering would otherwise look older)
        stamp = self.node.get_clock().now().to_msg()
        state, frames = self.backend.capture(list(self.pubs))
        robot = WorldState(state.ee_position, state.ee_quaternion, state.gripper_width, [])
        self.robot_state_pub.publish(ros_convert.state_to_msg(robot, stamp=stamp))
        for cam, (img_pub, depth_pub, info_pub, pose_pub) in self.pubs.items():
            rgb, depth, model = frames[cam]
            img, d, info, pose = camera_messages(cam, rgb, depth, model, stamp)
            pose_pub.publish(pose)
            info_pub.publish(info)
            depth_pub.publish(d)
            img_pub.publish(img)


def camera_messages(camera: str, rgb: np.ndarray, depth: np.ndarray, model: CameraModel,
                    stamp) -> tuple[Image, Image, CameraInfo, PoseStamped]:
    """One camera's frame as its messages: colour, depth (m), camera_info in its optical frame, and
    the camera's pose in world."""
    frame = camera + '_optical_frame'
    img = Image(height=rgb.shape[0], width=rgb.shape[1], encoding='rgb8', step=rgb.shape[1] * 3)
    img.data = np.ascontiguousarray(rgb).tobytes()
    d = Image(height=depth.shape[0], width=depth.shape[1], encoding='32FC1', step=depth.shape[1] * 4)
    d.data = np.ascontiguousarray(depth, dtype=np.float32).tobytes()
    info = ros_convert.camera_info_to_msg(model)
    pose = PoseStamped()
    pose.pose = ros_convert.pose_to_msg(model.position, quat_from_matrix(model.rotation))
    for m in (img, d, info):
        m.header.stamp, m.header.frame_id = stamp, frame
    pose.header.stamp, pose.header.frame_id = stamp, 'world'
    return img, d, info, pose
