"""The emulated cameras' mounting (extrinsic) error: under the d435 sensor model each camera truly
sits off its design pose by the distance and angle sensor_model.py states, in a direction fixed
by the cell's seed: the same for every task scene and reset of one cell (a camera does not move
between trials), another for another cell; under `none` the cameras sit exactly at their design
poses, the ones config/calibration/nominal.yaml holds."""
from __future__ import annotations

import math
import os

os.environ.setdefault('MUJOCO_GL', 'egl')

import numpy as np
import pytest
from mde_core.geometry import quat_to_matrix
from mde_perception.calibration import Calibration
from panda_emulation.emulator import EmulatedWorld
from panda_emulation.sensor_model import D435, mounting_error

ROOT = __import__('pathlib').Path(__file__).resolve().parents[2]
CAMS = ('overhead_camera', 'hand_camera')


def mounts(world: EmulatedWorld) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Each camera's pose in its mount frame: world for the overhead camera, the grasp frame for the hand's."""
    state = world.true_state()
    r_ee = quat_to_matrix(state.ee_quaternion)
    out = {}
    for cam in CAMS:
        m = world.camera_model(cam)
        out[cam] = ((m.position.copy(), m.rotation.copy()) if cam == 'overhead_camera'
                    else (r_ee.T @ (m.position - state.ee_position), r_ee.T @ m.rotation))
    return out


def angle_deg(a: np.ndarray, b: np.ndarray) -> float:
    return math.degrees(math.acos(min(1.0, (np.trace(a.T @ b) - 1.0) / 2.0)))


@pytest.fixture(scope='module')
def design():
    cal = Calibration.load(ROOT / 'config' / 'calibration' / 'nominal.yaml')
    return {cam: (cal.mount(cam).position, cal.mount(cam).rotation) for cam in CAMS}


def world(sensor_model: str, cell_seed: int) -> EmulatedWorld:
    return EmulatedWorld('rod_in_box', sensor_model=sensor_model, cell_seed=cell_seed, camera_width=64, camera_height=48)


def test_exact_cameras_sit_at_their_design_poses(design):
    w = world('none', 5)
    for cam, (pos, rot) in mounts(w).items():
        np.testing.assert_allclose(pos, design[cam][0], atol=1e-6)
        np.testing.assert_allclose(rot, design[cam][1], atol=1e-6)
    assert np.all(mounting_error('none', 'overhead_camera', 5, on_hand=False)[0] == 0.0)


def test_a_cells_cameras_sit_off_their_design_by_the_stated_error_the_same_in_every_scene(design):
    w = world('d435', 0)
    first = mounts(w)
    sizes = {'overhead_camera': (D435.fixed_offset_m, D435.fixed_tilt_deg), 'hand_camera': (D435.hand_offset_m, D435.hand_tilt_deg)}
    for cam, (pos, rot) in first.items():
        assert np.linalg.norm(pos - design[cam][0]) == pytest.approx(sizes[cam][0], abs=2e-6), cam
        assert angle_deg(rot, design[cam][1]) == pytest.approx(sizes[cam][1], abs=1e-3), cam
    # other task scenes, other seeds, back again: the cameras have not moved on their mounts
    for task, seed in (('rod_in_drawer', 4), ('rod_in_box', 9), ('rod_in_drawer', 0)):
        w.reset(task, seed)
        for cam, (pos, rot) in mounts(w).items():
            np.testing.assert_allclose(pos, first[cam][0], atol=1e-6, err_msg=f'{cam} in {task}/{seed}')
            np.testing.assert_allclose(rot, first[cam][1], atol=1e-6, err_msg=f'{cam} in {task}/{seed}')
    # the same cell built again: the same error; another cell: another one
    again, other = mounts(world('d435', 0)), mounts(world('d435', 1))
    for cam in CAMS:
        np.testing.assert_allclose(again[cam][0], first[cam][0], atol=1e-9)
        assert np.linalg.norm(other[cam][0] - first[cam][0]) > 1e-4, cam
