"""`./mde calibrate`: estimate the emulated cell's camera calibration as a lab does, and write it.

A checkerboard (7 x 6 inner corners, 30 mm squares) lies on the table of a calibration scene (the
task scenes never have it). The overhead camera takes a few frames of it with the arm at home;
the arm then moves the wrist camera through --poses poses that look at it from 0.32-0.42 m,
tilted up to 30 deg in every direction. mde_perception.calibrate estimates, from the images
(with the sensor model's noise), the cameras' intrinsics and the arm's reported grasp-frame poses
only, the wrist camera's hand-eye transform with the target's pose, then the overhead camera
from the target. The start is the design calibration (--nominal, config/calibration/nominal.yaml).

It prints per-pose progress, each camera's reprojection error and (emulation only, for the
record) its error against the emulator's true pose and the design's, and writes --out with a
header that says how it was made. Perception reads the file with `camera_poses: calibration`.
"""
from __future__ import annotations

import os
import pathlib
import sys
import time
from typing import Any

from .setup_env import ROOT

DEFAULT_OUT = 'config/calibration/emulated.yaml'
DEFAULT_NOMINAL = 'config/calibration/nominal.yaml'


def _bar(done: int, total: int, note: str, width: int = 24) -> str:
    filled = int(round(width * done / max(total, 1)))
    return f'  [{"#" * filled}{"." * (width - filled)}] {done:>2}/{total} {note}'


def run_calibration(*, cell_seed: int, poses: int, overhead_frames: int = 8, sensor_model: str = 'd435',
                    nominal_file: str | pathlib.Path = DEFAULT_NOMINAL, camera_width: int = 640,
                    camera_height: int = 480, pose_seed: int = 0, echo: Any = print) -> dict[str, Any]:
    """Calibrate the emulated cell: {'result': CalibrationResult, 'errors': {camera: (mm, deg)},
    'nominal_errors': {...}, 'seconds': s}. Raises CalibrationFailed (one line) when it cannot."""
    os.environ.setdefault('MUJOCO_GL', 'egl')
    from mde_perception.calibrate import Target, calibrate, detect, pose_error
    from mde_perception.calibration import Calibration
    from panda_emulation.calibration_cell import HAND_CAMERA, OVERHEAD, CalibrationCell, Checkerboard

    t0 = time.monotonic()
    nominal = Calibration.load(_path(nominal_file))
    target = Target()
    cell = CalibrationCell(cell_seed=cell_seed, sensor_model=sensor_model, camera_width=camera_width,
                           camera_height=camera_height, board=Checkerboard(corners=target.corners, square=target.square))
    try:
        echo(f'calibration cell: seed {cell_seed}, sensor model {sensor_model}, {camera_width}x{camera_height}; '
             f'target {target.corners[0]}x{target.corners[1]} corners of {target.square * 1e3:.0f} mm')
        fixed = cell.overhead_views(overhead_frames)
        seen = sum(detect(v.rgb, target) is not None for v in fixed)
        echo(f'{OVERHEAD}: {overhead_frames} frames with the arm at home, target found in {seen}')
        mount = nominal.mount(HAND_CAMERA)
        plan = cell.hand_poses(poses, (mount.position, mount.rotation), seed=pose_seed)
        echo(f'{HAND_CAMERA}: {poses} arm poses')
        hand = []
        for k, view in enumerate(cell.hand_views(plan), start=1):
            hand.append(view)
            found = detect(view.rgb, target) is not None
            echo(_bar(k, poses, 'target seen' if found else 'target NOT seen'))
        result = calibrate(fixed, hand, target, nominal)
        truth = cell.true_poses()
    finally:
        cell.close()
    errors = {cam: pose_error(result.calibration.mount(cam), truth[cam][1], truth[cam][2]) for cam in truth}
    before = {cam: pose_error(nominal.mount(cam), truth[cam][1], truth[cam][2]) for cam in truth}
    return {'result': result, 'errors': errors, 'nominal_errors': before, 'seconds': time.monotonic() - t0,
            'cell_seed': cell_seed, 'poses': poses, 'overhead_frames': overhead_frames, 'sensor_model': sensor_model}


def header(run: dict[str, Any]) -> str:
    fits, err = run['result'].fits, run['errors']
    lines = [f'Estimated by `./mde calibrate --cell-seed {run["cell_seed"]} --poses {run["poses"]}` on the emulated cell '
             f'({time.strftime("%Y-%m-%d")}; sensor model {run["sensor_model"]}):',
             'a checkerboard on the table seen by the wrist camera from the arm\'s poses (hand-eye transform and the',
             'target\'s pose, least squares on the reprojection error) and by the overhead camera (its corners and',
             'its face\'s depth); from the images, camera_info and the arm\'s grasp-frame poses only.',
             'Reprojection error (rms, max):']
    lines += [f'  {cam}: {f.rms_px:.3f} px, {f.max_px:.3f} px over {f.views_used}/{f.views_total} images' for cam, f in fits.items()]
    lines += ['Against the emulator\'s true poses (emulation only; the design was off by '
              + ', '.join(f'{mm:.2f} mm / {deg:.3f} deg' for mm, deg in run['nominal_errors'].values()) + '):']
    lines += [f'  {cam}: {mm:.3f} mm, {deg:.4f} deg' for cam, (mm, deg) in err.items()]
    lines += ['The overhead camera in world, the hand camera in the grasp frame (panda_hand_tcp).']
    return '\n'.join(lines)


def _path(p: str | pathlib.Path) -> pathlib.Path:
    p = pathlib.Path(p)
    return p if p.is_absolute() else ROOT / p


def main(args: Any) -> int:
    from mde_core.tasks import world_config
    from mde_perception.calibrate import CalibrationFailed
    from mde_perception.calibration import CalibrationError
    if args.poses < 1:
        print('mde calibrate: --poses must be at least 1', file=sys.stderr)
        return 2
    seed = int(world_config().get('cell_seed', 0)) if args.cell_seed is None else args.cell_seed
    try:
        run = run_calibration(cell_seed=seed, poses=args.poses, overhead_frames=args.overhead_frames,
                              sensor_model=args.sensor_model, nominal_file=args.nominal)
    except CalibrationFailed as exc:
        print(f'mde calibrate: {exc}', file=sys.stderr)
        return 1
    except CalibrationError as exc:      # the design calibration file
        print(f'mde calibrate: {exc} (write it with: python bench/emulated_calibration.py)', file=sys.stderr)
        return 2
    print('residuals:')
    for cam, fit in run['result'].fits.items():
        mm, deg = run['errors'][cam]
        mm0, deg0 = run['nominal_errors'][cam]
        print(f'  {fit.line()}')
        print(f'    against the true pose (emulation only): {mm:.3f} mm, {deg:.4f} deg (design: {mm0:.2f} mm, {deg0:.3f} deg)')
    out = run['result'].calibration.save(_path(args.out), header=header(run))
    print(f'wrote {out} ({run["seconds"]:.0f} s)')
    return 0
