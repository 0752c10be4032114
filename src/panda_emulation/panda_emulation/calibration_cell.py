"""The emulated cell set up for calibrating its cameras, as a lab does it: a checkerboard target
lies on the table, the arm moves the wrist camera through poses that look at it, and the cell
records what a real one could: the images (with the sensor model, so with its noise), the
cameras' intrinsics (camera_info) and the arm's reported grasp-frame pose of each image's
instant. The target exists only in this calibration scene, never in a task scene.

The target is the classic checkerboard (Checkerboard, what `./mde calibrate` estimates from) or a
ChArUco board (CharucoProp: mde_perception.charuco's board drawn cell by cell), which the
simulated labs lay on their table for `./mde calibrate --cell` (install_calibration_scene).

The cameras are the cell's (EmulatedWorld's cell_seed): they truly sit off their design poses by
the sensor model's mounting error. `true_poses()` reads where they are, for reporting an
estimate's error in the emulation only; an estimator must never be given it.

Plain Python, no ROS; mde_perception.calibrate estimates the calibration from what this records.
"""
from __future__ import annotations

import math
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np
from mde_core.charuco import CharucoTarget, aim_hand_poses, black_runs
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

    def middle(self) -> np.ndarray:
        """The printed face's middle in world."""
        return np.array([*self.center, self.plate_thickness + PRINT_M])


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


@dataclass(frozen=True)
class CharucoProp:
    """A printed ChArUco board (mde_perception.charuco.CharucoTarget) on a plate lying on the
    table, its middle at `center` (x, y), turned by `yaw` about the vertical. The board's frame
    (OpenCV's: x along the first row, y down the columns, z into the board) has z pointing down
    into the table: at yaw 0 its x is the world's x and its y the world's -y."""
    target: CharucoTarget = CharucoTarget()
    center: tuple[float, float] = (0.50, 0.05)
    yaw: float = 0.0
    plate_thickness: float = 0.003
    px_per_square: int = 8           # the drawing's grid: 8 cells a square, a 4x4 marker 6 of them

    def origin_in_world(self) -> tuple[np.ndarray, np.ndarray]:
        """(position, rotation) of the board frame in world, as built."""
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]) @ np.diag([1.0, -1.0, -1.0])
        w, h = self.target.size
        top = self.plate_thickness + PRINT_M
        return np.array([*self.center, top]) - rot @ np.array([w / 2.0, h / 2.0, 0.0]), rot

    def middle(self) -> np.ndarray:
        return np.array([*self.center, self.plate_thickness + PRINT_M])


def charuco_parts(prop: CharucoProp, *, name: str = 'calibration_target') -> MjcfParts:
    """The ChArUco board as MuJoCo geoms: a white plate (a square's margin) and its black cells,
    merged along each row. Visual only, matte."""
    t = prop.target
    cell = t.square / prop.px_per_square
    w, h = t.size
    origin, rot = prop.origin_in_world()
    quat = ' '.join(f'{v:.9g}' for v in quat_from_matrix(rot))
    geoms = [_geom(f'{name}_plate', (w / 2.0, h / 2.0, PRINT_M + prop.plate_thickness / 2.0),
                   (w / 2.0 + t.square, h / 2.0 + t.square, prop.plate_thickness / 2.0), 'calib_white')]
    for k, (row, col, n) in enumerate(black_runs(t, prop.px_per_square)):
        geoms.append(_geom(f'{name}_b{k}', ((col + n / 2.0) * cell, (row + 0.5) * cell, PRINT_M / 2.0),
                           (n * cell / 2.0, cell / 2.0, PRINT_M / 2.0), 'calib_black'))
    body = f'<body name="{name}" pos="{" ".join(f"{v:.9g}" for v in origin)}" quat="{quat}">' + ''.join(geoms) + '</body>'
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

    def __init__(self, *, cell_seed: int = 0, sensor_model: str = 'd435', board: Checkerboard | CharucoProp | None = None,
                 camera_width: int = 640, camera_height: int = 480) -> None:
        self.board = board or Checkerboard()
        self.world = EmulatedWorld(TASK, sensor_model=sensor_model, cell_seed=cell_seed,
                                   camera_width=camera_width, camera_height=camera_height)
        install_calibration_scene(self.world, self.board)
        self.world.reset(SCENE, 0)
        clear_table(self.world)

    def close(self) -> None:
        self.world.close_renderers()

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
        return aim_hand_poses(n, self.board.middle(), hand_mount, seed=seed, distance=distance, tilt_deg=tilt_deg)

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
        return move_grasp_frame(self.world, position, quaternion, speed=speed, rest_s=rest_s)

    # --- emulation only ---------------------------------------------------------------------
    def true_poses(self) -> dict[str, tuple[str, np.ndarray, np.ndarray]]:
        return true_camera_poses(self.world)


