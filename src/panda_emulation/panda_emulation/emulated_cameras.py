"""The emulated cameras: the fixed overhead camera and the wrist camera of the MuJoCo Panda,
rendered at one instant with the true state (EmulatedWorld.capture), with their OpenCV camera
models. Plain Python, no ROS; part of EmulatedWorld (emulator.py), which owns the physics lock
these readers take. The world is seen through the two protocols below (emulator.py imports this
module, so this one does not import it)."""
from __future__ import annotations

import math
import threading
import zlib
from collections.abc import Sequence
from contextlib import AbstractContextManager
from typing import Protocol

import mujoco
import numpy as np
from mde_core.camera import CameraModel
from mde_core.geometry import quat_multiply
from mde_core.tasks import world_config
from mde_core.world import WorldState

from .arm import HAND_CAMERA
from .sensor_model import SensorModel, check_model, mounting_error

CAMERAS = ('overhead_camera', HAND_CAMERA)


class Scene(Protocol):
    """A compiled scene as the cameras read it (emulator._Scene)."""
    model: mujoco.MjModel
    data: mujoco.MjData
    cameras: dict[str, int]     # camera name -> id in the model
    generation: int             # a new one for every compiled scene


class World(Protocol):
    """What the cameras read of the world they belong to (emulator.EmulatedWorld)."""

    def reading(self) -> AbstractContextManager[Scene]:
        """The physics lock held as a reader; the scene of that moment."""
        ...

    def true_state_locked(self) -> WorldState:
        """The true state, for a caller inside reading()."""
        ...


class EmulatedCameras:
    """The cameras of one EmulatedWorld, images width x height; renderers are per thread (GL
    contexts are thread-bound)."""

    def __init__(self, world: World, width: int, height: int, sensor_model: str = 'none',
                 cell_seed: int | None = None) -> None:
        self.world = world
        self.width, self.height = int(width), int(height)
        self._local = threading.local()
        self.sensor_model = check_model(sensor_model)
        # the cell: where its cameras truly sit against their design poses (sensor_model.py)
        self.cell_seed = int(world_config().get('cell_seed', 0) if cell_seed is None else cell_seed)
        self.sensors: dict[str, SensorModel] = {}
        self.reseed('')

    def mount(self, model: mujoco.MjModel) -> None:
        """Put each camera of a freshly compiled scene where this cell's camera truly sits: its
        design pose moved by the sensor model's mounting error (none under `none`). Once per
        compiled model, before anything renders; every scene of the cell gets the same error."""
        for cam in CAMERAS:
            cid = model.camera(cam).id
            offset, turn = mounting_error(self.sensor_model, cam, self.cell_seed, on_hand=cam == HAND_CAMERA)
            model.cam_pos[cid] = model.cam_pos[cid] + offset
            model.cam_quat[cid] = quat_multiply(turn, model.cam_quat[cid])

    def reseed(self, scene: str) -> None:
        """New sensor noise streams for a scene (a task and seed): the same scene, the same noise."""
        base = zlib.crc32(scene.encode())
        self.sensors = {cam: SensorModel(self.sensor_model, seed=base + 7919 * i) for i, cam in enumerate(CAMERAS)}

    def close_renderers(self) -> None:
        """Release this thread's renderers (their GL contexts)."""
        for per_camera in getattr(self._local, 'renderers', {}).values():
            for r in per_camera.values():
                r.close()
        self._local.renderers = {}

    @staticmethod
    def check(camera: str) -> None:
        if camera not in CAMERAS:
            raise ValueError(f'unknown camera {camera!r}: expected one of {", ".join(CAMERAS)}')

    def camera_model(self, camera: str) -> CameraModel:
        self.check(camera)
        with self.world.reading() as scene:
            return self._camera_model_now(scene, camera)

    def _camera_model_now(self, scene: Scene, camera: str) -> CameraModel:
        """The camera's model at the current physics state (caller holds the lock)."""
        cid = scene.cameras[camera]
        m, d = scene.model, scene.data
        fovy = math.radians(float(m.cam_fovy[cid]))
        pos = d.cam_xpos[cid].copy()
        rot = d.cam_xmat[cid].reshape(3, 3) @ np.diag([1.0, -1.0, -1.0])  # MuJoCo -> OpenCV axes
        width, h = self.width, self.height
        f = 0.5 * h / math.tan(fovy / 2.0)
        # MuJoCo samples pixel i at i + 0.5: the OpenCV principal point is W/2 - 0.5.
        return CameraModel(width, h, f, f, width / 2.0 - 0.5, h / 2.0 - 0.5, pos, rot, name=camera)

    def _renderers(self, scene: Scene) -> dict[str, mujoco.Renderer]:
        """This thread's renderers for a scene, one per camera (GL contexts are thread-bound; one
        per camera so that several cameras can be posed at one instant and drawn afterwards). Kept
        per scene: switching tasks back and forth does not rebuild them."""
        by_scene = getattr(self._local, 'renderers', None)
        if by_scene is None:
            by_scene = self._local.renderers = {}
        return by_scene.setdefault(scene.generation, {})

    def _make_renderer(self, model: mujoco.MjModel) -> mujoco.Renderer:
        r = mujoco.Renderer(model, self.height, self.width)
        r.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = 0
        r.scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = 0
        return r

    def render(self, camera: str) -> tuple[np.ndarray, np.ndarray]:
        """(rgb uint8 HxWx3, depth float32 HxW in metres, planar) from a camera at the current state."""
        _, frames = self.capture([camera])
        rgb, depth, _ = frames[camera]
        return rgb, depth

    def capture(self, cameras: Sequence[str] = CAMERAS) -> tuple[WorldState, dict[str, tuple[np.ndarray, np.ndarray, CameraModel]]]:
        """The true state and each camera's images and model, all of one instant: the moving hand
        camera's pose, the robot state and the images agree even while a skill runs."""
        for cam in cameras:
            self.check(cam)
        while True:
            # under the lock: a reset may swap the scene (and its model) at any other moment
            with self.world.reading() as scene:
                renderers = self._renderers(scene)
                missing = [cam for cam in cameras if cam not in renderers]
                if not missing:
                    renderers = {cam: renderers[cam] for cam in cameras}
                    for cam, r in renderers.items():
                        r.update_scene(scene.data, camera=scene.cameras[cam])
                    models = {cam: self._camera_model_now(scene, cam) for cam in cameras}
                    state = self.world.true_state_locked()
                    break
            # Building a renderer takes 60 ms to 0.45 s (GL context, model upload; the more the
            # machine is loaded, the longer) and needs only the model, which never changes: build it without holding up the physics
            # and the state readers, then look again (the scene may have been swapped meanwhile).
            for cam in missing:
                renderers[cam] = self._make_renderer(scene.model)
        frames = {}
        for cam, r in renderers.items():
            rgb = r.render().copy()
            r.enable_depth_rendering()
            depth = r.render().astype(np.float32)
            r.disable_depth_rendering()
            rgb, depth = self.sensors[cam].apply(rgb, depth, models[cam].fx)
            frames[cam] = (rgb, depth, models[cam])
        return state, frames
