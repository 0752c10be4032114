"""rod_under_bar, a first look with the shipped MDEs: the methods planned in process and executed
open loop on the emulated arm, before the task has MDEs of its own.

The shipped MDEs were trained in the paper's two tasks only: this measures what they make of a
world they never saw (the bar is not in their input), beside the single-model methods, on seeds of
the task_design range that no design choice used (79000 on). True start states (no perception),
so that the figures are the planner's and the models', not perception's; each plan executed once,
open loop, and judged with Task.goal_problem on the world at rest. A step whose arm result failed
(a rod lost from the fingers, a grasp on nothing) is counted even where the rod then fell into the
box. Methods interleaved start state by start state; the load average recorded.

    eval "$(./mde env)" && python bench/bench_third_task.py [--seeds 20] [--first-seed 79000]

Writes bench/results/third_task_first_look.md and .json.
"""
from __future__ import annotations

import argparse
import datetime
import json
import os
import pathlib
import statistics
import sys
import time

ROOT = pathlib.Path(__file__).resolve().parent.parent
for p in (ROOT / 'src').iterdir():
    sys.path.insert(0, str(p))
os.environ.setdefault('MUJOCO_GL', 'egl')

from mde_core.tasks import load_task  # noqa: E402
from mde_estimators.inference import DeviationEstimator  # noqa: E402
from mde_models.models import make_model  # noqa: E402
from mde_planner.problem import InProcessEvaluator, RodTaskProblem, plan_request  # noqa: E402
from mde_planner.search import MultiModelSearch  # noqa: E402
from panda_emulation.emulator import EmulatedWorld  # noqa: E402

from mde_core import seeds  # noqa: E402

TASK = 'rod_under_bar'
METHODS = [('multi_queue', ()), ('one_queue', ()), ('single_model', ('analytical_pick_place',)),
           ('single_model', ('simulator',))]


def label(method: str, models: tuple[str, ...]) -> str:
    return f'{method} ({models[0]})' if models else method


def run_one(world, models, estimator, task, seed: int, method: str, ms: tuple[str, ...], timeout: float) -> dict:
    start = world.reset(TASK, seed)
    rods = sorted(r.name for r in start.rods())
    target = rods[seed % len(rods)]
    req = plan_request(task=TASK, method=method, models=ms, seed=seed, timeout_s=timeout, target_rod=target, rods=rods)
    load0 = os.getloadavg()[0]
    res = MultiModelSearch(RodTaskProblem(req.task, start, req.target_rod),
                           InProcessEvaluator(models, TASK, estimator), req.config).run()
    failed, goal = '', None
    if res.plan_found:
        for st in res.steps:
            r = world.execute(st.action)
            if not r.success:
                failed = f'{st.action.skill} failed on the arm: {r.message}'
                break
        final = world.settle(1.0)
        goal = task.goal_problem(final, target) == ''
    by_skill: dict[str, int] = {}
    for st in res.steps:
        by_skill[f'{st.action.skill}/{st.model}'] = by_skill.get(f'{st.action.skill}/{st.model}', 0) + 1
    return {'seed': seed, 'method': label(method, ms), 'status': res.status, 'plan_found': res.plan_found,
            'plan_time_s': res.plan_time_s, 'expansions': res.expansions, 'evaluations': res.evaluations,
            'plan': [f'{st.action.skill}:{st.model}' for st in res.steps], 'steps_by_model': by_skill,
            'goal': goal, 'failed_step': failed, 'load': [load0, os.getloadavg()[0]]}


