"""`./mde ensemble --members DIR... --val-bags BAG... --out DIR [--test-bags BAG...]`: MDEs of several
training seeds as one ensemble artifact.

The members are artifact directories `./mde train` wrote from the same bags with different
`--seed`s. Each (skill, model)'s estimate becomes the members' mean plus kappa times their spread
(standard deviation); kappa is chosen per (skill, model) on the validation bags (seeds of the
validation range, never the evaluation's), from a fixed grid, by the rule fixed before looking:
the lowest 3 x false holds + false refusals (a false hold costs three false refusals, as the
training loss weighs an underestimate against an overestimate), the smaller kappa on a tie. With
`--test-bags` the accuracy table of the ensemble on them is written beside it, as `./mde train`
writes its own.
"""
from __future__ import annotations

import json
import pathlib
import sys
import time
from collections.abc import Sequence
from typing import Any

import numpy as np

KAPPA_GRID = (0.0, 0.25, 0.5, 0.75, 1.0, 1.5, 2.0, 3.0)


def member_predictions(members, records, data) -> dict[tuple[str, str], np.ndarray]:
    """Each member's d_hat on each labelled row: (members, rows) per (skill, model)."""
    out = {}
    for key, (idx, _d) in sorted(data.items()):
        skill, model = key
        if not all(key in m._nets for m in members):
            continue
        states = [records[i].transition.state for i in idx]
        calls = [records[i].transition.skill for i in idx]
        tasks = [records[i].transition.task or 'rod_in_box' for i in idx]
        ys = np.empty((len(members), len(idx)))
        for task in set(tasks):
            js = [j for j, t in enumerate(tasks) if t == task]
            for k, m in enumerate(members):
                ys[k, js] = m.predict(model, [states[j] for j in js], [calls[j] for j in js], task)
        out[key] = ys
    return out


def choose_kappa(ys: np.ndarray, d: np.ndarray, d_max: float, grid: Sequence[float] = KAPPA_GRID) -> tuple[float, list[dict]]:
    """The grid's kappa with the lowest 3 x false holds + false refusals on (member estimates `ys`,
    labels `d`); the smaller on a tie. Returns it and every kappa's counts."""
    mean, spread = ys.mean(axis=0), ys.std(axis=0)
    rows = []
    for kappa in grid:
        d_hat = np.maximum(mean + kappa * spread, 0.0)
        fh = int(((d_hat < d_max) & (d >= d_max)).sum())
        fr = int(((d_hat >= d_max) & (d < d_max)).sum())
        rows.append({'kappa': float(kappa), 'false_holds': fh, 'false_refusals': fr, 'score': 3 * fh + fr})
    best = min(rows, key=lambda r: (r['score'], r['kappa']))
    return best['kappa'], rows


