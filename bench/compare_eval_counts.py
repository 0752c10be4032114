"""Two `./mde eval` runs side by side, seed by seed: the same search effort? Beside
compare_eval_runs.py (the same plans and goals), this compares what a change that should not move
the search must leave alone: its status, expansions, evaluations per model and per (skill, model),
and, in closed loop, the replans. It prints one line per (task, method) present in both, the
median plan time of each run beside (not compared: it depends on the machine's load), and every
seed that differs.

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


def compare(old: list[dict[str, Any]], new: list[dict[str, Any]]) -> list[str]:
    def key(r: dict[str, Any]) -> tuple[str, str, int]:
        return r['task'], r['method'], int(r['seed'])
    a, b = {key(r): r for r in old}, {key(r): r for r in new}
    lines = ['| task | method | runs in both | same status, expansions, evaluations (per model and skill), replans | '
             'median plan time old / new (s) | seeds that differ |',
             '|---|---|---:|---:|---|---|']
    for task, method in sorted({k[:2] for k in a} & {k[:2] for k in b}):
        keys = sorted(k for k in a.keys() & b.keys() if k[:2] == (task, method))
        differ = []
        for k in keys:
            why = [f for f in KEYS if a[k].get(f) != b[k].get(f)]
            if why:
                differ.append(f"{k[2]} ({', '.join(why)})")
        t_old = statistics.median(a[k]['plan_time_s'] for k in keys)
        t_new = statistics.median(b[k]['plan_time_s'] for k in keys)
        lines.append(f"| {task} | {method} | {len(keys)} | {len(keys) - len(differ)} | {t_old:.3f} / {t_new:.3f} | "
                     f"{'; '.join(differ) or '-'} |")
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
