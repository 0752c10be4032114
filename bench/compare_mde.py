"""Two (or more) MDE artifact sets side by side on the same held-out bags, per group of bags.

    eval "$(./mde env)" && python bench/compare_mde.py \
        --artifacts shipped=DIR_A new=DIR_B \
        --group direct=runs/bags/box_test,runs/bags/drawer_test \
        --group perceived=runs/bags/box_graph_test,runs/bags/drawer_graph_test \
        [--out bench/results/mde_compare.md]

Every test transition is labelled once (`./mde train`'s labelling: each model's prediction from
the recorded state, d(s', M(s, a)) against the recorded next state), and each artifact set is
scored on exactly those rows with `./mde train`'s accuracy table, per group, so that a set trained
on planner-recorded (perceived) states and one trained on true states are compared on the same
numbers. The perceived group is what the planner sees at plan time.

The committed results (`bench/results/mde_compare.md`: the shipped set against sets trained with
the planner collections; `bench/results/mde_compare_seeds.md`: the same two training sets with
training seeds 0, 1 and 2) and the commands that made the artifact sets are in the documentation:
docs/results.md ("MDE accuracy") and docs/studies.md ("MDEs trained with planner collections").
"""
from __future__ import annotations

import argparse
import datetime
import json
import pathlib
import sys

ROOT = pathlib.Path(__file__).resolve().parent.parent
for p in [ROOT, *(ROOT / 'src').iterdir()]:
    sys.path.insert(0, str(p))

from mde_estimators.inference import DeviationEstimator  # noqa: E402
from mde_models.models import MODEL_NAMES, make_model  # noqa: E402

from mde_estimators import bags as bagmod  # noqa: E402
from mdecli.train import _dataset, _label_rows, accuracy, end_vs_centre  # noqa: E402

# the model that is wrong for a skill: its MDE should put d_hat at or above d_max
WRONG = {'lift_and_drop': 'analytical_drawer', 'open_drawer': 'analytical_pick_place'}


def _pairs(items: list[str]) -> list[tuple[str, str]]:
    out = []
    for it in items:
        name, sep, val = it.partition('=')
        if not sep or not name or not val:
            raise SystemExit(f'compare_mde: expected NAME=VALUE, got {it!r}')
        out.append((name, val))
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument('--artifacts', nargs='+', required=True, help='NAME=DIR, one per artifact set')
    ap.add_argument('--group', action='append', required=True, help='NAME=BAG[,BAG...] (repeatable)')
    ap.add_argument('--out', default=str(ROOT / 'bench' / 'results' / 'mde_compare.md'))
    args = ap.parse_args()
    sets = [(n, DeviationEstimator.load(d)) for n, d in _pairs(args.artifacts)]
    groups = [(n, v.split(',')) for n, v in _pairs(args.group)]
    built = {m: make_model(m) for m in MODEL_NAMES}
    result: dict = {'artifacts': {n: e.hash for n, e in sets},
                    'groups': {n: [pathlib.Path(b).name for b in bl] for n, bl in groups},
                    'when': datetime.datetime.now(datetime.UTC).isoformat(timespec='seconds'),
                    'tables': {}}
    try:
        labelled = []
        for gname, bag_list in groups:
            records = bagmod.read_transitions(bag_list)
            rows = _label_rows(records, MODEL_NAMES, built, None, truth=False)
            labelled.append((gname, records, _dataset(records, rows)[0]))
    finally:
        for m in built.values():
            m.close()   # the simulator's worker processes
    for gname, records, data in labelled:
        result['tables'][gname] = {'n_transitions': len(records), 'sets': {}}
        for sname, est in sets:
            dm = {k: est.d_max(*k) for k in data if k in est._nets}
            acc = accuracy(est, records, data, dm)
            for r in acc:
                r.pop('d'), r.pop('d_hat')
            result['tables'][gname]['sets'][sname] = {'rows': acc, 'end_vs_centre': end_vs_centre(est, records)}
    md = _markdown(result, [n for n, _ in sets])
    out = pathlib.Path(args.out)
    out.write_text(md)
    out.with_suffix('.json').write_text(json.dumps(result, indent=1) + '\n')
    print(md)
    return 0


