"""`viz` node: the scene, the plan and the search as markers, and the frames, for RViz and Foxglove.

A thin adapter over markers.py:
- `/mde/scene` (visualization_msgs/MarkerArray): the perceived state's objects and gripper with each
  `/perception/world_state`; in emulation the true state as ghosts (`/panda_bridge/true_state`, at
  most `true_state_rate_hz`); the current plan (way-points, predicted rods per step, coloured by model)
  from the last goal's search record.
- `/mde_planner/search` (MarkerArray, latched): the last goal's search (nodes, edges by model,
  skipped actions), and a PNG of it, `<picture_dir>/<goal_id>.png` (beside the record when viz runs
  where the planner does).
- `/tf` (tf2_msgs/TFMessage): the grasp frame, the perceived objects, the hand camera;
  `/tf_static` (latched): the overhead camera's optical frame, from its `pose` topic.
The record itself comes on `/mde_planner/search_record` (std_msgs/String holding its JSON, latched).
"""
from __future__ import annotations

import json
import pathlib
import threading
import time
from typing import Any

from geometry_msgs.msg import Point, PoseStamped, TransformStamped
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import ColorRGBA, String
from tf2_msgs.msg import TFMessage
from visualization_msgs.msg import Marker as MarkerMsg
from visualization_msgs.msg import MarkerArray

from mde_core import ros_convert

from . import markers
from .search_png import draw_search

_TYPES = {markers.CUBE: MarkerMsg.CUBE, markers.SPHERE: MarkerMsg.SPHERE, markers.CYLINDER: MarkerMsg.CYLINDER,
          markers.ARROW: MarkerMsg.ARROW, markers.LINE_STRIP: MarkerMsg.LINE_STRIP, markers.LINE_LIST: MarkerMsg.LINE_LIST,
          markers.SPHERE_LIST: MarkerMsg.SPHERE_LIST, markers.TEXT: MarkerMsg.TEXT_VIEW_FACING}


def _colour(c: Any) -> ColorRGBA:
    return ColorRGBA(r=float(c[0]), g=float(c[1]), b=float(c[2]), a=float(c[3]))


def marker_to_msg(m: markers.Marker, stamp: Any) -> MarkerMsg:
    msg = MarkerMsg()
    msg.header.stamp, msg.header.frame_id = stamp, m.frame_id
    msg.ns, msg.id, msg.type, msg.action = m.ns, int(m.id), _TYPES[m.type], MarkerMsg.ADD
    msg.pose = ros_convert.pose_to_msg(m.position, m.quaternion)
    msg.scale.x, msg.scale.y, msg.scale.z = (float(v) for v in m.scale)
    msg.color = _colour(m.colour)
    msg.points = [Point(x=float(p[0]), y=float(p[1]), z=float(p[2])) for p in m.points]
    msg.colors = [_colour(c) for c in m.colours]
    msg.text = m.text
    msg.frame_locked = False
    return msg


def marker_array(items: list[markers.Marker], stamp: Any, *, clear: bool = True) -> MarkerArray:
    """With `clear`, a DELETEALL first: what is not in this array is gone (a rod perception lost, an old plan)."""
    out = MarkerArray()
    if clear:
        wipe = MarkerMsg()
        wipe.header.stamp, wipe.header.frame_id, wipe.action = stamp, markers.WORLD, MarkerMsg.DELETEALL
        out.markers.append(wipe)
    out.markers += [marker_to_msg(m, stamp) for m in items]
    return out


def frame_to_msg(f: markers.Frame, stamp: Any) -> TransformStamped:
    t = TransformStamped()
    t.header.stamp, t.header.frame_id, t.child_frame_id = stamp, f.parent, f.child
    t.transform.translation.x, t.transform.translation.y, t.transform.translation.z = (float(v) for v in f.position)
    w, x, y, z = (float(v) for v in f.quaternion)
    t.transform.rotation.w, t.transform.rotation.x, t.transform.rotation.y, t.transform.rotation.z = w, x, y, z
    return t


