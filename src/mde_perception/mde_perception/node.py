"""`perception` node: camera frames and the robot's own state in, `/perception/world_state` out.

Subscribes, per camera (`overhead_camera`, `hand_camera`), under the camera's name: the colour
image (`image_topic`, rgb8), the depth image (`depth_topic`, 32FC1 metres or 16UC1 millimetres,
0 invalid), the colour camera_info (`info_topic`) and, with `camera_poses: topic`, `pose` (the
optical frame's pose in `world`, as the emulation publishes it); and `/panda_bridge/robot_state`
(ee pose, gripper width). The topic defaults are the emulation's names; a real cell's driver
(realsense2_camera) publishes `color/image_raw`, `aligned_depth_to_color/image_raw` and
`color/camera_info` (config/params/perception_hardware.yaml).

Where the cameras are (`camera_poses`): `topic`, each frame's pose topic; `calibration`, a file;
`tf`, the static transforms on `/tf_static` (the `calibration_publisher` node sends the file there):
each image's frame_id names its optical frame, a fixed camera's hangs from `world`, a wrist
camera's from the grasp frame, composed with the robot state of the frame's instant.

Pairing (inputs.py): a camera's image with its depth image (and pose) of the nearest stamp within
`depth_pairing_tolerance_s`; an overhead frame with the hand frame nearest in time within
`hand_pairing_tolerance_s`, and with the robot state of its instant (the one with its stamp, as
the emulated bridge publishes it, else interpolated between the two around it). Each overhead
frame gives a new world state; the latest is republished at `rate_hz` in between. A frame that
must not give a state (older than the newest robot state by more than `max_frame_age_s`, a
camera_info of another size, a depth image with no valid pixel, no camera pose yet) is reported
on `/perception/problems` and gives none. What perception doubts (a rod at the image border,
crossing rods, an unreadable image) goes to the log once per change, onto `/perception/problems`,
and into the objects' confidence. Nothing stops the node.

The scene model (which rods, box or drawer) is the `task` parameter at start; where the bridge
announces its scene on `/panda_bridge/task` (latched; the emulated bridge sends it at start and on
every reset), perception switches to that task and forgets what it tracked. The planner announces
each goal's task on `/mde_planner/task` (latched): where no reset announces the scene (a real
cell), perception switches on that the same way (a goal of the task already perceived changes
nothing).
"""
from __future__ import annotations

import bisect
import threading
import time

import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import PoseStamped
from mde_core.camera import camera_topic
from mde_core.geometry import quat_to_matrix
from mde_core.tasks import TASK_NAMES, TaskError, load_task
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import CameraInfo, Image
from std_msgs.msg import String
from tf2_msgs.msg import TFMessage

from mde_core import ros_convert

from .calibration import Calibration, CalibrationError
from .camera import CameraModel, Frame
from .inputs import PartPairer, StampedBuffer, StaticTransforms, frame_input_problems, interpolate_robot, transforms_from_msg
from .pipeline import PerceptionPipeline

CAMERAS = ('overhead_camera', 'hand_camera')
CAMERA_POSES = ('topic', 'calibration', 'tf')
PAIRING_WAIT_S = 0.5   # longest wait for a frame's in-hand view and robot state (1 MB frames lag under load)


def image_to_array(msg: Image):
    """rgb8 / 32FC1 / 16UC1 image data as an array; malformed data comes back as the raw 1-D
    buffer so the pipeline's frame check reports what is wrong instead of this node failing."""
    raw = np.frombuffer(bytes(msg.data), dtype=np.uint8)
    channels = {'rgb8': (np.uint8, 3), 'bgr8': (np.uint8, 3), '32FC1': (np.float32, 1), '16UC1': (np.uint16, 1),
                'mono16': (np.uint16, 1)}
    if msg.encoding not in channels:
        return raw
    dtype, ch = channels[msg.encoding]
    arr = raw.view(dtype) if raw.size % np.dtype(dtype).itemsize == 0 else raw
    shape = (msg.height, msg.width, ch) if ch > 1 else (msg.height, msg.width)
    if arr.dtype != dtype or arr.size != int(np.prod(shape)):
        return arr
    arr = arr.reshape(shape)
    return arr[..., ::-1] if msg.encoding == 'bgr8' else arr


def stamp_of(msg) -> float:
    return msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec


def camera_model(info: CameraInfo | None, pose: PoseStamped | None) -> CameraModel | None:
    if info is None or pose is None or info.width == 0 or info.k[0] == 0.0:
        return None
    pos, quat = ros_convert.pose_from_msg(pose.pose)
    return CameraModel(info.width, info.height, info.k[0], info.k[4], info.k[2], info.k[5], pos, quat_to_matrix(quat))


