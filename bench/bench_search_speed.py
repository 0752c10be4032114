"""The planner's search in process, this tree against an earlier commit, side by side: plan time per
phase, the same plans and evaluations, and (with --profile) where this tree's search spends its time.

Two worker processes run the same searches: one imports this tree's packages, the other the
packages of --baseline (a commit, extracted with `git archive` into a scratch directory, put first
on its PYTHONPATH: mde_core, mde_models, mde_estimators, mde_planner, the shipped MDEs included).
Each start state goes to both, in an order that turns each state, so that neither always runs first
and a change of the machine's load touches both alike. The models and the MDEs run in each worker's
own process (`InProcessEvaluator`, the shipped `DeviationEstimator`), as `bench_expansion.py`'s
"in process" mode: what the graph cannot beat. Start states are held-out seeds (20000 on: neither
the training seeds 0 on nor the evaluation's 10000 on), from `Task.start_state`; nothing is executed.

Every plan (its skill calls and models) and every count of evaluations must be the same in both
workers: the bench says so, or names the seeds that differ.

    eval "$(./mde env)" && python bench/bench_search_speed.py [--baseline c5636ca] [--seeds 8] [--profile]

Writes bench/results/search_speed.md and .json (--stem names others).
"""
from __future__ import annotations

import argparse
import json
import os
import pathlib
import statistics
import subprocess
import sys
import tarfile
import tempfile
import time
from typing import Any

ROOT = pathlib.Path(__file__).resolve().parent.parent
PACKAGES = ('mde_core', 'mde_models', 'mde_estimators', 'mde_planner')
METHODS = {'multi_queue': ('multi_queue', ()), 'one_queue': ('one_queue', ()),
           'single_model (simulator)': ('single_model', ('simulator',))}


# --- the worker: one process, the packages on its path, searches on request ------------------------
def worker(profile_out: str | None) -> int:
    import numpy as np
    from mde_core.tasks import load_task
    from mde_estimators.inference import DeviationEstimator
    from mde_models.models import make_model
    from mde_planner.problem import InProcessEvaluator, RodTaskProblem, plan_request
    from mde_planner.record import state_from_dict
    from mde_planner.search import MultiModelSearch

    import mde_planner
    estimator = DeviationEstimator.load(None)
    models: dict[str, Any] = {m: make_model(m) for m in ('analytical_pick_place', 'analytical_drawer', 'simulator')}
    models['simulator'].start_workers([load_task(t) for t in ('rod_in_box', 'rod_in_drawer')])
    profiler = None
    if profile_out:
        import cProfile
        profiler = cProfile.Profile()
    print(json.dumps({'ready': True, 'planner': str(pathlib.Path(mde_planner.__file__).resolve().parent)}), flush=True)
    for line in sys.stdin:
        job = json.loads(line)
        if job.get('stop'):
            break
        task = load_task(job['task'])
        seed = int(job['seed'])
        if 'start' in job:   # a start state as a search record keeps it (--records)
            start = state_from_dict(job['start'])
            method, ms = job['search_method'], tuple(job['models'])
        else:
            start = task.start_state(np.random.default_rng(seed))
            method, ms = METHODS[job['method']]
        rods = sorted(r.name for r in start.rods())
        req = plan_request(task=job['task'], method=method, models=ms, seed=seed, timeout_s=float(job['timeout']),
                           target_rod=job.get('target_rod') or rods[seed % len(rods)], rods=rods)
        search = MultiModelSearch(RodTaskProblem(req.task, start, req.target_rod),
                                  InProcessEvaluator(models, job['task'], estimator), req.config)
        cpu0 = time.process_time()
        if profiler is not None and job.get('profile'):
            profiler.enable()
            res = search.run()
            profiler.disable()
        else:
            res = search.run()
        cpu = time.process_time() - cpu0
        print(json.dumps({'status': res.status, 'plan_time_s': res.plan_time_s, 'cpu_s': cpu,
                          'expansions': res.expansions, 'evaluations': res.evaluations,
                          'deviation_queries': res.deviation_queries,
                          'model_time_s': res.model_time_s, 'precondition_time_s': res.precondition_time_s,
                          'overhead_s': res.overhead_s,
                          'plan': [f'{s.action} [{s.model}]' for s in res.steps]}), flush=True)

    models['simulator'].close()
    if profiler is not None and profile_out:
        profiler.dump_stats(profile_out)
    return 0


