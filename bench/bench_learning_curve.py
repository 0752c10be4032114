"""A learning curve of the MDEs: held-out MAE and false holds against the number of training
transitions, over several training seeds.

    eval "$(./mde env)" && python bench/bench_learning_curve.py \
        --bags runs/bags_p/box_train runs/bags_p/drawer_train \
        --test-bags runs/bags_p/box_test runs/bags_p/drawer_test [--fractions 0.125 0.25 0.5 1] [--seeds 0 1 2] \
        [--keep runs/curve]

For each fraction f the first f of each training bag's episodes (in seed order, so a smaller set is
part of every larger one) are trained on with `./mde train`'s own pipeline (labels, nets, early
stopping on a split of the training data: nothing is chosen on the test bags), once per training
seed, and scored on all the test bags with `./mde train`'s accuracy table. Reported per size: MAE
(weighted by rows), false holds (d_hat < d_max <= d) over all rows and the worst skill and model,
each as the mean over seeds with its min-max. Writes bench/results/learning_curve.md, .json, .png.
"""
from __future__ import annotations

import argparse
import collections
import json
import pathlib
import shutil
import sys
import tempfile
import time

ROOT = pathlib.Path(__file__).resolve().parent.parent
for p in [ROOT, *(ROOT / 'src').iterdir()]:
    sys.path.insert(0, str(p))


def episodes_of(records):
    by: dict[str, list] = collections.OrderedDict()
    for r in records:
        by.setdefault(r.transition.episode_id, []).append(r)
    return by


