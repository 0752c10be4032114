"""`./mde train --bags DIR... --out DIR [--test-bags DIR...]`: train the MDEs from bags.

1. read every transition of the bags (`mde_estimators.bags`; `--repair` first rewrites bags whose
   recorder was killed);
2. for every transition and model: the model's prediction from the recorded (perceived) state,
   batched through the model's `predict`, and the label d(s', M(s, a)); where the bag holds the
   emulator's true states, the same from the true states;
3. one MLP per skill and model (`mde_estimators.network`), on executed transitions the model could predict
   with d < 0.5 m;
4. the artifacts (weights.safetensors, metadata.json) and, on the test bags (a different
   collection run), the accuracy table: accuracy.md, accuracy.json and accuracy.png beside them.

Without `--test-bags`, a fifth of the episodes (by episode id) is held out as the test set, and
the table says so.
"""
from __future__ import annotations

import hashlib
import json
import pathlib
import sys
import time
from collections.abc import Sequence

import numpy as np


def _label_rows(records, models, built, bar, *, truth: bool):
    """Labels of every (record, model); with `truth`, from the emulator's true states, for the
    records that hold them (their indices stay those of `records`)."""
    from mde_core.world import Transition
    from mde_estimators.labels import label_transitions
    if not truth:
        return label_transitions([r.transition for r in records], models, built=built,
                                 progress=bar.update if bar else None)
    keep = [i for i, r in enumerate(records) if r.true_state is not None and r.true_next_state is not None]
    trs = [Transition(records[i].true_state, records[i].transition.skill, records[i].true_next_state,
                      task=records[i].transition.task) for i in keep]
    rows = label_transitions(trs, models, built=built, progress=bar.update if bar else None)
    for r in rows:
        r['index'] = keep[r['index']]
    return rows


def _dataset(records, rows, *, keep_failed: bool = True):
    """{(skill, model): (record indices, d)} of executed transitions the model predicted, d < cutoff.

    A skill that ran and failed on the arm (a rod lost from the fingers in transit, a grasp that
    closed on nothing) is kept: what it left is an outcome like any other, and the model that
    predicted success is off by d. These are the transitions an MDE exists to refuse (the paper's
    end grasps "drop the rod during transport"); leaving them out hides the commonest model error
    from training and from every accuracy figure. `keep_failed=False` (`./mde train --drop-failed`)
    leaves them out, as this project's artifacts up to `mde_default`'s 4b559a2e64ae were trained.
    The authors' own rule, d >= LABEL_CUTOFF dropped, applies either way."""
    from mde_estimators.labels import LABEL_CUTOFF
    data: dict = {}
    dropped: dict = {}
    na: dict = {}
    for r in rows:
        key = (r['skill'], r['model'])
        rec = records[r['index']]
        if not keep_failed and not rec.transition.skill_succeeded:
            continue
        if not r['applicable']:
            na[key] = na.get(key, 0) + 1
            continue
        if not r['d'] < LABEL_CUTOFF:
            dropped[key] = dropped.get(key, 0) + 1
            continue
        data.setdefault(key, ([], []))
        data[key][0].append(r['index'])
        data[key][1].append(r['d'])
    return {k: (np.asarray(v[0]), np.asarray(v[1])) for k, v in data.items()}, dropped, na


def _features_for(records, idx, skill):
    from mde_estimators.features import features
    by_task: dict = {}
    for j, i in enumerate(idx):
        by_task.setdefault(records[i].transition.task or 'rod_in_box', []).append(j)
    n_feat = None
    out = None
    for task, js in by_task.items():
        f = features([records[idx[j]].transition.state for j in js], [records[idx[j]].transition.skill for j in js], task)
        _, x = f[skill]
        if out is None:
            n_feat = x.shape[1]
            out = np.empty((len(idx), n_feat))
        out[js] = x
    return out


def _grasp_frac(state, call) -> float:
    from mde_core.geometry import rod_offset
    rod = state.object(call.target)
    along, _ = rod_offset(rod.position, rod.quaternion, [call.params[0], call.params[1], 0.0], planar=True)
    return abs(along) / (rod.size[0] / 2.0)


