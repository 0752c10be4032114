"""`perception` node: camera frames and the robot's own state in, `/perception/world_state` out.

Subscribes, per camera (`overhead_camera`, `hand_camera`): `image_raw` (rgb8), `depth/image_raw`
(32FC1, metres), `camera_info` and `pose` (the optical frame's pose in `world`); and
`/panda_bridge/robot_state` (ee pose, gripper width). A frame is complete when its image, depth and
pose with one time stamp have arrived; each complete overhead frame gives a new world state, and
the latest state is republished at `rate_hz` in between. What perception doubts (a rod at the
image border, crossing rods, an unreadable image, a missing camera_info) goes to the log once per
change, onto `/perception/problems`, and into the objects' confidence. Nothing stops the node.

The scene model (which rods, box or drawer) is the `task` parameter at start; where the bridge
announces its scene on `/panda_bridge/task` (latched; the emulated bridge sends it at start and on
every reset), perception switches to that task and forgets what it tracked. On the real arm no
announcement comes and the parameter stands.
"""
from __future__ import annotations

import bisect
import time

import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import PoseStamped
from mde_core.tasks import TASK_NAMES, TaskError, load_task
from mde_core.world import quat_to_matrix
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import CameraInfo, Image
from std_msgs.msg import String

from mde_core import ros_convert

from .calibration import Calibration, CalibrationError
from .camera import CameraModel, Frame
from .pipeline import PerceptionPipeline

CAMERAS = ('overhead_camera', 'hand_camera')
PAIRING_WAIT_S = 0.5   # longest wait for a frame's in-hand view and robot state (1 MB frames lag under load)


def image_to_array(msg: Image):
    """rgb8 / 32FC1 / 16UC1 image data as an array; malformed data comes back as the raw 1-D
    buffer so the pipeline's frame check reports what is wrong instead of this node failing."""
    raw = np.frombuffer(bytes(msg.data), dtype=np.uint8)
    channels = {'rgb8': (np.uint8, 3), 'bgr8': (np.uint8, 3), '32FC1': (np.float32, 1), '16UC1': (np.uint16, 1)}
    if msg.encoding not in channels:
        return raw
    dtype, ch = channels[msg.encoding]
    arr = raw.view(dtype) if raw.size % np.dtype(dtype).itemsize == 0 else raw
    shape = (msg.height, msg.width, ch) if ch > 1 else (msg.height, msg.width)
    if arr.dtype != dtype or arr.size != int(np.prod(shape)):
        return arr
    arr = arr.reshape(shape)
    return arr[..., ::-1] if msg.encoding == 'bgr8' else arr


def camera_model(info: CameraInfo | None, pose: PoseStamped | None) -> CameraModel | None:
    if info is None or pose is None or info.width == 0 or info.k[0] == 0.0:
        return None
    pos, quat = ros_convert.pose_from_msg(pose.pose)
    return CameraModel(info.width, info.height, info.k[0], info.k[4], info.k[2], info.k[5], pos, quat_to_matrix(quat))


class _FrameAssembler:
    """Collects a camera's image, depth and pose that share a time stamp."""

    def __init__(self) -> None:
        self.parts: dict[tuple[int, int], dict] = {}
        self.info: CameraInfo | None = None
        self.has_depth = True    # False: a colour-only camera; frames complete from image and pose
        self.needs_pose = True   # False: poses from a calibration file (camera_poses: calibration)

    def add(self, kind: str, msg) -> Frame | None:
        key = (msg.header.stamp.sec, msg.header.stamp.nanosec)
        entry = self.parts.setdefault(key, {})
        entry[kind] = msg
        if len(self.parts) > 8:  # drop stale partial frames
            for k in sorted(self.parts)[:-8]:
                del self.parts[k]
        needed = ({'image', 'depth'} if self.has_depth else {'image'}) | ({'pose'} if self.needs_pose else set())
        if not needed <= set(entry):
            return None
        del self.parts[key]
        stamp = key[0] + 1e-9 * key[1]
        depth = image_to_array(entry['depth']) if 'depth' in entry else None
        return Frame(image_to_array(entry['image']), depth, camera_model(self.info, entry.get('pose')), stamp)