def ensemble(members: Sequence[str], val_bags: Sequence[str], out: str, *, test_bags: Sequence[str] = (),
             quiet: bool = False) -> int:
    from mde_estimators.artifacts import save_ensemble
    from mde_estimators.errors import ArtifactError, MdeError
    from mde_estimators.inference import DeviationEstimator
    from mde_models.models import MODEL_NAMES, make_model

    from mde_core import seeds
    from mde_estimators import bags as bagmod

    from .train import _dataset, _label_rows, _markdown, _plot, accuracy
    t0 = time.time()
    if len(members) < 2:
        print(f'mde ensemble: --members takes at least 2 artifact directories, got {len(members)}', file=sys.stderr)
        return 2
    try:
        loaded = [DeviationEstimator.load(m) for m in members]
    except ArtifactError as exc:
        print(f'mde ensemble: {exc}', file=sys.stderr)
        return 2
    try:
        val_records = bagmod.read_transitions(val_bags)
        test_records = bagmod.read_transitions(test_bags) if test_bags else []
    except bagmod.BagError as exc:
        print(f'mde ensemble: {exc}', file=sys.stderr)
        return 2
    ranges = seeds.seed_ranges(r.transition.episode_id for r in val_records)
    if 'evaluation' in ranges:
        print(f"mde ensemble: the validation bags hold episodes of ./mde eval's seeds {ranges['evaluation']}: "
              'choices are made on validation seeds only (src/mde_core/mde_core/config/seeds.yaml)', file=sys.stderr)
        return 2
    built = {m: make_model(m) for m in MODEL_NAMES}
    try:
        val_rows = _label_rows(val_records, MODEL_NAMES, built, None, truth=False)
        test_rows = _label_rows(test_records, MODEL_NAMES, built, None, truth=False) if test_records else []
    finally:
        for m in built.values():
            m.close()
    val_data = _dataset(val_records, val_rows)[0]
    preds = member_predictions(loaded, val_records, val_data)
    kappas: dict[tuple[str, str], float] = {}
    table: list[dict[str, Any]] = []
    for key, ys in preds.items():
        d = val_data[key][1]
        d_max = loaded[0].d_max(*key)
        kappa, rows = choose_kappa(ys, d, d_max)
        kappas[key] = kappa
        plain = rows[0]
        chosen = next(r for r in rows if r['kappa'] == kappa)
        table.append({'skill': key[0], 'model': key[1], 'n': int(len(d)), 'kappa': kappa, 'plain': plain,
                      'chosen': chosen, 'grid': rows})
    try:
        outdir = save_ensemble(out, members, kappas, chosen_on={
            'kappa_grid': list(KAPPA_GRID), 'kappa_rule': 'lowest 3 x false holds + false refusals on the validation bags',
            'validation_bags': [pathlib.Path(b).name for b in val_bags], 'validation_bags_sha256': bagmod.bag_hash(val_bags),
            'validation_seed_ranges': ranges})
        est = DeviationEstimator.load(outdir)
    except (MdeError, ArtifactError) as exc:
        print(f'mde ensemble: {exc}', file=sys.stderr)
        return 2
    lines = [f'# MDE ensemble of {len(members)} training seeds: kappa chosen on the validation bags', '',
             f'Validation bags: {", ".join(pathlib.Path(b).name for b in val_bags)} ({len(val_records)} transitions, '
             f'seed ranges {ranges}). d_hat = mean + kappa x std over the members; kappa from {list(KAPPA_GRID)} by the '
             'lowest 3 x false holds + false refusals.', '',
             '| skill | model | n | kappa | false holds, mean of members | false refusals, mean | '
             'false holds, chosen | false refusals, chosen |', '|---|---|---:|---:|---:|---:|---:|---:|']
    for r in table:
        lines.append(f"| {r['skill']} | {r['model']} | {r['n']} | {r['kappa']:g} | {r['plain']['false_holds']} | "
                     f"{r['plain']['false_refusals']} | {r['chosen']['false_holds']} | {r['chosen']['false_refusals']} |")
    text = '\n'.join(lines) + '\n'
    (outdir / 'ensemble.md').write_text(text)
    (outdir / 'ensemble.json').write_text(json.dumps(table, indent=1) + '\n')
    if test_records:
        test_data = _dataset(test_records, test_rows)[0]
        dm = {k: est.d_max(*k) for k in test_data if k in est._nets}
        rows = accuracy(est, test_records, test_data, dm)
        note = (f'test set: the bags {", ".join(pathlib.Path(b).name for b in test_bags)}; the ensemble {est.hash[:12]} of '
                f'{len(members)} members, kappas chosen on the validation bags')
        (outdir / 'accuracy.md').write_text(_markdown(rows, {}, note))
        (outdir / 'accuracy.json').write_text(json.dumps({'rows': rows, 'note': note}, indent=1) + '\n')
        _plot(rows, outdir / 'accuracy.png')
    if not quiet:
        print(text)
    print(f'mde ensemble: {len(kappas)} ensembles of {len(members)} into {outdir} in {time.time() - t0:.0f} s '
          f'(artifacts {est.hash[:12]})')
    return 0


def main(args) -> int:
    return ensemble(args.members, args.val_bags, args.out, test_bags=args.test_bags or ())
