"""Which model evaluated what, method by method: this project's counterpart of the paper's Figure 4
(average model evaluations of each type for the methods that use several models), with what the
search records add: which queue each expansion came from, and which model each executed step
was planned with (closed loop: the replans too).

    python bench/figure4.py [--eval bench/results/eval] [--closed bench/results/eval_closed_loop ...]

Reads an `./mde eval` output folder (runs.json and each run's record: the one the evaluation kept
under records/, else, for runs older than the kept records, the live search record under
runs/search/; runs with neither are named in the table's header and left out of the counts that
need a record) and writes figure4.md and figure4.png into it. Nothing is rerun: the figures are
those of the evaluation's runs.
"""
from __future__ import annotations

import argparse
import collections
import json
import pathlib
import statistics
import sys

ROOT = pathlib.Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))
from mdecli.eval import load_records, runs_named  # noqa: E402

SEVERAL_MODELS = ('multi_queue', 'one_queue', 'random')


def load(folder: pathlib.Path) -> tuple[list[dict], list[dict | None], dict[str, list[dict]]]:
    """The folder's runs, each run's record (None: neither kept nor live) and the runs by where
    their record came from (mdecli.eval.load_records)."""
    runs = json.loads((folder / 'runs.json').read_text())
    records, sources = load_records(folder, runs, root=ROOT)
    return runs, records, sources


def provenance(sources: dict[str, list[dict]]) -> str:
    """Where the records came from, in words, naming the runs that had none."""
    text = (f"{len(sources['kept'])} from the records the evaluation kept, {len(sources['live'])} from live "
            f"search records, {len(sources['neither'])} with neither")
    return text + (f" ({runs_named(sources['neither'])})" if sources['neither'] else '')


def per_plan(runs: list[dict], records: list[dict | None], task: str, method: str) -> dict:
    """Means per plan: evaluations by model, expansions by queue, actions left unevaluated."""
    rs = [(r, rec) for r, rec in zip(runs, records) if r['task'] == task and r['method'] == method]
    by_model: collections.Counter = collections.Counter()
    sim_by_skill: collections.Counter = collections.Counter()
    planned: collections.Counter = collections.Counter()     # (skill, model) of the plans' steps
    queues: collections.Counter = collections.Counter()
    unevaluated = 0
    with_record = 0
    for r, rec in rs:
        for m, v in r['evaluations'].items():
            by_model[m] += v
        for key, v in (r.get('evaluations_by_skill') or {}).items():
            skill, _, model = key.partition('/')
            if model == 'simulator':
                sim_by_skill[skill] += v
        for step, model in zip(r.get('plan') or [], r.get('plan_models') or []):
            planned[(step.split('(')[0], model)] += 1
        if rec is None:
            continue
        with_record += 1
        for e in rec['expansions']:
            queues[e['queue']] += 1
            unevaluated += sum(1 for a in e.get('actions', []) if a.get('model') is None)
    # slowest first, as the search orders its queues
    first = next((rec for _, rec in rs if rec is not None), None)
    models = first['models'] if first else (list(rs[0][0]['evaluations']) if rs else [])
    return {'n': len(rs), 'models': list(models),
            'evaluations': {m: by_model[m] / max(len(rs), 1) for m in models},
            'simulator_by_skill': {k: v / max(len(rs), 1) for k, v in sorted(sim_by_skill.items())},
            'planned_steps': dict(sorted(planned.items())),
            'expansions_by_queue': {q: v / max(with_record, 1) for q, v in sorted(queues.items())},
            'unevaluated': unevaluated / max(with_record, 1),
            'plan_time_s': statistics.median(r['plan_time_s'] for r, _ in rs) if rs else float('nan')}


