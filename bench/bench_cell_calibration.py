"""The ChArUco calibration's solvers side by side (mde_perception.cell_calibration, what
`./mde calibrate --cell` runs), on the emulated cell with the board on its table
(panda_emulation.calibration_cell): for each cell (cell seed: where its cameras truly sit) and
camera model (exact images; the D435 model's noise with the seed's mounting error), every
estimate's error against the cell's true camera poses:

- wrist camera: each of OpenCV's hand-eye solvers (calibrateRobotWorldHandEye SHAH, LI;
  calibrateHandEye TSAI, PARK, HORAUD, ANDREFF, DANIILIDIS), the one --cell takes (the lowest
  reprojection error, chosen without the truth), and that one refined by the least squares of
  `./mde calibrate` (calibrate.py) over every corner's reprojection;
- overhead camera: solvePnP on the corners averaged over the frames, chained with the board pose,
  and the same refined with the board face's depth (calibrate.py's fit).

    python bench/bench_cell_calibration.py [--seeds 0 1 2] [--poses 12] [--out bench/results/cell_calibration.md]

Measured figures only; the markdown and a JSON beside it are written to --out.
"""
from __future__ import annotations

import argparse
import json
import os
import pathlib
import sys
import time

ROOT = pathlib.Path(__file__).resolve().parent.parent


def measure(seed: int, sensor_model: str, poses: int, frames: int) -> dict:
    from mde_core.charuco import CharucoTarget
    from mde_perception.calibrate import pose_error
    from mde_perception.calibration import Calibration
    from mde_perception.cell_calibration import calibrate_fixed, calibrate_hand
    from panda_emulation.calibration_cell import HAND_CAMERA, OVERHEAD, CalibrationCell, CharucoProp
    target = CharucoTarget()
    nominal = Calibration.load(ROOT / 'config' / 'calibration' / 'nominal.yaml')
    t0 = time.monotonic()
    cell = CalibrationCell(cell_seed=seed, sensor_model=sensor_model, board=CharucoProp(target))
    try:
        fixed = cell.overhead_views(frames)
        m = nominal.mount(HAND_CAMERA)
        hand = list(cell.hand_views(cell.hand_poses(poses, (m.position, m.rotation), seed=seed)))
        truth = cell.true_poses()
    finally:
        cell.close()
    capture_s = time.monotonic() - t0
    out: dict = {'seed': seed, 'sensor_model': sensor_model, 'poses': poses, 'frames': frames,
                 'capture_s': round(capture_s, 1), 'rows': []}

    def row(cam: str, solver: str, mount, seconds: float, rms: float | None = None) -> None:
        mm, deg = pose_error(mount, truth[cam][1], truth[cam][2])
        out['rows'].append({'camera': cam, 'solver': solver, 'mm': mm, 'deg': deg, 'rms_px': rms, 's': seconds})

    t = time.monotonic()
    fit0, z0, method0, cands = calibrate_hand(hand, target, refine=False)
    s_open = time.monotonic() - t
    for name, mount in cands.items():
        row(HAND_CAMERA, name, mount, s_open)
    row(HAND_CAMERA, f'--cell without refinement ({method0.split("(")[-1].rstrip(")")})', fit0.mount, s_open, fit0.rms_px)
    t = time.monotonic()
    fit1, z1, _, _ = calibrate_hand(hand, target, refine=True)
    row(HAND_CAMERA, 'refined (least squares, as --cell)', fit1.mount, time.monotonic() - t, fit1.rms_px)
    for refine, name in ((False, 'opencv solvePnP'), (True, 'solvePnP refined with depth (as --cell)')):
        t = time.monotonic()
        fit, _, _ = calibrate_fixed(fixed, target, z1, refine=refine)
        row(OVERHEAD, name, fit.mount, time.monotonic() - t, fit.rms_px)
    out['design'] = {cam: pose_error(nominal.mount(cam), truth[cam][1], truth[cam][2]) for cam in truth}
    return out


def markdown(runs: list[dict], command: str) -> str:
    lines = ['# The ChArUco calibration\'s solvers side by side', '',
             f'`{command}` ({time.strftime("%Y-%m-%d")}, emulated cell, board {runs[0]["board"]}). Error of each',
             'estimate against the cell\'s true camera pose (emulation only); rms: the reprojection error of the',
             'estimate over its own images (what --cell can see without the truth).', '']
    for r in runs:
        design = ', '.join(f'{cam} {mm:.2f} mm / {deg:.3f} deg' for cam, (mm, deg) in r['design'].items())
        lines += [f'## cell seed {r["seed"]}, sensor model {r["sensor_model"]}', '',
                  f'{r["poses"]} wrist-camera poses, {r["frames"]} overhead frames, captured in {r["capture_s"]} s; '
                  f'the design is off by {design}.', '',
                  '| camera | solver | error mm | error deg | rms px | solve s |', '|---|---|---|---|---|---|']
        for x in r['rows']:
            rms = f'{x["rms_px"]:.3f}' if x['rms_px'] is not None else ''
            lines.append(f'| {x["camera"]} | {x["solver"]} | {x["mm"]:.3f} | {x["deg"]:.4f} | {rms} | {x["s"]:.2f} |')
        lines.append('')
    return '\n'.join(lines)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--seeds', type=int, nargs='+', default=[0, 1, 2])
    ap.add_argument('--sensor-models', nargs='+', default=['none', 'd435'])
    ap.add_argument('--poses', type=int, default=12)
    ap.add_argument('--frames', type=int, default=8)
    ap.add_argument('--out', default=str(ROOT / 'bench' / 'results' / 'cell_calibration.md'))
    args = ap.parse_args()
    os.environ.setdefault('MUJOCO_GL', 'egl')
    from mde_core.charuco import CharucoTarget
    runs = []
    for sm in args.sensor_models:
        for seed in args.seeds:
            r = measure(seed, sm, args.poses, args.frames)
            r['board'] = CharucoTarget().describe()
            runs.append(r)
            for x in r['rows']:
                print(f'seed {seed} {sm:5s} {x["camera"]:16s} {x["solver"]:48s} {x["mm"]:7.3f} mm {x["deg"]:7.4f} deg')
            sys.stdout.flush()
    command = 'python bench/bench_cell_calibration.py ' + ' '.join(sys.argv[1:])
    out = pathlib.Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(markdown(runs, command.strip()) + '\n')
    out.with_suffix('.json').write_text(json.dumps(runs, indent=1) + '\n')
    print(f'wrote {out}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
