"""`./mde eval` runs of two (or more) MDE artifact sets side by side: each set's runs pooled over
the eval directories given for it (the same seeds split over several runs, say), summarised as
`./mde eval` summarises one run (mdecli.eval.summarize_runs), one row per task, method and set.

    python bench/compare_eval_sets.py --set shipped=runs/eval_shipped,runs/eval_shipped_b \
        --set kept4000=runs/eval_kept4000,runs/eval_kept4000_b --out bench/results/eval_kept4000/compare.md

Every set must hold the same (task, method, seed) runs: a comparison over different start states
says nothing, so it is refused.
"""
from __future__ import annotations

import argparse
import json
import pathlib
import sys

ROOT = pathlib.Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

COLUMNS = ('goals (true)', 'steps over d_max', 'per goal', 'replans', 'median plan time (s)',
           'median time to the end of the goal (s)')


def pooled(dirs: list[pathlib.Path]) -> list[dict]:
    runs: list[dict] = []
    for d in dirs:
        path = d / 'runs.json'
        if not path.exists():
            raise SystemExit(f'compare_eval_sets: {path} does not exist (an ./mde eval --out directory?)')
        runs += json.loads(path.read_text())
    return runs


def main(argv: list[str] | None = None) -> int:
    from mdecli.eval import summarize_runs
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--set', action='append', required=True, metavar='NAME=DIR[,DIR...]',
                    help='an artifact set and the eval directories of its runs')
    ap.add_argument('--out', help='also write the table here (markdown)')
    args = ap.parse_args(argv)
    sets: dict[str, list[dict]] = {}
    for spec in args.set:
        name, _, dirs = spec.partition('=')
        if not name or not dirs:
            ap.error(f'--set {spec!r}: NAME=DIR[,DIR...]')
        sets[name] = pooled([pathlib.Path(d) for d in dirs.split(',')])
    keys = {name: sorted((r['task'], r['method'], r['seed']) for r in runs) for name, runs in sets.items()}
    first = next(iter(keys.values()))
    for name, k in keys.items():
        if k != first:
            raise SystemExit(f'compare_eval_sets: set {name} holds other runs than {next(iter(keys))} '
                             f'({len(k)} against {len(first)}): compare the same start states')
    seeds = sorted({s for _, _, s in first})
    tables = {name: summarize_runs(runs) for name, runs in sets.items()}
    described = '; '.join(f"{spec.partition('=')[0]}: {', '.join(spec.partition('=')[2].split(','))}" for spec in args.set)
    command = ' '.join('--set ' + spec for spec in args.set)
    lines = ['# `./mde eval` with different MDE sets, side by side', '',
             f'Sets (their eval directories): {described}. Seeds {seeds[0]}-{seeds[-1]} ({len(seeds)} a task), the '
             f'same for every set. Made by `python bench/compare_eval_sets.py {command}`.', '']
    for task in tables[next(iter(tables))]:
        lines += [f'## {task}', '', '| method | set | ' + ' | '.join(COLUMNS) + ' |',
                  '|---|---|' + '---:|' * len(COLUMNS)]
        for method in tables[next(iter(tables))][task]:
            for name, table in tables.items():
                row = table[task][method]
                per = f"{row['wrong_steps'] / row['goals_true']:.2f}" if row['goals_true'] else 'no goal'
                lines.append(f"| {method} | {name} | {row['goals_true']}/{row['n']} | {row['wrong_steps']} | {per} | "
                             f"{row['replans']} | {row['median_plan_time_s']:.3f} | {row['median_goal_time_s']:.1f} |")
        lines.append('')
    text = '\n'.join(lines)
    print(text)
    if args.out:
        pathlib.Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        pathlib.Path(args.out).write_text(text)
    return 0


if __name__ == '__main__':
    sys.exit(main())
