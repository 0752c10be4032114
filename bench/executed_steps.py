"""What the executed steps of an evaluation deviated, against what their MDEs said: per method,
task, skill and model, how far the arm's outcome was from the model's prediction (d), the MDE's
estimate (d_hat) and the skill's d_max; false holds (d_hat < d_max <= d); and the goals missed
although every executed step stayed within its d_max (the precondition was right, the goal still
missed: d_max looser than the task needs), with the release heights of the drops.

    python bench/executed_steps.py [--eval bench/results/eval]

Reads an `./mde eval` output folder (runs.json and each run's record: the one the evaluation kept
under records/, else, for runs older than the kept records, the live search record under
runs/search/; executed runs with neither are named and left out) and writes executed_steps.md
into it. Nothing is rerun.
"""
from __future__ import annotations

import argparse
import collections
import json
import math
import pathlib
import re
import statistics
import sys

ROOT = pathlib.Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))
from mdecli.eval import load_records, runs_named  # noqa: E402

PARAMS = re.compile(r'\[([^\]]*)\]')


def number(v) -> float:
    try:
        return float(v)
    except (TypeError, ValueError):
        return math.nan


def release_height(action: str) -> float:
    """The gripper's height (m) a lift_and_drop call releases at: its third parameter."""
    m = PARAMS.search(action)
    return float(m.group(1).split(',')[2]) if m else math.nan


def steps_of(folder: pathlib.Path, runs: list[dict]) -> tuple[list[tuple[int, dict, dict]], dict[int, list[dict]], list[dict]]:
    """(run's index, run, executed step) of every run with a record (kept, or live); the executed
    steps by run index, of the runs that have any; the executed runs with neither, left out."""
    records, sources = load_records(folder, runs, root=ROOT)
    out: list[tuple[int, dict, dict]] = []
    by_run: dict[int, list[dict]] = {}
    for i, (r, rec) in enumerate(zip(runs, records)):
        ss = list(((rec or {}).get('execution') or {}).get('steps', []))
        if ss:
            by_run[i] = ss
            out.extend((i, r, s) for s in ss)
    return out, by_run, [r for r in sources['neither'] if r.get('executed', False)]


def fmt(v: float, scale: float = 1e3) -> str:
    return '-' if math.isnan(v) else f'{v * scale:.0f}'


def report(folder: pathlib.Path) -> str:
    runs = json.loads((folder / 'runs.json').read_text())
    steps, by_run, missing = steps_of(folder, runs)
    lines = [f'# Executed steps of `{folder.relative_to(ROOT) if folder.is_relative_to(ROOT) else folder}`', '',
             'Reproduce: `python bench/executed_steps.py --eval '
             f'{folder.relative_to(ROOT) if folder.is_relative_to(ROOT) else folder}`', '',
             f'{len(steps)} executed steps of {len(runs)} runs'
             + (f'; {len(missing)} executed runs left out (neither a kept record in the folder nor a live search '
                f'record: {runs_named(missing)})' if missing else '') + '.',
             'd: the deviation of the arm\'s outcome from the model\'s prediction (what labels the MDEs); '
             'd_hat: the MDE\'s estimate when the step was planned (methods without preconditions have none); '
             'mm, medians.', '',
             '| method | task | skill / model | steps | d | d_hat | d_max | d >= d_max | false holds |',
             '|---|---|---|---:|---:|---:|---:|---:|---:|']
    groups: dict[tuple, list[dict]] = collections.defaultdict(list)
    for _, r, s in steps:
        skill = s['action'].split('(')[0]
        groups[(r['method'], r['task'], f"{skill} / {s['model']}")].append(s)
    for (method, task, pair), ss in sorted(groups.items()):
        d = [number(s.get('deviation')) for s in ss]
        dh = [number(s.get('d_hat')) for s in ss]
        dmax = [number(s.get('d_max')) for s in ss]
        over = sum(1 for x, m in zip(d, dmax) if x >= m)
        false_holds = sum(1 for x, h, m in zip(d, dh, dmax) if not math.isnan(h) and h < m <= x)
        with_hat = [h for h in dh if not math.isnan(h)]
        known = [x for x in d if not math.isnan(x)]
        d_med = fmt(statistics.median(known)) if known else '-'
        hat_med = fmt(statistics.median(with_hat)) if with_hat else '-'
        lines.append(f'| {method} | {task} | {pair} | {len(ss)} | {d_med} | {hat_med} | {fmt(dmax[0])} | {over} '
                     f'| {false_holds if with_hat else "-"} |')

    # goals missed with every step inside its d_max: the precondition said yes and was right
    lines += ['', '## Goals missed with every executed step within its d_max', '',
              'Runs of the methods with preconditions whose executed steps all succeeded on the arm and '
              'all deviated less than their d_max, yet the goal (on the emulator\'s true state) was not '
              'reached: the models were as accurate as d_max asks, and that was not accurate enough.', '',
              '| method | task | such misses | of runs | their drops\' release heights (m) | release heights of the goals reached |',
              '|---|---|---:|---:|---|---|']
    for method in sorted({r['method'] for r in runs}):
        for task in sorted({r['task'] for r in runs}):
            rs = [(i, r) for i, r in enumerate(runs) if r['method'] == method and r['task'] == task and i in by_run]
            if not rs or not any(not math.isnan(number(s.get('d_hat'))) for i, _ in rs for s in by_run[i]):
                continue
            miss, reached = [], []
            for i, r in rs:
                ss = by_run[i]
                inside = all(s.get('succeeded') and number(s.get('deviation')) < number(s.get('d_max')) for s in ss)
                drops = [release_height(s['action']) for s in ss if s['action'].startswith('lift_and_drop')]
                if r.get('goal_reached_true'):
                    reached += drops
                elif inside and ss:
                    miss += drops
            n_miss = sum(1 for i, r in rs if not r.get('goal_reached_true') and by_run[i]
                         and all(s.get('succeeded') and number(s.get('deviation')) < number(s.get('d_max'))
                                 for s in by_run[i]))

            def heights(h: list[float]) -> str:
                return (f'{min(h):.3f}-{max(h):.3f} (median {statistics.median(h):.3f}, {len(h)})' if h else '-')
            lines.append(f'| {method} | {task} | {n_miss} | {len(rs)} | {heights(miss)} | {heights(reached)} |')
    return '\n'.join(lines) + '\n'


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--eval', type=pathlib.Path, default=ROOT / 'bench/results/eval',
                    help='an ./mde eval output folder (default: bench/results/eval)')
    args = ap.parse_args(argv)
    folder = args.eval.resolve()
    if not (folder / 'runs.json').is_file():
        print(f'{folder}: no runs.json here; give the folder ./mde eval wrote (--out)', file=sys.stderr)
        return 2
    text = report(folder)
    (folder / 'executed_steps.md').write_text(text)
    print(text)
    return 0


if __name__ == '__main__':
    sys.exit(main())
