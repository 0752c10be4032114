"""What it costs to bring the MDEs' false holds down: an ensemble's margin (kappa x the members'
spread) chosen by several rules on the validation bags, each scored on the test bags.

    eval "$(./mde env)" && python bench/bench_false_holds.py \
        --members runs/mde_p0 runs/mde_p1 runs/mde_p2 \
        --val-bags runs/bags_p/box_val runs/bags_p/drawer_val \
        --test-bags runs/bags_p/box_test runs/bags_p/drawer_test

A false hold is d_hat < d_max <= d (the precondition holds where the model is off by more than
d_max); a false refusal d_hat >= d_max > d. The rules, each per (skill, model), kappa from a grid:
- `score` (what `./mde ensemble` ships): the lowest 3 x false holds + false refusals on validation;
- `target 1 %`: the smallest kappa whose validation false holds are at most 1 % of that
  (skill, model)'s rows (none: the grid's largest);
- `kappa K`: one kappa everywhere, no choice (the curve the rules pick from).
Nothing is chosen on the test bags: they only score. Reports false holds, false refusals, and
the share of the held-out picks within d_max that the simulator's pick MDE accepts (the issue's
second target) for each rule; writes bench/results/false_holds.md, .json and .png.
"""
from __future__ import annotations

import argparse
import json
import pathlib
import sys
import time

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

GRID = (0.0, 0.25, 0.5, 0.75, 1.0, 1.5, 2.0, 3.0, 4.0, 6.0, 8.0)