def estimates(estimator, records, idx, model: str) -> np.ndarray:
    """The estimator's d_hat for `model` on the transitions records[i] for i in idx, task by task."""
    x_states = [records[i].transition.state for i in idx]
    x_calls = [records[i].transition.skill for i in idx]
    tasks = [records[i].transition.task or 'rod_in_box' for i in idx]
    d_hat = np.empty(len(idx))
    for task in set(tasks):
        js = [j for j, t in enumerate(tasks) if t == task]
        d_hat[js] = estimator.predict(model, [x_states[j] for j in js], [x_calls[j] for j in js], task)
    return d_hat


def accuracy(estimator, records, data, d_max, truth_data=None) -> list[dict]:
    """The paper's Table 1 per skill and model on the given labelled set."""
    rows = []
    for (skill, model), (idx, d) in sorted(data.items()):
        if (skill, model) not in estimator._nets:
            continue
        d_hat = estimates(estimator, records, idx, model)
        dm = d_max[(skill, model)]
        under = d_hat < d
        false_hold = (d_hat < dm) & (d >= dm)
        row = {'skill': skill, 'model': model, 'n': int(len(d)), 'd_max': dm,
               'mae': float(np.mean(np.abs(d_hat - d))), 'mean_d': float(np.mean(d)), 'std_d': float(np.std(d)),
               'mean_d_hat': float(np.mean(d_hat)),
               'underestimates': float(np.mean(under)), 'false_holds': int(false_hold.sum()),
               'false_hold_rate': float(np.mean(false_hold)), 'holds': int((d_hat < dm).sum()),
               'true_holds': int((d < dm).sum()),
               'd': d.tolist(), 'd_hat': d_hat.tolist()}
        if truth_data is not None and (skill, model) in truth_data:
            tidx, td = truth_data[(skill, model)]
            pos = {i: k for k, i in enumerate(idx)}
            common = [(pos[i], dv) for i, dv in zip(tidx, td) if i in pos]
            if common:
                k = np.array([c[0] for c in common])
                dt = np.array([c[1] for c in common])
                row.update({'n_true': int(len(k)), 'mae_true': float(np.mean(np.abs(d_hat[k] - dt))),
                            'mae_perceived_same': float(np.mean(np.abs(d_hat[k] - d[k]))),
                            'mean_d_perceived_same': float(np.mean(d[k])),
                            'false_holds_perceived_same': int(((d_hat[k] < dm) & (d[k] >= dm)).sum()),
                            'label_gap_mean': float(np.mean(np.abs(d[k] - dt))),
                            'mean_d_true': float(np.mean(dt)), 'std_d_true': float(np.std(dt)),
                            'underestimates_true': float(np.mean(d_hat[k] < dt)),
                            'false_holds_true': int(((d_hat[k] < dm) & (dt >= dm)).sum())})
        rows.append(row)
    return rows


def end_vs_centre(estimator, records) -> dict:
    """Held-out lift_and_drops after an end grasp against those after a centre grasp: in what
    fraction of (end, centre) pairs the Pick & Place MDE predicts more deviation for the end one."""
    by_ep = {(r.transition.episode_id, r.transition.step): r for r in records}
    groups: dict[str, list[float]] = {'end': [], 'centre': []}
    for r in records:
        t = r.transition
        if t.skill.skill != 'lift_and_drop' or not t.skill_succeeded:
            continue
        prev = by_ep.get((t.episode_id, t.step - 1))
        if prev is None or prev.transition.skill.skill != 'pick':
            continue
        frac = _grasp_frac(prev.transition.state, prev.transition.skill)
        kind = 'end' if frac > 0.75 else 'centre' if frac < 0.25 else None
        if kind is None:
            continue
        groups[kind].append(float(estimator.predict('analytical_pick_place', [t.state], [t.skill], t.task or 'rod_in_box')[0]))
    e, c = np.array(groups['end']), np.array(groups['centre'])
    frac = float(np.mean(e[:, None] > c[None, :])) if len(e) and len(c) else float('nan')
    return {'n_end': len(e), 'n_centre': len(c), 'fraction_end_higher': frac,
            'mean_d_hat_end': float(e.mean()) if len(e) else float('nan'),
            'mean_d_hat_centre': float(c.mean()) if len(c) else float('nan')}


