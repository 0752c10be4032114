"""Why simulator-only plans fail on the emulated arm: the same start states as `./mde eval`,
planned in process with single_model (simulator) at the task's eps and at eps 1 (optimal A*),
each plan executed open-loop on the emulated arm in this process (the calls as planned, each from
the true state the previous one left), judged with the strict goal test after the world settles.

    eval "$(./mde env)" && python bench/bench_sim_only.py [--seeds 10] [--eps 5 1] [--out bench/results/sim_only.md]

Per run: plan found, plan time, cost, the skills and grasps of the plan, whether the goal was
reached, and the first failing step. No rule oracle or MDE is involved: the simulator plans alone.
"""
from __future__ import annotations

import argparse
import dataclasses
import datetime
import json
import os
import pathlib
import statistics
import sys
import time

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parent.parent
for p in [ROOT, *(ROOT / 'src').iterdir()]:
    sys.path.insert(0, str(p))
os.environ.setdefault('MUJOCO_GL', 'egl')

from mde_core.geometry import rod_offset  # noqa: E402
from mde_models.models import make_model  # noqa: E402
from mde_planner.problem import InProcessEvaluator, RodTaskProblem, plan_request  # noqa: E402
from mde_planner.search import MultiModelSearch  # noqa: E402
from panda_emulation.emulator import EmulatedWorld  # noqa: E402

SETTLE_S = 1.0


def grasp_fraction(state, call) -> float:
    """Where along the rod a pick grasps: 0 at the centre, 1 at an end."""
    rod = state.object(call.target)
    along, _ = rod_offset(rod.position, rod.quaternion, np.asarray(call.params[:3]), planar=True)
    return float(abs(along) / (rod.size[0] / 2.0))


def run(world: EmulatedWorld, model, task_name: str, seed: int, eps: float, timeout: float) -> dict:
    start = world.reset(task_name, seed)
    target = sorted(r.name for r in start.rods())[seed % len(start.rods())]   # as ./mde eval picks it
    req = plan_request(task=task_name, method='single_model', models=['simulator'], seed=seed, timeout_s=timeout,
                       target_rod=target, rods=[r.name for r in start.rods()])
    cfg = dataclasses.replace(req.config, eps=eps)
    res = MultiModelSearch(RodTaskProblem(req.task, start, req.target_rod),
                           InProcessEvaluator({'simulator': model}, task_name), cfg).run()
    out = {'task': task_name, 'seed': seed, 'eps': eps, 'found': res.plan_found, 'plan_s': res.plan_time_s,
           'cost': res.cost if res.plan_found else None, 'expansions': res.expansions, 'skills': [], 'reached': False,
           'failure': '' if res.plan_found else res.message}
    if not res.plan_found:
        return out
    state = start
    for i, step in enumerate(res.steps):
        call = step.action
        label = call.skill
        if call.skill == 'pick':
            label += f'({call.target} at {grasp_fraction(state, call):.2f})'
        out['skills'].append(label)
        r = world.execute(call)
        state = r.final_state
        if not r.success:
            out['failure'] = f'step {i + 1} {call.skill}: {r.message}'
            break
    final = world.settle(SETTLE_S)
    problem = req.task.goal_problem(final, target)
    out['reached'] = problem == '' and not out['failure']
    out['failure'] = out['failure'] or problem
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--seeds', type=int, default=10)
    ap.add_argument('--seed-base', type=int, default=10000)
    ap.add_argument('--eps', type=float, nargs='+', default=[5.0, 1.0])
    ap.add_argument('--timeout', type=float, default=60.0)
    ap.add_argument('--tasks', nargs='*', default=['rod_in_box', 'rod_in_drawer'])
    ap.add_argument('--out', default=str(ROOT / 'bench' / 'results' / 'sim_only.md'))
    args = ap.parse_args()
    world = EmulatedWorld()
    model = make_model('simulator')
    runs = []
    t0 = time.time()
    try:
        for task_name in args.tasks:
            for seed in range(args.seed_base, args.seed_base + args.seeds):
                for eps in args.eps:
                    r = run(world, model, task_name, seed, eps, args.timeout)
                    runs.append(r)
                    print(f"{task_name} seed {seed} eps {eps:g}: found {r['found']} {r['plan_s']:.1f} s cost "
                          f"{r['cost'] if r['cost'] is None else round(r['cost'], 2)} reached {r['reached']} "
                          f"{' > '.join(r['skills'])} {r['failure']}", flush=True)
    finally:
        model.close()
    lines = ['# Simulator-only plans on the emulated arm, by eps', '',
             f'{datetime.datetime.now(datetime.UTC):%Y-%m-%d %H:%M} UTC, 2 cores (shared; load average at the '
             f'end {os.getloadavg()[0]:.1f}); seeds {args.seed_base}-{args.seed_base + args.seeds - 1} (those of '
             '`./mde eval`), target rod as the eval picks it; planned in process from the true start state with '
             'single_model (simulator), executed open-loop on the emulated arm in process; strict goal test after '
             f'{SETTLE_S:g} s of settling. Run took {time.time() - t0:.0f} s. Reproduce: '
             '`eval "$(./mde env)" && python bench/bench_sim_only.py`.', '',
             '| task | eps | plans found | reached goal | median plan time (s) | median cost | picks near an end (> 0.5) |',
             '|---|---:|---:|---:|---:|---:|---:|']
    for task_name in args.tasks:
        for eps in args.eps:
            rs = [r for r in runs if r['task'] == task_name and r['eps'] == eps]
            found = [r for r in rs if r['found']]
            ends = sum(1 for r in found for s in r['skills'] if s.startswith('pick') and float(s.split(' at ')[1][:-1]) > 0.5)
            picks = sum(1 for r in found for s in r['skills'] if s.startswith('pick'))
            lines.append(f"| {task_name} | {eps:g} | {len(found)}/{len(rs)} | {sum(r['reached'] for r in rs)}/{len(rs)} | "
                         f"{statistics.median([r['plan_s'] for r in found]) if found else float('nan'):.2f} | "
                         f"{statistics.median([r['cost'] for r in found]) if found else float('nan'):.2f} | {ends} of {picks} |")
    lines += ['', '| task | seed | eps | plan | reached | failure |', '|---|---:|---:|---|---|---|']
    for r in runs:
        lines.append(f"| {r['task']} | {r['seed']} | {r['eps']:g} | {' > '.join(r['skills']) or '-'} | "
                     f"{'yes' if r['reached'] else 'no'} | {r['failure']} |")
    out = pathlib.Path(args.out)
    out.write_text('\n'.join(lines) + '\n')
    out.with_suffix('.json').write_text(json.dumps(runs, indent=1))
    print(f'wrote {out}')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
