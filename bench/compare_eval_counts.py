"""Two `./mde eval` runs side by side, seed by seed: the same search effort? Beside
compare_eval_runs.py (the same plans and goals), this compares what a change that should not move
the search must leave alone: its status, expansions, evaluations per model and per (skill, model),
and, in closed loop, the replans; and whether each run's search started from the same perceived
state (node 0 of the search record each run names, to the record's digits: a change of perception
between the runs moves the plans without any change of the search). It prints one line per (task,
method) present in both, the median plan time of each run beside (not compared: it depends on the
machine's load), and every seed that differs.

    python bench/compare_eval_counts.py OLD/runs.json NEW/runs.json [--out FILE]
"""
from __future__ import annotations

import argparse
import json
import pathlib
import statistics
import sys
from typing import Any

KEYS = ('status', 'expansions', 'evaluations', 'evaluations_by_skill', 'replans')
ROOT = pathlib.Path(__file__).resolve().parent.parent


def start_state(run: dict[str, Any]) -> Any:
    """The perceived state the run's first search started from (its record's node 0), None without one."""
    path = pathlib.Path(run.get('search_record') or '')
    path = path if path.is_absolute() else ROOT / path
    if not run.get('search_record') or not path.is_file():
        return None
    nodes = (json.loads(path.read_text()).get('graph') or {}).get('nodes') or []
    return nodes[0]['state'] if nodes else None


def _plan(r: dict[str, Any]) -> list[str]:
    return [c.replace('-0.000', '0.000') for c in r.get('plan') or []] + list(r.get('plan_models') or [])


def compare(old: list[dict[str, Any]], new: list[dict[str, Any]]) -> list[str]:
    def key(r: dict[str, Any]) -> tuple[str, str, int]:
        return r['task'], r['method'], int(r['seed'])
    a, b = {key(r): r for r in old}, {key(r): r for r in new}
    lines = ['| task | method | runs in both | same status, expansions, evaluations (per model and skill), replans | '
             'same start state | of them: same plan and counts | median plan time old / new (s) | seeds that differ |',
             '|---|---|---:|---:|---:|---:|---|---|']
    totals = [0, 0, 0]
    for task, method in sorted({k[:2] for k in a} & {k[:2] for k in b}):
        keys = sorted(k for k in a.keys() & b.keys() if k[:2] == (task, method))
        differ = []
        same_start = same_both = 0
        for k in keys:
            why = [f for f in KEYS if a[k].get(f) != b[k].get(f)]
            if _plan(a[k]) != _plan(b[k]):
                why.append('plan')
            sa, sb = start_state(a[k]), start_state(b[k])
            if sa is not None and sa == sb:
                same_start += 1
                same_both += not why
            elif why:
                why.append('start state')
            if why:
                differ.append(f"{k[2]} ({', '.join(why)})")
        totals = [totals[0] + len(keys), totals[1] + same_start, totals[2] + same_both]
        t_old = statistics.median(a[k]['plan_time_s'] for k in keys)
        t_new = statistics.median(b[k]['plan_time_s'] for k in keys)
        same_counts = sum(1 for k in keys if all(a[k].get(f) == b[k].get(f) for f in KEYS))
        lines.append(f"| {task} | {method} | {len(keys)} | {same_counts} | {same_start} | {same_both} | "
                     f"{t_old:.3f} / {t_new:.3f} | {'; '.join(differ) or '-'} |")
    lines += ['', f'In all: {totals[0]} runs in both, {totals[1]} of them searched from the same perceived start state, '
              f'{totals[2]} of those with the same plan, status, expansions, evaluations and replans.']
    return lines


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('old')
    ap.add_argument('new')
    ap.add_argument('--out', help='also write the table here (markdown)')
    args = ap.parse_args()
    lines = compare(json.loads(pathlib.Path(args.old).read_text()), json.loads(pathlib.Path(args.new).read_text()))
    text = '\n'.join(lines) + '\n'
    print(text, end='')
    if args.out:
        pathlib.Path(args.out).write_text(f'`python bench/compare_eval_counts.py {args.old} {args.new}`\n\n' + text)
    return 0


if __name__ == '__main__':
    sys.exit(main())
