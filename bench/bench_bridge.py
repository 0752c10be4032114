"""Benchmark of the emulated Panda: wall time and real-time factor per skill, rendering fps, and how
long a state read waits while a skill runs beside a camera thread (with task switches, which make
the camera thread build new renderers).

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
import threading
import time

ROOT = pathlib.Path(__file__).resolve().parent.parent
for p in (ROOT / 'src').iterdir():
    sys.path.insert(0, str(p))
os.environ.setdefault('MUJOCO_GL', 'egl')

from mde_core.geometry import pitch_of_axis  # noqa: E402
from mde_core.skills import drawer_calls, drop_calls, pick_calls  # noqa: E402
from panda_emulation.emulator import CAMERAS, EmulatedWorld  # noqa: E402


def timed(world, call):
    t0 = time.perf_counter()
    r = world.execute(call)
    return r, time.perf_counter() - t0


def state_read_latency(rounds: int) -> tuple[list[float], list[float]]:
    """Milliseconds per state read while skills run, a camera thread captures, and tasks switch."""
    world = EmulatedWorld('rod_in_box')
    reads: list[float] = []
    builds: list[float] = []
    make = world.cameras._make_renderer

    def timed_make(model):
        t0 = time.perf_counter()
        r = make(model)
        builds.append(1e3 * (time.perf_counter() - t0))
        return r
    world.cameras._make_renderer = timed_make
    stop = threading.Event()

    def reader():
        while not stop.is_set():
            t0 = time.perf_counter()
            world.true_state()
            world.joint_state()
            reads.append(1e3 * (time.perf_counter() - t0))
            time.sleep(0.05)

    def cameras():
        while not stop.is_set():
            world.capture()
            time.sleep(0.1)
        world.close_renderers()
    threads = [threading.Thread(target=reader), threading.Thread(target=cameras)]
    for t in threads:
        t.start()
    try:
        for i in range(rounds):
            world.reset('rod_in_drawer', i)
            time.sleep(0.3)
            s = world.reset('rod_in_box', i)
            world.execute(pick_calls(s, 'rod_0')[0])
    finally:
        stop.set()
        for t in threads:
            t.join()
    return reads, builds


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument('--seeds', type=int, default=3)
    ap.add_argument('--frames', type=int, default=30)
    ap.add_argument('--rounds', type=int, default=6, help='picks in the state-read measurement')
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

    reads, builds = state_read_latency(args.rounds)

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
    q = statistics.quantiles(reads, n=100)
    lines += ["State reads (true state and joint state, as the node's 20 Hz publisher makes them) during "
              f'{args.rounds} picks, each after switching to rod_in_drawer and back, with a camera thread '
              'capturing both cameras every 0.1 s:', '',
              '| reads | median ms | p99 ms | max ms | over 50 ms |', '|---|---|---|---|---|',
              f'| {len(reads)} | {statistics.median(reads):.2f} | {q[98]:.1f} | {max(reads):.1f} | '
              f'{sum(r > 50.0 for r in reads)} |', '',
              f'Renderers built by the camera thread: {len(builds)}, {min(builds):.0f}-{max(builds):.0f} ms each '
              '(outside the physics lock: reads do not wait for them).', '']
    text = '\n'.join(lines)
    print(text)
    out = pathlib.Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(text)


if __name__ == '__main__':
    main()