def _image_size(arr) -> tuple[int, int] | None:
    return (int(arr.shape[1]), int(arr.shape[0])) if isinstance(arr, np.ndarray) and arr.ndim >= 2 else None


class PerceptionNode(Node):
    def __init__(self) -> None:
        super().__init__('perception')
        self.task = self.declare_parameter('task', 'rod_in_box').value
        rate = float(self.declare_parameter('rate_hz', 2.0).value)
        # cameras without a depth image: rods are placed with the table plane (less accurate)
        colour_only = [c.strip() for c in self.declare_parameter('colour_only_cameras', '').value.split(',') if c.strip()]
        # each camera's topics as realsense2_camera publishes them by default:
        # /<camera_namespace>/<camera name>/<topic> (the emulated bridge's: namespace '' and its own
        # topic names, config/params/perception.yaml); remapping still applies on top
        # (the defaults are mde_core.camera's DRIVER_* names, spelled out for the parameter reference)
        image_topic = str(self.declare_parameter('image_topic', 'color/image_raw').value).strip('/')
        depth_topic = str(self.declare_parameter('depth_topic', 'aligned_depth_to_color/image_raw').value).strip('/')
        info_topic = str(self.declare_parameter('info_topic', 'color/camera_info').value).strip('/')
        namespace = str(self.declare_parameter('camera_namespace', 'camera').value).strip('/')
        names = {'overhead_camera': str(self.declare_parameter('overhead_camera_name', 'overhead_camera').value),
                 'hand_camera': str(self.declare_parameter('hand_camera_name', 'hand_camera').value)}
        names = {cam: name.strip('/') or cam for cam, name in names.items()}
        depth_tol = float(self.declare_parameter('depth_pairing_tolerance_s', 0.02).value)
        self.hand_tol = float(self.declare_parameter('hand_pairing_tolerance_s', 0.25).value)
        self.max_age = float(self.declare_parameter('max_frame_age_s', 1.0).value)
        self.pipelines: dict[str, PerceptionPipeline] = {}   # one per task, built once
        self.pipeline = self._pipeline_for(self.task)
        for task in TASK_NAMES:   # built now, not on the first switch to them
            self._pipeline_for(task)
        # where the cameras are: each frame's own `pose` topic (the emulation publishes one), a
        # calibration file as a real cell has (extrinsics, hand-eye; calibration.py), or that
        # calibration as the cell publishes it on /tf_static
        self.calibration: Calibration | None = None
        self.static: StaticTransforms | None = None
        self.poses = str(self.declare_parameter('camera_poses', 'topic').value)
        path = str(self.declare_parameter('calibration_file', 'config/calibration/emulated.yaml').value)
        grasp_frame = str(self.declare_parameter('grasp_frame', 'panda_hand_tcp').value)
        if self.poses == 'calibration':
            try:
                self.calibration = Calibration.load(path)
                for cam in CAMERAS:
                    self.calibration.mount(cam)
            except CalibrationError as exc:
                raise SystemExit(f'perception: {exc}') from None
        elif self.poses == 'tf':
            self.static = StaticTransforms(grasp=grasp_frame)
        elif self.poses != 'topic':
            raise SystemExit(f"perception: camera_poses must be one of {', '.join(CAMERA_POSES)}, got {self.poses!r}")
        self.pairers = {cam: PartPairer(tolerance=depth_tol, needs_depth=cam not in colour_only,
                                        needs_pose=self.poses == 'topic') for cam in CAMERAS}
        # a driver sends a camera_info with each frame, with its stamp: a frame takes that one
        self.infos: dict[str, StampedBuffer[CameraInfo]] = {cam: StampedBuffer(8) for cam in CAMERAS}
        self.info_tol = depth_tol
        # learnt from the first camera_info whose stamp a frame shares: from then on a frame waits
        # for its own (one published just after the image must not be replaced by the one before)
        self.infos_match_frames = {cam: False for cam in CAMERAS}
        self.last_frame = -1.0   # time.monotonic() of the last overhead frame
        # recent in-hand frames, and overhead frames waiting for their partners (oldest first), each
        # with the newest robot stamp when it arrived (how old it came: the age check's measure)
        self.hand_frames: StampedBuffer[tuple[Frame, float | None]] = StampedBuffer(8)
        self.pending: list[tuple[Frame, float, float | None]] = []
        self.robot_stamps: list[float] = []    # sorted; robot_states in the same order
        self.robot_states: list = []
        self.frames_carry_robot_state = False  # learnt from the first frame whose stamp a robot state shares
        self.scene_from_reset = False   # the bridge announced its scene (emulation): it, not a goal, says it
        self.last_msg = None
        self.last_problems: tuple[str, ...] = ()
        group = MutuallyExclusiveCallbackGroup()
        # Scene announcements in a group of their own, never queued behind the frames' callbacks:
        # the bridge waits until its announcement is acknowledged before it renders the reset's
        # first frame, so an announcement is taken as soon as it comes and the frame group's
        # timer cannot perceive a new scene's frame with the previous scene's pipeline. The lock
        # keeps a switch and a perception apart (the two groups run on two threads).
        scenes = MutuallyExclusiveCallbackGroup()
        self.scene_lock = threading.Lock()
        # reliable, as drivers publish (a best-effort publisher would not match: none is expected)
        reliable = QoSProfile(depth=2, reliability=ReliabilityPolicy.RELIABLE)
        latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)

        def topic_of(cam: str, topic: str) -> str:
            # relative (no leading /): a node namespace and remapping apply as to any other topic
            return camera_topic(names[cam], topic, namespace).lstrip('/')

        def part(kind, cam, topic, name):
            self.create_subscription(kind, topic_of(cam, topic), lambda m: self.on_part(cam, name, m), reliable,
                                     callback_group=group)

        for cam in CAMERAS:
            part(Image, cam, image_topic, 'image')
            if cam not in colour_only:
                part(Image, cam, depth_topic, 'depth')
            if self.poses == 'topic':   # otherwise the poses come from the calibration or /tf_static alone
                part(PoseStamped, cam, 'pose', 'pose')
            self.create_subscription(CameraInfo, topic_of(cam, info_topic), lambda m, c=cam: self.on_info(c, m), reliable,
                                     callback_group=group)
        if self.static is not None:
            # every publisher's latched message, not only the last one's
            tf_qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
            self.create_subscription(TFMessage, 'tf_static', self.on_tf_static, tf_qos, callback_group=group)
        self.create_subscription(ros_convert.WorldStateMsg, 'panda_bridge/robot_state', self.on_robot, 10, callback_group=group)
        self.create_subscription(String, 'panda_bridge/task', lambda m: self.on_task(m, source='/panda_bridge/task'),
                                 latched, callback_group=scenes)
        self.create_subscription(String, 'mde_planner/task', lambda m: self.on_task(m, source='/mde_planner/task'),
                                 latched, callback_group=scenes)
        self.pub = self.create_publisher(ros_convert.WorldStateMsg, 'perception/world_state', 10)
        self.problems_pub = self.create_publisher(String, 'perception/problems', 10)
        self.create_timer(1.0 / max(rate, 0.1), self.republish, callback_group=group)
        self.create_timer(0.05, self.try_perceive, callback_group=group)
        self.get_logger().info(f'perception for {self.task}, camera poses from {self.poses}: waiting for camera frames')

    def _pipeline_for(self, task: str) -> PerceptionPipeline:
        if task not in self.pipelines:
            self.pipelines[task] = PerceptionPipeline(load_task(task))
        return self.pipelines[task]

    def on_task(self, msg: String, *, source: str = '/panda_bridge/task') -> None:
        """A scene announced: the bridge reset its scene (maybe to another task), or the planner took a
        goal of a task. Perceive the new scene from scratch. A goal's task counts only where no reset
        announces the scene (a real cell); one of the task already perceived changes nothing (no
        reset came with it). Frames still waiting are kept: one taken after the announcement may
        have overtaken it, and one from before only refreshes tracks the next frame replaces."""
        with self.scene_lock:
            self._switch_scene(msg.data.strip(), source)

    def _switch_scene(self, task: str, source: str) -> None:
        try:
            pipeline = self._pipeline_for(task)
        except (TaskError, OSError, ValueError, KeyError) as exc:
            self.report((f'{source} announced an unknown task ({exc}); keeping {self.task}',))
            return
        if source == '/panda_bridge/task':
            self.scene_from_reset = True
        elif self.scene_from_reset or task == self.task:
            return   # a reset's announcement says what the scene is; a goal's task only where none comes
        if task != self.task:
            self.get_logger().info(f'scene switched from {self.task} to {task} ({source})')
        self.task, self.pipeline = task, pipeline
        pipeline.reset()

    def on_info(self, cam: str, msg: CameraInfo) -> None:
        self.infos[cam].add(stamp_of(msg), msg)

    def _info_ready(self, cam: str, stamp: float) -> bool:
        if self.infos[cam].nearest(stamp, self.info_tol) is not None:
            self.infos_match_frames[cam] = True
            return True
        return not self.infos_match_frames[cam]

    def info_for(self, cam: str, stamp: float) -> CameraInfo | None:
        """The camera_info sent with the frame of this stamp, else the latest."""
        infos = self.infos[cam]
        i = infos.nearest(stamp, self.info_tol)
        return infos.items[i] if i is not None else (infos.items[-1] if len(infos) else None)

    def on_tf_static(self, msg: TFMessage) -> None:
        assert self.static is not None
        transforms = transforms_from_msg(msg)
        for t in transforms:
            old = self.static.by_child.get(t.child)
            if old is not None and old.parent != t.parent:
                # two publishers (a driver's own static transforms and the calibration?) disagree
                self.get_logger().warn(f'/tf_static gives {t.child} two parents, {old.parent} and {t.parent}: '
                                       f'using {t.parent}; turn the camera driver\'s own transforms off '
                                       '(publish_tf: false) or calibrate its camera link')
        changed = self.static.add(transforms)
        if changed:
            self.get_logger().info(f'static transforms to {", ".join(changed)} from /tf_static')

    def on_robot(self, msg) -> None:
        robot = ros_convert.state_from_msg(msg)
        # messages of two publishers may arrive out of stamp order: keep the history sorted
        i = bisect.bisect_right(self.robot_stamps, robot.stamp)
        self.robot_stamps.insert(i, robot.stamp)
        self.robot_states.insert(i, robot)
        del self.robot_stamps[:-400], self.robot_states[:-400]
        self.try_perceive()

    def _has_robot_state_at(self, stamp: float) -> bool:
        i = bisect.bisect_left(self.robot_stamps, stamp - 1e-6)
        return i < len(self.robot_stamps) and abs(self.robot_stamps[i] - stamp) < 1e-6

    def robot_at(self, stamp: float):
        """The robot state of a frame's instant: the one with the frame's stamp (the emulated bridge
        publishes both together), else interpolated between the two around it, else the nearest."""
        return interpolate_robot(self.robot_stamps, self.robot_states, stamp)

    def on_part(self, cam: str, kind: str, msg) -> None:
        for stamp, image, depth, pose in self.pairers[cam].add(kind, stamp_of(msg), msg):
            frame = Frame(image_to_array(image), image_to_array(depth) if depth is not None else None,
                          camera_model(self.info_for(cam, stamp), pose) if pose is not None else None, stamp,
                          frame_id=image.header.frame_id)
            newest = self.robot_stamps[-1] if self.robot_stamps else None
            if cam == 'hand_camera':
                self.hand_frames.add(stamp, (frame, newest))
            else:
                self.last_frame = time.monotonic()
                self.pending.append((frame, time.monotonic(), newest))
                self.pending.sort(key=lambda p: p[0].stamp)
        self.try_perceive()

    def _hand_for(self, overhead: Frame) -> tuple[Frame, float | None] | None:
        """The in-hand frame nearest in time to this overhead frame, within hand_pairing_tolerance_s
        (in emulation both cameras share a stamp)."""
        i = self.hand_frames.nearest(overhead.stamp, self.hand_tol)
        return self.hand_frames.items[i] if i is not None else None

    def try_perceive(self) -> None:
        """Perceive each pending overhead frame once its in-hand frame and the robot states around it
        have arrived, or after PAIRING_WAIT_S without them: messages of different topics arrive in
        any order, and a frame paired with a stale robot state or in-hand view misplaces a held rod."""
        # in stamp order: the pipeline tracks rods from frame to frame
        while self.pending:
            overhead, since, newest = self.pending[0]
            hand_ready = self.hand_frames.settled(overhead.stamp, self.hand_tol)
            hand = self._hand_for(overhead)
            exact = self._has_robot_state_at(overhead.stamp)
            self.frames_carry_robot_state |= exact
            # the emulated bridge publishes a robot state with each frame's stamp: wait for that one
            # (its simulation runs faster than the clock, so a neighbour may be centimetres off);
            # otherwise one at or after each frame's instant, to interpolate to it
            needed = max(overhead.stamp, hand[0].stamp if hand is not None else overhead.stamp)
            robot_ready = exact or (not self.frames_carry_robot_state and bool(self.robot_stamps)
                                    and self.robot_stamps[-1] >= needed - 1e-6)
            info_ready = self._info_ready('overhead_camera', overhead.stamp) and (
                hand is None or self._info_ready('hand_camera', hand[0].stamp))
            if not ((hand_ready and robot_ready and info_ready) or time.monotonic() - since > PAIRING_WAIT_S):
                return
            self.pending.pop(0)
            with self.scene_lock:
                self.perceive((overhead, newest), hand)

    def _input_problems(self, cam: str, frame: Frame, newest: float | None, label: str) -> list[str]:
        info = self.info_for(cam, frame.stamp)
        return frame_input_problems(
            label, image_size=_image_size(frame.rgb),
            info_size=(int(info.width), int(info.height)) if info is not None and info.width else None,
            depth=frame.depth, needs_depth=self.pairers[cam].needs_depth, stamp=frame.stamp,
            newest_robot=newest, max_age=self.max_age)

    def perceive(self, overhead_in: tuple[Frame, float | None], hand_in: tuple[Frame, float | None] | None) -> None:
        """One overhead frame (with the newest robot stamp when it came) and its hand frame, if any."""
        stamp = overhead_in[0].stamp
        robot = self.robot_at(stamp)
        problems: list[str] = []
        # a frame that cannot be placed in the world, or not at the arm's instant, gives no state
        refused = self._input_problems('overhead_camera', overhead_in[0], overhead_in[1], 'overhead')
        hand: Frame | None = None
        if hand_in is not None:
            hand_refused = self._input_problems('hand_camera', hand_in[0], hand_in[1], 'hand')
            problems += hand_refused
            hand = None if hand_refused else hand_in[0]
        overhead: Frame | None = overhead_in[0]
        if not refused and self.poses != 'topic':
            overhead, why = self._placed('overhead_camera', overhead_in[0], robot)
            refused += why
        if not refused and hand is not None and self.poses != 'topic':
            hand, why = self._placed('hand_camera', hand, self.robot_at(hand.stamp))
            problems += why
        if refused or overhead is None:
            self.report(tuple(refused + problems + ['no world state from this overhead frame']))
            return
        if robot is None:
            problems.append('no robot state yet on /panda_bridge/robot_state; the gripper is assumed open at the origin')
            ee_p, ee_q, width = np.zeros(3), np.array([1.0, 0, 0, 0]), 0.08
        else:
            ee_p, ee_q, width = robot.ee_position, robot.ee_quaternion, robot.gripper_width
        result = self.pipeline.update(overhead, hand, ee_p, ee_q, width, stamp=stamp)
        if hand is None and len(self.hand_frames):
            result.problems.append(f'hand_camera: no usable frame within {self.hand_tol:g} s of this overhead frame; '
                                   'a held rod is judged from the gripper alone')
        # stamped with the frame's time: when the world looked like this
        sec = int(stamp)
        msg = ros_convert.state_to_msg(result.state, stamp=Time(sec=sec, nanosec=int(round((stamp - sec) * 1e9))))
        self.last_msg = msg
        self.pub.publish(msg)
        self.report(tuple(problems + result.problems))

    def _placed(self, cam: str, frame: Frame, robot) -> tuple[Frame | None, list[str]]:
        """The frame with its camera model from camera_info and the calibration or /tf_static: a
        hand camera's pose from the robot state of the frame's instant. None and why: it cannot be
        placed (the pipeline would only say the same less clearly)."""
        label = 'overhead' if cam == 'overhead_camera' else 'hand'
        info = self.info_for(cam, frame.stamp)
        if info is None or info.width == 0 or info.k[0] == 0.0:
            return None, [f'{label}: no camera_info (or one without intrinsics) yet; cannot place pixels in the world']
        if self.calibration is not None:
            mount = self.calibration.mount(cam)
            if mount.mount == 'grasp' and robot is None:
                return None, [f'{label}: no robot state yet to place the hand camera']
            pos, rot = mount.pose(*((robot.ee_position, robot.ee_quaternion) if robot is not None else ()))
        else:
            assert self.static is not None
            found = self.static.camera_pose(frame.frame_id, robot)
            if isinstance(found, str):
                return None, [f'{label}: waiting for its camera pose: {found} '
                              f'(is the calibration_publisher running?)']
            pos, rot = found
        model = CameraModel(info.width, info.height, info.k[0], info.k[4], info.k[2], info.k[5], pos, rot)
        return Frame(frame.rgb, frame.depth, model, frame.stamp, frame.frame_id), []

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
        if self.static is not None and not self.static.by_child and time.monotonic() - self.last_frame > 2.0:
            # (while frames come, each one says what its pose waits for)
            self.report(('waiting for the camera poses on /tf_static (none received yet: is the '
                         'calibration_publisher running?)',))
        if self.last_msg is not None:
            self.pub.publish(self.last_msg)


def main() -> int:
    from mde_core.ros_runtime import run
    return run(PerceptionNode, threads=2)
