"""Perception benchmark: perceived vs true rod poses over seeded layouts of the emulated world.

    MUJOCO_GL=egl .venv/bin/python bench/bench_perception.py [--box 100] [--drawer 30] [--picks 5]

For every seed, EmulatedWorld.reset(task, seed) lays the rods out, the overhead and hand cameras
are rendered, and a fresh PerceptionPipeline turns them into a WorldState. Reported: position
error (3D, mm) and yaw error (deg, modulo a half turn) per rod, the drawer opening error, the
worst cases with their seeds, and the time of one pipeline update (rendering excluded, shown
apart). A short second part picks a rod in a few layouts and measures the held rod's error while
the arm hides it (pose kept relative to the gripper). Writes bench/results/perception.md,
perception.json and perception_errors.png.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import pathlib
import platform
import sys
import time

os.environ.setdefault('MUJOCO_GL', 'egl')
ROOT = pathlib.Path(__file__).resolve().parent.parent
for p in (ROOT / 'src').iterdir():
    if p.is_dir() and str(p) not in sys.path:
        sys.path.insert(0, str(p))

import matplotlib  # noqa: E402

matplotlib.use('Agg')
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from mde_models import skills  # noqa: E402
from mde_models.tasks import load_task  # noqa: E402
from mde_models.world import wrap_half_turn  # noqa: E402
from mde_perception import Frame, PerceptionPipeline  # noqa: E402
from panda_bridge.emulator import EmulatedWorld  # noqa: E402

OVERHEAD, HAND = 'overhead_camera', 'hand_camera'
RESULTS = ROOT / 'bench' / 'results'


def frames(world):
    t0 = time.perf_counter()
    out = {c: Frame(*world.render(c), world.camera_model(c), world.sim_time) for c in (OVERHEAD, HAND)}
    return out, time.perf_counter() - t0


def perceive(pipeline, world):
    fr, render_s = frames(world)
    s = world.true_state()
    t0 = time.perf_counter()
    r = pipeline.update(fr[OVERHEAD], fr[HAND], s.ee_position, s.ee_quaternion, s.gripper_width)
    return r, time.perf_counter() - t0, render_s


def rod_errors(perceived, truth):
    for o in perceived.rods():
        t = truth.object(o.name)
        yield (o.name, float(np.linalg.norm(o.position - t.position)) * 1e3,
               abs(math.degrees(wrap_half_turn(o.yaw - t.yaw))), o, t)


def layouts(task_name: str, seeds: range) -> tuple[list[dict], list[float], list[float]]:
    world = EmulatedWorld(task_name)
    pipeline = PerceptionPipeline(task_name)
    rows, times, renders = [], [], []
    for seed in seeds:
        world.reset(task_name, seed)
        pipeline.reset()
        r, dt, rt = perceive(pipeline, world)
        times.append(dt)
        renders.append(rt)
        truth = world.true_state()
        for name, pos, yaw, o, t in rod_errors(r.state, truth):
            rows.append(dict(task=task_name, seed=seed, rod=name, pos_mm=pos, yaw_deg=yaw,
                             xy_mm=float(np.linalg.norm(o.position[:2] - t.position[:2])) * 1e3,
                             z_mm=float(o.position[2] - t.position[2]) * 1e3, confidence=o.confidence,
                             source=r.sources[name], problems=[p for p in r.problems if name in p]))
        if task_name == 'rod_in_drawer':
            d, td = r.state.object('drawer'), truth.object('drawer')
            rows.append(dict(task=task_name, seed=seed, rod='drawer', opening_err_mm=abs(d.joint_position - td.joint_position) * 1e3,
                             source=r.sources['drawer']))
    return rows, times, renders


def held_runs(seeds: range) -> list[dict]:
    """Pick the target rod and measure it while held (at each phase change) and after the drop."""
    task = load_task('rod_in_box')
    world = EmulatedWorld('rod_in_box')
    pipeline = PerceptionPipeline(task)
    out = []
    for seed in seeds:
        start = world.reset('rod_in_box', seed)
        pipeline.reset()
        perceive(pipeline, world)
        rod = 'rod_0' if seed % 2 == 0 else 'rod_1'
        samples = []
        last = [None]

        def feedback(phase, progress):
            if phase != last[0]:
                last[0] = phase
                r, _, _ = perceive(pipeline, world)
                samples.append((phase, r, world.true_state()))
        world.execute(skills.pick_calls(start, rod)[0], feedback=feedback)
        samples.append(('after pick', perceive(pipeline, world)[0], world.true_state()))
        world.execute(skills.drop_calls(world.true_state(), task)[0], feedback=feedback)
        samples.append(('after drop', perceive(pipeline, world)[0], world.true_state()))
        for phase, r, truth in samples:
            o, t = r.state.object(rod), truth.object(rod)
            out.append(dict(seed=seed, rod=rod, phase=phase, true_held=bool(t.held), held=bool(o.held),
                            source=r.sources[rod], pos_mm=float(np.linalg.norm(o.position - t.position)) * 1e3,
                            confidence=o.confidence))
    return out


def stats(values) -> dict:
    v = np.asarray(values, float)
    return dict(n=int(v.size), mean=float(v.mean()), median=float(np.median(v)), p95=float(np.percentile(v, 95)),
                max=float(v.max()))



def _num(v: float) -> str:
    """Three decimals, or three significant digits for values that would print as 0.000."""
    return f'{v:.3f}' if v == 0 or abs(v) >= 0.0005 else f'{v:.2e}'


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--box', type=int, default=100, help='rod_in_box seeds')
    ap.add_argument('--drawer', type=int, default=30, help='rod_in_drawer seeds')
    ap.add_argument('--picks', type=int, default=5, help='pick-and-drop episodes for the held-rod part')
    args = ap.parse_args()
    RESULTS.mkdir(parents=True, exist_ok=True)

    t_start = time.time()
    rows, times, renders = layouts('rod_in_box', range(args.box))
    if args.drawer:
        r2, t2, rr2 = layouts('rod_in_drawer', range(args.drawer))
        rows, times, renders = rows + r2, times + t2, renders + rr2
    held = held_runs(range(args.picks)) if args.picks else []

    rod_rows = [r for r in rows if r['rod'] != 'drawer']
    drawer_rows = [r for r in rows if r['rod'] == 'drawer']
    pos, yaw = [r['pos_mm'] for r in rod_rows], [r['yaw_deg'] for r in rod_rows]
    held_in = [h for h in held if h['true_held'] and h['held']]
    summary = dict(
        position_mm=stats(pos), yaw_deg=stats(yaw), xy_mm=stats([r['xy_mm'] for r in rod_rows]),
        z_mm=stats([abs(r['z_mm']) for r in rod_rows]),
        update_ms=stats(np.array(times) * 1e3), render_ms=stats(np.array(renders) * 1e3),
        drawer_opening_mm=stats([r['opening_err_mm'] for r in drawer_rows]) if drawer_rows else None,
        frames_with_problems=sum(1 for r in rod_rows if r['problems']),
        held=dict(samples=len(held), held_agreement=sum(h['held'] == h['true_held'] for h in held),
                  held_position_mm=stats([h['pos_mm'] for h in held_in]) if held_in else None,
                  after_drop_mm=stats([h['pos_mm'] for h in held if h['phase'] == 'after drop']) if held else None),
        worst=sorted(rod_rows, key=lambda r: -r['pos_mm'])[:5],
        worst_yaw=sorted(rod_rows, key=lambda r: -r['yaw_deg'])[:5],
        layouts=dict(rod_in_box=args.box, rod_in_drawer=args.drawer), wall_s=time.time() - t_start,
        machine=f'{platform.processor() or platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}',
    )
    (RESULTS / 'perception.json').write_text(json.dumps(dict(summary=summary, rows=rows, held=held), indent=1))
    plot(pos, yaw, RESULTS / 'perception_errors.png')
    (RESULTS / 'perception.md').write_text(report(summary, held))
    print((RESULTS / 'perception.md').read_text())


def plot(pos, yaw, path: pathlib.Path) -> None:
    fig, ax = plt.subplots(1, 2, figsize=(10, 3.8))
    ax[0].hist(pos, bins=30, color='tab:blue')
    ax[0].axvline(np.mean(pos), color='k', ls='--', label=f'mean {np.mean(pos):.2f} mm')
    ax[0].axvline(2.0, color='tab:red', ls=':', label='target 2 mm')
    ax[0].set_xlabel('rod position error (mm, 3D)')
    ax[0].set_ylabel('rods')
    ax[0].legend()
    ax[1].hist(yaw, bins=30, color='tab:orange')
    ax[1].axvline(np.mean(yaw), color='k', ls='--', label=f'mean {np.mean(yaw):.3f} deg')
    ax[1].set_xlabel('rod yaw error (deg)')
    ax[1].legend()
    fig.suptitle(f'Overhead rod pose errors, {len(pos)} rods (EmulatedWorld.reset layouts)')
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def report(s: dict, held: list[dict]) -> str:
    def row(name, st, unit):
        return (f"| {name} | {st['n']} | " + " | ".join(_num(st[k]) for k in ("mean", "median", "p95", "max")) + f" | {unit} |")
    lines = [
        '# Perception benchmark', '',
        f'`bench/bench_perception.py`: {s["layouts"]["rod_in_box"]} `rod_in_box` and {s["layouts"]["rod_in_drawer"]} '
        '`rod_in_drawer` layouts from `EmulatedWorld.reset(task, seed)` (seeds 0..N-1), overhead camera straight down '
        'from 1 m, 640x480, plus the hand camera. A fresh `PerceptionPipeline` per layout.',
        f'Machine: {s["machine"]}; wall time {s["wall_s"]:.0f} s.', '',
        '| quantity | n | mean | median | p95 | max | unit |', '|---|---|---|---|---|---|---|',
        row('rod position error (3D)', s['position_mm'], 'mm'),
        row('rod position error (xy)', s['xy_mm'], 'mm'),
        row('rod height error', s['z_mm'], 'mm'),
        row('rod yaw error', s['yaw_deg'], 'deg'),
    ]
    if s['drawer_opening_mm']:
        lines.append(row('drawer opening error (front panel)', s['drawer_opening_mm'], 'mm'))
    lines += [
        row('pipeline update (both cameras)', s['update_ms'], 'ms'),
        row('rendering both cameras (emulator, not perception)', s['render_ms'], 'ms'), '',
        f'Target: mean position error <= 2 mm, mean yaw error <= 1 deg. Rods with a reported problem: '
        f'{s["frames_with_problems"]}.', '',
        '![errors](perception_errors.png)', '',
        '## Worst 5 rods by position error', '',
        '| task | seed | rod | position (mm) | yaw (deg) | confidence | source |', '|---|---|---|---|---|---|---|',
    ]
    lines += [f'| {r["task"]} | {r["seed"]} | {r["rod"]} | {r["pos_mm"]:.3f} | {r["yaw_deg"]:.3f} | '
              f'{r["confidence"]:.2f} | {r["source"]} |' for r in s['worst']]
    lines += ['', '## Worst 5 rods by yaw error', '',
              '| task | seed | rod | position (mm) | yaw (deg) |', '|---|---|---|---|---|']
    lines += [f'| {r["task"]} | {r["seed"]} | {r["rod"]} | {r["pos_mm"]:.3f} | {r["yaw_deg"]:.3f} |' for r in s['worst_yaw']]
    if held:
        h = s['held']
        lines += ['', '## Held rod (pick, carry, drop into the box)', '',
                  f'{len(set(x["seed"] for x in held))} episodes, perceived at every skill phase change: '
                  f'{h["samples"]} samples, `held` agrees with the emulator in {h["held_agreement"]}.']
        if h['held_position_mm']:
            st = h['held_position_mm']
            lines.append(f'While held (pose relative to the gripper, arm over the rod): position error mean '
                         f'{st["mean"]:.2f} mm, max {st["max"]:.2f} mm over {st["n"]} samples.')
        if h['after_drop_mm']:
            st = h['after_drop_mm']
            lines.append(f'After the drop (rod in the box, arm still above): mean {st["mean"]:.2f} mm, max {st["max"]:.2f} mm.')
        lines += ['', '| seed | rod | phase | held (true) | source | position error (mm) | confidence |',
                  '|---|---|---|---|---|---|---|']
        lines += [f'| {x["seed"]} | {x["rod"]} | {x["phase"]} | {x["held"]} ({x["true_held"]}) | {x["source"]} | '
                  f'{x["pos_mm"]:.2f} | {x["confidence"]:.2f} |' for x in held]
    return '\n'.join(lines) + '\n'


if __name__ == '__main__':
    main()
