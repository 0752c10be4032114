"""Preconditions with a stated risk, measured: the MDEs as shipped beside their d_hat thresholds
calibrated by `./mde conformal`'s two rules (risk, quantile), on the same held-out test bags.

    python bench/bench_conformal.py --calibration-bags data/bags/box_cal data/bags/drawer_cal \
        --test-bags data/bags/box_test data/bags/drawer_test [--artifact DIR] [--alphas 0.01 0.02 0.05] \
        --out bench/results/conformal

Per rule and alpha, per (skill, model): the test rows, false holds (d_hat' < d_max <= d) with their
95 % Clopper-Pearson interval, false refusals (d_hat' >= d_max > d) and how many good rows hold.
Overall: false holds and refusals over every pair, and the simulator's pick MDE's acceptance of good
picks (the issue's three targets). Nothing is chosen here: the calibration bags fix each threshold,
the test bags only score it.
"""
from __future__ import annotations

import argparse
import json
import os
import pathlib
import sys
import time

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def score(d_hat: np.ndarray, d: np.ndarray, d_max: float) -> dict:
    from mde_estimators.conformal import binomial_interval
    n = int(d.size)
    fh = int(((d_hat < d_max) & (d >= d_max)).sum())
    good = d < d_max
    held_good = int((good & (d_hat < d_max)).sum())
    lo, hi = binomial_interval(fh, n)
    return {'n': n, 'false_holds': fh, 'rate': fh / max(n, 1), 'ci': [lo, hi], 'good': int(good.sum()),
            'good_held': held_good, 'false_refusals': int(good.sum()) - held_good, 'holds': int((d_hat < d_max).sum())}


def rows_to_prove(rate: float, alpha: float, confidence: float) -> int | None:
    """The fewest calibration rows at which a false-hold rate `rate` is proved below alpha
    (Clopper-Pearson); None where rate >= alpha: no number of rows proves it."""
    import math

    from mde_estimators.conformal import binomial_upper
    if rate >= alpha:
        return None
    n = 50
    while n < 10_000_000:
        if binomial_upper(int(math.floor(rate * n)), n, confidence) <= alpha:
            return n
        n = int(n * 1.05) + 1
    return None


def needs(key, d_hat: np.ndarray, d: np.ndarray, d_max: float, alpha: float, confidence: float,
          keep: float = 0.85) -> dict:
    """What a pair would need to hold `keep` of its good rows with false holds proved below alpha:
    the threshold that holds that share of the calibration's good rows, the false-hold rate there,
    and the calibration rows that would prove it (None: the rate is alpha or more, and only a
    better MDE, not more calibration rows, gets there)."""
    good = d < d_max
    if good.sum() < 5:
        return {'skill': key[0], 'model': key[1], 'good': int(good.sum()), 'threshold': None, 'rate': None, 'rows': None}
    t = float(np.quantile(d_hat[good], keep))
    rate = float(np.mean((d_hat < t) & ~good))
    return {'skill': key[0], 'model': key[1], 'good': int(good.sum()), 'threshold': t, 'rate': rate,
            'rows': rows_to_prove(rate, alpha, confidence), 'n': int(d.size)}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--artifact', help='default: the shipped mde_default')
    ap.add_argument('--calibration-bags', nargs='+', required=True)
    ap.add_argument('--test-bags', nargs='+', required=True)
    ap.add_argument('--alphas', nargs='+', type=float, default=[0.01, 0.02, 0.05])
    ap.add_argument('--confidence', type=float, default=0.95)
    ap.add_argument('--out', default=str(ROOT / 'bench' / 'results' / 'conformal'))
    args = ap.parse_args()

    from mde_estimators.conformal import METHODS, calibrate
    from mde_estimators.inference import DeviationEstimator

    from mde_estimators import bags as bagmod
    from mdecli.conformal import labelled, raw_estimates
    t0 = time.time()
    est = DeviationEstimator.load(args.artifact)
    cal_records = bagmod.read_transitions(args.calibration_bags)
    test_records = bagmod.read_transitions(args.test_bags)
    cal, test = labelled(cal_records), labelled(test_records)
    raw_cal, raw_test = raw_estimates(est, cal_records, cal), raw_estimates(est, test_records, test)
    pairs = sorted(k for k in raw_test if k in raw_cal)
    configs: list[tuple[str, float | None]] = [('none', None)] + [(m, a) for a in args.alphas for m in METHODS
                                                                  if m != 'none']
    result: dict = {'artifact': est.hash[:12], 'calibration_bags': [pathlib.Path(b).name for b in args.calibration_bags],
                    'test_bags': [pathlib.Path(b).name for b in args.test_bags], 'confidence': args.confidence,
                    'calibration_transitions': len(cal_records), 'test_transitions': len(test_records), 'configs': []}
    for method, alpha in configs:
        rows = []
        for key in pairs:
            d_max = est.d_max(*key)
            c = calibrate(raw_cal[key], cal[key][1], d_max, alpha=alpha or 0.01, confidence=args.confidence,
                          method=method)
            d_hat = np.maximum(np.maximum(raw_test[key], 0.0) + c.offset, 0.0)
            cal_good = cal[key][1] < d_max
            rows.append({'skill': key[0], 'model': key[1], 'd_max': d_max, **score(d_hat, test[key][1], d_max),
                         'calibration': c.record(), 'cal_good': int(cal_good.sum()),
                         'cal_refused': int((cal_good & (np.maximum(raw_cal[key], 0.0) >= c.threshold)).sum())})
        result['configs'].append({'method': method, 'alpha': alpha, 'rows': rows})
    result['needs'] = [needs(key, np.maximum(raw_cal[key], 0.0), cal[key][1], est.d_max(*key), args.alphas[0],
                             args.confidence) for key in pairs]
    out = pathlib.Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / 'conformal.json').write_text(json.dumps(result, indent=1) + '\n')
    text = markdown(result, args, time.time() - t0)
    (out / 'conformal.md').write_text(text)
    print(text)
    return 0


