"""Perception of rods that end standing or steeply tilted after a drop, on scenes from real drops
(bench/standing_scenes.py): each scene's MuJoCo state restored in the emulated cell, both cameras
rendered through the D435 sensor model (cell seed 0, its cameras off their design poses) and
perception told the calibration's camera poses (config/calibration/emulated.yaml), never the true
ones. Perception sees `--frames` frames of the still scene (each with its own noise), as the stack
sees a scene after a skill, and is scored on the last against the rods' true poses.

    python bench/bench_standing.py --scenes bench/results/standing_scenes_held_out.json --name standing

writes bench/results/<name>.md and .json: per tilt band, position and axis errors, rods lost, and
the confidence's calibration (rods reported at >= 0.8 within 5 mm).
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

import mujoco
import numpy as np
from mde_core.geometry import pitch_of_axis
from mde_core.tasks import load_task

ROOT = pathlib.Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / 'bench'))
from bench_perception import HAND, OVERHEAD, Cameras  # noqa: E402
from standing_scenes import where  # noqa: E402

from mde_perception import PerceptionPipeline  # noqa: E402

RESULTS = ROOT / 'bench' / 'results'
BANDS = (('flat or low', 0.0, 30.0), ('leaning', 30.0, 60.0), ('steep or standing', 60.0, 91.0))
TARGETS = dict(steep_mm=10.0, steep_deg=5.0, high_conf=0.95)


def restore(world, scene: dict) -> None:
    """The scene's MuJoCo state in `world` (reset to the scene's task and seed first)."""
    world.reset(scene['task'], scene['seed'])
    with world._lock:
        world.data.qpos[:] = scene['qpos']
        world.data.qvel[:] = 0.0
        mujoco.mj_forward(world.model, world.data)


def perceive_scene(world, cams: Cameras, scene: dict, frames: int) -> list[dict]:
    """One row per rod: its true tilt, where it leans, and perception's errors on the last frame."""
    task = load_task(scene['task'])
    restore(world, scene)
    truth = world.true_state()
    pipe = PerceptionPipeline(task)
    result = None
    for _ in range(frames):
        state, fs = cams.capture(world)
        result = pipe.update(fs[OVERHEAD], fs[HAND], state.ee_position, state.ee_quaternion, state.gripper_width)
    assert result is not None
    rows = []
    for t in truth.rods():
        o = result.state.get(t.name)
        row = dict(task=scene['task'], seed=scene['seed'], drop=scene['drop'], rod=t.name,
                   tilt_deg=math.degrees(pitch_of_axis(t.quaternion)), where=where(task, t, truth.rods()),
                   reported=o is not None)
        if o is not None:
            row.update(pos_mm=float(np.linalg.norm(o.position - t.position)) * 1e3,
                       axis_deg=math.degrees(math.acos(min(1.0, abs(float(o.axis @ t.axis))))),
                       confidence=float(o.confidence), source=result.sources.get(t.name, ''))
        rows.append(row)
    return rows


def run(scenes: list[dict], frames: int, echo=print) -> list[dict]:
    cams = Cameras('d435')
    world = cams.world('rod_in_box')
    rows = []
    for i, sc in enumerate(scenes):
        got = perceive_scene(world, cams, sc, frames)
        rows += got
        echo(f'  scene {i + 1}/{len(scenes)} (seed {sc["seed"]}, drop {sc["drop"]}): '
             + '; '.join(f'{r["rod"]} tilt {r["tilt_deg"]:.0f} -> ' + (f'{r["pos_mm"]:.1f} mm, {r["axis_deg"]:.1f} deg, '
                                                                      f'conf {r["confidence"]:.2f}' if r['reported'] else 'lost')
                         for r in got), flush=True)
    return rows


def summary(rows: list[dict]) -> dict:
    def scored(band: list[dict]) -> dict:
        seen = [r for r in band if r['reported']]
        return dict(rods=len(band), lost=len(band) - len(seen),
                    pos_mean_mm=float(np.mean([r['pos_mm'] for r in seen])) if seen else None,
                    pos_max_mm=float(np.max([r['pos_mm'] for r in seen])) if seen else None,
                    axis_mean_deg=float(np.mean([r['axis_deg'] for r in seen])) if seen else None,
                    axis_max_deg=float(np.max([r['axis_deg'] for r in seen])) if seen else None)
    out: dict = {'bands': {name: scored([r for r in rows if lo <= r['tilt_deg'] < hi]) for name, lo, hi in BANDS},
                 'steep_by_lean': {lean: scored([r for r in rows if r['tilt_deg'] >= 60.0 and r['where'] == lean])
                                   for lean in ('open', 'wall', 'corner', 'rod')}}
    high = [r for r in rows if r['reported'] and r['confidence'] >= 0.8]
    out['high_conf'] = dict(rods=len(high), within_5mm=sum(r['pos_mm'] <= 5.0 for r in high))
    out['lost'] = sum(not r['reported'] for r in rows)
    return out


