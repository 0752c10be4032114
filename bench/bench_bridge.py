"""Benchmark of the emulated Panda: wall time and real-time factor per skill, rendering fps.

    MUJOCO_GL=egl .venv/bin/python bench/bench_bridge.py [--seeds 3] [--out bench/results/bridge.md]
"""
from __future__ import annotations

import argparse
import datetime
import math
import os
import pathlib
import platform
import statistics
import sys
import time

ROOT = pathlib.Path(__file__).resolve().parent.parent
for p in (ROOT / 'src').iterdir():
    sys.path.insert(0, str(p))
os.environ.setdefault('MUJOCO_GL', 'egl')

from mde_models.skills import drawer_calls, drop_calls, pick_calls  # noqa: E402
from mde_models.world import pitch_of_axis  # noqa: E402
from panda_bridge.emulator import CAMERAS, EmulatedWorld  # noqa: E402


def timed(world, call):
    t0 = time.perf_counter()
    r = world.execute(call)
    return r, time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument('--seeds', type=int, default=3)
    ap.add_argument('--frames', type=int, default=30)
    ap.add_argument('--out', default=str(ROOT / 'bench/results/bridge.md'))
    args = ap.parse_args()
    rows: dict[str, list[tuple[float, float, bool]]] = {}
    pitches: dict[str, list[float]] = {'centre grasp': [], 'end grasp': []}

    def record(name, r, wall):
        rows.setdefault(name, []).append((wall, r.duration_s, r.success))

    box = EmulatedWorld('rod_in_box')
    for seed in range(args.seeds):
        for grasp, idx in (('centre grasp', 0), ('end grasp', 1)):
            s = box.reset('rod_in_box', seed)
            rod = f'rod_{seed % 2}'
            r, wall = timed(box, pick_calls(s, rod)[idx])
            record(f'pick ({grasp})', r, wall)
            pitches[grasp].append(math.degrees(pitch_of_axis(r.final_state.object(rod).quaternion)))
            r, wall = timed(box, drop_calls(r.final_state, box.task)[0])
            record(f'lift_and_drop ({grasp})', r, wall)
    drawer = EmulatedWorld('rod_in_drawer')
    for seed in range(args.seeds):
        s = drawer.reset('rod_in_drawer', seed)
        r, wall = timed(drawer, drawer_calls(s, drawer.task)[0])
        record('open_drawer', r, wall)

    fps = {}
    box.reset('rod_in_box', 0)
    for cam in CAMERAS:
        box.render(cam)   # context and upload
        t0 = time.perf_counter()
        for _ in range(args.frames):
            box.render(cam)
        fps[cam] = args.frames / (time.perf_counter() - t0)

    lines = [
        '# panda_bridge emulator benchmark',
        '',
        f'{datetime.date.today().isoformat()}, {platform.node() or "this machine"}: 2 cores shared, no GPU, '
        f'MUJOCO_GL={os.environ.get("MUJOCO_GL")}; {args.seeds} seeds per skill; real_time_factor 0 (as fast as possible).',
        '',
        '| skill | runs | ok | wall s (mean) | sim s (mean) | real-time factor (sim / wall) |',
        '|---|---|---|---|---|---|',
    ]
    for name, rs in rows.items():
        wall = statistics.mean(w for w, _, _ in rs)
        sim = statistics.mean(s for _, s, _ in rs)
        lines.append(f'| {name} | {len(rs)} | {sum(ok for *_, ok in rs)} | {wall:.2f} | {sim:.2f} | {sim / wall:.1f} |')
    lines += ['', 'Rendering (640x480, RGB + depth per call, shadows off, offsamples 0):', '',
              '| camera | fps |', '|---|---|']
    lines += [f'| {cam} | {f:.0f} |' for cam, f in fps.items()]
    lines += ['', 'Pitch of the held rod after pick (deg): '
              + '; '.join(f'{k} {", ".join(f"{p:.1f}" for p in v)}' for k, v in pitches.items()), '']
    text = '\n'.join(lines)
    print(text)
    out = pathlib.Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(text)


if __name__ == '__main__':
    main()