def _markdown(result: dict, names: list[str]) -> str:
    lines = ['# MDE artifact sets side by side on the same held-out bags', '',
             f"Run {result['when']} (`python bench/compare_mde.py`, see its docstring). Artifacts: " +
             ', '.join(f'{n} `{h[:12]}`' for n, h in result['artifacts'].items()) + '. Groups: ' +
             '; '.join(f'{g}: {", ".join(b)}' for g, b in result['groups'].items()) + '.', '',
             'A false "holds" is d_hat < d_max <= d (the precondition holds where the model is off by more '
             'than d_max); "d_hat >= d_max" is how often the precondition is refused.', '']
    for gname, g in result['tables'].items():
        lines += [f"## {gname} ({g['n_transitions']} transitions)", '']
        head = '| skill | model | n |' + ''.join(f' MAE {n} |' for n in names) + \
            ''.join(f' false holds {n} |' for n in names) + ''.join(f' d_hat >= d_max {n} |' for n in names) + \
            ' share with d >= d_max |'
        lines += [head, '|---|---|---:|' + '---:|' * (3 * len(names) + 1)]
        by_key: dict = {}
        for n in names:
            for r in g['sets'][n]['rows']:
                by_key.setdefault((r['skill'], r['model']), {})[n] = r
        tot = {n: [0, 0, 0.0, 0, 0] for n in names}   # false holds, rows, sum of absolute errors, refusals, false refusals
        for (skill, model), rs in sorted(by_key.items()):
            r0 = next(iter(rs.values()))
            nn = r0['n']
            cells = [f"{rs[n]['mae']:.4f}" if n in rs else '-' for n in names]
            cells += [f"{rs[n]['false_holds']} ({100 * rs[n]['false_hold_rate']:.1f}%)" if n in rs else '-' for n in names]
            cells += [f"{100 * (1 - rs[n]['holds'] / max(nn, 1)):.0f}%" if n in rs else '-' for n in names]
            cells.append(f"{100 * (1 - r0['true_holds'] / max(nn, 1)):.0f}%")
            lines.append(f'| {skill} | {model} | {nn} | ' + ' | '.join(cells) + ' |')
            for n in names:
                if n in rs:
                    tot[n][0] += rs[n]['false_holds']
                    tot[n][1] += nn
                    tot[n][2] += rs[n]['mae'] * nn
                    tot[n][3] += nn - rs[n]['holds']
                    # refused although d < d_max: the rows that truly hold less those the MDE let through
                    tot[n][4] += r0['true_holds'] - (rs[n]['holds'] - rs[n]['false_holds'])
        lines += ['', 'False "holds" over every skill and model: ' +
                  '; '.join(f'{n} {t[0]} of {t[1]} ({100 * t[0] / max(t[1], 1):.1f}%)' for n, t in tot.items()) + '.',
                  'MAE over every row, and how often the precondition is refused: ' +
                  '; '.join(f'{n} {t[2] / max(t[1], 1):.4f} m, {100 * t[3] / max(t[1], 1):.0f}%' for n, t in tot.items()) + '.',
                  # the rule a set is chosen by on validation bags, fixed before looking: a false hold
                  # costs three false refusals, as the training loss weighs under- against overestimates
                  'Selection score, 3 x false holds + false refusals (refused with d < d_max), lower is better: ' +
                  '; '.join(f'{n} {3 * t[0] + t[4]} (false refusals {t[4]})' for n, t in tot.items()) + '.']
        for skill, model in WRONG.items():
            parts = []
            for n in names:
                r = next((r for r in g['sets'][n]['rows'] if r['skill'] == skill and r['model'] == model), None)
                if r:
                    parts.append(f"{n} {100 * (1 - r['holds'] / max(r['n'], 1)):.0f}% (mean d_hat {r['mean_d_hat']:.3f} "
                                 f"m, mean d {r['mean_d']:.3f} m)")
            if parts:
                lines.append(f'Wrong model {model} for {skill}, d_hat >= d_max: ' + '; '.join(parts) + '.')
        parts = []
        for n in names:
            ev = g['sets'][n]['end_vs_centre']
            if ev['n_end'] and ev['n_centre']:
                parts.append(f"{n} {100 * ev['fraction_end_higher']:.0f}% ({ev['n_end']} end, {ev['n_centre']} centre)")
        if parts:
            lines.append('lift_and_drop after an end grasp gets the higher Pick & Place d_hat than after a centre '
                         'grasp, share of pairs: ' + '; '.join(parts) + '.')
        lines.append('')
    return '\n'.join(lines)


if __name__ == '__main__':
    sys.exit(main())
