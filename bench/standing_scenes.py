"""Post-drop scenes in which a rod ends standing or steeply tilted, collected as a lab meets them:
on the emulated arm (in process, no ROS), each episode picks a rod with an end grasp (it pivots in
the fingers) and drops it into the box with one of the task's own drop calls (what the planner
sends), then does the same with the other rod, up to `--drops` drops an episode, each skill built from the true state when
it starts. After every drop the world is settled, and a scene is kept where a rod lies tilted
`--min-tilt` degrees or more: the whole MuJoCo state (qpos), so that a test or a bench restores it
exactly and renders it through any sensor model, with the rods' true poses beside it.

Seeds: the episodes draw their start states from a seed range of their own (mde_core/config/
seeds.yaml): `perception_development` for the scenes the perception tests and tuning use,
`held_out_perception` for the bench that scores perception on scenes nothing was chosen on.

    python bench/standing_scenes.py --first 400000 --episodes 60 --out tests/mde_perception/data/standing_scenes.json
"""
from __future__ import annotations

import argparse
import json
import math
import os
import pathlib
import sys
import time

import numpy as np

os.environ.setdefault('MUJOCO_GL', 'egl')

from mde_core.geometry import pitch_of_axis
from mde_core.tasks import load_task
from panda_emulation.emulator import EmulatedWorld

from mde_core import seeds, skills

ROOT = pathlib.Path(__file__).resolve().parent.parent
TASK = 'rod_in_box'


def tilt_deg(rod) -> float:
    return math.degrees(pitch_of_axis(rod.quaternion))


def _segment(position, quaternion, length: float, n: int = 21) -> np.ndarray:
    from mde_core.geometry import axis_of
    return np.asarray(position, float) + np.outer(np.linspace(-length / 2, length / 2, n), axis_of(quaternion))


def where(task, rod, others=()) -> str:
    """What the rod leans on, roughly: the other rod (its axis within a bar's width and a bit of
    this one's), a box wall, a corner, or nothing (open)."""
    specs = {r.name: r for r in task.rods}
    mine = _segment(rod.position, rod.quaternion, specs[rod.name].size[0])
    for o in others:
        if o.name == rod.name:
            continue
        theirs = _segment(o.position, o.quaternion, specs[o.name].size[0])
        gap = float(np.min(np.linalg.norm(mine[:, None, :] - theirs[None, :, :], axis=2)))
        if gap < 0.5 * (specs[rod.name].size[1] + specs[o.name].size[1]) + 0.01:
            return 'rod'
    box = task.box
    if box is None:
        return 'open'
    half = np.array(box['size'][:2]) / 2.0 - float(box['wall'])
    rel = np.abs(rod.position[:2] - np.array(box['center'])) - half
    near = rel > -0.06          # its centre within 6 cm of that wall's inside face
    if near.all():
        return 'corner'
    if near.any():
        return 'wall'
    return 'open'


