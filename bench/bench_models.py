"""Transition models in process: time per prediction, and accuracy against observed transitions.

    eval "$(./mde env)" && python bench/bench_models.py [--repeats N] [--out bench/results/models_inprocess.md]

timing: per model, task and skill, the wall time of one `predict` call over a batch of 1, 8 and 64
(state, call) pairs from seeded start states, divided by the batch size (median of the repeats),
side by side in one run with: the scalar implementation the analytical models replaced
(tests/mde_models/reference_analytical.py, "before"), `predict_batch` on arrays (what the service
node calls with a packed request), and the simulator serial (workers=1) against its default (one
process per core).
accuracy_table(transitions): the paper's Table 1 shape, the deviation d between each model's
prediction and the observed next state, per skill and model (filled once the emulated arm records
transitions).
"""
from __future__ import annotations

import argparse
import datetime
import os
import pathlib
import platform
import statistics
import sys
import time
from collections import defaultdict
from collections.abc import Iterable, Sequence

ROOT = pathlib.Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / 'src' / 'mde_models'))

import numpy as np  # noqa: E402
from mde_core.skills import drawer_calls, drop_calls, pick_calls  # noqa: E402
from mde_core.tasks import Task, load_task  # noqa: E402
from mde_core.world import SkillCall, Transition, WorldState, held_object  # noqa: E402
from mde_models.models import MODEL_NAMES, TransitionModel, make_model  # noqa: E402

BATCHES = (1, 8, 64)
# which (task, skill) pairs each model is timed on: the skills it is meant for, plus pick
CASES = {
    'analytical_pick_place': [('rod_in_box', 'pick'), ('rod_in_box', 'lift_and_drop')],
    'analytical_drawer': [('rod_in_drawer', 'open_drawer'), ('rod_in_drawer', 'pick')],
    'simulator': [('rod_in_box', 'pick'), ('rod_in_box', 'lift_and_drop'), ('rod_in_drawer', 'open_drawer')],
}


def sample_inputs(task: Task, skill: str, n: int, seed: int = 0) -> tuple[list[WorldState], list[SkillCall]]:
    """n (state, call) pairs of one skill from seeded start states. lift_and_drop starts from the
    state an analytical centre pick of rod_0 leads to (the rod held level at the transit height)."""
    rng = np.random.default_rng(seed)
    grasp = make_model('analytical_pick_place')
    states, calls = [], []
    while len(states) < n:
        s = task.start_state(rng)
        if skill == 'pick':
            batch = pick_calls(s, 'rod_0') + pick_calls(s, 'rod_1')
        elif skill == 'open_drawer':
            batch = drawer_calls(s, task, n=5)
        else:
            s = grasp.predict_one(s, pick_calls(s, 'rod_0', n=1)[0], task).next_state
            assert held_object(s) is not None
            batch = drop_calls(s, task)
        states += [s] * len(batch)
        calls += batch
    return states[:n], calls[:n]


def _interleaved(fns: dict, batch: int, repeats: int, min_sample_s: float = 0.02) -> dict[str, float]:
    """Median seconds per prediction of each function, timed round-robin (a burst of load from the
    machine's other users falls on every variant alike). A sample repeats a fast call until it
    lasts at least `min_sample_s`, so that one timer tick or cache miss does not decide it."""
    number = {}
    for k, fn in fns.items():
        t0 = time.perf_counter()
        fn()
        number[k] = max(1, int(min_sample_s / max(time.perf_counter() - t0, 1e-9)))
    times: dict[str, list[float]] = {k: [] for k in fns}
    for _ in range(repeats):
        for k, fn in fns.items():
            t0 = time.perf_counter()
            for _ in range(number[k]):
                fn()
            times[k].append((time.perf_counter() - t0) / (batch * number[k]))
    out = {k: statistics.median(v) for k, v in times.items()}
    out.update({f'{k}_min': min(v) for k, v in times.items()})   # the least disturbed repeat
    return out