# --- the driver --------------------------------------------------------------------------------------
class Worker:
    def __init__(self, name: str, pythonpath: list[str], profile_out: str | None = None) -> None:
        env = dict(os.environ)
        env['PYTHONPATH'] = os.pathsep.join([*pythonpath, env.get('PYTHONPATH', '')])
        cmd = [sys.executable, __file__, '--worker'] + (['--profile-out', profile_out] if profile_out else [])
        self.name = name
        self.proc = subprocess.Popen(cmd, stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True, env=env, cwd=ROOT)
        hello = json.loads(self._line())
        self.planner_dir = hello['planner']

    def _line(self) -> str:
        assert self.proc.stdout is not None
        line = self.proc.stdout.readline()
        if not line:
            raise RuntimeError(f'the {self.name} worker ended (exit {self.proc.wait()})')
        return line

    def run(self, **job: Any) -> dict[str, Any]:
        assert self.proc.stdin is not None
        self.proc.stdin.write(json.dumps(job) + '\n')
        self.proc.stdin.flush()
        return json.loads(self._line())

    def stop(self) -> None:
        assert self.proc.stdin is not None
        self.proc.stdin.write(json.dumps({'stop': True}) + '\n')
        self.proc.stdin.flush()
        self.proc.wait(timeout=60)


def extract(rev: str, into: pathlib.Path, files: list[str] | None = None) -> list[str]:
    """The packages of commit `rev`, as `git archive` gives them, under `into`: their PYTHONPATH entries.
    With `files`: the working tree's packages instead, but for those files, as `rev` holds them (what
    this tree would be without the changes made to them since: other changes to the packages, such
    as other people's commits beside, on both sides)."""
    if files:
        import shutil
        for p in PACKAGES:
            shutil.copytree(ROOT / 'src' / p, into / 'src' / p, symlinks=True,
                            ignore=shutil.ignore_patterns('__pycache__', '*.egg-info'))
        for f in files:
            text = subprocess.run(['git', 'show', f'{rev}:{f}'], cwd=ROOT, check=True, capture_output=True).stdout
            (into / f).write_bytes(text)
        return [str(into / 'src' / p) for p in PACKAGES]
    archive = into / 'src.tar'
    paths = [f'src/{p}' for p in PACKAGES]
    subprocess.run(['git', 'archive', '--format=tar', '-o', str(archive), rev, *paths], cwd=ROOT, check=True)
    with tarfile.open(archive) as tar:
        tar.extractall(into, filter='data')
    return [str(into / 'src' / p) for p in PACKAGES]


def _same_as_recorded(r: dict[str, Any]) -> bool:
    """A search's plan, status, expansions and evaluations are what the evaluation's record says."""
    rec = r.get('recorded')
    if rec is None:
        return False
    plan = [f"{step['action']} [{step['model']}]".replace('-0.000', '0.000') for step in rec.get('plan') or []]
    return (plan == [p.replace('-0.000', '0.000') for p in r['plan']] and rec.get('status') == r['status']
            and rec.get('expansions') == r['expansions'] and rec.get('evaluations') == r['evaluations'])


def record_jobs(runs_json: str, timeout: float) -> list[dict[str, Any]]:
    """One search a run of an evaluation: its goal and the start state its search record kept (node 0),
    with what the evaluation's search found (plan, expansions, evaluations), from that record."""
    jobs = []
    for run in json.loads(pathlib.Path(runs_json).read_text()):
        path = pathlib.Path(run.get('search_record') or '')
        if not path.is_absolute():
            path = ROOT / path
        if not run.get('search_record') or not path.is_file():
            continue
        doc = json.loads(path.read_text())
        nodes = (doc.get('graph') or {}).get('nodes') or []
        if not nodes:
            continue
        goal, result = doc['goal'], doc['result']
        jobs.append({'task': goal['task'], 'seed': int(goal['seed']), 'method': run['method'], 'search_method': goal['method'],
                     'models': goal['models'], 'target_rod': goal['target_rod'], 'timeout': timeout,
                     'start': nodes[0]['state'],
                     'recorded': {'plan': result.get('plan'), 'expansions': result.get('expansions'),
                                  'evaluations': result.get('evaluations'), 'status': result.get('status')}})
    return jobs


