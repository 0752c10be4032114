"""Two `./mde eval` runs side by side, seed by seed: the same plans (the same skill calls, to the
record's 3 decimals, with the same models) and the same goals reached? For checking that a change
which should not move the evaluation did not.

    python bench/compare_eval_runs.py OLD/runs.json NEW/runs.json [--out FILE]
    python bench/compare_eval_runs.py git:HEAD~3:bench/results/eval/runs.json bench/results/eval/runs.json

Prints one line per (task, method) present in both: runs compared, identical plans, goals reached
in each, and every seed whose plan or verdict differs.
"""
from __future__ import annotations

import argparse
import json
import pathlib
import subprocess
import sys
from typing import Any

ROOT = pathlib.Path(__file__).resolve().parent.parent


def load(spec: str) -> list[dict[str, Any]]:
    if spec.startswith('git:'):
        rev, _, path = spec[4:].partition(':')
        text = subprocess.run(['git', 'show', f'{rev}:{path}'], cwd=ROOT, check=True, capture_output=True,
                              text=True).stdout
        return json.loads(text)
    return json.loads(pathlib.Path(spec).read_text())


def _plan(r: dict[str, Any]) -> tuple[list[str], list[str]]:
    # the record writes a yaw of -0.0004 as -0.000: the same call
    return [c.replace('-0.000', '0.000') for c in r['plan']], list(r['plan_models'])


def compare(old: list[dict[str, Any]], new: list[dict[str, Any]]) -> list[str]:
    def key(r: dict[str, Any]) -> tuple[str, str, int]:
        return r['task'], r['method'], int(r['seed'])
    a, b = {key(r): r for r in old}, {key(r): r for r in new}
    lines = ['| task | method | runs in both | same plan | goals reached (true) old -> new | seeds that differ |',
             '|---|---|---:|---:|---|---|']
    groups = sorted({k[:2] for k in a} & {k[:2] for k in b})
    for task, method in groups:
        keys = sorted(k for k in a.keys() & b.keys() if k[:2] == (task, method))
        same = [k for k in keys if _plan(a[k]) == _plan(b[k])]
        differ = []
        for k in keys:
            why = []
            if k not in same:
                why.append('plan')
            if bool(a[k].get('goal_reached_true')) != bool(b[k].get('goal_reached_true')):
                why.append(f"goal {a[k].get('goal_reached_true')}->{b[k].get('goal_reached_true')}")
            if why:
                differ.append(f"{k[2]} ({', '.join(why)})")
        old_goals = sum(bool(a[k].get('goal_reached_true')) for k in keys)
        new_goals = sum(bool(b[k].get('goal_reached_true')) for k in keys)
        lines.append(f"| {task} | {method} | {len(keys)} | {len(same)} | {old_goals} -> {new_goals} | "
                     f"{'; '.join(differ) or '-'} |")
    only = sorted({k[:2] for k in b} - {k[:2] for k in a})
    if only:
        lines.append('')
        lines.append('Only in the new run: ' + ', '.join(f'{t} {m}' for t, m in only))
    return lines


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('old')
    ap.add_argument('new')
    ap.add_argument('--out', help='also write the table here (markdown)')
    args = ap.parse_args()
    lines = compare(load(args.old), load(args.new))
    text = '\n'.join(lines) + '\n'
    print(text, end='')
    if args.out:
        pathlib.Path(args.out).write_text(f'`python bench/compare_eval_runs.py {args.old} {args.new}`\n\n' + text)
    return 0


if __name__ == '__main__':
    sys.exit(main())