def episode(world: EmulatedWorld, task, seed: int, drops: int, min_tilt: float, seen=None) -> list[dict]:
    """`seen`: a PerceivedWorld around `world`, whose perceived states build each skill (as the
    planner's do on the cell); None: each skill from the true state."""
    rng = np.random.default_rng(seed)
    perceived = seen.reset(TASK, seed) if seen is not None else None
    if seen is None:
        world.reset(TASK, seed)
    kept = []
    sent: list[dict] = []       # the calls so far, to replay the episode (through the graph too)

    def run(call):
        nonlocal perceived
        if seen is None:
            return world.execute(call)
        out, perceived = seen.execute(call)
        return out

    for k in range(drops):
        state = perceived if seen is not None else world.true_state()
        free = [r for r in state.rods() if not task.in_container(state, r.name)]
        if not free:
            break
        rod = free[int(rng.integers(len(free)))].name
        grasp = int(rng.choice([1, 2]))               # an end grasp: near one end or the other
        calls = skills.pick_calls(state, rod, task=task)
        if not calls:
            continue            # it stands on an end: no pick takes it
        out = run(calls[grasp])
        sent.append(dict(skill='pick', target=rod, params=[float(v) for v in calls[grasp].params], settle_s=0.0))
        if not out.success:
            continue
        try:
            drop_list = skills.drop_calls(perceived if seen is not None else world.true_state(), task)
        except skills.SkillError:
            continue
        if not drop_list:
            continue
        drop = drop_list[int(rng.integers(len(drop_list)))]     # the task's own drops, as the planner's
        run(drop)
        truth = world.settle(2.0, still_speed=0.002)
        if seen is not None:
            perceived = seen.look()
        sent.append(dict(skill=drop.skill, target=drop.target, params=[float(v) for v in drop.params], settle_s=2.0))
        steep = [r for r in truth.rods() if tilt_deg(r) >= min_tilt and not r.held]
        if steep:
            with world._lock:
                qpos = world.data.qpos.copy()
            kept.append(dict(task=TASK, seed=seed, drop=k, calls=[dict(c) for c in sent], qpos=[float(v) for v in qpos],
                             rods={r.name: dict(position=[float(v) for v in r.position],
                                                quaternion=[float(v) for v in r.quaternion],
                                                tilt_deg=round(tilt_deg(r), 2), where=where(task, r, truth.rods()),
                                                in_box=bool(task.in_container(truth, r.name)))
                                   for r in truth.rods()}))
    return kept


def collect(first: int, episodes: int, drops: int, min_tilt: float, echo=print, perceive: bool = False) -> list[dict]:
    for s in (first, first + episodes - 1):
        if seeds.purpose(s) not in ('perception_development', 'held_out_perception'):
            raise SystemExit(f'seed {s} is in range {seeds.purpose(s) or "none"!r}: perception scenes come from '
                             'perception_development or held_out_perception (mde_core/config/seeds.yaml)')
    task = load_task(TASK)
    world = EmulatedWorld(TASK, sensor_model='d435' if perceive else 'none')
    seen = None
    if perceive:
        sys.path.insert(0, str(ROOT))
        from mdecli.perceived import PerceivedWorld
        seen = PerceivedWorld(world)
    scenes = []
    t0 = time.monotonic()
    for i, seed in enumerate(range(first, first + episodes)):
        got = episode(world, task, seed, drops, min_tilt, seen)
        scenes += got
        tilts = [r['tilt_deg'] for sc in got for r in sc['rods'].values() if r['tilt_deg'] >= min_tilt]
        echo(f'  episode {i + 1}/{episodes} (seed {seed}): {len(got)} scenes'
             + (f', tilts {", ".join(f"{t:.0f}" for t in tilts)} deg' if tilts else ''), flush=True)
    echo(f'{len(scenes)} scenes from {episodes} episodes in {time.monotonic() - t0:.0f} s')
    return scenes


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--first', type=int, default=400000, help='the first episode seed')
    ap.add_argument('--episodes', type=int, default=60)
    ap.add_argument('--drops', type=int, default=4, help='drops an episode (end grasps, the rods in turn)')
    ap.add_argument('--min-tilt', type=float, default=45.0, help='keep a scene where a rod is tilted this much (deg)')
    ap.add_argument('--perceive', action='store_true',
                    help='build each skill from the state perception makes of the D435 cameras (as on the cell), not the true one')
    ap.add_argument('--out', type=pathlib.Path, required=True)
    args = ap.parse_args(argv)
    scenes = collect(args.first, args.episodes, args.drops, args.min_tilt, perceive=args.perceive)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    meta = dict(made_by='bench/standing_scenes.py ' + ' '.join(sys.argv[1:]), first=args.first, episodes=args.episodes,
                drops=args.drops, min_tilt_deg=args.min_tilt, perceive=args.perceive)
    args.out.write_text(json.dumps(dict(meta=meta, scenes=scenes), indent=1) + '\n')
    print(f'wrote {args.out}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