def time_per_prediction(model: TransitionModel, task: Task, skill: str, batch: int, repeats: int,
                        serial: TransitionModel | None = None) -> dict[str, float]:
    """Seconds per prediction: 'predict' (WorldState lists), and where they apply 'arrays'
    (predict_batch), 'before' (the scalar reference implementation), 'serial' (the same model
    with workers=1)."""
    from mde_core.batch import CallBatch, StateBatch
    states, calls = sample_inputs(task, skill, batch)
    model.predict(states[:1], calls[:1], task)  # warm up (the simulator compiles its scene once)
    preds = model.predict(states, calls, task)
    assert all(p.applicable for p in preds), [p.reason for p in preds if not p.applicable][:3]
    fns = {'predict': lambda: model.predict(states, calls, task)}
    if serial is not None:
        serial.predict(states[:1], calls[:1], task)
        fns['serial'] = lambda: serial.predict(states, calls, task)
    if model.name != 'simulator':
        sb, cb = StateBatch.from_states(states), CallBatch.from_calls(calls)
        reference = _reference()
        fns['arrays'] = lambda: model.predict_batch(sb, cb, task)
        fns['before'] = lambda: reference.reference_predict(model, states, calls, task)
    return _interleaved(fns, batch, repeats)


def _reference():
    """The scalar analytical models as they were (kept beside the tests that compare with them)."""
    import importlib.util
    sys.path.insert(0, str(ROOT / 'tests' / 'mde_models'))
    spec = importlib.util.spec_from_file_location('reference_analytical', ROOT / 'tests' / 'mde_models' / 'reference_analytical.py')
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def timing_table(repeats: int, models: Sequence[str] = MODEL_NAMES) -> list[dict]:
    rows = []
    for name in models:
        model = make_model(name)
        serial = make_model(name, workers=1) if name == 'simulator' else None
        if serial is not None:
            model.start_workers([load_task(t) for t, _ in CASES[name]])   # spawned before the clock starts
        for task_name, skill in CASES[name]:
            task = load_task(task_name)
            row = {'model': name, 'task': task_name, 'skill': skill}
            for b in BATCHES:
                row[b] = time_per_prediction(model, task, skill, b, repeats, serial)
            rows.append(row)
            keys = ('before', 'serial', 'predict', 'arrays')
            print(f'{name:22s} {task_name:14s} {skill:14s} ' + '  '.join(
                '/'.join(f'{row[b][k] * 1e6:.1f}' for k in keys if k in row[b]) for b in BATCHES) + ' us', flush=True)
        model.close()
    return rows


def accuracy_table(transitions: Iterable[Transition], models: Sequence[str] = MODEL_NAMES) -> list[dict]:
    """Per skill and model: the deviation d (metres) between the model's prediction and the observed
    next state, over the transitions the model can predict (mean, standard deviation, count), and
    how many it could not (its own check said not applicable). Transitions carry their task name."""
    from mde_estimators.labels import label_transitions  # the labelling the MDE trainer uses
    d = defaultdict(list)
    skipped = defaultdict(int)
    for r in label_transitions(transitions, models):
        if r['applicable']:
            d[(r['skill'], r['model'])].append(r['d'])
        else:
            skipped[(r['skill'], r['model'])] += 1
    rows = []
    for key in sorted(set(d) | set(skipped)):
        v = d.get(key, [])
        rows.append({'skill': key[0], 'model': key[1], 'n': len(v), 'not_applicable': skipped.get(key, 0),
                     'mean_d': float(np.mean(v)) if v else float('nan'),
                     'std_d': float(np.std(v)) if v else float('nan'),
                     'median_d': float(np.median(v)) if v else float('nan'),
                     'max_d': float(np.max(v)) if v else float('nan')})
    return rows