def _markdown(rows, extra: dict, title_note: str) -> str:
    from mde_estimators.conformal import binomial_interval, binomial_upper
    alpha = extra.get('alpha')
    lines = ['| skill | model | n | d_max (m) | MAE of d_hat (m) | mean d (m) | std d (m) | mean d_hat (m) | '
             'underestimates | false "holds" (d_hat < d_max <= d), 95 % interval | d_hat >= d_max | '
             'good rows held (d < d_max) |' + (' within alpha (95 % upper bound) |' if alpha is not None else ''),
             '|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|' + ('---|' if alpha is not None else '')]
    total = {'n': 0, 'fh': 0, 'fr': 0, 'good': 0}
    for r in rows:
        lo, hi = binomial_interval(r['false_holds'], r['n'])
        d, d_hat, dm = np.asarray(r['d']), np.asarray(r['d_hat']), r['d_max']
        good = int((d < dm).sum())
        held = int(((d < dm) & (d_hat < dm)).sum())
        total['n'] += r['n']
        total['fh'] += r['false_holds']
        total['fr'] += good - held
        total['good'] += good
        line = (f"| {r['skill']} | {r['model']} | {r['n']} | {r['d_max']:.2f} | {r['mae']:.4f} | {r['mean_d']:.4f} | "
                f"{r['std_d']:.4f} | {r['mean_d_hat']:.4f} | {100 * r['underestimates']:.0f}% | "
                f"{r['false_holds']} of {r['n']} ({100 * r['false_hold_rate']:.1f}%; {100 * lo:.1f}-{100 * hi:.1f}%) | "
                f"{100 * (1 - r['holds'] / max(r['n'], 1)):.0f}% | {held} of {good} ({100 * held / max(good, 1):.0f}%) |")
        if alpha is not None:
            up = binomial_upper(r['false_holds'], r['n'])
            line += (f" {'yes' if r['false_hold_rate'] <= alpha else 'NO'} ({100 * up:.1f}%) |")
        lines.append(line)
    if rows:
        lo, hi = binomial_interval(total['fh'], total['n'])
        lines += ['', f"Over every skill and model: false holds {total['fh']} of {total['n']} rows "
                      f"({100 * total['fh'] / max(total['n'], 1):.1f}%, 95 % interval {100 * lo:.1f}-{100 * hi:.1f}%); "
                      f"false refusals {total['fr']} of {total['good']} good rows ({100 * total['fr'] / max(total['good'], 1):.1f}%)"
                      + (f'; alpha {100 * alpha:g}% per pair.' if alpha is not None else '.')]
    ev = extra.get('end_vs_centre', {})
    out = ['# MDE accuracy on the held-out collection', '', title_note, '', *lines, '']
    truth = [r for r in rows if 'mae_true' in r]
    if truth:
        out += ['Labels from perceived and from true states, on the test transitions that carry the emulator\'s '
                'true states (d_hat from the perceived state in both; |label gap|: mean |d_perceived - d_true|):', '',
                '| skill | model | n | MAE, perceived labels (m) | MAE, true labels (m) | mean d perceived (m) | '
                'mean d true (m) | mean label gap (m) | false "holds" perceived | false "holds" true |',
                '|---|---|---:|---:|---:|---:|---:|---:|---:|---:|']
        for r in truth:
            out.append(f"| {r['skill']} | {r['model']} | {r['n_true']} | {r['mae_perceived_same']:.4f} | {r['mae_true']:.4f} | "
                       f"{r['mean_d_perceived_same']:.4f} | {r['mean_d_true']:.4f} | {r['label_gap_mean']:.4f} | "
                       f"{r['false_holds_perceived_same']} | {r['false_holds_true']} |")
        out.append('')
    if ev:
        out += [f"lift_and_drop after an end grasp vs after a centre grasp (Analytical (Pick & Place) MDE): "
                f"{ev['n_end']} end, {ev['n_centre']} centre transitions; the end one gets the higher d_hat in "
                f"{100 * ev['fraction_end_higher']:.0f}% of the pairs (mean d_hat {ev['mean_d_hat_end']:.3f} vs "
                f"{ev['mean_d_hat_centre']:.3f} m).", '']
    return '\n'.join(out)