def _med(xs: list[float]) -> float:
    return statistics.median(xs) if xs else float('nan')


def write(runs: list[dict[str, Any]], meta: dict[str, Any], out: pathlib.Path, stem: str, profile: str) -> str:
    (out / f'{stem}.json').write_text(json.dumps({'meta': meta, 'runs': runs}, indent=1))
    la0, la1 = meta['load_start'], meta['load_end']
    base, this = meta['baseline'], 'this tree'
    lines = ['# The search in process: this tree against an earlier commit', '',
             f'{meta["date"]}, {os.cpu_count()} cores, whatever else runs beside recorded by the load (noise this bench '
             f'cannot remove, only share alike between the two sides); load '
             f'average (1, 5, 15 min) {la0[0]:.2f} {la0[1]:.2f} {la0[2]:.2f} at the start and '
             f'{la1[0]:.2f} {la1[1]:.2f} {la1[2]:.2f} at the end. '
             + (f'The start states of the evaluation run `{meta["records"]}` as their search records keep them (the '
                'perceived state each first search started from, node 0 of its graph), each'
                if meta.get('records') else
                f'{meta["seeds"]} held-out start states per task (seeds {meta["seed_base"]}-'
                f'{meta["seed_base"] + meta["seeds"] - 1}), each') + ' searched once by a worker '
             + (f'process on this tree with {", ".join(f"`{f}`" for f in meta["files"])} as commit `{base}` holds them '
                if meta.get('files') else f'process on commit `{base}` ') +
             f'and once by one on {this} ({meta["this_commit"]} with the working tree\'s '
             f'changes), interleaved state by state, the order turned each state; models and MDEs in each '
             f'worker\'s process, time limit {meta["timeout_s"]:g} s, nothing executed. The run took '
             f'{meta["wall_s"]:.0f} s.',
             f'Reproduce: `{meta["command"]}`', '',
             'Medians over the start states (ms). *models*: inside the models\' predict; *preconditions*: inside '
             'the MDE (features and networks); *planner*: the rest of the plan time (the search\'s own work: '
             'actions generated, nodes, queues, duplicates); *CPU*: the worker process\'s CPU time over the search '
             '(on a loaded machine wall time is mostly waiting for a core). *ratio*: the median over the start states of '
             f'{this} / `{base}`, paired by state (below 1: {this} is faster).', '',
             '| task | method | side | plans found | same plans and evaluations | as the evaluation recorded | plan time | '
             'models | preconditions | planner | CPU | ratio: plan time (CPU) | faster on |',
             '|---|---|---|---:|---|---|---:|---:|---:|---:|---:|---:|---:|']
    summary: dict[str, Any] = {}
    for task in meta['tasks']:
        for method in meta['methods']:
            rs = {side: {r['seed']: r for r in runs if (r['task'], r['method'], r['side']) == (task, method, side)}
                  for side in ('baseline', 'this')}
            seeds = sorted(set(rs['baseline']) & set(rs['this']))
            if not seeds:   # a method the other task has (--records)
                continue
            same = [s for s in seeds if all(rs['baseline'][s][k] == rs['this'][s][k]
                                            for k in ('plan', 'evaluations', 'expansions', 'status'))]
            differ = [s for s in seeds if s not in same]
            ratios = [rs['this'][s]['plan_time_s'] / rs['baseline'][s]['plan_time_s'] for s in seeds
                      if rs['baseline'][s]['plan_time_s'] > 0]
            faster = sum(x < 1.0 for x in ratios)
            cpu_ratios = [rs['this'][s]['cpu_s'] / rs['baseline'][s]['cpu_s'] for s in seeds
                          if rs['baseline'][s]['cpu_s'] > 0]
            for side, name in (('baseline', f'`{base}`'), ('this', this)):
                r = list(rs[side].values())
                row = {k: 1e3 * _med([x[k] for x in r]) for k in ('plan_time_s', 'model_time_s', 'precondition_time_s',
                                                                 'overhead_s', 'cpu_s')}
                summary.setdefault(task, {}).setdefault(method, {})[side] = row
                sameness = (f'{len(same)}/{len(seeds)}' + (f' (differ: {", ".join(map(str, differ))})' if differ else '')
                            if side == 'this' else '')
                ratio = f'{_med(ratios):.2f}x (CPU {_med(cpu_ratios):.2f}x)' if side == 'this' else ''
                fast = f'{faster}/{len(ratios)}' if side == 'this' else ''
                recorded = (f"{sum(_same_as_recorded(x) for x in r)}/{len(r)}" if meta.get('records') else '-')
                lines.append(f"| {task} | {method} | {name} | {sum(x['status'] == 'goal' for x in r)}/{len(r)} | {sameness} | "
                             f"{recorded} | "
                             f"{row['plan_time_s']:.1f} | {row['model_time_s']:.1f} | {row['precondition_time_s']:.1f} | "
                             f"{row['overhead_s']:.1f} | {row['cpu_s']:.1f} | {ratio} | {fast} |")
            summary[task][method]['ratio'] = _med(ratios)
            summary[task][method]['cpu_ratio'] = _med(cpu_ratios)
            summary[task][method]['same'] = [len(same), len(seeds)]
    meta['summary'] = summary
    (out / f'{stem}.json').write_text(json.dumps({'meta': meta, 'runs': runs}, indent=1))
    if profile:
        lines += ['', f'Where {this}\'s search spends its time: cProfile over its `multi_queue` plans of the start '
                  'states above, run again after the timed runs '
                  '(both tasks; the profiler\'s own cost inflates small calls), by own time:', '',
                  '```', profile.rstrip(), '```']
    text = '\n'.join(lines) + '\n'
    (out / f'{stem}.md').write_text(text)
    return text


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--worker', action='store_true', help=argparse.SUPPRESS)
    ap.add_argument('--profile-out', help=argparse.SUPPRESS)
    ap.add_argument('--baseline', default='c5636ca', help='the commit to compare with (default: before issue 41)')
    ap.add_argument('--files', nargs='*', default=[],
                    help='the baseline is this tree with only these files as --baseline holds them')
    ap.add_argument('--seeds', type=int, default=8)
    ap.add_argument('--seed-base', type=int, default=20000)
    ap.add_argument('--tasks', nargs='*', default=['rod_in_box', 'rod_in_drawer'])
    ap.add_argument('--methods', nargs='*', default=['multi_queue', 'one_queue'], choices=list(METHODS))
    ap.add_argument('--timeout', type=float, default=60.0)
    ap.add_argument('--profile', action='store_true', help="cProfile this tree's multi_queue searches")
    ap.add_argument('--records', metavar='RUNS_JSON',
                    help="an ./mde eval run's runs.json: search again from the perceived start state each run's search "
                         "record kept (its first search), instead of the seeded start states; each plan also compared "
                         "with the one the evaluation made")
    ap.add_argument('--out', default=str(ROOT / 'bench' / 'results'))
    ap.add_argument('--stem', default='search_speed')
    args = ap.parse_args()
    if args.worker:
        return worker(args.profile_out)
    command = (f'python bench/bench_search_speed.py --baseline {args.baseline} --seeds {args.seeds} '
               f'--seed-base {args.seed_base} --timeout {args.timeout:g}'
               + (f' --tasks {" ".join(args.tasks)}' if args.tasks != ['rod_in_box', 'rod_in_drawer'] else '')
               + (' --methods ' + ' '.join(f"'{m}'" for m in args.methods) if args.methods != ['multi_queue', 'one_queue'] else '')
               + (' --profile' if args.profile else '') + (f' --records {args.records}' if args.records else '')
               + (f' --stem {args.stem}' if args.stem != 'search_speed' else '')
               + (' --files ' + ' '.join(args.files) if args.files else ''))
    this_commit = subprocess.run(['git', 'rev-parse', '--short', 'HEAD'], cwd=ROOT, capture_output=True,
                                 text=True, check=True).stdout.strip()
    runs: list[dict[str, Any]] = []
    load_start = os.getloadavg()
    t_all = time.time()
    with tempfile.TemporaryDirectory() as scratch:
        prof_file = str(pathlib.Path(scratch) / 'this.prof') if args.profile else None
        base = Worker('baseline', extract(args.baseline, pathlib.Path(scratch), args.files))
        this = Worker('this', [], prof_file)
        if base.planner_dir == this.planner_dir:
            raise RuntimeError(f'both workers import {this.planner_dir}: the baseline did not take its own packages')
        sides = [('baseline', base), ('this', this)]
        try:
            for task in args.tasks:   # warm-up: first calls, the simulator's scenes (not recorded)
                for method in args.methods:
                    for _, w in sides:
                        w.run(task=task, seed=args.seed_base - 1, method=method, timeout=args.timeout)
            k = 0
            if args.records:
                for job in record_jobs(args.records, args.timeout):
                    order = sides if k % 2 == 0 else sides[::-1]
                    k += 1
                    for side, w in order:
                        r = w.run(**{key: v for key, v in job.items() if key != 'recorded'})
                        r.update(task=job['task'], seed=job['seed'], method=job['method'], side=side,
                                 load=os.getloadavg()[0], recorded=job['recorded'])
                        runs.append(r)
                        print(f"{job['task']} {job['seed']} {job['method']:26s} {side:8s} {r['status']:8s} "
                              f"{1e3 * r['plan_time_s']:8.1f} ms", flush=True)
            for task in ([] if args.records else args.tasks):
                for seed in range(args.seed_base, args.seed_base + args.seeds):
                    for method in args.methods:
                        order = sides if k % 2 == 0 else sides[::-1]
                        k += 1
                        for side, w in order:
                            r = w.run(task=task, seed=seed, method=method, timeout=args.timeout)
                            r.update(task=task, seed=seed, method=method, side=side, load=os.getloadavg()[0])
                            runs.append(r)
                            print(f"{task} {seed} {method:12s} {side:8s} {r['status']:8s} {1e3 * r['plan_time_s']:8.1f} ms "
                                  f"{r['expansions']:4d} exp", flush=True)
            if args.profile:   # apart from the timed runs: the profiler slows what it watches
                for task in args.tasks:
                    for seed in range(args.seed_base, args.seed_base + args.seeds):
                        this.run(task=task, seed=seed, method='multi_queue', timeout=args.timeout, profile=True)
        finally:
            for _, w in sides:
                w.stop()
        profile = ''
        if prof_file:
            import io
            import pstats
            buf = io.StringIO()
            pstats.Stats(prof_file, stream=buf).strip_dirs().sort_stats('tottime').print_stats(25)
            # the profile's header names its scratch file: not a path of this machine in the results
            profile = '\n'.join(line.replace(prof_file, '<temporary>/this.prof')
                                for line in buf.getvalue().splitlines() if line.strip())
    tasks = sorted({r['task'] for r in runs}, key=lambda t: (t != 'rod_in_box', t)) if args.records else args.tasks
    methods = list(dict.fromkeys(r['method'] for r in runs)) if args.records else args.methods
    meta = {'date': time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime()), 'command': command, 'seeds': args.seeds,
            'seed_base': args.seed_base, 'timeout_s': args.timeout, 'tasks': tasks, 'methods': methods,
            'records': args.records, 'files': args.files,
            'baseline': args.baseline, 'this_commit': this_commit, 'load_start': load_start,
            'load_end': os.getloadavg(), 'wall_s': time.time() - t_all}
    out = pathlib.Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    print(write(runs, meta, out, args.stem, profile))
    return 0


if __name__ == '__main__':
    sys.exit(main())
