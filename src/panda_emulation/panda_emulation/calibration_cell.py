"""The emulated cell set up for calibrating its cameras, as a lab does it: a checkerboard target
lies on the table, the arm moves the wrist camera through poses that look at it, and the cell
records what a real one could: the images (with the sensor model, so with its noise), the
cameras' intrinsics (camera_info) and the arm's reported grasp-frame pose of each image's
instant. The target exists only in this calibration scene, never in a task scene.

The cameras are the cell's (EmulatedWorld's cell_seed): they truly sit off their design poses by
the sensor model's mounting error. `true_poses()` reads where they are, for reporting an
estimate's error in the emulation only; an estimator must never be given it.

Plain Python, no ROS; mde_perception.calibrate estimates the calibration from what this records.
"""
from __future__ import annotations

import math
from collections.abc import Callable, Iterator
from dataclasses import dataclass

import mujoco
import numpy as np
from mde_core.geometry import quat_from_matrix, quat_to_matrix
from mde_core.scene_mjcf import MjcfParts
from mde_core.tasks import load_task

from .arm import HAND_CAMERA
from .controllers import CartesianTrajectory
from .emulator import EmulatedWorld, _Scene

OVERHEAD = 'overhead_camera'
SCENE = 'calibration'
TASK = 'rod_in_box'            # the table the target lies on (the rods are moved aside)


@dataclass(frozen=True)
class Checkerboard:
    """A printed checkerboard on a plate: `corners` inner corners (x, y), squares of `square` m.
    Its frame: origin at the first inner corner, x along the first row, z out of the printed face
    (up when it lies on the table); the plate's centre at `center` (x, y) on the table, turned by
    `yaw` (where the lab put it: a guess for aiming the camera, not used by the estimate)."""
    corners: tuple[int, int] = (7, 6)
    square: float = 0.030
    center: tuple[float, float] = (0.50, 0.05)
    yaw: float = 0.0
    plate_thickness: float = 0.003

    def origin_in_world(self) -> tuple[np.ndarray, np.ndarray]:
        """(position, rotation) of the board frame in world, as built."""
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        nx, ny = self.corners
        half = np.array([(nx - 1) * self.square / 2.0, (ny - 1) * self.square / 2.0, 0.0])
        top = self.plate_thickness + PRINT_M
        return np.array([*self.center, top]) - rot @ half, rot


PRINT_M = 0.0002               # the black squares stand this much above the white plate


def target_parts(board: Checkerboard) -> MjcfParts:
    """The board as MuJoCo geoms: a white plate with black squares (one square's white margin).
    Visual only (no contacts); matte, so no highlight moves a corner."""
    nx, ny = board.corners
    sq = board.square
    origin, rot = board.origin_in_world()
    quat = ' '.join(f'{v:.9g}' for v in quat_from_matrix(rot))
    geoms = []
    plate_half = ((nx + 3) * sq / 2.0, (ny + 3) * sq / 2.0, board.plate_thickness / 2.0)
    centre = ((nx - 1) * sq / 2.0, (ny - 1) * sq / 2.0, -PRINT_M - board.plate_thickness / 2.0)
    geoms.append(_geom('calib_plate', centre, plate_half, 'calib_white'))
    for i in range(nx + 1):            # squares (i, j) span corners i-1..i, j-1..j
        for j in range(ny + 1):
            if (i + j) % 2:
                continue
            pos = ((i - 0.5) * sq, (j - 0.5) * sq, -PRINT_M / 2.0)
            geoms.append(_geom(f'calib_sq_{i}_{j}', pos, (sq / 2.0, sq / 2.0, PRINT_M / 2.0), 'calib_black'))
    body = f'<body name="calibration_target" pos="{" ".join(f"{v:.9g}" for v in origin)}" quat="{quat}">' + ''.join(geoms) + '</body>'
    asset = ('<material name="calib_white" rgba="0.92 0.92 0.92 1" specular="0" shininess="0" reflectance="0"/>'
             '<material name="calib_black" rgba="0.03 0.03 0.03 1" specular="0" shininess="0" reflectance="0"/>')
    return MjcfParts(asset=asset, worldbody=body)


