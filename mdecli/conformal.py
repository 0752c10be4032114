"""`./mde conformal --artifact DIR --calibration-bags BAG... --out DIR [--alpha A] [--confidence C]
[--method risk|quantile] [--test-bags BAG...]`: preconditions with a stated risk.

Per (skill, model), the d_hat threshold below which the precondition holds is calibrated on bags of
the calibration seed range (config/seeds.yaml) so that P(d >= d_max and it holds) <= alpha with
the stated confidence (mde_estimators.conformal). The artifact is copied to --out with the
weights unchanged and each pair's calibration in metadata.json (`estimators[].precondition`,
`precondition_calibration`): the MDE service and the planner then serve the calibrated d_hat.
`preconditions.md` says, per pair, the threshold, the calibration rows and the bound, and where a
pair has too few rows, how many it would need. With --test-bags, `accuracy.md` reports the
realized false holds beside alpha with their binomial confidence interval.
"""
from __future__ import annotations

import json
import pathlib
import shutil
import sys
import time
from collections.abc import Sequence

import numpy as np


def raw_estimates(est, records, data) -> dict[tuple[str, str], np.ndarray]:
    """The estimator's own d_hat (no calibration) on each labelled row, per (skill, model)."""
    from .train import estimates
    saved, est.offsets = est.offsets, {}
    try:
        return {key: estimates(est, records, idx, key[1]) for key, (idx, _d) in sorted(data.items()) if key in est._nets}
    finally:
        est.offsets = saved


def labelled(records) -> dict:
    """(row indices, d) per (skill, model) of these transitions, labels from their perceived states."""
    from mde_models.models import MODEL_NAMES, make_model

    from .train import _dataset, _label_rows
    built = {m: make_model(m) for m in MODEL_NAMES}
    try:
        rows = _label_rows(records, MODEL_NAMES, built, None, truth=False)
    finally:
        for m in built.values():
            m.close()
    return _dataset(records, rows)[0]


def conformal(artifact: str | None, calibration_bags: Sequence[str], out: str, *, alpha: float = 0.01,
              confidence: float = 0.95, method: str = 'risk', test_bags: Sequence[str] = ()) -> int:
    from mde_estimators.artifacts import METADATA_FILE, default_artifact_dir
    from mde_estimators.conformal import METHODS, calibrate
    from mde_estimators.errors import ArtifactError
    from mde_estimators.inference import DeviationEstimator

    from mde_core import seeds
    from mde_estimators import bags as bagmod

    from .train import _markdown, _plot, accuracy
    t0 = time.time()
    if method not in METHODS:
        print(f'mde conformal: --method {method!r}: one of {", ".join(METHODS)}', file=sys.stderr)
        return 2
    if not (0.0 < alpha < 0.5 and 0.5 <= confidence < 1.0):
        print(f'mde conformal: --alpha must lie in (0, 0.5) and --confidence in [0.5, 1), got {alpha} and {confidence}',
              file=sys.stderr)
        return 2
    src = pathlib.Path(artifact) if artifact else default_artifact_dir()
    dst = pathlib.Path(out)
    try:
        est = DeviationEstimator.load(src)
        cal_records = bagmod.read_transitions(calibration_bags)
        test_records = bagmod.read_transitions(test_bags) if test_bags else []
    except (ArtifactError, bagmod.BagError) as exc:
        print(f'mde conformal: {exc}', file=sys.stderr)
        return 2
    ranges = seeds.seed_ranges(r.transition.episode_id for r in cal_records)
    wrong = sorted(set(ranges) - {'calibration'})
    if wrong:
        print(f'mde conformal: the calibration bags hold episodes of the {", ".join(wrong)} seed range(s) '
              f'{[ranges[w] for w in wrong]}: calibration takes its own split, the calibration range '
              f'{list(seeds.ranges()["calibration"])} (src/mde_core/mde_core/config/seeds.yaml)', file=sys.stderr)
        return 2
    cal_data = labelled(cal_records)
    raw = raw_estimates(est, cal_records, cal_data)
    results = {}
    for key, d_hat in raw.items():
        results[key] = calibrate(d_hat, cal_data[key][1], est.d_max(*key), alpha=alpha, confidence=confidence,
                                 method=method)
    if dst.resolve() != src.resolve():
        if dst.exists() and any(dst.iterdir()):
            print(f'mde conformal: {dst} exists and is not empty: give a new directory (or the artifact itself)',
                  file=sys.stderr)
            return 2
        shutil.copytree(src, dst, dirs_exist_ok=True)
    meta = json.loads((dst / METADATA_FILE).read_text())
    for e in meta['estimators']:
        c = results.get((e['skill'], e['model']))
        if c is not None:
            e['precondition'] = c.record()
        else:
            e.pop('precondition', None)
    meta['precondition_calibration'] = {
        'rule': ("per (skill, model): the largest threshold t on d_hat whose false holds on the calibration rows keep "
                 "Clopper-Pearson's upper bound <= alpha (fixed-sequence testing, most cautious first), at most d_max"
                 if method == 'risk' else
                 'per (skill, model): split conformal quantile q of d - d_hat; holds where d_hat + q < d_max (at most d_max)'
                 if method == 'quantile' else
                 'per (skill, model): the thresholds as the networks give them (d_max), their risk stated'),
        'method': method, 'alpha': alpha, 'confidence': confidence,
        'calibration_bags': [pathlib.Path(b).name for b in calibration_bags],
        'calibration_bags_sha256': bagmod.bag_hash(calibration_bags),
        'calibration_transitions': len(cal_records), 'calibration_seed_ranges': ranges,
        'applied_as': "d_hat' = max(d_hat, 0) + offset, offset = d_max - t"}
    (dst / METADATA_FILE).write_text(json.dumps(meta, indent=1) + '\n')
    calibrated = DeviationEstimator.load(dst)
    text = report(results, alpha, confidence, method, calibration_bags, len(cal_records), ranges)
    (dst / 'preconditions.md').write_text(text)
    (dst / 'preconditions.json').write_text(json.dumps(
        [{'skill': k[0], 'model': k[1], **c.record()} for k, c in sorted(results.items())], indent=1) + '\n')
    print(text)
    if test_records:
        test_data = labelled(test_records)
        dm = {k: calibrated.d_max(*k) for k in test_data if k in calibrated._nets}
        rows = accuracy(calibrated, test_records, test_data, dm)
        how = (f'with preconditions calibrated ({method}) for alpha {alpha:g} at {100 * confidence:g} % confidence'
               if method != 'none' else
               f'with the thresholds at d_max, their risk stated at {100 * confidence:g} % confidence (preconditions.md)')
        # the artifact's own weights (its tasks/<task>/ MDEs, if any, answer other bags and keep their own report)
        note = (f'test set: the bags {", ".join(pathlib.Path(b).name for b in test_bags)}; the MDEs '
                f'{calibrated.metadata["weights_sha256"][:12]} '
                f'{how} on {", ".join(pathlib.Path(b).name for b in calibration_bags)}')
        extra = {'alpha': alpha} if method != 'none' else {}
        table = _markdown(rows, extra, note)
        (dst / 'accuracy.md').write_text(table)
        (dst / 'accuracy.json').write_text(json.dumps({'rows': rows, 'note': note, 'alpha': alpha}, indent=1) + '\n')
        _plot(rows, dst / 'accuracy.png')
        print(table)
    print(f'mde conformal: {len(results)} preconditions {"stated" if method == "none" else "calibrated"} into {dst} '
          f'in {time.time() - t0:.0f} s')
    return 0


