"""The ceiling: how often the simplest sound plan puts the rod in its container on the emulated arm.

The plan (issue 11): in rod_in_drawer, open the drawer with the first `drawer_calls` pull; pick the
target rod at its centre (the first `pick_calls` grasp); `lift_and_drop` at the first `drop_calls`
pose, generated from the state after the pick. Each step starts from the true state the previous
one left. The outcome is judged with the strict goal test (`Task.goal_problem`: the rod's whole
body inside the container, below its rim) on the true state after the world has come to rest;
every failure is reported with its reason. Every planner's success rate is measured against this.

    MUJOCO_GL=egl .venv/bin/python bench/bench_ceiling.py [--seeds 20] [--out bench/results/ceiling.md]
"""
from __future__ import annotations

import argparse
import datetime
import json
import math
import os
import pathlib
import platform
import sys
import time

ROOT = pathlib.Path(__file__).resolve().parent.parent
for p in (ROOT / 'src').iterdir():
    sys.path.insert(0, str(p))
os.environ.setdefault('MUJOCO_GL', 'egl')

from mde_core.geometry import pitch_of_axis  # noqa: E402
from mde_core.skills import drawer_calls, drop_calls, pick_calls  # noqa: E402
from mde_core.tasks import TASK_NAMES  # noqa: E402
from mde_core.world import DRAWER, Transition  # noqa: E402
from panda_emulation.emulator import EmulatedWorld  # noqa: E402

SETTLE_S = 1.0   # simulated seconds after the last step before judging (rods stop sliding)


GRASPS = {'centre': 0, 'end': 1}   # index into pick_calls: the centre, near the +x end


def simplest_plan_steps(task_name: str, grasp: str = 'centre'):
    """The plan as functions of the state each step starts from."""
    steps = []
    if task_name == 'rod_in_drawer':
        steps.append(lambda s, task, rod: drawer_calls(s, task)[0])
    steps.append(lambda s, task, rod: pick_calls(s, rod, task=task)[GRASPS[grasp]])
    steps.append(lambda s, task, rod: (drop_calls(s, task) or [None])[0])
    return steps


def run_episode(world: EmulatedWorld, task_name: str, seed: int, grasp: str = 'centre') -> dict:
    state = world.reset(task_name, seed)
    task = world.task
    rod = f'rod_{seed % 2}'
    start = state.object(rod)
    ep = {'task': task_name, 'grasp': grasp, 'seed': seed, 'rod': rod,
          'start': [round(float(v), 3) for v in (*start.position[:2], start.yaw)], 'steps': []}
    failure = ''
    for i, make in enumerate(simplest_plan_steps(task_name, grasp)):
        call = make(state, task, rod)
        if call is None:
            failure = f'step {i + 1}: no drop pose fits the container in this state'
            break
        t0 = time.perf_counter()
        r = world.execute(call)
        tr = Transition(state, call, r.final_state, skill_succeeded=r.success, task=task_name,
                        episode_id=f'{task_name}-{seed}', step=i)
        step = {'call': str(call), 'success': tr.skill_succeeded, 'outcome': r.outcome, 'message': r.message,
                'wall_s': round(time.perf_counter() - t0, 2)}
        if state.get(DRAWER) is not None:
            step['drawer_opening'] = round(r.final_state.object(DRAWER).joint_position, 3)
        ep['steps'].append(step)
        state = r.final_state
        if not r.success:
            failure = f'step {i + 1} ({call.skill}): {r.message}'
            break
    final = world.settle(SETTLE_S)
    problem = task.goal_problem(final, rod)
    ep['goal_reached'] = problem == ''
    ep['failure'] = failure or problem
    if ep['failure'] and not failure:
        ep['failure'] = f'after the plan: {problem}'
    end = final.object(rod)
    ep['final'] = {'position': [round(float(v), 3) for v in end.position],
                   'pitch_deg': round(math.degrees(pitch_of_axis(end.quaternion)), 1)}
    if final.get(DRAWER) is not None:
        ep['final']['drawer_opening'] = round(final.object(DRAWER).joint_position, 3)
    return ep