def _plot(rows, path: pathlib.Path) -> None:
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    skills = sorted({r['skill'] for r in rows})
    models = sorted({r['model'] for r in rows})
    fig, axes = plt.subplots(len(skills), len(models), figsize=(4 * len(models), 3.6 * len(skills)), squeeze=False)
    for i, s in enumerate(skills):
        for j, m in enumerate(models):
            ax = axes[i][j]
            r = next((r for r in rows if r['skill'] == s and r['model'] == m), None)
            ax.set_title(f'{s} / {m}', fontsize=9)
            if r is None:
                ax.axis('off')
                continue
            d, dh = np.array(r['d']), np.array(r['d_hat'])
            hi = max(float(d.max()), float(dh.max()), r['d_max']) * 1.05
            ax.scatter(d, dh, s=6, alpha=0.6)
            ax.plot([0, hi], [0, hi], 'k-', lw=0.6)
            ax.axhline(r['d_max'], color='r', lw=0.6, ls='--')
            ax.axvline(r['d_max'], color='r', lw=0.6, ls='--')
            ax.set_xlim(0, hi)
            ax.set_ylim(0, hi)
            ax.set_xlabel('d (m)', fontsize=8)
            ax.set_ylabel('d_hat (m)', fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=80)
    plt.close(fig)


def _split_by_episode(records, fraction: float = 0.2):
    eps = sorted({r.transition.episode_id for r in records})
    test = {e for e in eps if int(hashlib.sha256(e.encode()).hexdigest(), 16) % 100 < fraction * 100}
    return [r for r in records if r.transition.episode_id not in test], [r for r in records if r.transition.episode_id in test]


def tasks_problem(records) -> str:
    """'' when every transition names a task this version knows and its states hold that task's
    container (the box, the drawer); otherwise which bag is wrong and how. Transitions without a
    task name are rod_in_box (the first bags)."""
    from collections import Counter

    from mde_core.tasks import TASK_NAMES, load_task
    container = {name: load_task(name).container for name in TASK_NAMES}
    unknown: Counter = Counter()
    mismatched: Counter = Counter()
    for r in records:
        task = r.transition.task or 'rod_in_box'
        if task not in TASK_NAMES:
            unknown[(r.bag, task)] += 1
        elif r.transition.state.get(container[task]) is None:
            mismatched[(r.bag, task)] += 1
    if unknown:
        (bag, task), n = next(iter(unknown.items()))
        more = f' (and {len(unknown) - 1} more bag/task pairs)' if len(unknown) > 1 else ''
        return (f'{bag}: {n} transitions of the task {task!r}, which this version does not know '
                f'(known: {", ".join(TASK_NAMES)}){more}: leave the bag out or add the task')
    if mismatched:
        (bag, task), n = next(iter(mismatched.items()))
        return (f'{bag}: {n} transitions say {task} but their states hold no {container[task]}: '
                'the bag mixes up its tasks; leave it out')
    return ''


def train(bags: Sequence[str], out: str, *, test_bags: Sequence[str] = (), repair: bool = False,
          models: Sequence[str] | None = None, quiet: bool = False, config=None, init: str | None = None,
          keep_failed: bool = True) -> int:
    from mde_models.models import MODEL_NAMES, make_model

    from mde_estimators import bags as bagmod
    t0 = time.time()
    models = list(models or MODEL_NAMES)
    # a directory of bags (one per arm) stands for the bags in it
    bags, test_bags = [str(b) for b in bagmod.bag_paths(bags)], [str(b) for b in bagmod.bag_paths(test_bags)]
    all_paths = [*bags, *test_bags]
    if repair:
        for p in all_paths:
            if bagmod.is_unclosed(p):
                kept = bagmod.repair_bag(p)
                print(f'mde train: repaired {p} ({kept} messages kept)')
    try:
        train_records = bagmod.read_transitions(bags)
        test_records = bagmod.read_transitions(test_bags) if test_bags else []
    except bagmod.BagError as exc:
        print(f'mde train: {exc}', file=sys.stderr)
        return 2
    problem = tasks_problem([*train_records, *test_records])
    if problem:
        print(f'mde train: {problem}', file=sys.stderr)
        return 2
    note = f'test set: the bags {", ".join(str(b) for b in test_bags)} (a separate collection run)'
    if not test_bags:
        train_records, test_records = _split_by_episode(train_records)
        note = 'test set: a fifth of the episodes of the training bags, held out by episode id (no --test-bags given)'
    start = None
    if init:
        from mde_estimators.errors import ArtifactError
        from mde_estimators.inference import DeviationEstimator
        try:
            start = DeviationEstimator.load(init)
        except ArtifactError as exc:
            print(f'mde train: --init {init}: {exc}', file=sys.stderr)
            return 2
        if start.metadata.get('ensemble'):
            print(f'mde train: --init {init}: an ensemble (./mde ensemble); refine each of its members '
                  f'({", ".join(m["directory"] for m in start.metadata["ensemble"].get("members", []))}) and ensemble them again',
                  file=sys.stderr)
            return 2
    built = {m: make_model(m) for m in models}
    try:
        return _train(train_records, test_records, bags, test_bags, out, models, built, note, quiet, config, t0, start,
                      keep_failed=keep_failed)
    finally:
        for m in built.values():
            m.close()   # the simulator's worker processes, which otherwise die noisily at exit