def report(runs: list[dict], first: int, n: int, wall: float, timeout: float) -> str:
    la = [v for r in runs for v in r['load']]
    lines = ['# rod_under_bar, a first look: the shipped MDEs in a task they were not trained in', '',
             f'{datetime.date.today().isoformat()}, 2 cores (shared with other work), no GPU; seeds {first}-{first + n - 1} '
             '(task_design range, used by no design choice); true start states; each method planned in process (the '
             'models and the shipped MDEs in this process, the simulator serial) and its plan executed open loop on the '
             f'emulated arm; time limit {timeout:g} s; methods interleaved start state by start state; run took '
             f'{wall:.0f} s; load average (1 min) over the runs {statistics.median(la):.2f} [{min(la):.2f}-{max(la):.2f}].',
             f'Reproduce: `eval "$(./mde env)" && python bench/bench_third_task.py --seeds {n} --first-seed {first}`', '',
             '| method | plans found | goals reached | goals with every step done on the arm | median plan time (s) | '
             'simulator evaluations per plan (median) | plan steps planned with the simulator |',
             '|---|---:|---:|---:|---:|---:|---|']
    for method, ms in METHODS:
        rs = [r for r in runs if r['method'] == label(method, ms)]
        if not rs:
            continue
        sim_steps = sum(v for r in rs for k, v in r['steps_by_model'].items() if k.endswith('/simulator'))
        all_steps = sum(len(r['plan']) for r in rs)
        by = {}
        for r in rs:
            for k, v in r['steps_by_model'].items():
                if k.endswith('/simulator'):
                    by[k.split('/')[0]] = by.get(k.split('/')[0], 0) + v
        lines.append(f"| {label(method, ms)} | {sum(r['plan_found'] for r in rs)}/{len(rs)} | "
                     f"{sum(bool(r['goal']) for r in rs)}/{len(rs)} | "
                     f"{sum(bool(r['goal']) and not r['failed_step'] for r in rs)}/{len(rs)} | "
                     f"{statistics.median(r['plan_time_s'] for r in rs):.3f} | "
                     f"{statistics.median(r['evaluations'].get('simulator', 0) for r in rs):.0f} | "
                     f"{sim_steps} of {all_steps}" + (f" ({', '.join(f'{k} {v}' for k, v in sorted(by.items()))})" if by else '')
                     + ' |')
    lines += ['', 'Steps that failed on the arm, by method:', '']
    for method, ms in METHODS:
        fails: dict[str, int] = {}
        for r in runs:
            if r['method'] == label(method, ms) and r['failed_step']:
                key = r['failed_step'].split(':')[0] + ': ' + ' '.join(r['failed_step'].split(': ', 1)[1].split()[1:8])
                fails[key] = fails.get(key, 0) + 1
        lines.append(f'- {label(method, ms)}: ' + ('; '.join(f'{k} ({v})' for k, v in sorted(fails.items())) or 'none'))
    return '\n'.join(lines) + '\n'


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--seeds', type=int, default=20)
    ap.add_argument('--first-seed', type=int, default=79000)
    ap.add_argument('--timeout', type=float, default=120.0)
    ap.add_argument('--out', default=str(ROOT / 'bench/results/third_task_first_look.md'))
    args = ap.parse_args()
    lo, hi = seeds.ranges()['task_design']
    if not (lo <= args.first_seed and args.first_seed + args.seeds - 1 <= hi):
        print(f'seeds must lie in the task_design range {lo}-{hi}', file=sys.stderr)
        return 2
    estimator = DeviationEstimator.load(None)
    models = {m: make_model(m, **({'workers': 1} if m == 'simulator' else {})) for m in ('analytical_pick_place', 'simulator')}
    world, task = EmulatedWorld(sensor_model='none'), load_task(TASK)
    runs, t0 = [], time.perf_counter()
    for seed in range(args.first_seed, args.first_seed + args.seeds):
        for method, ms in METHODS:
            r = run_one(world, models, estimator, task, seed, method, ms, args.timeout)
            runs.append(r)
            print(f"{seed} {r['method']:40s} {r['status']:10s} {r['plan_time_s']:7.2f} s goal {r['goal']} "
                  f"{' '.join(r['plan'])} {r['failed_step'][:60]}", flush=True)
    text = report(runs, args.first_seed, args.seeds, time.perf_counter() - t0, args.timeout)
    out = pathlib.Path(args.out)
    out.write_text(text)
    out.with_suffix('.json').write_text(json.dumps(runs, indent=1) + '\n')
    print(text)
    return 0


if __name__ == '__main__':
    sys.exit(main())