def counts(d_hat: np.ndarray, d: np.ndarray, d_max: float) -> tuple[int, int]:
    return int(((d_hat < d_max) & (d >= d_max)).sum()), int(((d_hat >= d_max) & (d < d_max)).sum())


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--members', nargs='+', required=True)
    ap.add_argument('--val-bags', nargs='+', required=True)
    ap.add_argument('--test-bags', nargs='+', required=True)
    ap.add_argument('--out', default=str(ROOT / 'bench' / 'results'))
    args = ap.parse_args()
    from mde_estimators.inference import DeviationEstimator
    from mde_models.models import MODEL_NAMES, make_model

    from mde_estimators import bags as bagmod
    from mdecli.ensemble import member_predictions
    from mdecli.train import _dataset, _label_rows
    members = [DeviationEstimator.load(m) for m in args.members]
    val = bagmod.read_transitions(bagmod.bag_paths(args.val_bags))
    test = bagmod.read_transitions(bagmod.bag_paths(args.test_bags))
    built = {m: make_model(m) for m in MODEL_NAMES}
    try:
        val_data = _dataset(val, _label_rows(val, MODEL_NAMES, built, None, truth=False))[0]
        test_data = _dataset(test, _label_rows(test, MODEL_NAMES, built, None, truth=False))[0]
    finally:
        for m in built.values():
            m.close()
    pv, pt = member_predictions(members, val, val_data), member_predictions(members, test, test_data)
    keys = sorted(set(pv) & set(pt))

    def d_hat(ys: np.ndarray, kappa: float) -> np.ndarray:
        return np.maximum(ys.mean(axis=0) + kappa * ys.std(axis=0), 0.0)

    rules: dict[str, dict] = {}
    for key in keys:
        d_max = members[0].d_max(*key)
        dv = val_data[key][1]
        per_k = {k: counts(d_hat(pv[key], k), dv, d_max) for k in GRID}
        score = min(GRID, key=lambda k: (3 * per_k[k][0] + per_k[k][1], k))
        target = next((k for k in GRID if per_k[k][0] <= 0.01 * len(dv)), GRID[-1])
        rules.setdefault('score', {})[key] = score
        rules.setdefault('target 1 %', {})[key] = target
    for k in (0.0, 1.0, 2.0, 3.0, 4.0, 6.0):
        rules[f'kappa {k:g}'] = {key: k for key in keys}

    rows = []
    n_all = sum(len(test_data[k][1]) for k in keys)
    for name, kap in rules.items():
        fh = fr = 0
        per_key = {}
        for key in keys:
            d_max = members[0].d_max(*key)
            dt = test_data[key][1]
            est = d_hat(pt[key], kap[key])
            h, r = counts(est, dt, d_max)
            fh, fr = fh + h, fr + r
            held_wrong = (est < d_max) & (dt >= d_max)
            per_key[f'{key[0]}/{key[1]}'] = {'kappa': kap[key], 'n': int(len(dt)), 'false_holds': h, 'false_refusals': r,
                                             'd_max': d_max,
                                             'false_hold_d': sorted(float(x) for x in dt[held_wrong])}
        sim = ('pick', 'simulator')
        dt = test_data[sim][1]
        within = dt < members[0].d_max(*sim)
        accepted = float((d_hat(pt[sim], kap[sim])[within] < members[0].d_max(*sim)).mean()) if within.any() else float('nan')
        worst = max(per_key.items(), key=lambda kv: kv[1]['false_holds'] / max(kv[1]['n'], 1))
        rows.append({'rule': name, 'false_holds': fh, 'false_refusals': fr, 'n': n_all, 'sim_pick_accepts': accepted,
                     'worst': worst[0], 'worst_rate': worst[1]['false_holds'] / max(worst[1]['n'], 1), 'per_key': per_key})
    lines = ['# False holds against false refusals: the ensemble\'s margin chosen by several rules', '',
             f'{time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())}; members {", ".join(args.members)}; '
             f'kappa chosen on {", ".join(args.val_bags)} ({sum(len(val_data[k][1]) for k in keys)} rows), scored on '
             f'{", ".join(args.test_bags)} ({n_all} rows). Reproduce: `python bench/bench_false_holds.py --members '
             f'{" ".join(args.members)} --val-bags {" ".join(args.val_bags)} --test-bags {" ".join(args.test_bags)}`', '',
             '| rule | false holds (test) | false refusals (test) | worst skill/model: false holds | '
             'simulator pick MDE accepts, of the picks within d_max |',
             '|---|---:|---:|---|---:|']
    for r in rows:
        lines.append(f"| {r['rule']} | {r['false_holds']} ({100 * r['false_holds'] / r['n']:.1f} %) | {r['false_refusals']} "
                     f"({100 * r['false_refusals'] / r['n']:.1f} %) | {r['worst']} {100 * r['worst_rate']:.1f} % | "
                     f"{100 * r['sim_pick_accepts']:.0f} % |")
    lines += ['', 'Kappa per skill/model for the two rules that choose:', '',
              '| skill/model | validation rows | score | target 1 % |', '|---|---:|---:|---:|']
    for key in keys:
        lines.append(f"| {key[0]}/{key[1]} | {len(val_data[key][1])} | {rules['score'][key]:g} | {rules['target 1 %'][key]:g} |")
    lines += ['', 'How far past d_max the outcomes of the false holds were, with the shipped rule (`score`): '
              'd / d_max of each (a step just past d_max is a small miss; twice d_max a wrong prediction):', '',
              '| skill/model | test rows | false holds | d / d_max of each |', '|---|---:|---:|---|']
    shipped = next(r for r in rows if r['rule'] == 'score')
    for key, v in shipped['per_key'].items():
        if v['false_holds']:
            each = ', '.join(f'{x / v["d_max"]:.2f}' for x in v['false_hold_d'])
            lines.append(f"| {key} | {v['n']} | {v['false_holds']} | {each} |")
    ratios = [x / v['d_max'] for v in shipped['per_key'].values() for x in v['false_hold_d']]
    if ratios:
        lines.append('')
        lines.append(f'{sum(1 for q in ratios if q < 1.2)} of {len(ratios)} false holds ended within 1.2 d_max.')
    out = pathlib.Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / 'false_holds.md').write_text('\n'.join(lines) + '\n')
    (out / 'false_holds.json').write_text(json.dumps(rows, indent=1) + '\n')
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(6.5, 4.5))
    fixed = [r for r in rows if r['rule'].startswith('kappa')]
    ax.plot([100 * r['false_refusals'] / r['n'] for r in fixed], [100 * r['false_holds'] / r['n'] for r in fixed], 'o-',
            label='one kappa everywhere')
    for r in fixed:
        ax.annotate(r['rule'].split()[1], (100 * r['false_refusals'] / r['n'], 100 * r['false_holds'] / r['n']), fontsize=8,
                    xytext=(3, 3), textcoords='offset points')
    for r in rows:
        if not r['rule'].startswith('kappa'):
            ax.plot(100 * r['false_refusals'] / r['n'], 100 * r['false_holds'] / r['n'], 's', label=f"rule: {r['rule']}")
    ax.axhline(1.0, color='grey', ls=':', label='target: 1 % false holds')
    ax.set_xlabel('false refusals on the test bags (% of rows)')
    ax.set_ylabel('false holds on the test bags (% of rows)')
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / 'false_holds.png', dpi=110)
    print('\n'.join(lines))
    return 0


if __name__ == '__main__':
    sys.exit(main())
