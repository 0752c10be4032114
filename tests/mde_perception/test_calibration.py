"""Camera calibration files (mde_perception.calibration): read, refused with the entry named, and a
hand camera's pose composed from the grasp frame as the emulator renders it."""
from __future__ import annotations

import numpy as np
import pytest
from mde_core.geometry import quat_from_yaw, quat_multiply, quat_to_matrix
from mde_perception.calibration import Calibration, CalibrationError, mount_from_world

ROOT = __import__('pathlib').Path(__file__).resolve().parents[2]


def test_the_shipped_emulated_calibration_loads_with_both_cameras():
    calib = Calibration.load(ROOT / 'config' / 'calibration' / 'emulated.yaml')
    assert calib.mount('overhead_camera').mount == 'world' and calib.mount('hand_camera').mount == 'grasp'
    pos, rot = calib.mount('overhead_camera').pose()
    assert pos[2] > 0.5 and rot[2, 2] < -0.99      # above the table, looking down
    with pytest.raises(CalibrationError, match='no entry for side_camera'):
        calib.mount('side_camera')


@pytest.mark.parametrize('text, message', [
    ('overhead_camera: {mount: ceiling, position: [0, 0, 1], quaternion: [1, 0, 0, 0]}', "mount 'ceiling'"),
    ('overhead_camera: {mount: world, position: [0, 0], quaternion: [1, 0, 0, 0]}', 'position needs 3'),
    ('overhead_camera: {mount: world, position: [0, 0, 1], quaternion: [2, 0, 0, 0]}', 'norm 2.0000'),
    ('[1, 2]', 'expected a mapping'),
    ('a: [', 'not valid YAML'),
])
def test_a_bad_calibration_file_is_refused_naming_the_entry(tmp_path, text, message):
    f = tmp_path / 'cell.yaml'
    f.write_text(text)
    with pytest.raises(CalibrationError, match=message):
        Calibration.load(f)
    with pytest.raises(CalibrationError, match='no such calibration file'):
        Calibration.load(tmp_path / 'none.yaml')


def test_a_hand_camera_follows_the_grasp_frame_and_a_saved_file_reads_back(tmp_path):
    rng = np.random.default_rng(3)
    ee0, q0 = np.array([0.4, 0.1, 0.3]), quat_multiply(quat_from_yaw(0.3), [0.0, 1.0, 0.0, 0.0])
    cam_rot = quat_to_matrix(q0) @ quat_to_matrix(quat_from_yaw(0.7))
    cam_pos = ee0 + quat_to_matrix(q0) @ np.array([0.01, -0.02, -0.05])
    mount = mount_from_world('grasp', cam_pos, cam_rot, ee0, q0)
    pos, rot = mount.pose(ee0, q0)
    np.testing.assert_allclose(pos, cam_pos, atol=1e-12)
    np.testing.assert_allclose(rot, cam_rot, atol=1e-12)
    # the arm elsewhere: the camera moves rigidly with it
    ee1, q1 = ee0 + rng.normal(0, 0.1, 3), quat_multiply(quat_from_yaw(-1.1), q0)
    pos1, rot1 = mount.pose(ee1, q1)
    assert np.linalg.norm(pos1 - ee1) == pytest.approx(np.linalg.norm(cam_pos - ee0))
    np.testing.assert_allclose(quat_to_matrix(q1).T @ rot1, quat_to_matrix(q0).T @ cam_rot, atol=1e-12)
    with pytest.raises(CalibrationError, match='needs the arm'):
        mount.pose()
    saved = Calibration({'hand_camera': mount}).save(tmp_path / 'c.yaml', header='test')
    back = Calibration.load(saved).mount('hand_camera')
    np.testing.assert_allclose(back.pose(ee1, q1)[0], pos1, atol=1e-6)