def report(s: dict, rows: list[dict], meta: dict) -> str:
    lines = [f'# Rods standing or steep after a drop: perception under the D435 model ({meta["name"]})', '',
             f'`python bench/bench_standing.py --scenes {meta["scenes"]} --frames {meta["frames"]} --name {meta["name"]}`: '
             f'{meta["n_scenes"]} post-drop scenes ({meta["scenes_made_by"]}), {len(rows)} rods, each scene restored in '
             'the emulated cell (cell seed 0) and perceived through both cameras with the D435 model, camera poses from '
             '`config/calibration/emulated.yaml`.', f'Machine {meta["machine"]}; wall time {meta["wall_s"]:.0f} s.', '',
             '| tilt band | rods | lost | position mean (mm) | max | axis mean (deg) | max |',
             '|---|---:|---:|---:|---:|---:|---:|']
    for name, b in s['bands'].items():
        def f(v):
            return '-' if v is None else f'{v:.2f}'
        lines.append(f'| {name} | {b["rods"]} | {b["lost"]} | {f(b["pos_mean_mm"])} | {f(b["pos_max_mm"])} | '
                     f'{f(b["axis_mean_deg"])} | {f(b["axis_max_deg"])} |')
    def g(v):
        return '-' if v is None else f'{v:.2f}'
    lines += ['', 'Steep or standing rods (tilt >= 60 deg) by what they lean on (the other rod: its axis within a '
              'bar\'s width and 1 cm; a wall or corner: the rod\'s centre within 6 cm of its inside face):', '',
              '| leans on | rods | lost | position mean (mm) | max | axis mean (deg) | max |',
              '|---|---:|---:|---:|---:|---:|---:|']
    for lean, b in s['steep_by_lean'].items():
        lines.append(f'| {lean} | {b["rods"]} | {b["lost"]} | {g(b["pos_mean_mm"])} | {g(b["pos_max_mm"])} | '
                     f'{g(b["axis_mean_deg"])} | {g(b["axis_max_deg"])} |')
    h = s['high_conf']
    steep = s['bands']['steep or standing']
    lines += ['', '## Targets (issue 38)', '', '| target | figure | |', '|---|---|---|']
    if steep['pos_mean_mm'] is not None:
        ok = steep['pos_mean_mm'] <= TARGETS['steep_mm']
        lines.append(f'| steep and standing (tilt >= 60 deg): position mean <= 10 mm | {steep["pos_mean_mm"]:.2f} mm | '
                     f'{"met" if ok else "not met"} |')
        ok = steep['axis_mean_deg'] <= TARGETS['steep_deg']
        lines.append(f'| steep and standing: axis mean <= 5 deg | {steep["axis_mean_deg"]:.2f} deg | {"met" if ok else "not met"} |')
    lines.append(f'| no rod lost | {s["lost"]} lost | {"met" if s["lost"] == 0 else "not met"} |')
    frac = h['within_5mm'] / h['rods'] if h['rods'] else float('nan')
    lines.append(f'| confidence >= 0.8: within 5 mm in >= 95 % | {h["within_5mm"]}/{h["rods"]} ({100 * frac:.1f} %) | '
                 f'{"met" if h["rods"] and frac >= TARGETS["high_conf"] else "not met"} |')
    lines += ['', '## Every steep or standing rod', '',
              '| seed | drop | rod | tilt (deg) | leans | position (mm) | axis (deg) | confidence | source |',
              '|---|---:|---|---:|---|---:|---:|---:|---|']
    for r in sorted((r for r in rows if r['tilt_deg'] >= 60.0), key=lambda r: (r['seed'], r['drop'], r['rod'])):
        if r['reported']:
            lines.append(f'| {r["seed"]} | {r["drop"]} | {r["rod"]} | {r["tilt_deg"]:.1f} | {r["where"]} | {r["pos_mm"]:.1f} | '
                         f'{r["axis_deg"]:.1f} | {r["confidence"]:.2f} | {r["source"]} |')
        else:
            lines.append(f'| {r["seed"]} | {r["drop"]} | {r["rod"]} | {r["tilt_deg"]:.1f} | {r["where"]} | lost | | | |')
    return '\n'.join(lines) + '\n'


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--scenes', type=pathlib.Path, required=True)
    ap.add_argument('--frames', type=int, default=3)
    ap.add_argument('--name', default='standing')
    args = ap.parse_args(argv)
    doc = json.loads(args.scenes.read_text())
    t0 = time.monotonic()
    rows = run(doc['scenes'], args.frames)
    s = summary(rows)
    meta = dict(name=args.name, scenes=str(args.scenes.relative_to(ROOT) if args.scenes.is_absolute() else args.scenes),
                frames=args.frames, n_scenes=len(doc['scenes']), scenes_made_by=doc['meta']['made_by'],
                machine=f'{platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}',
                wall_s=time.monotonic() - t0)
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / f'{args.name}.json').write_text(json.dumps(dict(meta=meta, summary=s, rows=rows), indent=1) + '\n')
    text = report(s, rows, meta)
    (RESULTS / f'{args.name}.md').write_text(text)
    print(text)
    return 0


if __name__ == '__main__':
    sys.exit(main())
