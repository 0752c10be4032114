"""Compare runs of bench_models.py of two checkouts, run alternately on one machine.

    python bench/compare_models_runs.py --before A1.md A2.md ... --after B1.md B2.md ... [--out FILE]

Each cell's figure is the smallest over the runs of a side (the least disturbed on a shared
machine); the table gives before / after and the ratio after / before (above 1: slower).
"""
from __future__ import annotations

import argparse
import pathlib
import re


def cells(path: str) -> dict[tuple, float]:
    """(table, row key, column, position) -> microseconds, from one results file."""
    out: dict[tuple, float] = {}
    table = 0
    for line in pathlib.Path(path).read_text().splitlines():
        if line.startswith('| model |'):
            table = 1
        elif line.startswith('| task | skill |'):
            table = 2
        if not line.startswith('| ') or line.startswith('|---') or ' model |' in line or 'task | skill |' in line:
            continue
        parts = [p.strip() for p in line.strip('|').split('|')]
        if table == 1:
            key, values = tuple(parts[:3]), parts[3:7]
            names = ['batch 1', 'batch 8', 'batch 64', 'batch 64 fastest']
        elif table == 2:
            key, values = tuple(parts[:2]), parts[2:5]
            names = ['batch 1', 'batch 8', 'batch 64']
        else:
            continue
        for name, v in zip(names, values):
            nums = [float(x) for x in re.findall(r'[\d.]+(?=\s*(?:/|$|\())', re.sub(r'\([\d.]+x\)', '', v))]
            for i, x in enumerate(nums):
                out[(table, key, name, i)] = x
    return out


def smallest(paths: list[str]) -> dict[tuple, float]:
    best: dict[tuple, float] = {}
    for p in paths:
        for k, v in cells(p).items():
            best[k] = min(v, best.get(k, v))
    return best


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--before', nargs='+', required=True)
    ap.add_argument('--after', nargs='+', required=True)
    ap.add_argument('--out', default='')
    ap.add_argument('--title', default='bench_models: before / after, smallest of the runs (us per prediction)')
    a = ap.parse_args()
    b, c = smallest(a.before), smallest(a.after)
    labels = {1: ['before (scalar)', 'predict', 'arrays'], 2: ['serial', 'one process per core']}
    lines = [f'# {a.title}', '', f'{len(a.before)} runs before, {len(a.after)} after, alternating.', '',
             '| model / task / skill | batch | what | before | after | after / before |', '|---|---|---|---:|---:|---:|']
    ratios = []
    for k in sorted(set(b) & set(c), key=lambda k: (k[0], k[1], k[2], k[3])):
        table, key, name, i = k
        r = c[k] / b[k]
        if i > 0 or table == 2:
            ratios.append(r)
        lines.append(f'| {" / ".join(key)} | {name} | {labels[table][i]} | {b[k]:.1f} | {c[k]:.1f} | {r:.2f} |')
    ratios.sort()
    lines += ['', f'Median ratio over the model columns (not the scalar "before" reference): {ratios[len(ratios) // 2]:.2f}; '
              f'range {ratios[0]:.2f} to {ratios[-1]:.2f}.']
    text = '\n'.join(lines) + '\n'
    print(text)
    if a.out:
        pathlib.Path(a.out).write_text(text)


if __name__ == '__main__':
    main()