class PerceptionNode(Node):
    def __init__(self) -> None:
        super().__init__('perception')
        self.task = self.declare_parameter('task', 'rod_in_box').value
        rate = float(self.declare_parameter('rate_hz', 2.0).value)
        # cameras without a depth image: rods are placed with the table plane (less accurate)
        colour_only = [c.strip() for c in self.declare_parameter('colour_only_cameras', '').value.split(',') if c.strip()]
        self.pipelines: dict[str, PerceptionPipeline] = {}   # one per task, built once
        self.pipeline = self._pipeline_for(self.task)
        for task in TASK_NAMES:   # built now, not on the first switch to them
            self._pipeline_for(task)
        self.assemblers = {cam: _FrameAssembler() for cam in CAMERAS}
        for cam in colour_only:
            if cam in self.assemblers:
                self.assemblers[cam].has_depth = False
        # where the cameras are: each frame's own `pose` topic (the emulation publishes one), or a
        # calibration file as a real cell has (extrinsics, hand-eye; calibration.py)
        self.calibration: Calibration | None = None
        poses = str(self.declare_parameter('camera_poses', 'topic').value)
        if poses == 'calibration':
            path = str(self.declare_parameter('calibration_file', 'config/calibration/emulated.yaml').value)
            try:
                self.calibration = Calibration.load(path)
                for cam in CAMERAS:
                    self.calibration.mount(cam)
            except CalibrationError as exc:
                raise SystemExit(f'perception: {exc}') from None
            for assembler in self.assemblers.values():
                assembler.needs_pose = False
        elif poses != 'topic':
            raise SystemExit(f"perception: camera_poses must be 'topic' or 'calibration', got {poses!r}")
        self.hand_frames: dict[float, Frame] = {}   # recent in-hand frames by stamp
        self.pending: list[tuple[Frame, float]] = []   # overhead frames waiting for their partners, oldest first
        self.robot_stamps: list[float] = []    # sorted; robot_states in the same order
        self.robot_states: list = []
        self.frames_carry_robot_state = False  # learnt from the first frame whose stamp a robot state shares
        self.last_msg = None
        self.last_problems: tuple[str, ...] = ()
        group = MutuallyExclusiveCallbackGroup()
        reliable = QoSProfile(depth=2, reliability=ReliabilityPolicy.RELIABLE)
        def part(kind, cam, topic, name):
            self.create_subscription(kind, f'/{cam}/{topic}', lambda m: self.on_part(cam, name, m), reliable, callback_group=group)

        for cam in CAMERAS:
            part(Image, cam, 'image_raw', 'image')
            part(Image, cam, 'depth/image_raw', 'depth')
            if self.calibration is None:   # with a calibration, the poses come from it alone
                part(PoseStamped, cam, 'pose', 'pose')
            self.create_subscription(CameraInfo, f'/{cam}/camera_info', lambda m, c=cam: self.on_info(c, m), reliable, callback_group=group)
        self.create_subscription(ros_convert.WorldStateMsg, '/panda_bridge/robot_state', self.on_robot, 10, callback_group=group)
        latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self.create_subscription(String, '/panda_bridge/task', self.on_task, latched, callback_group=group)
        self.pub = self.create_publisher(ros_convert.WorldStateMsg, '/perception/world_state', 10)
        self.problems_pub = self.create_publisher(String, '/perception/problems', 10)
        self.create_timer(1.0 / max(rate, 0.1), self.republish, callback_group=group)
        self.create_timer(0.05, self.try_perceive, callback_group=group)
        self.get_logger().info(f'perception for {self.task}: waiting for camera frames')

    def _pipeline_for(self, task: str) -> PerceptionPipeline:
        if task not in self.pipelines:
            self.pipelines[task] = PerceptionPipeline(load_task(task))
        return self.pipelines[task]

    def on_task(self, msg: String) -> None:
        """The bridge reset its scene (maybe to another task): perceive the new scene from scratch.
        Frames still waiting are kept: one taken after the reset may have overtaken the
        announcement, and one from before only refreshes tracks the next frame replaces."""
        task = msg.data.strip()
        try:
            pipeline = self._pipeline_for(task)
        except (TaskError, OSError, ValueError, KeyError) as exc:
            self.report((f'/panda_bridge/task announced an unknown task ({exc}); keeping {self.task}',))
            return
        if task != self.task:
            self.get_logger().info(f'scene switched from {self.task} to {task}')
        self.task, self.pipeline = task, pipeline
        pipeline.reset()

    def on_info(self, cam: str, msg: CameraInfo) -> None:
        self.assemblers[cam].info = msg

    def on_robot(self, msg) -> None:
        robot = ros_convert.state_from_msg(msg)
        # messages of two publishers may arrive out of stamp order: keep the history sorted
        i = bisect.bisect_right(self.robot_stamps, robot.stamp)
        self.robot_stamps.insert(i, robot.stamp)
        self.robot_states.insert(i, robot)
        del self.robot_stamps[:-200], self.robot_states[:-200]
        self.try_perceive()

    def _has_robot_state_at(self, stamp: float) -> bool:
        i = bisect.bisect_left(self.robot_stamps, stamp - 1e-6)
        return i < len(self.robot_stamps) and abs(self.robot_stamps[i] - stamp) < 1e-6

    def robot_at(self, stamp: float):
        """The robot state taken with a frame: the one with the frame's stamp (the emulated
        bridge publishes both together), else the latest one not after it, else the latest."""
        i = bisect.bisect_right(self.robot_stamps, stamp + 1e-6)
        if i > 0:
            return self.robot_states[i - 1]
        return self.robot_states[-1] if self.robot_states else None

    def on_part(self, cam: str, kind: str, msg) -> None:
        frame = self.assemblers[cam].add(kind, msg)
        if frame is None:
            return
        if cam == 'hand_camera':
            self.hand_frames[frame.stamp] = frame
            while len(self.hand_frames) > 8:
                del self.hand_frames[min(self.hand_frames)]
        else:
            self.pending.append((frame, time.monotonic()))
            self.pending.sort(key=lambda p: p[0].stamp)
        self.try_perceive()

    def _hand_for(self, overhead: Frame) -> Frame | None:
        """The in-hand frame taken with this overhead frame (both cameras share a stamp)."""
        return self.hand_frames.get(overhead.stamp)

    def try_perceive(self) -> None:
        """Perceive each pending overhead frame once its in-hand frame and a robot state taken at
        (or after) it have arrived, or after PAIRING_WAIT_S without them: messages of different
        topics arrive in any order, and a frame paired with a stale robot state or in-hand view
        misplaces a held rod."""
        # in stamp order: the pipeline tracks rods from frame to frame
        while self.pending:
            overhead, since = self.pending[0]
            hand = self._hand_for(overhead)
            exact = self._has_robot_state_at(overhead.stamp)
            self.frames_carry_robot_state |= exact
            # the emulated bridge publishes a robot state with each frame's stamp: wait for that one
            # (its simulation runs faster than the clock, so a neighbour may be centimetres off);
            # otherwise any robot state at or after the frame will do
            robot_ready = exact or (not self.frames_carry_robot_state and bool(self.robot_stamps)
                                    and self.robot_stamps[-1] >= overhead.stamp - 1e-6)
            if not ((hand is not None and robot_ready) or time.monotonic() - since > PAIRING_WAIT_S):
                return
            self.pending.pop(0)
            self.perceive(overhead, hand)

    def perceive(self, overhead: Frame, hand: Frame | None) -> None:
        robot = self.robot_at(overhead.stamp)
        if robot is None:
            self.report(('no robot state yet on /panda_bridge/robot_state; the gripper is assumed open at the origin',))
            ee_p, ee_q, width = np.zeros(3), np.array([1.0, 0, 0, 0]), 0.08
        else:
            ee_p, ee_q, width = robot.ee_position, robot.ee_quaternion, robot.gripper_width
        if self.calibration is not None:
            overhead = self._calibrated('overhead_camera', overhead, robot)
            hand = self._calibrated('hand_camera', hand, robot) if hand is not None else None
        result = self.pipeline.update(overhead, hand, ee_p, ee_q, width, stamp=overhead.stamp)
        if hand is None and self.hand_frames:
            result.problems.append(f'hand_camera: no frame taken with this overhead frame within {PAIRING_WAIT_S} s; '
                                   'a held rod is judged from the gripper alone')
        # stamped with the frame's time: when the world looked like this
        sec = int(overhead.stamp)
        msg = ros_convert.state_to_msg(result.state, stamp=Time(sec=sec, nanosec=int(round((overhead.stamp - sec) * 1e9))))
        self.last_msg = msg
        self.pub.publish(msg)
        self.report(tuple(result.problems))

    def _calibrated(self, cam: str, frame: Frame, robot) -> Frame:
        """The frame with its camera model from camera_info and the calibration: a hand camera's pose
        from the robot state of the frame's instant (none: the frame stays without a model, and the
        pipeline says so)."""
        assert self.calibration is not None
        mount = self.calibration.mount(cam)
        info = self.assemblers[cam].info
        if info is None or info.width == 0 or info.k[0] == 0.0 or (mount.mount == 'grasp' and robot is None):
            return frame
        pos, rot = mount.pose(*((robot.ee_position, robot.ee_quaternion) if robot is not None else ()))
        model = CameraModel(info.width, info.height, info.k[0], info.k[4], info.k[2], info.k[5], pos, rot)
        return Frame(frame.rgb, frame.depth, model, frame.stamp)

    def report(self, problems: tuple[str, ...]) -> None:
        if problems != self.last_problems:
            for p in problems:
                if p not in self.last_problems:
                    self.get_logger().warn(p)
            if not problems:
                self.get_logger().info('all objects seen clearly again')
            self.last_problems = problems
        if problems:
            self.problems_pub.publish(String(data='; '.join(problems)))

    def republish(self) -> None:
        """The last perceived state again, unchanged (its stamp says when it was seen)."""
        if self.last_msg is not None:
            self.pub.publish(self.last_msg)


def main() -> int:
    from mde_core.ros_runtime import run
    return run(PerceptionNode, threads=2)
