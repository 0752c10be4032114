"""The planner's search in process: every method on both tasks over seeded start states.

Models run in this process (mde_models), preconditions come from the rule oracle
(mde_planner.problem.RuleOracle, a stand-in for the learned MDEs), nothing is executed. Per task
and method: plans found, plan time, expansions, evaluations per model, model time, and the
planner's own time per expansion apart from the models and preconditions.

    eval "$(./mde env)" && python bench/bench_planner.py [--seeds 10] [--timeout 60]

Writes bench/results/planner.md and planner.json.
"""
from __future__ import annotations

import argparse
import json
import pathlib
import platform
import statistics
import sys
import time

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parent.parent
for p in [ROOT, *(ROOT / 'src').iterdir()]:
    sys.path.insert(0, str(p))

from mde_core.tasks import load_task  # noqa: E402
from mde_models.models import make_model  # noqa: E402
from mde_planner.problem import InProcessEvaluator, RodTaskProblem, RuleOracle, plan_request  # noqa: E402
from mde_planner.search import MultiModelSearch  # noqa: E402

METHODS = [('multi_queue', ()), ('one_queue', ()), ('random', ()), ('single_model', ('simulator',)),
           ('single_model', ('analytical_pick_place',))]


def label(method: str, models: tuple[str, ...]) -> str:
    return f'{method} ({models[0]})' if models else method


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--seeds', type=int, default=10)
    ap.add_argument('--timeout', type=float, default=60.0, help='time limit per plan (s)')
    ap.add_argument('--tasks', nargs='*', default=['rod_in_box', 'rod_in_drawer'])
    ap.add_argument('--out', default=str(ROOT / 'bench' / 'results'))
    args = ap.parse_args()
    models = {m: make_model(m) for m in ('simulator', 'analytical_pick_place', 'analytical_drawer')}
    runs = []
    t_all = time.time()
    for task_name in args.tasks:
        task = load_task(task_name)
        for seed in range(args.seeds):
            start = task.start_state(np.random.default_rng(1000 + seed))
            for method, ms in METHODS:
                req = plan_request(task=task_name, method=method, models=ms, seed=seed, timeout_s=args.timeout,
                                   rods=[r.name for r in start.rods()])
                problem = RodTaskProblem(req.task, start, req.target_rod)
                res = MultiModelSearch(problem, InProcessEvaluator(models, task_name, RuleOracle()), req.config).run()
                runs.append({'task': task_name, 'seed': seed, 'method': label(method, ms), 'status': res.status,
                             'plan_found': res.plan_found, 'plan_time_s': res.plan_time_s, 'expansions': res.expansions,
                             'evaluations': res.evaluations, 'model_time_s': res.model_time_s,
                             'precondition_time_s': res.precondition_time_s, 'overhead_s': res.overhead_s,
                             'steps': [f'{s.action.skill}:{s.model}' for s in res.steps], 'cost': res.cost if res.plan_found else None})
                print(f'{task_name} seed {seed} {label(method, ms):36s} {res.status:15s} {res.plan_time_s:7.3f} s '
                      f'{res.expansions:5d} exp {res.evaluations}', flush=True)
    out = pathlib.Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / 'planner.json').write_text(json.dumps(runs, indent=1))
    lines = ['# The planner in process: methods side by side', '',
             f'{time.strftime("%Y-%m-%d")}, {platform.processor() or platform.machine()}, 2 cores shared with other work '
             f'(timings are noisy; compare within a row). {args.seeds} seeded start states per task (seeds 1000-{999 + args.seeds}), '
             f'time limit {args.timeout:g} s per plan (a run that hits it counts at the limit), models in process, '
             'preconditions from the rule oracle (`RuleOracle`), no execution. Total run '
             f'{time.time() - t_all:.0f} s.',
             f'Reproduce: `eval "$(./mde env)" && python bench/bench_planner.py --seeds {args.seeds} --timeout {args.timeout:g}`', '']
    for task_name in args.tasks:
        lines += [f'## {task_name}', '',
                  '| method | plans found | median plan time (s) | mean plan time (s) | median expansions | '
                  'mean evaluations per model | median model time (s) | planner\'s own time per expansion (ms) |',
                  '|---|---:|---:|---:|---:|---|---:|---:|']
        base = None
        rows = []
        for method, ms in METHODS:
            rs = [r for r in runs if r['task'] == task_name and r['method'] == label(method, ms)]
            times = [r['plan_time_s'] for r in rs]
            evals = {m: statistics.mean(r['evaluations'].get(m, 0) for r in rs) for m in rs[0]['evaluations']}
            per_exp = [1000 * r['overhead_s'] / r['expansions'] for r in rs if r['expansions']]
            med = statistics.median(times)
            if label(method, ms) == 'single_model (simulator)':
                base = med
            rows.append((label(method, ms), med))
            lines.append(f"| {label(method, ms)} | {sum(r['plan_found'] for r in rs)}/{len(rs)} | {med:.3f} | "
                         f"{statistics.mean(times):.3f} | {statistics.median(r['expansions'] for r in rs):.0f} | "
                         + ', '.join(f'{m} {v:.1f}' for m, v in evals.items())
                         + f" | {statistics.median(r['model_time_s'] for r in rs):.3f} | "
                         f"{statistics.median(per_exp) if per_exp else 0:.2f} |")
        if base:
            lines += ['', 'Median plan time relative to simulator-only: ' + ', '.join(
                f'{name} {base / med:.1f}x faster' if med > 0 else f'{name} -' for name, med in rows
                if name != 'single_model (simulator)')]
        lines.append('')
    (out / 'planner.md').write_text('\n'.join(lines) + '\n')
    print('\n'.join(lines))
    return 0


if __name__ == '__main__':
    sys.exit(main())
