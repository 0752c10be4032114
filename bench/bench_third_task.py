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

`--artifacts NAME=DIR ...` plans with each artifact's MDEs in turn (a task's own MDEs inside one,
`tasks/rod_under_bar/`, answer for it), `--methods` keeps some methods, `--range` takes the seeds
from another range of config/seeds.yaml: with `--range validation` it is how the task's shipped
MDEs were chosen (docs/results.md).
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


def run_one(world, models, estimator, task, seed: int, method: str, ms: tuple[str, ...], timeout: float,
            artifact: str = '') -> dict:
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
    name = label(method, ms) + (f' [{artifact}]' if artifact else '')
    return {'seed': seed, 'method': name, 'status': res.status, 'plan_found': res.plan_found,
            'plan_time_s': res.plan_time_s, 'expansions': res.expansions, 'evaluations': res.evaluations,
            'plan': [f'{st.action.skill}:{st.model}' for st in res.steps], 'steps_by_model': by_skill,
            'goal': goal, 'failed_step': failed, 'load': [load0, os.getloadavg()[0]]}


def report(runs: list[dict], first: int, n: int, wall: float, timeout: float, *, range_name: str = 'task_design',
           artifacts: dict[str, str] | None = None, command: str = '') -> str:
    la = [v for r in runs for v in r['load']]
    title = ('# rod_under_bar, a first look: the shipped MDEs in a task they were not trained in' if not artifacts else
             '# rod_under_bar: MDE artifacts side by side in plans executed on the arm')
    used = ('(task_design range, used by no design choice)' if range_name == 'task_design' else f'({range_name} range)')
    lines = [title, '',
             f'{datetime.date.today().isoformat()}, 2 cores (shared with other work), no GPU; seeds {first}-{first + n - 1} '
             f'{used}; true start states; each method planned in process (the '
             'models and the MDEs in this process, the simulator serial) and its plan executed open loop on the '
             f'emulated arm; time limit {timeout:g} s; methods interleaved start state by start state; run took '
             f'{wall:.0f} s; load average (1 min) over the runs {statistics.median(la):.2f} [{min(la):.2f}-{max(la):.2f}].',
             f'Reproduce: `eval "$(./mde env)" && python bench/bench_third_task.py {command}`'.rstrip() + '', '']
    if artifacts:
        lines += ['Artifacts: ' + '; '.join(f'{k}: `{v}`' for k, v in artifacts.items()) + '.', '']
    lines += ['| method | plans found | goals reached | goals with every step done on the arm | median plan time (s) | '
              'simulator evaluations per plan (median) | plan steps planned with the simulator |',
              '|---|---:|---:|---:|---:|---:|---|']
    names = list(dict.fromkeys(r['method'] for r in runs))
    for name in names:
        rs = [r for r in runs if r['method'] == name]
        if not rs:
            continue
        sim_steps = sum(v for r in rs for k, v in r['steps_by_model'].items() if k.endswith('/simulator'))
        all_steps = sum(len(r['plan']) for r in rs)
        by = {}
        for r in rs:
            for k, v in r['steps_by_model'].items():
                if k.endswith('/simulator'):
                    by[k.split('/')[0]] = by.get(k.split('/')[0], 0) + v
        lines.append(f"| {name} | {sum(r['plan_found'] for r in rs)}/{len(rs)} | "
                     f"{sum(bool(r['goal']) for r in rs)}/{len(rs)} | "
                     f"{sum(bool(r['goal']) and not r['failed_step'] for r in rs)}/{len(rs)} | "
                     f"{statistics.median(r['plan_time_s'] for r in rs):.3f} | "
                     f"{statistics.median(r['evaluations'].get('simulator', 0) for r in rs):.0f} | "
                     f"{sim_steps} of {all_steps}" + (f" ({', '.join(f'{k} {v}' for k, v in sorted(by.items()))})" if by else '')
                     + ' |')
    lines += ['', 'Steps that failed on the arm, by method:', '']
    for name in names:
        fails: dict[str, int] = {}
        for r in runs:
            if r['method'] == name and r['failed_step']:
                key = r['failed_step'].split(':')[0] + ': ' + ' '.join(r['failed_step'].split(': ', 1)[1].split()[1:8])
                fails[key] = fails.get(key, 0) + 1
        lines.append(f'- {name}: ' + ('; '.join(f'{k} ({v})' for k, v in sorted(fails.items())) or 'none'))
    return '\n'.join(lines) + '\n'


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--seeds', type=int, default=20)
    ap.add_argument('--first-seed', type=int, default=79000)
    ap.add_argument('--timeout', type=float, default=120.0)
    ap.add_argument('--out', default=str(ROOT / 'bench/results/third_task_first_look.md'))
    ap.add_argument('--artifacts', nargs='+', metavar='NAME=DIR', help='MDE artifacts to plan with, each in turn '
                    '(default: the shipped ones)')
    ap.add_argument('--methods', nargs='+', help='some of ' + ', '.join(label(m, ms) for m, ms in METHODS))
    ap.add_argument('--range', default='task_design', help='the seed range of config/seeds.yaml the seeds lie in '
                    '(task_design, or validation to choose between artifacts)')
    args = ap.parse_args()
    if args.range not in ('task_design', 'validation'):
        print('--range: task_design or validation (the evaluation\'s and the test ranges are not for this)', file=sys.stderr)
        return 2
    lo, hi = seeds.ranges()[args.range]
    if not (lo <= args.first_seed and args.first_seed + args.seeds - 1 <= hi):
        print(f'seeds must lie in the {args.range} range {lo}-{hi}', file=sys.stderr)
        return 2
    methods = [(m, ms) for m, ms in METHODS if not args.methods or label(m, ms) in args.methods]
    if not methods:
        print(f'--methods: none of {args.methods} is one of {", ".join(label(m, ms) for m, ms in METHODS)}', file=sys.stderr)
        return 2
    named = dict(a.split('=', 1) for a in args.artifacts) if args.artifacts else {'': ''}
    estimators = {k: DeviationEstimator.load(v or None) for k, v in named.items()}
    models = {m: make_model(m, **({'workers': 1} if m == 'simulator' else {})) for m in ('analytical_pick_place', 'simulator')}
    world, task = EmulatedWorld(sensor_model='none'), load_task(TASK)
    runs, t0 = [], time.perf_counter()
    for seed in range(args.first_seed, args.first_seed + args.seeds):
        for method, ms in methods:
            for name, estimator in estimators.items():
                r = run_one(world, models, estimator, task, seed, method, ms, args.timeout, artifact=name)
                runs.append(r)
                print(f"{seed} {r['method']:40s} {r['status']:10s} {r['plan_time_s']:7.2f} s goal {r['goal']} "
                      f"{' '.join(r['plan'])} {r['failed_step'][:60]}", flush=True)
    argv = ' '.join(a if ' ' not in a and '(' not in a else repr(a) for a in sys.argv[1:])
    text = report(runs, args.first_seed, args.seeds, time.perf_counter() - t0, args.timeout, range_name=args.range,
                  artifacts={k: f'{v} ({estimators[k].hash[:12]})' for k, v in named.items() if k}, command=argv)
    out = pathlib.Path(args.out)
    out.write_text(text)
    out.with_suffix('.json').write_text(json.dumps(runs, indent=1) + '\n')
    print(text)
    return 0


if __name__ == '__main__':
    sys.exit(main())