def accuracy_markdown(rows: list[dict]) -> str:
    out = ['| skill | model | n | not applicable | d mean (cm) | d std (cm) |', '|---|---|---|---|---|---|']
    for r in rows:
        out.append(f"| {r['skill']} | {r['model']} | {r['n']} | {r['not_applicable']} | "
                   f"{r['mean_d'] * 100:.1f} | {r['std_d'] * 100:.1f} |")
    return '\n'.join(out)


def timing_markdown(rows: list[dict], repeats: int) -> str:
    load = os.getloadavg()
    out = [
        '# Transition models in process: time per prediction',
        '',
        f'{datetime.datetime.now(datetime.UTC):%Y-%m-%d %H:%M} UTC, Python {platform.python_version()}, '
        f'{platform.machine()}, {len(os.sched_getaffinity(0))} cores, one process (the simulator\'s workers '
        f'aside), median of {repeats} repeats, taken round-robin between the variants of a row. Each figure '
        'is the wall time of calls over the batch divided by the batch size, in microseconds (a repeat calls a fast '
        'variant as often as it takes to last 20 ms). Inputs: seeded '
        'start states of the task and the skill\'s parameter generators (lift_and_drop from a centre grasp of '
        'rod_0). Written by `bench/bench_models.py`; reproduce with '
        '`eval "$(./mde env)" && python bench/bench_models.py`.',
        '',
        f'Load average at the end of the run: {load[0]:.1f} (1 min): the machine is shared with other agents, so the '
        'figures are noisy; the columns of one row were measured in the same run, minutes apart at most.',
        '',
        '- before: the scalar implementation the analytical models replaced (reference_analytical.py), same inputs;',
        '- predict: `model.predict(states, calls, task)`, WorldState lists in and Predictions out;',
        '- arrays: `model.predict_batch` on a StateBatch / CallBatch (what the service node runs for a packed request);',
        '- batch 64, fastest repeat: the least disturbed of the repeats (the other users of the machine add to every other one).',
        '',
        '| model | task | skill | batch 1: before / predict / arrays | batch 8 | batch 64 | batch 64, fastest repeat '
        '| speed-up at 64 (before / predict) |',
        '|---|---|---|---|---|---|---|---:|',
    ]
    for r in rows:
        if r['model'] == 'simulator':
            continue
        cells = []
        for b in BATCHES:
            v = r[b]
            cells.append(' / '.join(f'{v[k] * 1e6:.1f}' for k in ('before', 'predict', 'arrays') if k in v))
        v = r[64]
        fastest = ' / '.join(f"{v[k + '_min'] * 1e6:.1f}" for k in ('before', 'predict', 'arrays'))
        out.append(f"| {r['model']} | {r['task']} | {r['skill']} | " + ' | '.join(cells)
                   + f" | {fastest} | {v['before'] / v['predict']:.1f}x |")
    sims = [r for r in rows if r['model'] == 'simulator']
    if sims:
        out += ['', f'The simulator, serial (workers=1) / over one process per core ({len(os.sched_getaffinity(0))}), '
                'microseconds per prediction, and the speed-up:', '',
                '| task | skill | batch 1 | batch 8 | batch 64 |', '|---|---|---|---|---|']
        for r in sims:
            out.append(f"| {r['task']} | {r['skill']} | " + ' | '.join(
                f"{r[b]['serial'] * 1e6:.0f} / {r[b]['predict'] * 1e6:.0f} ({r[b]['serial'] / r[b]['predict']:.2f}x)"
                for b in BATCHES) + ' |')
    return '\n'.join(out) + '\n'


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--repeats', type=int, default=15)
    ap.add_argument('--models', nargs='*', default=list(MODEL_NAMES))
    ap.add_argument('--out', default=str(ROOT / 'bench' / 'results' / 'models_inprocess.md'))
    args = ap.parse_args(argv)
    rows = timing_table(args.repeats, args.models)
    out = pathlib.Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(timing_markdown(rows, args.repeats))
    print(f'wrote {out}')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