def executed_models(runs: list[dict], records: list[dict | None], task: str, method: str) -> collections.Counter:
    c: collections.Counter = collections.Counter()
    for r, rec in zip(runs, records):
        if r['task'] != task or r['method'] != method:
            continue
        for s in ((rec or {}).get('execution') or {}).get('steps', []):
            c[(s['action'].split('(')[0], s['model'])] += 1
    return c


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--eval', default='bench/results/eval')
    ap.add_argument('--closed', nargs='*', default=['bench/results/eval_closed_loop',
                                                      'bench/results/eval_disturbed_closed_loop'])
    args = ap.parse_args(argv)
    folder = ROOT / args.eval
    runs, records, sources = load(folder)
    tasks = list(dict.fromkeys(r['task'] for r in runs))
    methods = [m for m in SEVERAL_MODELS if any(r['method'] == m for r in runs)]
    lines = ['# Which model evaluated what: beside the paper\'s Figure 4', '',
             f'From `{args.eval}` ({len(runs)} runs; their records: {provenance(sources)}). '
             f'Reproduce: `python bench/figure4.py --eval {args.eval}`.', '']
    table = {}
    for task in tasks:
        lines += [f'## {task}', '', '| method | plans | ' + ' | '.join(
            f'{m} evaluations / plan' for m in per_plan(runs, records, task, methods[0])['models'])
            + ' | simulator evaluations / plan by skill | expansions / plan by queue | actions left unevaluated / plan '
            '| median plan time (s) |',
            '|---|---:|' + '---:|' * len(per_plan(runs, records, task, methods[0])['models']) + '---|---|---:|---:|']
        for m in methods:
            row = per_plan(runs, records, task, m)
            table[(task, m)] = row
            names = row['models']
            # queue 0 is the anchor (full expansion); queue i > 0 model i's (models slowest first)
            first = 'anchor' if m == 'multi_queue' else 'its one queue'
            qs = ', '.join(f'{first if q == 0 else names[q]} {v:.1f}' for q, v in row['expansions_by_queue'].items())
            sims = ', '.join(f'{k} {v:.1f}' for k, v in row['simulator_by_skill'].items()) or 'none'
            lines.append(f"| {m} | {row['n']} | " + ' | '.join(f"{row['evaluations'][n]:.1f}" for n in names)
                         + f" | {sims} | {qs} | {row['unevaluated']:.1f} | {row['plan_time_s']:.3f} |")
        lines += ['', 'The plans\' steps by skill and the model that planned them (each run\'s first plan; '
                  'random plans without preconditions):', '',
                  '| method | skill/model: steps |', '|---|---|']
        for m in methods:
            steps = table[(task, m)]['planned_steps']
            lines.append(f'| {m} | ' + (', '.join(f'{s}/{model} {v}' for (s, model), v in steps.items()) or '-') + ' |')
        lines.append('')
    closed_lines, left_out = [], []
    for c in dict.fromkeys([args.eval, *args.closed]):   # the evaluation's own closed-loop runs first
        cf = ROOT / c
        if not (cf / 'runs.json').is_file():
            continue
        cruns, crecs, csources = load(cf)
        closed = [r for r in cruns if r['method'].startswith('multi_queue') and not r.get('open_loop', True)]
        if closed and not any(crecs):
            left_out.append(f'`{c}`: {len(closed)} closed-loop runs, none with its record, kept or live (left out)')
            continue
        if c != args.eval and any(r in closed for r in csources['neither']):
            left_out.append(f'`{c}`: the closed-loop runs without a record, kept or live '
                            f"({runs_named([r for r in csources['neither'] if r in closed])})")
        for task in tasks:
            for m in dict.fromkeys(r['method'] for r in closed):
                ex = executed_models(cruns, crecs, task, m)
                if ex:
                    total = sum(ex.values())
                    sim = sum(v for (_, model), v in ex.items() if model == 'simulator')
                    closed_lines.append(f'| `{c}` | {task} | {m} | {total} | {sim} | '
                                        + ', '.join(f'{s}/{model} {v}' for (s, model), v in sorted(ex.items())) + ' |')
    if closed_lines:
        lines += ['## Executed steps by the model that planned them (closed loop: replans included)', '',
                  '| evaluation | task | method | steps | with the simulator | skill/model: steps |',
                  '|---|---|---|---:|---:|---|', *closed_lines, '']
    if left_out:
        lines += ['Not counted: ' + '; '.join(left_out) + '.', '']
    (folder / 'figure4.md').write_text('\n'.join(lines) + '\n')

    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(1, len(tasks), figsize=(6 * len(tasks), 4.2), squeeze=False)
    for ax, task in zip(axes[0], tasks):
        names = table[(task, methods[0])]['models']
        width = 0.8 / len(names)
        for k, name in enumerate(names):
            vals = [table[(task, m)]['evaluations'].get(name, 0.0) for m in methods]
            bars = ax.bar([i + (k - (len(names) - 1) / 2) * width for i in range(len(methods))], vals, width, label=name)
            ax.bar_label(bars, fmt='%.0f', fontsize=7)
        ax.set_xticks(range(len(methods)), methods)
        ax.set_ylabel('model evaluations per plan (mean over start states)')
        ax.set_title(f'{task}: evaluations of each model (all skills)')
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(folder / 'figure4.png', dpi=110)
    print('\n'.join(lines))
    return 0


if __name__ == '__main__':
    sys.exit(main())