def _geom(name: str, pos, half, material: str) -> str:
    return (f'<geom name="{name}" type="box" pos="{" ".join(f"{v:.9g}" for v in pos)}" '
            f'size="{" ".join(f"{v:.9g}" for v in half)}" material="{material}" contype="0" conaffinity="0"/>')


@dataclass
class View:
    """One image of a camera with what the cell reports beside it (no true camera pose)."""
    camera: str
    rgb: np.ndarray
    depth: np.ndarray
    intrinsics: tuple[float, float, float, float]   # fx, fy, cx, cy (px), as camera_info has them
    size: tuple[int, int]                           # width, height
    ee_position: np.ndarray                         # the grasp frame of the image's instant, in world
    ee_quaternion: np.ndarray


class CalibrationCell:
    """The emulated cell with the target on its table (see the module's doc)."""

    def __init__(self, *, cell_seed: int = 0, sensor_model: str = 'd435', board: Checkerboard | None = None,
                 camera_width: int = 640, camera_height: int = 480) -> None:
        self.board = board or Checkerboard()
        self.world = EmulatedWorld(TASK, sensor_model=sensor_model, cell_seed=cell_seed,
                                   camera_width=camera_width, camera_height=camera_height)
        w = self.world
        scene = _Scene(load_task(TASK), w._cfg, w.camera_width, w.camera_height, extra=[target_parts(self.board)])
        w.cameras.mount(scene.model)
        # A real pixel integrates the light over its area; the task scenes render without
        # anti-aliasing (speed), which moves a checkerboard corner by 0.4 px rms at random. Here,
        # where the estimate lives on subpixel corners, 4 samples per pixel (0.1 px rms).
        scene.model.vis.quality.offsamples = 4
        w._generation += 1
        scene.generation = w._generation
        w._scenes[SCENE] = scene
        w.reset(SCENE, 0)
        self._clear_table()

    def close(self) -> None:
        self.world.close_renderers()

    def _clear_table(self) -> None:
        """Lay the task's rods aside, near the robot's base, out of the target's way."""
        w = self.world
        with w._lock:
            m, d = w.model, w.data
            for k, spec in enumerate(w.task.rods):
                adr = m.joint(spec.name).qposadr[0]
                d.qpos[adr:adr + 3] = [0.16, 0.36 + 0.05 * k, spec.size[2] / 2.0 + 0.0005]
                d.qpos[adr + 3:adr + 7] = [1.0, 0.0, 0.0, 0.0]
                d.qvel[m.joint(spec.name).dofadr[0]:m.joint(spec.name).dofadr[0] + 6] = 0.0
            mujoco.mj_forward(m, d)
        w.settle(0.3)

    # --- what the cell records --------------------------------------------------------------
    def capture(self, camera: str) -> View:
        state, frames = self.world.capture([camera])
        rgb, depth, model = frames[camera]
        return View(camera, rgb, depth, (model.fx, model.fy, model.cx, model.cy), (model.width, model.height),
                    state.ee_position.copy(), state.ee_quaternion.copy())

    def overhead_views(self, n: int) -> list[View]:
        """n frames of the fixed camera with the arm at its home pose, clear of the target (each
        frame its own noise: averaging them is what a lab does with a static target)."""
        return [self.capture(OVERHEAD) for _ in range(n)]

    def hand_poses(self, n: int, hand_mount: tuple[np.ndarray, np.ndarray], *, seed: int = 0,
                   distance: tuple[float, float] = (0.32, 0.42), tilt_deg: float = 30.0) -> list[tuple[np.ndarray, np.ndarray]]:
        """n grasp-frame poses (position, quaternion) from which the wrist camera looks at the
        target's middle from `distance`, tilted up to `tilt_deg` from straight down, turned about
        its view up to 40 deg. `hand_mount` (position, rotation of the camera in the grasp frame)
        is what the lab believes (the design), good enough to aim with."""
        rng = np.random.default_rng(seed)
        origin, rot = self.board.origin_in_world()
        nx, ny = self.board.corners
        middle = origin + rot @ np.array([(nx - 1) * self.board.square / 2.0, (ny - 1) * self.board.square / 2.0, 0.0])
        cam_in_grasp, cam_rot_in_grasp = (np.asarray(v, dtype=float) for v in hand_mount)
        poses = []
        for k in range(n):
            # spread the tilts' directions evenly, so that the rotations span more than one axis
            az = 2.0 * math.pi * (k + rng.uniform(-0.2, 0.2)) / max(n, 1)
            tilt = math.radians(tilt_deg) * math.sqrt(rng.uniform(0.3, 1.0))
            up = np.array([math.sin(tilt) * math.cos(az), math.sin(tilt) * math.sin(az), math.cos(tilt)])
            cam_pos = middle + rng.uniform(*distance) * up
            z = -up                                      # optical axis towards the target
            # image x as near world -y as the tilt allows: the hand's yaw near 0, mid-range of joint 7
            x = np.array([0.0, -1.0, 0.0]) + z * z[1]
            x /= np.linalg.norm(x)
            y = np.cross(z, x)
            roll = math.radians(rng.uniform(-40.0, 40.0))
            cam_rot = np.column_stack([x, y, z]) @ np.array([[math.cos(roll), -math.sin(roll), 0.0],
                                                             [math.sin(roll), math.cos(roll), 0.0], [0.0, 0.0, 1.0]])
            grasp_rot = cam_rot @ cam_rot_in_grasp.T
            grasp_pos = cam_pos - grasp_rot @ cam_in_grasp
            poses.append((grasp_pos, quat_from_matrix(grasp_rot)))
        return poses

    def hand_views(self, poses: list[tuple[np.ndarray, np.ndarray]], *,
                   progress: Callable[[int, int], None] | None = None) -> Iterator[View]:
        """Move the grasp frame to each pose, let the arm come to rest, capture the wrist camera."""
        for k, (pos, quat) in enumerate(poses):
            self.move_grasp_frame(pos, quat)
            yield self.capture(HAND_CAMERA)
            if progress is not None:
                progress(k + 1, len(poses))

    def move_grasp_frame(self, position, quaternion, *, speed: float = 0.25, rest_s: float = 0.3) -> bool:
        """A straight move of the grasp frame to any pose (the skills only ever point the hand
        down), then rest_s of holding still; True when it converged."""
        w = self.world
        ctl = w._ctl
        if not w._exec_lock.acquire(blocking=False):
            raise RuntimeError('cannot move the arm while a skill runs')
        try:
            p0, q0 = w._scene.kin.fk(w._q_ref)
            traj = CartesianTrajectory.plan(p0 - w._ee_bias, q0, np.asarray(position, float), np.asarray(quaternion, float),
                                            speed=speed, angular_speed=ctl['angular_speed'])
            dt = w.model.opt.timestep
            t, converged = 0.0, False
            while t < traj.duration + ctl['settle_time_limit']:
                w._control_step(traj.at(t))
                t += dt
                if t >= traj.duration:
                    p, q, v = w._measured()
                    err = np.linalg.norm(p - traj.p1)
                    if err < 1e-3 and v < 0.005:
                        converged = True
                        break
            for _ in range(int(round(rest_s / dt))):
                w._control_step(None)
            return converged
        finally:
            w._exec_lock.release()

    # --- emulation only ---------------------------------------------------------------------
    def true_poses(self) -> dict[str, tuple[str, np.ndarray, np.ndarray]]:
        """Where the cameras truly are: {camera: (mount, position, rotation)} in their mount frame
        (world; the grasp frame for the wrist camera). For reporting an estimate's error only."""
        state = self.world.true_state()
        out = {}
        for cam, mount in ((OVERHEAD, 'world'), (HAND_CAMERA, 'grasp')):
            model = self.world.camera_model(cam)
            if mount == 'world':
                out[cam] = (mount, model.position.copy(), model.rotation.copy())
            else:
                r = quat_to_matrix(state.ee_quaternion)
                out[cam] = (mount, r.T @ (model.position - state.ee_position), r.T @ model.rotation)
        return out