def install_calibration_scene(world: EmulatedWorld, board: Checkerboard | CharucoProp) -> None:
    """Give an emulated world a scene named `calibration`: the task TASK's table with the board
    on it (reset(SCENE, seed) sets it up; clear_table then lays the rods aside)."""
    w = world
    parts = charuco_parts(board) if isinstance(board, CharucoProp) else target_parts(board)
    scene = _Scene(load_task(TASK), w._cfg, w.camera_width, w.camera_height, extra=[parts])
    w.cameras.mount(scene.model)
    # A real pixel integrates the light over its area; the task scenes render without
    # anti-aliasing (speed), which moves a checkerboard corner by 0.4 px rms at random. Here,
    # where the estimate lives on subpixel corners, 4 samples per pixel (0.1 px rms).
    scene.model.vis.quality.offsamples = 4
    with w._lock:
        w._generation += 1
        scene.generation = w._generation
        w._scenes[SCENE] = scene


def clear_table(world: EmulatedWorld) -> None:
    """Lay the task's rods aside, near the robot's base, out of the target's way."""
    w = world
    with w._lock:
        m, d = w.model, w.data
        for k, spec in enumerate(w.task.rods):
            adr = m.joint(spec.name).qposadr[0]
            d.qpos[adr:adr + 3] = [0.16, 0.36 + 0.05 * k, spec.size[2] / 2.0 + 0.0005]
            d.qpos[adr + 3:adr + 7] = [1.0, 0.0, 0.0, 0.0]
            d.qvel[m.joint(spec.name).dofadr[0]:m.joint(spec.name).dofadr[0] + 6] = 0.0
        mujoco.mj_forward(m, d)
    w.settle(0.3)


class Unreachable(ValueError):
    """A grasp-frame pose the emulated arm's inverse kinematics cannot reach."""


def move_grasp_frame(world: EmulatedWorld, position, quaternion, *, speed: float = 0.25, rest_s: float = 0.3,
                     should_stop: Callable[[], bool] | None = None, progress: Callable[[float], None] | None = None,
                     check_reach: bool = False) -> bool:
    """A straight move of an emulated arm's grasp frame to any pose (the skills only ever point
    the hand down), then rest_s of holding still; True when it converged. should_stop() true:
    the arm holds where it is and False comes back; progress(fraction) now and then;
    check_reach: Unreachable, before anything moves, where the inverse kinematics finds no
    joint configuration for the pose."""
    w = world
    ctl = w._ctl
    if not w._exec_lock.acquire(blocking=False):
        raise RuntimeError('cannot move the arm while a skill runs')
    try:
        p0, q0 = w._scene.kin.fk(w._q_ref)
        if check_reach:
            _, ok = w._scene.kin.solve(w._q_ref, np.asarray(position, float) + w._ee_bias, np.asarray(quaternion, float),
                                       tol=1e-4)
            w._scene.kin.fk(w._q_ref)
            if not ok:
                raise Unreachable(f'no joint configuration of the arm puts the grasp frame at {np.round(position, 3).tolist()} '
                                  'with that orientation: unreachable')
        traj = CartesianTrajectory.plan(p0 - w._ee_bias, q0, np.asarray(position, float), np.asarray(quaternion, float),
                                        speed=speed, angular_speed=ctl['angular_speed'])
        dt = w.model.opt.timestep
        t, converged, step = 0.0, False, 0
        while t < traj.duration + ctl['settle_time_limit']:
            if should_stop is not None and should_stop():
                break
            if progress is not None and step % 50 == 0:
                progress(min(1.0, t / max(traj.duration, 1e-9)))
            step += 1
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


def true_camera_poses(world: Any) -> dict[str, tuple[str, np.ndarray, np.ndarray]]:
    """Where a world's cameras truly are: {camera: (mount, position, rotation)} in their mount
    frame (world; the grasp frame for the wrist camera), from one instant's true state and camera
    models (an EmulatedWorld, or the franky lab's world: EmulatedCameras' World protocol). For
    reporting an estimate's error only."""
    with world.reading() as scene:      # the state and the cameras of one instant, nothing rendered
        state = world.true_state_locked()
        models = {cam: world.cameras._camera_model_now(scene, cam) for cam in (OVERHEAD, HAND_CAMERA)}
    out = {}
    for cam, mount in ((OVERHEAD, 'world'), (HAND_CAMERA, 'grasp')):
        model = models[cam]
        if mount == 'world':
            out[cam] = (mount, model.position.copy(), model.rotation.copy())
        else:
            r = quat_to_matrix(state.ee_quaternion)
            out[cam] = (mount, r.T @ (model.position - state.ee_position), r.T @ model.rotation)
    return out
