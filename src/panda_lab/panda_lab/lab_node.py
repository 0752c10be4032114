"""`lab` node: the simulated lab, a stand-in for the real cell around the hardware stack.

One process holds the emulated world (MuJoCo Panda, rods, box or drawer) and plays three parts of
a real cell, so that the hardware stack (config/stack/hardware.yaml) runs unchanged against it:

- the arm's control PC: franka-interface's answers to frankapy's FrankaArm calls (control_pc.py),
  served on a local socket (link.py) that `panda_lab.frankapy`'s FrankaArm reaches, held by the
  frankapy adapter (panda_bridge/frankapy_adapter.py --franka-module panda_lab.frankapy) that the
  bridge's franka backend talks to, as on a real cell;
- the cameras' drivers, as realsense2_camera 4.x publishes them with its default namespace
  (`camera_namespace` parameter, `camera`) and the camera's name as `camera_name`, each camera at
  its own rate and stamped with its own capture time (never shared with another camera or with a
  robot state):
    /camera/<camera>/color/image_raw                     sensor_msgs/Image rgb8
    /camera/<camera>/color/camera_info                   sensor_msgs/CameraInfo
    /camera/<camera>/aligned_depth_to_color/image_raw    sensor_msgs/Image 16UC1, millimetres, 0 = no depth
    /camera/<camera>/aligned_depth_to_color/camera_info
  frame ids `<camera>_color_optical_frame`; images through the emulated sensor model (`sensor_model`;
  empty: the world file's, as for the emulated bridge; d435: noise, invalid pixels, and the cameras
  mounted off their design poses as the world file's `cell_seed` has it, which `./mde calibrate`
  estimates); no camera poses (a real cell has a calibration, published on /tf_static by the stack);
- the person at the table, and the judge (lab only: nothing of the stack uses them):
    /lab/reset_scene   service mde_interfaces/ResetScene   the table set up anew (task, seed); task
                                                           `calibration`: a ChArUco board on the table
                                                           (mde_core.charuco), the rods laid aside, for
                                                           `./mde calibrate --cell`
    /lab/true_camera_poses topic std_msgs/String (latched)  the cameras' true mounts, YAML as a calibration
                                                           file has them (world; the grasp frame for the
                                                           wrist camera), for judging a calibration
    /lab/true_state    topic   mde_interfaces/WorldState   where everything truly is, for judging goals
    /lab/fault         topic   std_msgs/String             "reflex" or "reflex <fraction>": the next
                                                           goto_pose stops part-way with a reflex
"""
from __future__ import annotations

import threading
import time

import numpy as np
from builtin_interfaces.msg import Time
from mde_core.camera import (
    DRIVER_COLOR,
    DRIVER_COLOR_INFO,
    DRIVER_DEPTH,
    DRIVER_DEPTH_INFO,
    camera_topic,
    color_optical_frame,
)
from mde_interfaces.srv import ResetScene
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup, ReentrantCallbackGroup
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import CameraInfo, Image
from std_msgs.msg import String

from mde_core import ros_convert

from .control_pc import SimulatedControlPC
from .link import LinkError, LinkServer

CAMERAS = ('overhead_camera', 'hand_camera')
CALIBRATION = 'calibration'     # the scene with the calibration board on the table
LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)


def camera_truth_text(world) -> str:
    """The world's cameras' true mounts as calibration-file YAML (emulation only: a judge's view)."""
    import yaml
    from mde_core.geometry import quat_from_matrix
    from panda_emulation.calibration_cell import true_camera_poses
    return yaml.safe_dump({cam: {'mount': mount, 'position': [float(v) for v in pos],
                                 'quaternion': [float(v) for v in quat_from_matrix(rot)]}
                           for cam, (mount, pos, rot) in true_camera_poses(world).items()}, sort_keys=False)