def report(results, alpha: float, confidence: float, method: str, bags: Sequence[str], n_transitions: int,
           ranges: dict) -> str:
    from mde_estimators.conformal import rows_needed
    need = rows_needed(alpha, confidence)
    title = (f'# Preconditions with a stated risk: alpha {100 * alpha:g} %, {100 * confidence:g} % confidence ({method})'
             if method != 'none' else
             f"# The preconditions' risk, stated: the thresholds at d_max, {100 * confidence:g} % confidence")
    lines = [title, '',
             f'Calibration bags: {", ".join(pathlib.Path(b).name for b in bags)} ({n_transitions} transitions, seed ranges '
             f'{ranges}). A pair holds where its raw d_hat < the threshold; the bound is the upper '
             f'{100 * confidence:g} % confidence bound on P(d >= d_max and it holds) on these rows. A pair needs at '
             f'least {need} calibration rows before any threshold can be proved; with fewer it never holds.', '',
             '| skill | model | d_max (m) | rows | threshold (m) | offset (m) | holds | false holds | bound | '
             'at d_max: false holds, bound | proved |',
             '|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---|']
    for (skill, model), c in sorted(results.items()):
        proved = ('stated, not calibrated' if method == 'none' else 'yes' if c.certified
                  else f'no: {c.rows_needed - c.n} more rows needed')
        lines.append(f'| {skill} | {model} | {c.d_max:.2f} | {c.n} | {c.threshold:.4f} | {c.offset:+.4f} | '
                     f'{c.holds} ({100 * c.holds / max(c.n, 1):.0f}%) | {c.false_holds} | {100 * c.bound:.2f}% | '
                     f'{c.as_given_false_holds}, {100 * c.as_given_bound:.2f}% | {proved} |')
    return '\n'.join(lines) + '\n'


def main(args) -> int:
    return conformal(args.artifact, args.calibration_bags, args.out, alpha=args.alpha, confidence=args.confidence,
                     method=args.method, test_bags=args.test_bags or ())