class VizNode(Node):
    def __init__(self) -> None:
        super().__init__('viz')
        p = self.declare_parameter
        self.true_period = 1.0 / max(float(p('true_state_rate_hz', 5.0).value), 1e-3)
        self.write_png = bool(p('write_search_png', True).value)
        # the planner's record_dir by default: each goal's PNG beside its record (<goal_id>.png)
        self.picture_dir = pathlib.Path(str(p('picture_dir', 'runs/search').value))
        static_cameras = list(p('static_cameras', ['overhead_camera']).value)
        moving_cameras = list(p('moving_cameras', ['hand_camera']).value)
        latched = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL, reliability=ReliabilityPolicy.RELIABLE)
        self.scene_pub = self.create_publisher(MarkerArray, 'mde/scene', 10)
        self.search_pub = self.create_publisher(MarkerArray, 'mde_planner/search', latched)
        self.tf_pub = self.create_publisher(TFMessage, 'tf', 100)
        self.tf_static_pub = self.create_publisher(TFMessage, 'tf_static', latched)
        self.lock = threading.Lock()
        self.perceived: Any = None
        self.true_markers: list[markers.Marker] = []
        self.plan: list[markers.Marker] = []
        self.last_true = 0.0
        self.static_frames: dict[str, markers.Frame] = {}
        self.scene_count = 0
        # the PNG takes ~1 s to draw: its own group, so scene updates go on meanwhile
        slow = MutuallyExclusiveCallbackGroup()
        self.create_subscription(ros_convert.WorldStateMsg, 'perception/world_state', self.on_perceived, 10)
        self.create_subscription(ros_convert.WorldStateMsg, 'panda_bridge/true_state', self.on_true, 10)
        self.create_subscription(String, 'mde_planner/search_record', self.on_record, latched, callback_group=slow)
        for cam in static_cameras:
            self.create_subscription(PoseStamped, f'{cam}/pose', lambda m, c=cam: self.on_static_camera(c, m), 10)
        for cam in moving_cameras:
            self.create_subscription(PoseStamped, f'{cam}/pose', lambda m, c=cam: self.on_moving_camera(c, m), 10)
        self.get_logger().info('markers on /mde/scene and /mde_planner/search, frames on /tf and /tf_static')

    # --- the scene ------------------------------------------------------------------------------
    def on_perceived(self, msg: Any) -> None:
        state = ros_convert.state_from_msg(msg)
        with self.lock:
            scene = markers.scene_markers(state) + self.true_markers + self.plan
        self.scene_pub.publish(marker_array(scene, msg.header.stamp))
        self.tf_pub.publish(TFMessage(transforms=[frame_to_msg(f, msg.header.stamp) for f in markers.state_frames(state)]))
        self.scene_count += 1

    def on_true(self, msg: Any) -> None:
        now = time.monotonic()
        if now - self.last_true < self.true_period:
            return
        self.last_true = now
        ghosts = markers.scene_markers(ros_convert.state_from_msg(msg), ghost=True)
        with self.lock:
            self.true_markers = ghosts

    # --- the plan and the search ----------------------------------------------------------------
    def on_record(self, msg: String) -> None:
        """A goal's search record, the document itself (the planner may run on another machine)."""
        try:
            doc = json.loads(msg.data)
            if not isinstance(doc, dict):
                raise ValueError(f'a JSON {type(doc).__name__}, not a record')
            search = markers.search_markers(doc)
            start, steps = markers.plan_from_record(doc)
        except ValueError as exc:   # bad JSON, and RecordError, are ValueErrors
            self.get_logger().warn(f'cannot draw the search record from /mde_planner/search_record: {exc}')
            return
        with self.lock:
            self.plan = markers.plan_markers(start, steps)
        self.search_pub.publish(marker_array(search, self.get_clock().now().to_msg()))
        if self.write_png:
            name = str((doc.get('goal') or {}).get('goal_id') or f'search-{time.strftime("%Y%m%d-%H%M%S")}')
            try:
                png = draw_search(doc, self.picture_dir / f'{pathlib.Path(name).name}.png')
                self.get_logger().info(f'search drawn: {png}')
            except Exception as exc:   # a picture that fails must not stop the markers
                self.get_logger().warn(f'cannot write the search picture for {name}: {exc}')

    # --- frames ---------------------------------------------------------------------------------
    def on_static_camera(self, cam: str, msg: PoseStamped) -> None:
        pos, quat = ros_convert.pose_from_msg(msg.pose)
        frame = markers.camera_frame(cam, pos, quat)
        old = self.static_frames.get(cam)
        if old is not None and (abs(old.position - frame.position).max() < 1e-6 and abs(old.quaternion - frame.quaternion).max() < 1e-6):
            return   # /tf_static is latched: send only when a camera moved (a recalibration)
        self.static_frames[cam] = frame
        self.tf_static_pub.publish(TFMessage(transforms=[frame_to_msg(f, msg.header.stamp)
                                                         for f in self.static_frames.values()]))

    def on_moving_camera(self, cam: str, msg: PoseStamped) -> None:
        pos, quat = ros_convert.pose_from_msg(msg.pose)
        self.tf_pub.publish(TFMessage(transforms=[frame_to_msg(markers.camera_frame(cam, pos, quat), msg.header.stamp)]))


def main() -> int:
    from mde_core.ros_runtime import run
    return run(VizNode, threads=2)
