"""A cell's calibration from a ChArUco board (mde_perception.cell_calibration, mde_core.charuco) on
images of the emulated cell with the board on its table (panda_emulation.calibration_cell): within
the issue's bounds of the cameras' true poses, partial views used, the refusals, and the file's
replacement (mdecli.calibrate.replace_file): asked first where worse, the old one kept."""
from __future__ import annotations

import copy
import os

import numpy as np
import pytest
from mde_core.charuco import CharucoTarget
from mde_core.geometry import quat_from_matrix, quat_to_matrix
from mde_perception.calibrate import CalibrationFailed, pose_error
from mde_perception.calibration import Calibration
from mde_perception.cell_calibration import board_middle, calibrate_cell, score

ROOT = __import__('pathlib').Path(__file__).resolve().parents[2]
os.environ.setdefault('MUJOCO_GL', 'egl')


def _capture(sensor_model: str, poses: int = 10, frames: int = 4) -> dict:
    from panda_emulation.calibration_cell import HAND_CAMERA, CalibrationCell, CharucoProp
    target = CharucoTarget()
    nominal = Calibration.load(ROOT / 'config' / 'calibration' / 'nominal.yaml')
    cell = CalibrationCell(cell_seed=0, sensor_model=sensor_model, board=CharucoProp(target))
    try:
        fixed = cell.overhead_views(frames)
        mount = nominal.mount(HAND_CAMERA)
        hand = list(cell.hand_views(cell.hand_poses(poses, (mount.position, mount.rotation))))
        truth = cell.true_poses()
        middle = cell.board.middle()
    finally:
        cell.close()
    return {'target': target, 'fixed': fixed, 'hand': hand, 'truth': truth, 'nominal': nominal, 'middle': middle}


@pytest.fixture(scope='module')
def noisy() -> dict:
    return _capture('d435')


@pytest.fixture(scope='module')
def exact() -> dict:
    return _capture('none', poses=8, frames=2)


def _errors(result, truth) -> dict:
    return {cam: pose_error(fit.mount, truth[cam][1], truth[cam][2]) for cam, fit in result.fits.items()}


def test_the_exact_cameras_are_found_within_a_millimetre_and_a_tenth_of_a_degree(exact):
    result = calibrate_cell(exact['fixed'], exact['hand'], exact['target'])
    for cam, (mm, deg) in _errors(result, exact['truth']).items():
        assert mm < 1.0 and deg < 0.1, (cam, mm, deg)
    assert 'calibrateHandEye' in result.methods['hand_camera'] or 'calibrateRobotWorldHandEye' in result.methods['hand_camera']
    assert 'solvePnP' in result.methods['overhead_camera']


def test_the_d435_cameras_off_their_design_are_found_within_two_millimetres_and_a_fifth_of_a_degree(noisy):
    result = calibrate_cell(noisy['fixed'], noisy['hand'], noisy['target'])
    design = {cam: pose_error(noisy['nominal'].mount(cam), t[1], t[2]) for cam, t in noisy['truth'].items()}
    for cam, (mm, deg) in _errors(result, noisy['truth']).items():
        assert mm < 2.0 and deg < 0.2, (cam, mm, deg)
        assert mm < design[cam][0] / 2, (cam, mm, design[cam])      # better than the design by far
    for fit in result.fits.values():
        assert fit.rms_px < 0.5 and fit.views_used == fit.views_total
    # the new estimate explains the images better than the design does
    assert score(result.calibration, noisy['fixed'], noisy['hand'], noisy['target']) < \
        score(noisy['nominal'], noisy['fixed'], noisy['hand'], noisy['target'])


def test_the_overhead_camera_finds_the_board_to_aim_the_wrist_camera(noisy):
    middle = board_middle(noisy['fixed'], noisy['target'], noisy['nominal'].mount('overhead_camera'))
    assert np.linalg.norm(middle - noisy['middle']) < 0.02      # the design pose is off by mm and tenths of a degree