def _drawer_note(ep: dict) -> str:
    """The drawer's opening after the pull and at the end: a rod that swings through the drawer's
    front during the transit drags it shut."""
    if 'drawer_opening' not in ep['final'] or not ep['steps']:
        return ''
    return f"; drawer opened to {ep['steps'][0]['drawer_opening']}, {ep['final']['drawer_opening']} at the end"


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument('--seeds', type=int, default=20)
    ap.add_argument('--first-seed', type=int, default=0)
    ap.add_argument('--tasks', nargs='+', default=list(TASK_NAMES))
    ap.add_argument('--grasps', nargs='+', default=['centre', 'end'], choices=list(GRASPS),
                    help='the ceiling is the centre grasp; the end grasp shows what the pivot does')
    ap.add_argument('--out', default=str(ROOT / 'bench/results/ceiling.md'))
    args = ap.parse_args()
    episodes = []
    t0 = time.perf_counter()
    for task_name in args.tasks:
        world = EmulatedWorld(task_name)
        for grasp in args.grasps:
            for seed in range(args.first_seed, args.first_seed + args.seeds):
                ep = run_episode(world, task_name, seed, grasp)
                episodes.append(ep)
                print(f"{task_name} {grasp} seed {seed} {ep['rod']}: "
                      f"{'IN' if ep['goal_reached'] else 'FAILED: ' + ep['failure']}", flush=True)
    wall = time.perf_counter() - t0
    lines = ['# Ceiling: the simplest sound plan on the emulated arm', '',
             f'{datetime.date.today().isoformat()}, {platform.node() or "this machine"}: 2 cores shared, no GPU; '
             f'seeds {args.first_seed}-{args.first_seed + args.seeds - 1} per task, target rod_(seed mod 2); '
             f'{wall:.0f} s wall in all. `python bench/bench_ceiling.py`', '',
             'Plan: (rod_in_drawer: the first `drawer_calls` pull,) the pick, the first `drop_calls` pose '
             'from the state after the pick. Judged by `Task.goal_problem` (the rod\'s whole body inside the '
             f'container, below its rim, not held) on the true state {SETTLE_S:.1f} s after the last step.', '',
             'The ceiling is the centre grasp (the simplest sound plan). The same plan with the grasp near '
             'the rod\'s end (the second `pick_calls` grasp) shows what the pivot of a heavy rod does to it.', '',
             '| task | grasp | episodes | rod in the container | rate |', '|---|---|---:|---:|---:|']
    for task_name in args.tasks:
        for grasp in args.grasps:
            eps = [e for e in episodes if e['task'] == task_name and e['grasp'] == grasp]
            ok = sum(e['goal_reached'] for e in eps)
            lines.append(f'| {task_name} | {grasp}{" (ceiling)" if grasp == "centre" else ""} | {len(eps)} | {ok} | '
                         f'{100.0 * ok / len(eps):.0f}% |')
    fails = [e for e in episodes if not e['goal_reached']]
    lines += ['', f'Failures ({len(fails)}):', '']
    lines += [f"- {e['task']}, {e['grasp']} grasp, seed {e['seed']} ({e['rod']}, start x y yaw {e['start']}): {e['failure']}; "
              f"rod at {e['final']['position']}, pitch {e['final']['pitch_deg']} deg{_drawer_note(e)}" for e in fails] or ['- none']
    skill_fail = [(e, s) for e in episodes for s in e['steps'] if not s['success']]
    lines += ['', f'Skills that reported failure: {len(skill_fail)} of {sum(len(e["steps"]) for e in episodes)} steps.', '']
    text = '\n'.join(lines)
    print(text)
    out = pathlib.Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(text + '\n')
    out.with_suffix('.json').write_text(json.dumps(episodes, indent=1) + '\n')


if __name__ == '__main__':
    main()
