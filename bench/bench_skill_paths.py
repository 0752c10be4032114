"""The skills' path and cost functions against an earlier commit's, interleaved in one process.

    eval "$(./mde env)" && python bench/bench_skill_paths.py [--ref 6bcb137] [--out bench/results/skill_paths.md]

The phases of the skills became data (skills.PHASES); the cost (skill_cost, per planner edge)
and its batch form (skill_costs, inside the analytical models) now read them. This times both
beside the hand-written versions of `--ref` (loaded from git), alternating repeats on the same
inputs, and checks the results agree (within 1e-9 m).
"""
from __future__ import annotations

import argparse
import datetime
import os
import pathlib
import subprocess
import sys
import time
import types

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parent.parent
from mde_core.tasks import load_task  # noqa: E402

from mde_core import skills as new  # noqa: E402


def old_module(ref: str) -> types.ModuleType:
    src = subprocess.run(['git', 'show', f'{ref}:src/mde_models/mde_models/skills.py'], cwd=ROOT, check=True,
                         capture_output=True, text=True).stdout
    src = src.replace('from .tasks', 'from mde_core.tasks').replace('from .world', 'from mde_core.world')
    mod = types.ModuleType('skills_before')
    sys.modules['skills_before'] = mod
    exec(compile(src, 'skills_before', 'exec'), mod.__dict__)
    return mod


def timed(fn, reps: int, inner: int) -> float:
    best = []
    for _ in range(reps):
        # CPU time of this process: on a machine shared by many, wall time mostly measures the queue
        t0 = time.process_time()
        for _ in range(inner):
            fn()
        best.append((time.process_time() - t0) / inner * 1e6)
    return min(best)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--ref', default='6bcb137')
    ap.add_argument('--repeats', type=int, default=9)
    ap.add_argument('--out', default=str(ROOT / 'bench' / 'results' / 'skill_paths.md'))
    a = ap.parse_args()
    old = old_module(a.ref)
    rows = []
    for tn in ('rod_in_box', 'rod_in_drawer'):
        t = load_task(tn)
        st = t.start_state(np.random.default_rng(0))
        calls = new.generate_calls(st, t)
        diff = max(abs(old.skill_cost(st, c, t) - new.skill_cost(st, c, t)) for c in calls)
        assert diff < 1e-9, diff
        res = {'before': [], 'now': []}
        for _ in range(a.repeats):   # alternate, so that a disturbance hits both alike
            for name, m in (('before', old), ('now', new)):
                res[name].append(timed(lambda: [m.skill_cost(st, c, t) for c in calls], 1, 200) / len(calls))
        rows.append((f'skill_cost, {tn} (every generated call)', min(res['before']), min(res['now']), diff))
    t = load_task('rod_in_box')
    rng = np.random.default_rng(0)
    for mix in ('pick / lift_and_drop only', 'open_drawer only', 'mixed'):
        for n in (8, 64):
            start, par = rng.uniform(0.1, 0.5, (n, 3)), rng.uniform(0.0, 0.4, (n, 5))
            sk = np.zeros(n, bool) if mix.startswith('pick') else np.ones(n, bool) if mix.startswith('open') \
                else rng.random(n) < 0.5
            diff = float(np.max(np.abs(old.skill_costs(start, sk, par, t) - new.skill_costs(start, sk, par, t))))
            assert diff < 1e-9, diff
            res = {'before': [], 'now': []}
            for _ in range(a.repeats):
                for name, m in (('before', old), ('now', new)):
                    res[name].append(timed(lambda: m.skill_costs(start, sk, par, t), 1, 1000))
            rows.append((f'skill_costs, batch {n}, {mix} (per call)', min(res['before']), min(res['now']), diff))
    load = os.getloadavg()[0]
    lines = ['# Skill paths and costs: the phase table against the hand-written functions', '',
             f'{datetime.datetime.now(datetime.UTC):%Y-%m-%d %H:%M} UTC, before = `{a.ref}`, '
             f'fastest of {a.repeats} alternating repeats, microseconds of this process\'s CPU time. Load average at the end: {load:.1f} '
             '(a shared 2-core machine: figures are noisy). Written by `bench/bench_skill_paths.py`.', '',
             '| what | before | now | now / before | largest difference of the results |', '|---|---:|---:|---:|---:|']
    for what, b, n, d in rows:
        lines.append(f'| {what} | {b:.1f} | {n:.1f} | {n / b:.2f} | {d:.1e} |')
    text = '\n'.join(lines) + '\n'
    print(text)
    pathlib.Path(a.out).write_text(text)


if __name__ == '__main__':
    main()