def test_a_view_that_shows_part_of_the_board_is_used(noisy):
    target = noisy['target']
    views = [copy.copy(v) for v in noisy['hand']]
    full = target.detect(views[0].rgb)
    assert full is not None
    cut = views[0].rgb.copy()
    cut[:, : cut.shape[1] // 2] = 200           # the left half of the image covered
    views[0].rgb = cut
    part = target.detect(cut)
    assert part is not None and 6 <= len(part[0]) < len(full[0])
    result = calibrate_cell(noisy['fixed'], views, target)
    assert result.fits['hand_camera'].views_used == len(views)
    mm, deg = _errors(result, noisy['truth'])['hand_camera']
    assert mm < 2.0 and deg < 0.2


def test_too_few_poses_are_refused(noisy):
    with pytest.raises(CalibrationFailed, match='only 3 of 3 images; the hand-eye transform needs at least 4'):
        calibrate_cell(noisy['fixed'], noisy['hand'][:3], noisy['target'])


def test_poses_about_one_axis_are_refused(noisy):
    views = [copy.copy(v) for v in noisy['hand']]
    base = quat_to_matrix(views[0].ee_quaternion)
    for k, v in enumerate(views):     # as if every pose turned the hand about its own z only
        a = 0.2 * k
        rz = np.array([[np.cos(a), -np.sin(a), 0.0], [np.sin(a), np.cos(a), 0.0], [0.0, 0.0, 1.0]])
        v.ee_quaternion = quat_from_matrix(base @ rz)
    with pytest.raises(CalibrationFailed, match='about one axis only'):
        calibrate_cell(noisy['fixed'], views, noisy['target'])


def test_a_board_not_seen_is_refused_naming_the_camera(noisy):
    blank = [copy.copy(v) for v in noisy['hand']]
    for v in blank:
        v.rgb = np.full_like(v.rgb, 180)
    with pytest.raises(CalibrationFailed, match='hand_camera: the target was found in none of its 10 images'):
        calibrate_cell(noisy['fixed'], blank, noisy['target'])
    dark = [copy.copy(v) for v in noisy['fixed']]
    for v in dark:
        v.rgb = np.zeros_like(v.rgb)
    with pytest.raises(CalibrationFailed, match='overhead_camera: the board was found in none of its 4 images'):
        calibrate_cell(dark, noisy['hand'], noisy['target'])


def test_residuals_over_the_limit_are_refused(noisy):
    rng = np.random.default_rng(1)
    shaken = [copy.copy(v) for v in noisy['hand']]
    for v in shaken:     # the arm's reported poses off by centimetres: the board seems to move
        v.ee_position = v.ee_position + rng.normal(0.0, 0.01, 3)
    with pytest.raises(CalibrationFailed, match=r'hand_camera: the board\'s corners reproject with .* px rms, over the limit'):
        calibrate_cell(noisy['fixed'], shaken, noisy['target'])


# --- the file ---------------------------------------------------------------------------------------
def _cal(z: float) -> Calibration:
    from mde_perception.calibration import CameraMount
    return Calibration({'overhead_camera': CameraMount('world', np.array([0.5, 0.0, z]), np.diag([1.0, -1.0, -1.0])),
                        'hand_camera': CameraMount('grasp', np.array([0.0, 0.0, -0.035]), np.eye(3))},
                       meta={'date': '2026-12-23T20:00:00Z', 'residuals_px': {'hand_camera': {'rms': 0.1}}})


def test_the_file_keeps_its_record_and_the_old_file_is_kept_with_its_date(tmp_path):
    from mdecli.calibrate import replace_file
    out = tmp_path / 'cell.yaml'
    assert replace_file(out, _cal(1.0), new_score=0.2, old_score=None, yes=False, interactive=False, echo=lambda *_: None) == out
    back = Calibration.load(out)
    assert back.meta['residuals_px']['hand_camera']['rms'] == 0.1 and set(back.cameras) == {'overhead_camera', 'hand_camera'}
    os.utime(out, (1766520000, 1766520000))        # 2025-12-23
    replace_file(out, _cal(1.1), new_score=0.2, old_score=0.3, yes=False, interactive=False, echo=lambda *_: None)
    kept = [p for p in tmp_path.iterdir() if p.name != 'cell.yaml']
    assert len(kept) == 1 and kept[0].name.startswith('cell.2025-12-2') and kept[0].suffix == '.yaml'
    assert Calibration.load(kept[0]).mount('overhead_camera').position[2] == pytest.approx(1.0)
    assert Calibration.load(out).mount('overhead_camera').position[2] == pytest.approx(1.1)


def test_a_worse_calibration_asks_first_and_without_a_terminal_replaces_nothing(tmp_path):
    from mdecli.calibrate import replace_file
    out = tmp_path / 'cell.yaml'
    _cal(1.0).save(out)
    said: list[str] = []
    assert replace_file(out, _cal(1.2), new_score=0.5, old_score=0.2, yes=False, interactive=False, echo=said.append) is None
    assert 'not replaced' in said[-1] and '--yes' in said[-1]
    assert Calibration.load(out).mount('overhead_camera').position[2] == pytest.approx(1.0)
    assert [p.name for p in tmp_path.iterdir()] == ['cell.yaml']
    asked: list[str] = []
    assert replace_file(out, _cal(1.2), new_score=0.5, old_score=0.2, yes=False, interactive=True,
                        ask=lambda q: asked.append(q) or 'n', echo=said.append) is None
    assert 'Replace it' in asked[0] and Calibration.load(out).mount('overhead_camera').position[2] == pytest.approx(1.0)
    assert replace_file(out, _cal(1.2), new_score=0.5, old_score=0.2, yes=False, interactive=True,
                        ask=lambda q: 'y', echo=said.append) == out
    assert Calibration.load(out).mount('overhead_camera').position[2] == pytest.approx(1.2)
    assert replace_file(out, _cal(1.3), new_score=0.5, old_score=0.2, yes=True, interactive=False, echo=said.append) == out
    assert Calibration.load(out).mount('overhead_camera').position[2] == pytest.approx(1.3)
    assert len(list(tmp_path.iterdir())) == 3      # every replaced file kept


def test_the_cell_command_refuses_too_few_poses_before_it_listens(capsys):
    import argparse

    from mdecli.calibrate import main
    args = argparse.Namespace(cell=True, out=None, nominal='config/calibration/nominal.yaml', poses=3, overhead_frames=8,
                              camera_namespace='camera', board_at=None, max_rms=1.0, pose_seed=0, timeout=1.0, yes=False,
                              speed=0.0)
    assert main(args) == 2
    assert 'needs at least 4 poses' in capsys.readouterr().err
