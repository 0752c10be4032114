"""Calibrating the cameras from what the cell observes by itself (mde_perception.calibrate on the
emulated calibration cell, panda_emulation.calibration_cell): from the d435 images, camera_info and
the arm's reported grasp-frame poses, both cameras come back from their mounting error (3 mm /
0.3 deg, 1.5 mm / 0.25 deg) to well within what perception needs, with the residuals reported;
a target that is not seen, too few poses, or poses that turn about one axis only give one clear
error. `./mde calibrate` writes a file with its header that perception loads."""
from __future__ import annotations

import argparse
import os

os.environ.setdefault('MUJOCO_GL', 'egl')

import numpy as np
import pytest
from mde_core.geometry import quat_from_matrix, quat_to_matrix
from mde_perception.calibrate import CalibrationFailed, Target, calibrate, calibrate_fixed, calibrate_hand
from mde_perception.calibration import Calibration

ROOT = __import__('pathlib').Path(__file__).resolve().parents[2]
NOMINAL = ROOT / 'config' / 'calibration' / 'nominal.yaml'


@pytest.fixture(scope='module')
def cell_run():
    from mdecli.calibrate import run_calibration
    lines: list[str] = []
    run = run_calibration(cell_seed=3, poses=8, overhead_frames=4, echo=lines.append)
    return run, lines


def test_both_cameras_come_back_from_their_mounting_error(cell_run):
    run, lines = cell_run
    for cam, (mm, deg) in run['errors'].items():
        mm0, deg0 = run['nominal_errors'][cam]
        assert mm0 > 1.0 and deg0 > 0.2, (cam, mm0, deg0)           # the design is off: there is something to find
        assert mm < 0.5 and deg < 0.08, (cam, mm, deg)                # and the estimate finds it
    fits = run['result'].fits
    assert set(fits) == {'overhead_camera', 'hand_camera'}
    for fit in fits.values():
        assert 0.0 < fit.rms_px < 0.3 and fit.max_px < 1.0, fit.line()
        assert fit.views_used >= fit.views_total - 1, fit.line()
    assert fits['hand_camera'].mount.mount == 'grasp' and fits['overhead_camera'].mount.mount == 'world'
    assert sum('target seen' in line for line in lines) >= 7         # the per-pose progress


def test_the_command_writes_a_file_with_how_it_was_made(tmp_path, capsys, monkeypatch, cell_run):
    import mdecli.calibrate as cli
    run, _ = cell_run
    monkeypatch.setattr(cli, 'run_calibration', lambda **kw: run)    # the same run: the command's own part
    out = tmp_path / 'cell.yaml'
    args = argparse.Namespace(cell_seed=3, poses=8, overhead_frames=4, sensor_model='d435', nominal=str(NOMINAL), out=str(out))
    assert cli.main(args) == 0
    printed = capsys.readouterr().out
    assert 'reprojection error rms' in printed and 'against the true pose' in printed
    text = out.read_text()
    assert text.startswith('# Estimated by `./mde calibrate --cell-seed 3 --poses 8`')
    cal = Calibration.load(out)
    np.testing.assert_allclose(cal.mount('hand_camera').position, run['result'].calibration.mount('hand_camera').position, atol=1e-6)


class Blank:
    """An image with nothing on it, and an arm pose."""
    def __init__(self, camera: str):
        self.camera, self.rgb = camera, np.full((120, 160, 3), 128, np.uint8)
        self.depth = np.zeros((120, 160), np.float32)
        self.intrinsics = (145.0, 145.0, 79.5, 59.5)
        self.ee_position, self.ee_quaternion = np.array([0.5, 0.0, 0.3]), np.array([0.0, 1.0, 0.0, 0.0])


def test_a_target_not_seen_says_so():
    nominal = Calibration.load(NOMINAL)
    with pytest.raises(CalibrationFailed, match='hand_camera: the target was found in none of its 5 images'):
        calibrate_hand([Blank('hand_camera')] * 5, Target(), nominal.mount('hand_camera'))
    with pytest.raises(CalibrationFailed, match='overhead_camera: the target was found in none of its 3 images'):
        calibrate_fixed([Blank('overhead_camera')] * 3, Target(), np.eye(4), nominal.mount('overhead_camera'))
    with pytest.raises(CalibrationFailed, match='no images'):
        calibrate([], [], Target(), nominal)


def test_too_few_or_too_alike_poses_say_so():
    from panda_emulation.calibration_cell import CalibrationCell
    nominal = Calibration.load(NOMINAL)
    mount = nominal.mount('hand_camera')
    cell = CalibrationCell(cell_seed=3, camera_width=320, camera_height=240)
    try:
        poses = cell.hand_poses(3, (mount.position, mount.rotation))
        views = list(cell.hand_views(poses))
        with pytest.raises(CalibrationFailed, match='found in only 3 of 3 images; the hand-eye transform needs at least 4'):
            calibrate_hand(views, Target(), mount)
        # four poses that differ only by a turn about the vertical: the hand-eye transform is not determined
        pos, quat = poses[0]
        r = quat_to_matrix(quat)
        turned = []
        for a in (0.0, 0.2, 0.4, 0.6):
            rz = np.array([[np.cos(a), -np.sin(a), 0.0], [np.sin(a), np.cos(a), 0.0], [0.0, 0.0, 1.0]])
            turned.append((pos, quat_from_matrix(rz @ r)))
        views = list(cell.hand_views(turned))
        with pytest.raises(CalibrationFailed, match='about one axis only'):
            calibrate_hand(views, Target(), mount)
    finally:
        cell.close()
