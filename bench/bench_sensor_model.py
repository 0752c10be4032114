"""Perception under the emulated cameras' sensor model, beside the exact images of the same scenes.

    python bench/bench_sensor_model.py [--layouts 16]

Held-out start layouts of both tasks (seeds 300000 on: never a training or an evaluation seed),
each perceived by a fresh PerceptionPipeline three ways: exact images (`none`), the `d435` model,
and the `d435` model with the overhead camera's pose told to perception 3 mm and 0.3 deg off (what
an unrefined calibration gives; the model itself keeps the true pose). Per variant: rod position
error (mean, max), yaw error, rods not reported, the drawer opening error, time per frame.
Writes bench/results/sensor_model.md and sensor_model.png (one overhead frame exact and modelled,
colour and depth; copied to docs/img/ for the documentation site).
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


def told_off(model, rng_seed: int):
    """The camera model with its pose 3 mm and 0.3 deg off (a fixed direction per scene)."""
    import numpy as np
    from mde_core.world import quat_to_matrix
    rng = np.random.default_rng(rng_seed)
    shift = rng.normal(size=3)
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    half = math.radians(0.3) / 2
    r = quat_to_matrix([math.cos(half), *(math.sin(half) * axis)])
    from mde_perception.camera import CameraModel
    return CameraModel(model.width, model.height, model.fx, model.fy, model.cx, model.cy,
                       model.position + 0.003 * shift / np.linalg.norm(shift), r @ model.rotation)


def run(task_name: str, n: int) -> dict[str, list[dict]]:
    import numpy as np
    from mde_core.world import wrap_half_turn
    from panda_bridge.emulator import EmulatedWorld

    from mde_perception import Frame, PerceptionPipeline
    worlds = {'none': EmulatedWorld(task_name, sensor_model='none'), 'd435': EmulatedWorld(task_name, sensor_model='d435')}
    out: dict[str, list[dict]] = {'none': [], 'd435': [], 'd435, pose told 3 mm / 0.3 deg off': []}
    for seed in range(SEED0, SEED0 + n):
        for name, world in worlds.items():
            world.reset(task_name, seed)
            truth, frames = world.capture([OVERHEAD, HAND])
            variants = [name] if name == 'none' else [name, 'd435, pose told 3 mm / 0.3 deg off']
            for variant in variants:
                cams = {c: frames[c][2] for c in (OVERHEAD, HAND)}
                if variant != name:
                    cams[OVERHEAD] = told_off(cams[OVERHEAD], seed)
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
    from panda_bridge.emulator import EmulatedWorld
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
             '| task | images | rods reported | position error mean (mm) | max (mm) | yaw error mean (deg) | '
             'drawer opening error mean (mm) | time per frame (ms) |', '|---|---|---:|---:|---:|---:|---:|---:|']
    for task in ('rod_in_box', 'rod_in_drawer'):
        for variant, rows in run(task, args.layouts).items():
            pos = [v for r in rows for v in r['pos_mm']]
            yaw = [v for r in rows for v in r['yaw_deg']]
            n = sum(len(r['pos_mm']) + r['missing'] for r in rows)
            opening = [r['opening_mm'] for r in rows if 'opening_mm' in r]
            lines.append(f"| {task} | {variant} | {len(pos)}/{n} | {np.mean(pos):.2f} | {np.max(pos):.2f} | "
                         f"{np.mean(yaw):.2f} | {f'{np.mean(opening):.2f}' if opening else '-'} | "
                         f"{1e3 * np.median([r['time_s'] for r in rows]):.0f} |")
    RESULTS.mkdir(parents=True, exist_ok=True)
    picture(RESULTS / 'sensor_model.png')
    (ROOT / 'docs' / 'img').mkdir(exist_ok=True)          # the documentation site shows it too
    (ROOT / 'docs' / 'img' / 'sensor_model.png').write_bytes((RESULTS / 'sensor_model.png').read_bytes())
    lines += ['', f'Run took {time.time() - t0:.0f} s. One overhead frame exact and modelled: `sensor_model.png`.']
    text = '\n'.join(lines) + '\n'
    (RESULTS / 'sensor_model.md').write_text(text)
    print(text)
    return 0


if __name__ == '__main__':
    sys.exit(main())
