"""A small MuJoCo scene for perception tests that do not need the full emulated world: table, the
task's two coloured square bars, a floating parallel gripper (palm + two fingers, grey) with a
hand camera, an optional green drawer handle, an overhead camera (straight down, or tilted).

Bodies are mocap-driven: the tests place rods and the gripper exactly, so the true poses are known
without running physics.
"""
from __future__ import annotations

import math
import os

os.environ.setdefault('MUJOCO_GL', 'egl')

import mujoco
import numpy as np
from mde_core.geometry import quat_from_yaw
from mde_core.tasks import load_task
from mde_core.world import ObjectState, WorldState
from mde_perception.camera import CameraModel, Frame

RGBA = {'red': '0.8 0.1 0.1 1', 'blue': '0.1 0.2 0.8 1'}
W, H = 640, 480


def _xml(task, overhead_pos, overhead_xyaxes, with_handle: bool) -> str:
    rods = ''.join(
        f'<body name="{r.name}" mocap="true" pos="0.5 0 {r.size[2] / 2}">'
        f'<geom type="box" size="{r.size[0] / 2} {r.size[1] / 2} {r.size[2] / 2}" rgba="{RGBA[r.color]}"/></body>'
        for r in task.rods)
    handle = ('<body name="handle" mocap="true" pos="0.5 -0.2 0.08"><geom type="box" size="0.07 0.007 0.007" '
              'rgba="0.1 0.7 0.1 1"/></body>') if with_handle else ''
    # Grasp frame at the fingertips' centre; z points up out of the hand here (the palm sits above
    # the grasp point), fingers close along y. The hand camera looks down past the palm.
    return f"""
<mujoco>
  <visual><global offwidth="{W}" offheight="{H}"/><quality shadowsize="0"/></visual>
  <worldbody>
    <light pos="0.5 0 2.0" dir="0 0 -1" diffuse="0.7 0.7 0.7"/>
    <light pos="0.0 0.5 1.5" dir="0.3 -0.3 -1" diffuse="0.3 0.3 0.3"/>
    <geom name="table" type="box" pos="0.5 0 -0.02" size="0.5 0.6 0.02" rgba="0.6 0.6 0.58 1"/>
    {rods}{handle}
    <body name="hand" mocap="true" pos="0.5 0.4 0.3">
      <geom name="palm" type="box" pos="0 0 0.06" size="0.02 0.1 0.03" rgba="0.9 0.9 0.9 1"/>
      <body name="finger_l" pos="0 0.04 0.02"><geom type="box" size="0.01 0.005 0.025" rgba="0.3 0.3 0.3 1"/></body>
      <body name="finger_r" pos="0 -0.04 0.02"><geom type="box" size="0.01 0.005 0.025" rgba="0.3 0.3 0.3 1"/></body>
      <camera name="hand" pos="-0.06 0 0.12" xyaxes="0 -1 0 0.866 0 0.5" fovy="70"/>
    </body>
    <camera name="overhead" pos="{overhead_pos}" xyaxes="{overhead_xyaxes}" fovy="45"/>
  </worldbody>
</mujoco>"""


class MiniScene:
    def __init__(self, task_name: str = 'rod_in_box', *, tilted: bool = False, with_handle: bool = False):
        self.task = load_task(task_name)
        if tilted:
            a = math.radians(37)    # camera in front of the table looking back and down
            pos = f'{0.5 + math.sin(a) * 1.0} 0 {math.cos(a) * 1.0}'
            axes = f'0 1 0 {-math.cos(a)} 0 {math.sin(a)}'
        else:
            pos, axes = '0.5 0 1.0', '1 0 0 0 1 0'
        self.model = mujoco.MjModel.from_xml_string(_xml(self.task, pos, axes, with_handle))
        self.model.vis.quality.offsamples = 4
        self.data = mujoco.MjData(self.model)
        self.renderer = mujoco.Renderer(self.model, H, W)
        self.gripper_width = 0.08
        self.set_hand([0.5, 0.4, 0.3], 0.0, 0.08)
        mujoco.mj_forward(self.model, self.data)

    def _mocap(self, body: str) -> int:
        return int(self.model.body_mocapid[self.model.body(body).id])

    def set_rod(self, name: str, xyz, quat) -> None:
        i = self._mocap(name)
        self.data.mocap_pos[i] = xyz
        self.data.mocap_quat[i] = quat
        mujoco.mj_forward(self.model, self.data)

    def set_rod_flat(self, name: str, x: float, y: float, yaw: float) -> None:
        size = self.task.rod(name).size
        self.set_rod(name, [x, y, size[2] / 2.0], quat_from_yaw(yaw))

    def set_handle(self, xyz) -> None:
        self.data.mocap_pos[self._mocap('handle')] = xyz
        mujoco.mj_forward(self.model, self.data)

    def set_hand(self, xyz, yaw: float, width: float) -> None:
        """Grasp frame pose and finger opening (fingers move in the hand body's y)."""
        i = self._mocap('hand')
        self.data.mocap_pos[i] = xyz
        self.data.mocap_quat[i] = quat_from_yaw(yaw)
        self.gripper_width = width
        half = width / 2.0 + 0.005
        self.model.body_pos[self.model.body('finger_l').id] = [0, half, 0.02]
        self.model.body_pos[self.model.body('finger_r').id] = [0, -half, 0.02]
        mujoco.mj_forward(self.model, self.data)

    @property
    def ee_position(self) -> np.ndarray:
        return self.data.mocap_pos[self._mocap('hand')].copy()

    @property
    def ee_quaternion(self) -> np.ndarray:
        return self.data.mocap_quat[self._mocap('hand')].copy()

    def camera_model(self, camera: str) -> CameraModel:
        cid = self.model.camera(camera).id
        rot = self.data.cam_xmat[cid].reshape(3, 3) @ np.diag([1.0, -1.0, -1.0])
        return CameraModel.from_fovy(W, H, float(self.model.cam_fovy[cid]), self.data.cam_xpos[cid].copy(), rot)

    def render(self, camera: str) -> tuple[np.ndarray, np.ndarray]:
        self.renderer.update_scene(self.data, camera=camera)
        rgb = self.renderer.render().copy()
        self.renderer.enable_depth_rendering()
        self.renderer.update_scene(self.data, camera=camera)
        depth = self.renderer.render().copy()
        self.renderer.disable_depth_rendering()
        return rgb, depth

    def frame(self, camera: str, stamp: float = 0.0) -> Frame:
        rgb, depth = self.render(camera)
        return Frame(rgb, depth, self.camera_model(camera), stamp)

    def true_state(self) -> WorldState:
        objs = []
        for r in self.task.rods:
            i = self._mocap(r.name)
            objs.append(ObjectState(r.name, 'rod', self.data.mocap_pos[i].copy(), self.data.mocap_quat[i].copy(), r.size))
        objs.append(self.task.box_object() if self.task.box is not None else self.task.drawer_object(0.0))
        return WorldState(self.ee_position, self.ee_quaternion, self.gripper_width, objs)