def _refined_or_new(skill, model, x, d, cfg, start):
    """train_net from scratch, or refining `start`'s MDE of (skill, model) where it has one."""
    from mde_estimators.network import train_net
    given = start._nets.get((skill, model)) if start is not None else None
    return train_net(skill, model, x, d, cfg, init=given)


def _carried_over(start, skill, model):
    """`start`'s MDE of (skill, model) as it is (the new bags have too little for it)."""
    import copy

    from mde_estimators.network import TrainedNet
    given = start._nets[(skill, model)]
    entry: dict = next((e for e in start.metadata.get('estimators', []) if (e['skill'], e['model']) == (skill, model)), {})
    return TrainedNet(skill, model, copy.deepcopy(given.net), given.x_mean, given.x_std, given.y_mean, given.y_std,
                      int(entry.get('n_train', 0)), int(entry.get('n_val', 0)), 0, float(entry.get('val_loss', float('nan'))))


def _train(train_records, test_records, bags, test_bags, out, models, built, note, quiet, config, t0, start=None, *,
           keep_failed: bool = True) -> int:
    from mde_estimators.artifacts import save_artifacts
    from mde_estimators.errors import ArtifactError
    from mde_estimators.inference import DeviationEstimator
    from mde_estimators.network import TrainConfig
    from tqdm import tqdm

    from mde_core import seeds
    from mde_estimators import bags as bagmod
    n_true_test = sum(r.true_state is not None for r in test_records)
    has_truth = n_true_test > 0
    n_label = (len(train_records) + len(test_records) + n_true_test) * len(models)
    bar = tqdm(total=n_label, desc='labels', unit='pred', disable=quiet)
    rows_train = _label_rows(train_records, models, built, bar, truth=False)
    rows_test = _label_rows(test_records, models, built, bar, truth=False)
    truth_test = _label_rows(test_records, models, built, bar, truth=True) if has_truth else None
    bar.close()
    data, dropped, na = _dataset(train_records, rows_train, keep_failed=keep_failed)
    # the test rows keep every executed transition whatever the training did: the figures are the truth
    test_data, _, _ = _dataset(test_records, rows_test)
    test_truth = _dataset(test_records, truth_test)[0] if truth_test is not None else None
    cfg = config or TrainConfig()
    nets = []
    bar = tqdm(total=len(data), desc='training', unit='net', disable=quiet)
    for (skill, model), (idx, d) in sorted(data.items()):
        if len(d) < 10:
            if start is not None and (skill, model) in start._nets:
                print(f'mde train: {skill}/{model}: only {len(d)} new samples, the given MDE kept as it is', file=sys.stderr)
                nets.append(_carried_over(start, skill, model))
            else:
                print(f'mde train: {skill}/{model}: only {len(d)} samples, no MDE', file=sys.stderr)
            bar.update()
            continue
        x = _features_for(train_records, idx, skill)
        nets.append(_refined_or_new(skill, model, x, d, cfg, start))
        bar.update()
    bar.close()
    if start is not None:   # the given MDEs the new bags have nothing for at all
        have = {(n.skill, n.model) for n in nets}
        nets += [_carried_over(start, s, m) for (s, m) in sorted(start._nets) if (s, m) not in have and m in models]
    if not nets:
        print('mde train: no (skill, model) has enough samples to train on', file=sys.stderr)
        return 2
    counts: dict[str, int] = {}
    failed: dict[str, int] = {}
    for r in train_records:
        if r.transition.skill_succeeded:
            counts[r.transition.skill.skill] = counts.get(r.transition.skill.skill, 0) + 1
        else:
            failed[r.transition.skill.skill] = failed.get(r.transition.skill.skill, 0) + 1
    data_meta = {'bags': [pathlib.Path(b).name for b in bags], 'bags_sha256': bagmod.bag_hash(bags),
                 'test_bags': [pathlib.Path(b).name for b in test_bags],
                 'test_bags_sha256': bagmod.bag_hash(test_bags) if test_bags else '',
                 'transitions': len(train_records), 'executed_per_skill': counts,
                 # skills that ran and failed on the arm, per skill, and whether they were trained on
                 'failed_per_skill': failed,
                 'failed_executions': 'kept: labelled with the outcome they left' if keep_failed else
                                      'dropped (./mde train --drop-failed)',
                 'dropped_d_ge_cutoff': {f'{k[0]}/{k[1]}': v for k, v in dropped.items()},
                 'not_applicable': {f'{k[0]}/{k[1]}': v for k, v in na.items()},
                 'labels_from': 'perceived states (the recorded state and next_state)',
                 'train_transitions_with_true_states': sum(r.true_state is not None for r in train_records),
                 # steps the planner executed whose observed d exceeded the MDE's d_hat when planned
                 'train_transitions_mde_underestimated': sum(bool(r.mde_underestimated) for r in train_records),
                 'test_transitions_with_true_states': n_true_test,
                 # which seed ranges (mde_core/config/seeds.yaml) the episodes came from
                 'seed_ranges': seeds.seed_ranges(r.transition.episode_id for r in train_records),
                 'test_seed_ranges': seeds.seed_ranges(r.transition.episode_id for r in test_records),
                 # ./mde train --init: the MDEs these refine (their weights the start, the new bags the data)
                 'refined_from': ({'directory': str(start.directory), 'weights_sha256': start.hash,
                                   'bags': start.metadata.get('training_data', {}).get('bags', [])}
                                  if start is not None else None)}
    outdir = save_artifacts(out, nets, cfg, data=data_meta)
    try:
        est = DeviationEstimator.load(outdir)
    except ArtifactError as exc:
        print(f'mde train: the artifacts just written do not load: {exc}', file=sys.stderr)
        return 1
    dm = {(tn.skill, tn.model): est.d_max(tn.skill, tn.model) for tn in nets}
    rows = accuracy(est, test_records, test_data, dm, test_truth)
    extra = {'end_vs_centre': end_vs_centre(est, test_records) if 'analytical_pick_place' in models else {},
             'note': note, 'weights_sha256': est.hash, 'train_seconds': time.time() - t0,
             'train_transitions': len(train_records), 'test_transitions': len(test_records)}
    note_full = (f'{note}. {len(test_records)} test transitions, {len(train_records)} training transitions; '
                 f'labels d from the recorded (perceived) states' +
                 (f'; the "true" columns label the {n_true_test} test transitions that carry the emulator\'s true '
                  'states from those (d_hat still from the perceived state)' if has_truth else
                  '; the test bags hold no true states') +
                 f'. Artifacts {est.hash[:12]}. An underestimate is d_hat < d; a false "holds" is an underestimate '
                 'that crosses d_max (the precondition holds where the model is wrong).')
    (outdir / 'accuracy.md').write_text(_markdown(rows, extra, note_full))
    (outdir / 'accuracy.json').write_text(json.dumps({'rows': rows, **extra}, indent=1) + '\n')
    if rows:
        _plot(rows, outdir / 'accuracy.png')
    else:   # no test rows (a handful of transitions, all in training): nothing to draw
        print(f'mde train: no test rows to score the MDEs on: no {outdir / "accuracy.png"} (give --test-bags)',
              file=sys.stderr)
    if not quiet:
        print(_markdown(rows, extra, note_full))
    print(f'mde train: {len(nets)} MDEs into {outdir} in {time.time() - t0:.0f} s (artifacts {est.hash[:12]})')
    return 0


def main(args) -> int:
    from mde_estimators.network import TrainConfig
    return train(args.bags, args.out, test_bags=args.test_bags or (), repair=args.repair,
                 config=TrainConfig(seed=args.seed), init=getattr(args, 'init', None),
                 keep_failed=not getattr(args, 'drop_failed', False))
