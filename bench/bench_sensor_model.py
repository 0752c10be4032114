"""Perception under the emulated cameras' sensor model, beside the exact images of the same scenes.

    python bench/bench_sensor_model.py [--layouts 16]

Held-out start layouts of both tasks (seeds 300000 on: never a training or an evaluation seed),
each perceived by a fresh PerceptionPipeline: with exact images (`none`, cameras at their design
poses), and with the `d435` model (cell seed 0: its cameras truly sit 3 mm / 0.3 deg and 1.5 mm /
0.25 deg off their design poses) three ways: the camera poses perception is told are the true ones
(the emulator's), the design's (config/calibration/nominal.yaml: uncalibrated), or those
`./mde calibrate` estimated (config/calibration/emulated.yaml; the hand camera's composed with the
arm's reported grasp frame). Per variant: rod position error (mean, max), yaw error, rods not
reported, the drawer opening error, time per frame, and whether issue 23's targets hold (rods
lying flat: mean position error <= 2 mm, yaw <= 1 deg; drawer opening <= 3 mm).
Writes bench/results/sensor_model.md and sensor_model.png (one overhead frame exact and modelled,
colour and depth; the documentation site shows it from there, mdecli/doc_site.py).
"""
from __future__ import annotations

import argparse
import math
import os
import pathlib
import sys
import time

os.environ.setdefault('MUJOCO_GL', 'egl')
ROOT = pathlib.Path(__file__).resolve().parent.parent
RESULTS = ROOT / 'bench' / 'results'
SEED0 = 300000
OVERHEAD, HAND = 'overhead_camera', 'hand_camera'


CALIBRATIONS = {'d435, poses told: design (uncalibrated)': ROOT / 'config' / 'calibration' / 'nominal.yaml',
                'd435, poses told: ./mde calibrate': ROOT / 'config' / 'calibration' / 'emulated.yaml'}
TRUE = 'd435, poses told: true'


def told(model, mount, truth):
    """The camera model with the pose a calibration file gives (a hand camera's through the arm's
    reported grasp frame of the frame's instant)."""
    from mde_perception.camera import CameraModel
    pos, rot = mount.pose(truth.ee_position, truth.ee_quaternion)
    return CameraModel(model.width, model.height, model.fx, model.fy, model.cx, model.cy, pos, rot)


def run(task_name: str, n: int) -> dict[str, list[dict]]:
    import numpy as np
    from mde_core.geometry import wrap_half_turn
    from mde_perception.calibration import Calibration
    from panda_emulation.emulator import EmulatedWorld

    from mde_perception import Frame, PerceptionPipeline
    calibrations = {name: Calibration.load(path) for name, path in CALIBRATIONS.items()}
    worlds = {'none': EmulatedWorld(task_name, sensor_model='none'),
              'd435': EmulatedWorld(task_name, sensor_model='d435', cell_seed=0)}
    out: dict[str, list[dict]] = {'none': [], TRUE: [], **{name: [] for name in calibrations}}
    for seed in range(SEED0, SEED0 + n):
        for name, world in worlds.items():
            world.reset(task_name, seed)
            truth, frames = world.capture([OVERHEAD, HAND])
            variants = [name] if name == 'none' else [TRUE, *calibrations]
            for variant in variants:
                cams = {c: frames[c][2] for c in (OVERHEAD, HAND)}
                if variant in calibrations:
                    cams = {c: told(cams[c], calibrations[variant].mount(c), truth) for c in cams}
                fr = {c: Frame(frames[c][0], frames[c][1], cams[c], truth.sim_time) for c in (OVERHEAD, HAND)}
                pipe = PerceptionPipeline(task_name)
                t0 = time.perf_counter()
                res = pipe.update(fr[OVERHEAD], fr[HAND], truth.ee_position, truth.ee_quaternion, truth.gripper_width)
                dt = time.perf_counter() - t0
                row = {'seed': seed, 'time_s': dt, 'missing': 0, 'pos_mm': [], 'yaw_deg': []}
                for t in truth.rods():
                    o = res.state.get(t.name)
                    if o is None or o.confidence <= 0.0:
                        row['missing'] += 1
                        continue
                    row['pos_mm'].append(float(np.linalg.norm(o.position - t.position)) * 1e3)
                    row['yaw_deg'].append(abs(math.degrees(wrap_half_turn(o.yaw - t.yaw))))
                if truth.get('drawer') is not None:
                    row['opening_mm'] = abs(res.state.object('drawer').joint_position - truth.object('drawer').joint_position) * 1e3
                out[variant].append(row)
    for w in worlds.values():
        w.close_renderers()
    return out