def markdown(result: dict, args, seconds: float) -> str:
    from mde_estimators.conformal import binomial_interval
    load = ', '.join(f'{v:.2f}' for v in os.getloadavg())
    lines = ['# Preconditions with a stated risk: as shipped and calibrated, on the same test bags', '',
             f'{time.strftime("%Y-%m-%d %H:%M", time.gmtime())} UTC, {os.cpu_count()} cores, load {load}; {seconds:.0f} s. '
             f'MDEs `{result["artifact"]}`. Calibration: {", ".join(result["calibration_bags"])} '
             f'({result["calibration_transitions"]} transitions); test: {", ".join(result["test_bags"])} '
             f'({result["test_transitions"]} transitions). Confidence {100 * result["confidence"]:g} %.',
             f'Reproduce: `python bench/bench_conformal.py --calibration-bags {" ".join(args.calibration_bags)} '
             f'--test-bags {" ".join(args.test_bags)} --alphas {" ".join(f"{a:g}" for a in args.alphas)}`', '',
             'A false hold: d_hat < d_max <= d (the precondition held where the model was off by d_max or more); '
             'a false refusal: d_hat >= d_max > d. Intervals are 95 % Clopper-Pearson.', '',
             '## Over every skill and model', '',
             '| rule | alpha | false holds | 95 % interval | pairs above alpha | worst pair | false refusals of good rows '
             '| simulator pick: good picks held | false refusals on the calibration rows |',
             '|---|---:|---:|---:|---:|---|---:|---:|---:|']
    for cfg in result['configs']:
        rows = cfg['rows']
        fh, n = sum(r['false_holds'] for r in rows), sum(r['n'] for r in rows)
        fr, good = sum(r['false_refusals'] for r in rows), sum(r['good'] for r in rows)
        lo, hi = binomial_interval(fh, n)
        alpha = cfg['alpha']
        above = sum(r['rate'] > alpha for r in rows) if alpha is not None else '-'
        worst = max(rows, key=lambda r: r['rate'])
        sim = next((r for r in rows if (r['skill'], r['model']) == ('pick', 'simulator')), None)
        sim_text = f"{sim['good_held']} of {sim['good']} ({100 * sim['good_held'] / max(sim['good'], 1):.0f} %)" if sim else '-'
        cal_fr, cal_good = sum(r['cal_refused'] for r in rows), sum(r['cal_good'] for r in rows)
        cal_text = f'{cal_fr} of {cal_good} ({100 * cal_fr / max(cal_good, 1):.1f} %)'
        name = 'as shipped' if cfg['method'] == 'none' else cfg['method']
        lines.append(f"| {name} | {'-' if alpha is None else f'{100 * alpha:g} %'} | {fh} of {n} "
                     f"({100 * fh / max(n, 1):.2f} %) | {100 * lo:.2f}-{100 * hi:.2f} % | {above} | "
                     f"{worst['skill']} / {worst['model']} {100 * worst['rate']:.1f} % | {fr} of {good} "
                     f"({100 * fr / max(good, 1):.1f} %) | {sim_text} | {cal_text} |")
    for cfg in result['configs']:
        alpha = cfg['alpha']
        title = 'as shipped (none: the thresholds at d_max, their risk stated)' if cfg['method'] == 'none' else \
            f"{cfg['method']}, alpha {100 * alpha:g} %"
        lines += ['', f'## {title}', '',
                  '| skill | model | test rows | false holds (95 % interval) | good rows held | threshold (m) | '
                  'calibration rows | bound on the calibration rows |', '|---|---|---:|---:|---:|---:|---:|---|']
        for r in cfg['rows']:
            c = r['calibration']
            proved = f"{100 * c['bound']:.2f} %" + ('' if c['certified'] else
                                                    f", unproved: {c['rows_needed'] - c['n']} more rows needed")
            lines.append(f"| {r['skill']} | {r['model']} | {r['n']} | {r['false_holds']} ({100 * r['rate']:.1f} %; "
                         f"{100 * r['ci'][0]:.1f}-{100 * r['ci'][1]:.1f} %) | {r['good_held']} of {r['good']} | "
                         f"{c['threshold']:.4f} | {c['n']} | {proved} |")
    alpha = args.alphas[0]
    lines += ['', f'## What each pair would need for alpha {100 * alpha:g} % with 85 % of its good rows held', '',
              'On the calibration rows: the threshold that holds 85 % of the rows within d_max, the share of all rows '
              'that are false holds there, and the calibration rows that would prove that share below alpha at '
              f'{100 * result["confidence"]:g} % confidence. Where the share is alpha or more, no number of calibration '
              'rows proves it: the MDE must tell these rows apart better (more training data, or features).', '',
              '| skill | model | calibration rows | good rows | threshold (m) | false holds there | rows to prove it |',
              '|---|---|---:|---:|---:|---:|---|']
    for r in result['needs']:
        if r['threshold'] is None:
            lines.append(f"| {r['skill']} | {r['model']} | - | {r['good']} | - | - | too few good rows: a wrong model |")
            continue
        rows = (f"{r['rows']}" if r['rows'] is not None else 'none: the MDE must separate better')
        lines.append(f"| {r['skill']} | {r['model']} | {r['n']} | {r['good']} | {r['threshold']:.4f} | "
                     f"{100 * r['rate']:.2f} % | {rows} |")
    return '\n'.join(lines) + '\n'


if __name__ == '__main__':
    sys.exit(main())