def driver_messages(camera: str, rgb: np.ndarray, depth_m: np.ndarray, model, stamp: Time) -> tuple[Image, Image, CameraInfo]:
    """One camera frame as realsense2_camera sends it: colour rgb8, depth aligned to colour in
    16UC1 millimetres (0 where the camera has no depth), and the colour camera's camera_info."""
    frame = color_optical_frame(camera)
    img = Image(height=rgb.shape[0], width=rgb.shape[1], encoding='rgb8', step=rgb.shape[1] * 3)
    img.data = np.ascontiguousarray(rgb, dtype=np.uint8).tobytes()
    z = np.asarray(depth_m, dtype=np.float32)
    mm = np.where(np.isfinite(z) & (z > 0), np.rint(z * 1000.0), 0.0)
    d = Image(height=z.shape[0], width=z.shape[1], encoding='16UC1', step=z.shape[1] * 2)
    d.data = np.clip(mm, 0, 65535).astype(np.uint16).tobytes()
    info = ros_convert.camera_info_to_msg(model)
    for m in (img, d, info):
        m.header.stamp, m.header.frame_id = stamp, frame
    return img, d, info


class LabNode(Node):
    def __init__(self, name: str = 'lab') -> None:
        super().__init__(name)
        p = self.declare_parameter
        task = str(p('task', 'rod_in_box').value)
        seed = int(p('seed', 0).value)
        rates = {'overhead_camera': float(p('overhead_camera_rate_hz', 3.0).value),
                 'hand_camera': float(p('hand_camera_rate_hz', 3.0).value)}
        state_rate = float(p('true_state_rate_hz', 10.0).value)
        where = self._start_cell(task, seed)
        events = ReentrantCallbackGroup()
        reliable = QoSProfile(depth=2, reliability=ReliabilityPolicy.RELIABLE)
        self.truth_pub = self.create_publisher(ros_convert.WorldStateMsg, '/lab/true_state', 10)
        self.camera_truth_pub = self.create_publisher(String, '/lab/true_camera_poses', LATCHED)
        self.publish_camera_truth()
        self.create_service(ResetScene, '/lab/reset_scene', self.reset_scene, callback_group=events)
        self.create_subscription(String, '/lab/fault', self.on_fault, 10, callback_group=events)
        self.create_timer(1.0 / max(state_rate, 0.1), self.publish_truth, callback_group=MutuallyExclusiveCallbackGroup())
        ns = str(self.declare_parameter('camera_namespace', 'camera').value)   # realsense2_camera's default
        self.pubs = {cam: (self.create_publisher(Image, camera_topic(cam, DRIVER_COLOR, ns), reliable),
                           self.create_publisher(CameraInfo, camera_topic(cam, DRIVER_COLOR_INFO, ns), reliable),
                           self.create_publisher(Image, camera_topic(cam, DRIVER_DEPTH, ns), reliable),
                           self.create_publisher(CameraInfo, camera_topic(cam, DRIVER_DEPTH_INFO, ns), reliable))
                     for cam in CAMERAS}
        self._closing = threading.Event()
        self._drivers = [threading.Thread(target=self._driver, args=(cam, rates[cam]), daemon=True, name=cam)
                         for cam in CAMERAS if rates[cam] > 0]
        for t in self._drivers:
            t.start()
        self.get_logger().info(f'simulated lab: {task} seed {seed}; {where}; cameras '
                               + ', '.join(f'{c} {rates[c]:g} Hz' for c in CAMERAS))

    # --- the arm's side of the cell (the franky lab has its own) -----------------------------------
    def _start_cell(self, task: str, seed: int) -> str:
        """The world and what the bridge's backend talks to; returns where that is."""
        p = self.declare_parameter
        address = str(p('address', '').value) or None
        from panda_emulation.emulator import EmulatedWorld
        try:
            self.world = EmulatedWorld(task, real_time_factor=float(p('real_time_factor', 1.0).value),
                                       camera_width=int(p('camera_width', 640).value),
                                       camera_height=int(p('camera_height', 480).value),
                                       sensor_model=str(p('sensor_model', '').value))
        except ValueError as exc:
            raise SystemExit(f'lab: {exc}') from None
        self.control_pc = SimulatedControlPC(self.world)
        self.world.reset(task, seed)
        try:
            self.link = LinkServer(self.control_pc, address)
        except LinkError as exc:
            raise SystemExit(f'lab: {exc}') from None
        return f'control PC on {self.link.address}'

    def _reset_cell(self, task: str, seed: int):
        if task != CALIBRATION:
            return self.control_pc.reset(task, seed)
        from panda_emulation.calibration_cell import SCENE, CharucoProp, clear_table, install_calibration_scene
        if SCENE not in self.world._scenes:
            install_calibration_scene(self.world, CharucoProp())
        self.control_pc.reset(SCENE, seed)
        clear_table(self.world)
        return self.world.true_state()

    def _inject_reflex(self, fraction: float) -> None:
        self.control_pc.inject_reflex(fraction)

    def _close_cell(self) -> None:
        self.control_pc.stop_skill()
        self.link.close()

    # --- camera drivers ------------------------------------------------------------------------
    def _driver(self, camera: str, rate_hz: float) -> None:
        period = 1.0 / rate_hz
        # the drivers start at different instants, as two USB cameras do
        next_t = time.monotonic() + (0.37 * period if camera == 'hand_camera' else 0.0)
        while not self._closing.is_set():
            if self._closing.wait(max(0.0, next_t - time.monotonic())):
                break
            next_t = max(next_t + period, time.monotonic())
            try:
                t = time.time()      # the exposure: the world as it is now
                _, frames = self.world.capture([camera])
                rgb, depth, model = frames[camera]
                img, depth_msg, info = driver_messages(camera, rgb, depth, model, ros_convert.time_to_msg(t))
                img_pub, info_pub, depth_pub, depth_info_pub = self.pubs[camera]
                info_pub.publish(info)
                depth_info_pub.publish(info)
                depth_pub.publish(depth_msg)
                img_pub.publish(img)
            except Exception as exc:
                if self._closing.is_set() or not self.context.ok():
                    break
                self.get_logger().error(f'{camera}: frame failed: {exc}')
                time.sleep(1.0)
        self.world.close_renderers()

    # --- lab only ----------------------------------------------------------------------------------
    def publish_truth(self) -> None:
        try:
            self.truth_pub.publish(ros_convert.state_to_msg(self.world.true_state(), stamp=self.get_clock().now().to_msg()))
        except Exception as exc:
            if self.context.ok():
                self.get_logger().error(f'true state failed: {exc}')

    def reset_scene(self, req: ResetScene.Request, res: ResetScene.Response) -> ResetScene.Response:
        task = req.task or self.world.task.name
        try:
            state = self._reset_cell(task, int(req.seed))
        except (ValueError, RuntimeError) as exc:
            res.success, res.message = False, str(exc)
            self.get_logger().warn(f'reset refused: {exc}')
            return res
        res.success, res.message = True, f'{task} set up with seed {req.seed}'
        self.publish_camera_truth()
        res.true_state = ros_convert.state_to_msg(state, stamp=self.get_clock().now().to_msg())
        self.get_logger().info(res.message)
        self.publish_truth()
        return res

    def publish_camera_truth(self) -> None:
        try:
            self.camera_truth_pub.publish(String(data=camera_truth_text(self.world)))
        except Exception as exc:
            self.get_logger().error(f'true camera poses failed: {exc}')

    def on_fault(self, msg: String) -> None:
        words = msg.data.split()
        if not words or words[0] != 'reflex':
            self.get_logger().warn(f'/lab/fault: unknown fault {msg.data!r} (expected "reflex [fraction]")')
            return
        try:
            fraction = float(words[1]) if len(words) > 1 else 0.5
        except ValueError:
            self.get_logger().warn(f'/lab/fault: {words[1]!r} is not a fraction of the motion')
            return
        self._inject_reflex(fraction)
        self.get_logger().info(f'the next motion stops with a reflex {fraction:.0%} of the way')

    def close(self) -> None:
        self._closing.set()
        for t in self._drivers:
            t.join(timeout=5.0)
        self._close_cell()


def main() -> int:
    from mde_core.ros_runtime import run
    return run(LabNode, threads=4)