def picture(path: pathlib.Path) -> None:
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    import numpy as np
    from panda_emulation.emulator import EmulatedWorld
    fig, axes = plt.subplots(2, 2, figsize=(10, 7.5))
    for col, name in enumerate(('none', 'd435')):
        w = EmulatedWorld('rod_in_box', sensor_model=name)
        w.reset('rod_in_box', SEED0)
        rgb, depth = w.render(OVERHEAD)
        w.close_renderers()
        axes[0, col].imshow(rgb)
        axes[0, col].set_title(f'colour, {name}')
        shown = np.where(depth > 0, depth, np.nan)
        im = axes[1, col].imshow(shown, cmap='viridis', vmin=0.90, vmax=1.01)
        axes[1, col].set_title(f'depth (m), {name}: {100 * (depth == 0).mean():.1f} % invalid')
        fig.colorbar(im, ax=axes[1, col], fraction=0.04)
    for ax in axes.ravel():
        ax.set_xticks([])
        ax.set_yticks([])
    fig.tight_layout()
    fig.savefig(path, dpi=90)


def main() -> int:
    import numpy as np
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--layouts', type=int, default=16, help='start layouts per task')
    args = ap.parse_args()
    t0 = time.time()
    lines = ['# Perception under the emulated cameras\' sensor model', '',
             f'{time.strftime("%Y-%m-%d")}; {args.layouts} held-out start layouts per task (seeds {SEED0}-'
             f'{SEED0 + args.layouts - 1}), rods lying flat; a fresh pipeline per scene.',
             f'Reproduce: `python bench/bench_sensor_model.py --layouts {args.layouts}`', '',
             'Under `d435` the cameras of cell seed 0 sit off their design poses (overhead 3 mm / 0.3 deg, hand camera '
             '1.5 mm / 0.25 deg); perception is told the true poses, the design\'s, or `./mde calibrate`\'s '
             '(`config/calibration/emulated.yaml`). Targets (issue 23, rods lying flat): mean position error <= 2 mm, '
             'yaw <= 1 deg, drawer opening <= 3 mm.', '',
             '| task | images, camera poses | rods reported | position error mean (mm) | max (mm) | yaw error mean (deg) | '
             'drawer opening error mean (mm) | time per frame (ms) | targets |', '|---|---|---:|---:|---:|---:|---:|---:|---|']
    for task in ('rod_in_box', 'rod_in_drawer'):
        for variant, rows in run(task, args.layouts).items():
            pos = [v for r in rows for v in r['pos_mm']]
            yaw = [v for r in rows for v in r['yaw_deg']]
            n = sum(len(r['pos_mm']) + r['missing'] for r in rows)
            opening = [r['opening_mm'] for r in rows if 'opening_mm' in r]
            met = np.mean(pos) <= 2.0 and np.mean(yaw) <= 1.0 and (not opening or np.mean(opening) <= 3.0) and len(pos) == n
            lines.append(f"| {task} | {variant} | {len(pos)}/{n} | {np.mean(pos):.2f} | {np.max(pos):.2f} | "
                         f"{np.mean(yaw):.2f} | {f'{np.mean(opening):.2f}' if opening else '-'} | "
                         f"{1e3 * np.median([r['time_s'] for r in rows]):.0f} | {'met' if met else 'missed'} |")
    RESULTS.mkdir(parents=True, exist_ok=True)
    picture(RESULTS / 'sensor_model.png')
    (ROOT / 'docs' / 'img').mkdir(exist_ok=True)          # the documentation site shows it too
    (ROOT / 'docs' / 'img' / 'sensor_model.png').write_bytes((RESULTS / 'sensor_model.png').read_bytes())
    made = [line[2:] for line in CALIBRATIONS['d435, poses told: ./mde calibrate'].read_text().splitlines() if line.startswith('# ')]
    lines += ['', 'The calibration told (`config/calibration/emulated.yaml`, from its header):', '', '```', *made, '```',
              '', f'Run took {time.time() - t0:.0f} s. One overhead frame exact and modelled: `sensor_model.png`.']
    text = '\n'.join(lines) + '\n'
    (RESULTS / 'sensor_model.md').write_text(text)
    print(text)
    return 0


if __name__ == '__main__':
    sys.exit(main())