def subset(records_by_bag, fraction: float):
    out = []
    for records in records_by_bag:
        eps = episodes_of(records)
        keys = list(eps)
        keep = max(1, round(fraction * len(keys)))
        for k in keys[:keep]:
            out += eps[k]
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--bags', nargs='+', required=True)
    ap.add_argument('--test-bags', nargs='+', required=True)
    ap.add_argument('--fractions', nargs='+', type=float, default=[0.125, 0.25, 0.5, 1.0])
    ap.add_argument('--seeds', nargs='+', type=int, default=[0, 1, 2])
    ap.add_argument('--out', default=str(ROOT / 'bench' / 'results'))
    ap.add_argument('--keep', default='', help="a directory to keep the largest size's artifacts in (one per seed, "
                                              "DIR/mde_s<seed>): members for bench_false_holds.py")
    args = ap.parse_args()
    from mde_estimators.network import TrainConfig
    from mde_models.models import MODEL_NAMES, make_model

    from mde_estimators import bags as bagmod
    from mdecli.train import _train
    train_by_bag = [bagmod.read_transitions([b]) for b in args.bags]
    test_records = bagmod.read_transitions(args.test_bags)
    models = list(MODEL_NAMES)
    built = {m: make_model(m) for m in models}
    results = []
    t_all = time.time()
    try:
        with tempfile.TemporaryDirectory() as tmp:
            for f in args.fractions:
                records = subset(train_by_bag, f)
                for seed in args.seeds:
                    out = pathlib.Path(tmp) / f'f{f}_s{seed}'
                    t0 = time.time()
                    rc = _train(records, test_records, args.bags, args.test_bags, str(out), models, built,
                                'learning curve', True, TrainConfig(seed=seed), t0)
                    if rc != 0:
                        raise SystemExit(f'training failed at fraction {f}, seed {seed}')
                    if args.keep and f == max(args.fractions):
                        shutil.copytree(out, pathlib.Path(args.keep) / f'mde_s{seed}', dirs_exist_ok=True)
                    acc = json.loads((out / 'accuracy.json').read_text())
                    rows = acc['rows']
                    n = sum(r['n'] for r in rows)
                    fh = sum(r['false_holds'] for r in rows)
                    mae = sum(r['mae'] * r['n'] for r in rows) / n
                    worst = max(rows, key=lambda r: r['false_hold_rate'])
                    results.append(dict(fraction=f, transitions=len(records), seed=seed, rows=n, false_holds=fh,
                                        false_hold_rate=fh / n, mae=mae,
                                        worst=f"{worst['skill']} / {worst['model']}", worst_rate=worst['false_hold_rate'],
                                        per_row={f"{r['skill']}/{r['model']}": [r['false_holds'], r['n'], r['mae']] for r in rows},
                                        seconds=time.time() - t0))
                    print(f'{len(records)} transitions, seed {seed}: MAE {mae:.4f} m, false holds {fh}/{n} '
                          f'({100 * fh / n:.1f} %), worst {worst["skill"]}/{worst["model"]} '
                          f'{100 * worst["false_hold_rate"]:.0f} % ({time.time() - t0:.0f} s)', flush=True)
    finally:
        for m in built.values():
            m.close()
    by_size: dict[int, list] = collections.OrderedDict()
    for r in results:
        by_size.setdefault(r['transitions'], []).append(r)

    def span(xs, fmt):
        return f'{fmt(sum(xs) / len(xs))} [{fmt(min(xs))}-{fmt(max(xs))}]'
    lines = ['# MDE learning curve', '',
             f'{time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())}; training bags {", ".join(pathlib.Path(b).name for b in args.bags)} '
             f'(the first part of each bag\'s episodes), test bags {", ".join(pathlib.Path(b).name for b in args.test_bags)} '
             f'({len(test_records)} transitions, every skill and model: {results[0]["rows"]} rows); training seeds '
             f'{", ".join(map(str, args.seeds))}; each figure the mean over seeds [min-max]. {time.time() - t_all:.0f} s in all.',
             '', 'Reproduce: `python bench/bench_learning_curve.py --bags ' + ' '.join(args.bags) + ' --test-bags '
             + ' '.join(args.test_bags) + ' --fractions ' + ' '.join(f'{f:g}' for f in args.fractions)
             + ' --seeds ' + ' '.join(map(str, args.seeds)) + f' --out {args.out}`', '',
             '| training transitions | MAE (m) | false holds | false-hold rate | worst skill / model (its rate, by seed) |',
             '|---:|---:|---:|---:|---|']
    for size, rs in by_size.items():
        lines.append(f"| {size} | {span([r['mae'] for r in rs], lambda v: f'{v:.4f}')} | "
                     f"{span([r['false_holds'] for r in rs], lambda v: f'{v:.1f}' if v != int(v) else str(int(v)))} | "
                     f"{span([100 * r['false_hold_rate'] for r in rs], lambda v: f'{v:.1f} %')} | "
                     + '; '.join(f"{r['worst']} {100 * r['worst_rate']:.0f} %" for r in rs) + ' |')
    text = '\n'.join(lines) + '\n'
    out_dir = pathlib.Path(args.out)
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / 'learning_curve.md').write_text(text)
    (out_dir / 'learning_curve.json').write_text(json.dumps(results, indent=1) + '\n')
    try:
        import matplotlib
        matplotlib.use('Agg')
        import matplotlib.pyplot as plt
        fig, axes = plt.subplots(1, 2, figsize=(10, 4))
        sizes = list(by_size)
        for ax, key, label, scale in ((axes[0], 'mae', 'MAE on the test bags (m)', 1.0),
                                      (axes[1], 'false_hold_rate', 'false holds on the test bags (%)', 100.0)):
            mean = [scale * sum(r[key] for r in by_size[s]) / len(by_size[s]) for s in sizes]
            lo = [scale * min(r[key] for r in by_size[s]) for s in sizes]
            hi = [scale * max(r[key] for r in by_size[s]) for s in sizes]
            ax.plot(sizes, mean, 'o-')
            ax.fill_between(sizes, lo, hi, alpha=0.25, label='min-max over training seeds')
            ax.set_xscale('log')
            ax.set_xlabel('training transitions')
            ax.set_ylabel(label)
            ax.grid(True, alpha=0.3)
        axes[1].axhline(1.0, color='r', ls='--', lw=1, label='target 1 %')
        axes[1].legend()
        fig.tight_layout()
        fig.savefig(out_dir / 'learning_curve.png', dpi=110)
    except ImportError:
        pass
    print(text)
    return 0


if __name__ == '__main__':
    sys.exit(main())
