"""`./mde eval`: the paper's Table 2 and Figures 4-5 in the emulated world.

For each task and method over N seeded start states, through the graph and the planner action:
plan time, expansions, model evaluations (per second, per skill and model), the planner's own
time apart from the models, the MDE and the transport, plan-found rate and, with execution on
the emulated arm, the goal-reached rate judged on the perceived state and, for the record, on the
true state. Writes into --out: runs.json (every run), results.md (the tables), PNG plots and
records/: what bench/figure4.py and bench/executed_steps.py read of each run's search record.

The search record a run's `search_record` names lies under runs/search/, which git ignores, and
is large (it holds every node's state, for viz: gzipped, 2-4 kB for a plan with the analytical
models, 40-50 kB for a drawer plan with the simulator at 500-600 evaluations, about 1.5 MB for a
260-run evaluation, and as much again in git's history on every rerun). So the evaluation keeps,
in the folder, only the fields those two scripts read: the models, each expansion's queue and the
model that evaluated each of its actions (None: left unevaluated), and each executed step's
action, model, outcome, deviation, d_hat and d_max (`kept_fields`); gzipped JSON of 0.3-0.4 kB a
run, box or drawer, one file a run, records/<task>_<seed>_<method>.json.gz, which the run's
`kept_record` names.

The runs go start state by start state, every method on one start state before the next one
(`plan_order`), so that a change of the machine's load touches all methods alike; each run records
the load average (1 min, `os.getloadavg`) at its start and end, and the tables show it beside the
times: the ratios between methods depend on it (the simulator-only runs and the fast ones do not
slow down alike on a loaded machine).

By default it brings up its own graph (the stack of --config) on a ROS domain of its own and
shuts it down at the end; --attach uses a graph that is already running. Evaluation start states
use seeds from --seed-base (10000) on, apart from the seeds `./mde collect` trains on (0 on).
"""
from __future__ import annotations

import gzip
import json
import math
import os
import pathlib
import re
import statistics
import subprocess
import sys
import time
from collections.abc import Sequence
from typing import Any

DEFAULT_TIMEOUT_S = 60.0
DEFAULT_CONFIG = 'config/stack/emulated.yaml'


CLOSED = '+closed_loop'
# The paper's methods open loop (its execution), then each of them closed loop: with replanning a
# cheap model alone also reaches goals by retrying, and what the preconditions save shows in the
# steps that went wrong on the arm on the way (summarize_runs: wrong_steps)
PAPER_METHODS = ['multi_queue', 'one_queue', 'random', 'single_model']
DEFAULT_METHODS = PAPER_METHODS + [m + CLOSED for m in PAPER_METHODS]


def methods_for(task: Any, wanted: list[str] | None) -> list[tuple[str, str, list[str], bool]]:
    """(label, method, models, open_loop) for a task. 'single_model' expands to one run per model of
    the task; 'single_model:<model>' names one; a '+closed_loop' suffix executes the method's plans
    closed loop (replanning from the perceived state when a step goes wrong), the rest open loop
    (the paper's execution)."""
    wanted = wanted or DEFAULT_METHODS
    out = []
    for w in wanted:
        closed = w.endswith(CLOSED)
        method, _, model = w.removesuffix(CLOSED).partition(':')
        suffix = CLOSED if closed else ''
        if method == 'single_model':
            for m in ([model] if model else task.default_models):
                out.append((f'single_model ({m}){suffix}', 'single_model', [m], not closed))
        else:
            out.append((method + suffix, method, [], not closed))
    return out


def plan_order(tasks: list[str], seeds: range, methods: Any) -> list[tuple[str, int, Any]]:
    """(task, seed, method) in the order they run: task by task, start state by start state, each
    start state's methods one after another (`methods(task)` lists a task's), so that the load of
    the moment touches every method of a start state alike."""
    return [(t, s, m) for t in tasks for s in seeds for m in methods(t)]


def load_average() -> float:
    """The machine's load average over the last minute."""
    return os.getloadavg()[0]


def _median(values: list[float]) -> float:
    return statistics.median(values) if values else float('nan')


def _load_of(rs: list[dict[str, Any]]) -> tuple[float, float, float]:
    """(median, min, max) of the load averages the runs recorded at their start and end (NaN for
    runs of an older runs.json, which recorded none)."""
    loads = [float(r[k]) for r in rs for k in ('load_start', 'load_end') if r.get(k) is not None]
    if not loads:
        return float('nan'), float('nan'), float('nan')
    return statistics.median(loads), min(loads), max(loads)


def wrong_steps(run: dict[str, Any]) -> int:
    """The run's executed steps that went wrong on the arm: the state perceived after the step
    deviates from the step's prediction by more than its d_max, or cannot be compared with it (a
    rod no longer seen, a step the arm failed before it could be judged)."""
    return sum(1 for st in run.get('steps', []) if not (st.get('d') is not None and st['d'] <= st['d_max']))


def summarize_runs(runs: list[dict[str, Any]]) -> dict[str, dict[str, dict[str, Any]]]:
    """Per task and method: medians over seeds and rates."""
    table: dict[str, dict[str, dict[str, Any]]] = {}
    for r in runs:
        table.setdefault(r['task'], {}).setdefault(r['method'], {'runs': []})['runs'].append(r)
    for rows in table.values():
        for row in rows.values():
            rs = row['runs']
            evals = [sum(r['evaluations'].values()) for r in rs]
            times = [r['plan_time_s'] for r in rs]
            row.update(n=len(rs), plans_found=sum(r['plan_found'] for r in rs),
                       executed=sum(r['executed'] for r in rs),
                       goals_perceived=sum(r['goal_reached'] for r in rs),
                       goals_true=sum(bool(r['goal_reached_true']) for r in rs),
                       disagreements=[r['seed'] for r in rs if r['executed'] and r['goal_reached_true'] is not None
                                      and r['goal_reached'] != r['goal_reached_true']],
                       median_plan_time_s=_median(times), median_expansions=_median([r['expansions'] for r in rs]),
                       evaluations_per_s=sum(evals) / sum(times) if sum(times) > 0 else 0.0,
                       median_overhead_s=_median([r['overhead_s'] for r in rs]),
                       replans=sum(r.get('replans', 0) for r in rs),
                       wrong_steps=sum(wrong_steps(r) for r in rs if r['executed']),
                       steps_executed=sum(int(r.get('steps_executed', len(r.get('steps', [])))) for r in rs if r['executed']),
                       median_goal_time_s=_median([r.get('goal_time_s', 0.0) for r in rs]),
                       timeouts=sum(r['status'] == 'time_limit' for r in rs))
            row['median_load'], row['min_load'], row['max_load'] = _load_of(rs)
            row.pop('runs')
    return table


def write_tables(table: dict[str, Any], out: pathlib.Path, header: list[str], tail: Sequence[str] = ()) -> str:
    lines = list(header)
    for task, rows in table.items():
        lines += ['', f'## {task}', '',
                  '| method | plans found | goals reached (perceived) | goals reached (true) | median plan time (s) | '
                  'model evaluations per s | median expansions | median planner overhead (s) | runs at the time limit | '
                  'replans (all runs) | steps over d_max (all runs) | steps over d_max per goal reached | '
                  'median time to the end of the goal (s) | load average (1 min): median [min-max] |',
                  '|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|']
        for label, r in rows.items():
            reached = f"{r['goals_perceived']}/{r['n']}" if r['executed'] else 'not executed'
            true = f"{r['goals_true']}/{r['n']}" if r['executed'] else '-'
            lines.append(f"| {label} | {r['plans_found']}/{r['n']} | {reached} | {true} | {r['median_plan_time_s']:.3f} | "
                         f"{r['evaluations_per_s']:.1f} | {r['median_expansions']:.0f} | {r['median_overhead_s']:.3f} | "
                         f"{r['timeouts']} | {r.get('replans', 0)} | {_wrong_cells(r)} | "
                         f"{r.get('median_goal_time_s', 0.0):.1f} | {_load_cell(r)} |")
        sim = rows.get('single_model (simulator)')
        mq = rows.get('multi_queue')
        oq = rows.get('one_queue')
        if sim and mq and mq['median_plan_time_s'] > 0:
            ratio = sim['median_plan_time_s'] / mq['median_plan_time_s']
            lines.append('')
            lines.append(f'multi_queue plans {ratio:.1f}x faster than simulator-only (median plan time)'
                         + (f", {oq['median_plan_time_s'] / mq['median_plan_time_s']:.1f}x faster than one_queue" if oq else '')
                         + (f" (load average over these runs {_load_cell(mq)} for multi_queue, {_load_cell(sim)} for "
                            'simulator-only: the ratio depends on it)' if _load_cell(mq) != '-' else '')
                         + '.')
        closed = closed_loop_line(rows)
        if closed:
            lines += ['', closed]
        dis = {label: r['disagreements'] for label, r in rows.items() if r['disagreements']}
        if dis:
            lines.append('')
            lines.append('Perceived and true goal judgements disagree on seeds: '
                         + '; '.join(f'{k}: {v}' for k, v in dis.items()))
    lines += list(tail)
    text = '\n'.join(lines) + '\n'
    (out / 'results.md').write_text(text)
    return text


def _wrong_cells(r: dict[str, Any]) -> str:
    """The steps-over-d_max cells: the count over all executed runs, and per goal reached."""
    if not r['executed'] or 'wrong_steps' not in r:
        return '- | -'
    per = f"{r['wrong_steps'] / r['goals_perceived']:.2f}" if r['goals_perceived'] else 'no goal'
    return f"{r['wrong_steps']} | {per}"


def _count(n: int, what: str) -> str:
    return f'{n} {what}' + ('' if n == 1 else 's')


def closed_loop_line(rows: dict[str, Any]) -> str:
    """One sentence on the closed-loop methods of a task: steps that went wrong on the arm per goal
    reached, fewest first, and whether multi_queue has the fewest ('' without closed-loop rows)."""
    closed = {label.removesuffix(CLOSED): r for label, r in rows.items()
              if label.endswith(CLOSED) and r['executed'] and 'wrong_steps' in r}
    if not closed:
        return ''
    per = {m: (r['wrong_steps'] / r['goals_perceived'] if r['goals_perceived'] else math.inf) for m, r in closed.items()}
    order = sorted(per, key=lambda m: (per[m], m))
    cells = '; '.join(f"{m} {per[m]:.2f} ({_count(closed[m]['wrong_steps'], 'step')}, {closed[m]['goals_perceived']}/"
                      f"{closed[m]['n']} goals, {_count(closed[m]['replans'], 'replan')})" if math.isfinite(per[m])
                      else f"{m}: no goal ({_count(closed[m]['wrong_steps'], 'step')})" for m in order)
    text = f'Closed loop, steps over d_max per goal reached (fewest first): {cells}.'
    if 'multi_queue' in per and len(per) > 1:
        best = min(per.values())
        if per['multi_queue'] == best:
            tied = [m for m in order if m != 'multi_queue' and per[m] == best]
            text += ' multi_queue has the fewest' + (f" (tied with {', '.join(tied)})" if tied else '') + '.'
        else:
            text += f" multi_queue does not have the fewest: {order[0]} has {per[order[0]]:.2f} per goal against its " \
                    f"{per['multi_queue']:.2f}."
    return text


def _served_artifact(args: Any) -> pathlib.Path | None:
    """The MDE artifact directory the graph's MDE service loads (its `artifacts` parameter in the
    stack, else the shipped defaults); None where the stack cannot be read (--attach)."""
    from mde_estimators.artifacts import default_artifact_dir

    from .launcher import ROOT, load_stack
    if args.attach:
        return None
    try:
        stack = load_stack(args.config)
    except Exception:
        return None
    mde = next((n for n in stack.nodes if n.name == 'mde'), None)
    if mde is None:
        return None
    chosen = mde.parameters.get('artifacts') or ''
    if not chosen and mde.params_file and (ROOT / mde.params_file).is_file():
        import yaml
        doc = yaml.safe_load((ROOT / mde.params_file).read_text()) or {}
        chosen = ((doc.get(mde.node or mde.name) or {}).get('ros__parameters') or {}).get('artifacts') or ''
    return (ROOT / chosen) if chosen else default_artifact_dir()


def precondition_lines(runs: list[dict[str, Any]], artifact: pathlib.Path | None) -> list[str]:
    """results.md's section on the preconditions' risk: the served MDEs' alpha, their realized false
    holds on their test bags (accuracy.json), and this evaluation's executed steps planned with the
    precondition holding that then deviated past d_max, each with its 95 % binomial interval. A
    task with MDEs of its own in the artifact (`tasks/<task>/`) gets their paragraph."""
    from mde_estimators.artifacts import task_artifact_dirs
    from mde_estimators.conformal import binomial_interval
    lines = ['', '## Preconditions: the risk taken', '']
    own: dict[str, pathlib.Path] = {}
    if artifact is not None and artifact.is_dir():
        own = {t: d for t, d in task_artifact_dirs(artifact).items() if any(r.get('task') == t for r in runs)}
    others = sorted({str(r.get('task')) for r in runs} - set(own))
    if others or not own:
        lines += _risk_lines(artifact, f" ({', '.join(others)})" if own else '')
    for task, d in sorted(own.items()):
        lines += [''] if lines[-1] else []
        lines += _risk_lines(d, f' ({task}: its own MDEs, `tasks/{task}` in the artifact)')
    steps: dict[tuple[str, str], list[int]] = {}
    for r in runs:
        for st in r.get('steps', []):
            d, dm, dh = st.get('d'), st.get('d_max'), st.get('d_hat')
            if not all(isinstance(v, (int, float)) and math.isfinite(v) for v in (d, dm, dh)):
                continue
            held = dh < dm
            if held:
                c = steps.setdefault((st['skill'], st['model']), [0, 0])
                c[0] += 1
                c[1] += int(d >= dm)
    if steps:
        lines += ['', 'Executed steps of this evaluation planned where the precondition held (every method with '
                  'preconditions), and those that deviated by d_max or more on the arm:', '',
                  '| skill | model | steps held | of them d >= d_max | share, 95 % interval |', '|---|---|---:|---:|---:|']
        for (skill, model), (held_n, bad) in sorted(steps.items()):
            lo, hi = binomial_interval(bad, held_n)
            lines.append(f'| {skill} | {model} | {held_n} | {bad} | {100 * bad / held_n:.1f} % '
                         f'({100 * lo:.1f}-{100 * hi:.1f} %) |')
    return lines


def _risk_lines(artifact: pathlib.Path | None, which: str) -> list[str]:
    """What an artifact states about its preconditions' risk and its false holds on its own test
    bags (metadata.json, accuracy.json); `which` names the tasks it answered for."""
    from mde_estimators.conformal import binomial_interval
    lines: list[str] = []
    meta: dict[str, Any] = {}
    acc: dict[str, Any] = {}
    if artifact is not None and (artifact / 'metadata.json').is_file():
        meta = json.loads((artifact / 'metadata.json').read_text())
        if (artifact / 'accuracy.json').is_file():
            acc = json.loads((artifact / 'accuracy.json').read_text())
    cal = meta.get('precondition_calibration')
    name = (f"`{meta.get('weights_sha256', '?')[:12]}`" if meta else 'the MDEs served') + which
    if cal and cal.get('method') == 'none':
        bounds = [e['precondition']['bound'] for e in meta.get('estimators', []) if e.get('precondition')]
        lines.append(f"MDEs {name}, the thresholds at d_max as the networks give them; their risk stated at "
                     f"{100 * cal['confidence']:g} % confidence on {', '.join(cal['calibration_bags'])} "
                     f"({cal['calibration_transitions']} transitions): upper bounds {100 * min(bounds):.1f}-"
                     f"{100 * max(bounds):.1f} % per skill and model (preconditions.md beside the MDEs); alpha none.")
    elif cal:
        lines.append(f"MDEs {name}, preconditions calibrated ({cal['method']}) for alpha {100 * cal['alpha']:g} % at "
                     f"{100 * cal['confidence']:g} % confidence on {', '.join(cal['calibration_bags'])} "
                     f"({cal['calibration_transitions']} transitions).")
    else:
        lines.append(f'MDEs {name}: preconditions not calibrated for a stated risk (./mde conformal); alpha none.')
    rows = acc.get('rows', [])
    if rows:
        fh, n = sum(r['false_holds'] for r in rows), sum(r['n'] for r in rows)
        lo, hi = binomial_interval(fh, n)
        worst = max(rows, key=lambda r: r['false_hold_rate'])
        lines.append(f"On their test bags: false holds {fh} of {n} rows ({100 * fh / max(n, 1):.1f} %, 95 % interval "
                     f"{100 * lo:.1f}-{100 * hi:.1f} %); worst pair {worst['skill']} / {worst['model']} "
                     f"{worst['false_holds']} of {worst['n']} ({100 * worst['false_hold_rate']:.1f} %).")
    return lines


def _load_cell(row: dict[str, Any]) -> str:
    med = row.get('median_load', float('nan'))
    if med != med:   # NaN: runs recorded before the load was
        return '-'
    return f"{med:.2f} [{row['min_load']:.2f}-{row['max_load']:.2f}]"


def plot(runs: list[dict[str, Any]], table: dict[str, Any], out: pathlib.Path) -> list[pathlib.Path]:
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    written = []
    tasks = list(table)
    # Figure 4: evaluations per skill and model, per method
    fig, axes = plt.subplots(1, len(tasks), figsize=(7 * len(tasks), 4.5), squeeze=False)
    for ax, task in zip(axes[0], tasks):
        labels = list(table[task])
        keys = sorted({k for r in runs if r['task'] == task for k in r['evaluations_by_skill']})
        bottom = [0.0] * len(labels)
        for key in keys:
            vals = [statistics.mean(r['evaluations_by_skill'].get(key, 0) for r in runs
                                    if r['task'] == task and r['method'] == lab) for lab in labels]
            ax.bar(range(len(labels)), vals, bottom=bottom, label=key)
            bottom = [b + v for b, v in zip(bottom, vals)]
        ax.set_xticks(range(len(labels)), [lab.replace(' (', '\n(') for lab in labels], fontsize=8)
        ax.set_ylabel('model evaluations per plan (mean)')
        ax.set_title(f'{task}: evaluations by skill/model')
        ax.legend(fontsize=7)
    fig.tight_layout()
    p = out / 'evaluations_by_skill_and_model.png'
    fig.savefig(p, dpi=110)
    plt.close(fig)
    written.append(p)
    # Figure 5: plans found and goals reached per method
    fig, axes = plt.subplots(1, len(tasks), figsize=(7 * len(tasks), 4.5), squeeze=False)
    for ax, task in zip(axes[0], tasks):
        labels = list(table[task])
        rows = [table[task][lab] for lab in labels]
        x = range(len(labels))
        ax.bar([i - 0.27 for i in x], [r['plans_found'] for r in rows], width=0.27, label='plans found')
        ax.bar(list(x), [r['goals_perceived'] for r in rows], width=0.27, label='goal reached (perceived)')
        ax.bar([i + 0.27 for i in x], [r['goals_true'] for r in rows], width=0.27, label='goal reached (true)')
        ax.set_xticks(list(x), [lab.replace(' (', '\n(') for lab in labels], fontsize=8)
        ax.set_ylabel(f"of {rows[0]['n']} start states")
        ax.set_title(task)
        ax.legend(fontsize=7)
    fig.tight_layout()
    p = out / 'plans_and_goals.png'
    fig.savefig(p, dpi=110)
    plt.close(fig)
    written.append(p)
    # plan time per method, log axis
    fig, axes = plt.subplots(1, len(tasks), figsize=(7 * len(tasks), 4.5), squeeze=False)
    for ax, task in zip(axes[0], tasks):
        labels = list(table[task])
        data = [[max(r['plan_time_s'], 1e-4) for r in runs if r['task'] == task and r['method'] == lab] for lab in labels]
        ax.boxplot(data)
        ax.set_xticks(range(1, len(labels) + 1), [lab.replace(' (', '\n(') for lab in labels], fontsize=8)
        ax.set_yscale('log')
        ax.set_ylabel('plan time (s, log)')
        ax.set_title(task)
    fig.tight_layout()
    p = out / 'plan_time.png'
    fig.savefig(p, dpi=110)
    plt.close(fig)
    written.append(p)
    return written


def _read_record(path: str) -> dict[str, Any]:
    """A run's search record as the planner wrote it ({} where there is none to read)."""
    try:
        doc = json.loads(pathlib.Path(path).read_text()) if path else {}
        return doc if isinstance(doc, dict) else {}
    except (OSError, ValueError):
        return {}


RECORDS = 'records'
STEP_FIELDS = ('action', 'model', 'succeeded', 'deviation', 'd_hat', 'd_max')


def kept_fields(doc: dict[str, Any]) -> dict[str, Any]:
    """What bench/figure4.py and bench/executed_steps.py read of a search record, in the record's
    own shape (either reads a kept record as it reads a whole one)."""
    execution = doc.get('execution')
    return {'models': list(doc.get('models', [])),
            'expansions': [{'queue': e['queue'], 'actions': [{'model': a.get('model')} for a in e.get('actions', [])]}
                           for e in doc.get('expansions', [])],
            'execution': None if execution is None else
            {'steps': [{k: s.get(k) for k in STEP_FIELDS} for s in execution.get('steps', [])]}}


def kept_name(task: str, seed: int, label: str) -> str:
    """A run's kept record, relative to the eval folder: records/<task>_<seed>_<method>.json.gz."""
    slug = re.sub(r'[^A-Za-z0-9_]+', '-', label).strip('-')
    return f'{RECORDS}/{task}_{seed}_{slug}.json.gz'


def keep_record(out: pathlib.Path, name: str, doc: dict[str, Any]) -> str:
    """`kept_fields(doc)` gzipped as out/name (no timestamp in the gzip header: the same record
    gives the same bytes); returns name, runs.json's `kept_record`."""
    path = out / name
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(gzip.compress(json.dumps(kept_fields(doc), separators=(',', ':')).encode(), mtime=0))
    return name


def load_records(folder: pathlib.Path, runs: list[dict[str, Any]], *,
                 root: pathlib.Path) -> tuple[list[dict[str, Any] | None], dict[str, list[dict[str, Any]]]]:
    """Each run's record: its kept record under `folder`, else the live search record it names
    (relative to `root`: runs of an evaluation older than the kept records), else None; and the
    runs by where theirs came from ('kept', 'live', 'neither')."""
    records: list[dict[str, Any] | None] = []
    sources: dict[str, list[dict[str, Any]]] = {'kept': [], 'live': [], 'neither': []}
    for r in runs:
        kept, live = folder / (r.get('kept_record') or ''), root / (r.get('search_record') or '')
        if r.get('kept_record') and kept.is_file():
            records.append(json.loads(gzip.decompress(kept.read_bytes())))
            sources['kept'].append(r)
        elif r.get('search_record') and live.is_file():
            records.append(json.loads(live.read_text()))
            sources['live'].append(r)
        else:
            records.append(None)
            sources['neither'].append(r)
    return records, sources


def runs_named(runs: list[dict[str, Any]]) -> str:
    """Runs by task and method with their seeds: 'rod_in_box multi_queue seeds 10000-10002, 10005; ...'."""
    seeds: dict[tuple[str, str], list[int]] = {}
    for r in runs:
        seeds.setdefault((r['task'], r['method']), []).append(int(r['seed']))
    return '; '.join(f'{t} {m} seed{"s" if len(s) > 1 else ""} {_spans(s)}' for (t, m), s in seeds.items())


def _spans(values: list[int]) -> str:
    """Sorted integers with consecutive ones as spans: [1, 2, 3, 7] -> '1-3, 7'."""
    spans: list[list[int]] = []
    for v in sorted(set(values)):
        if spans and v == spans[-1][1] + 1:
            spans[-1][1] = v
        else:
            spans.append([v, v])
    return ', '.join(f'{a}-{b}' if b > a else f'{a}' for a, b in spans)


def _loads(la: tuple[float, float, float]) -> str:
    return ' '.join(f'{v:.2f}' for v in la)


def run_eval(args: Any) -> int:
    out = pathlib.Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    launcher = None
    if not args.attach:
        # a domain of its own, before rclpy is loaded: never another graph's bridge
        os.environ['ROS_DOMAIN_ID'] = str(args.domain if args.domain is not None else 120 + os.getpid() % 100)
    from mde_core.tasks import load_task
    from mde_planner.client import PlannerUnavailable
    from panda_bridge.client import BridgeUnavailable

    from .launcher import LaunchError
    try:
        if not args.attach:
            launcher = _launcher(args)
            launcher.start()
            launcher.wait_ready()
        from mde_core.tasks import PAPER_TASKS
        tasks = args.tasks or list(PAPER_TASKS)   # as bench/results/eval; rod_under_bar named (bench/results/eval_bar)
        plan_list = plan_order(tasks, range(args.seed_base, args.seed_base + args.seeds),
                               lambda t: methods_for(load_task(t), args.methods))
        t0 = time.time()
        load_at_start, commit = os.getloadavg(), source_commit()
        runs = _run_all(plan_list, args, out)
        table = summarize_runs(runs)
        (out / 'summary.json').write_text(json.dumps(table, indent=1))
        print(write_tables(table, out, _header(args, t0, load_at_start, commit),
                           precondition_lines(runs, _served_artifact(args))))
        for p in plot(runs, table, out):
            print(f'[eval] wrote {p}')
        return 0
    except (LaunchError, BridgeUnavailable, PlannerUnavailable, ValueError) as exc:
        print(f'[eval] {exc}', file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print('[eval] interrupted: runs so far are in runs.json', file=sys.stderr)
        return 130
    finally:
        if launcher is not None:
            launcher.stop()


def _launcher(args: Any) -> Any:
    """The graph of --config, with --disturbance given to its bridge, not started yet."""
    from .demo import ErrorsOnly
    from .launcher import Launcher, load_stack
    stack = load_stack(args.config)
    if getattr(args, 'disturbance', 'none') != 'none':
        bridge, = [n for n in stack.nodes if n.name == 'panda_bridge']
        bridge.parameters['disturbance'] = args.disturbance
    print(f'[eval] bringing up {len(stack.nodes)} nodes from {args.config} on ROS domain '
          f'{os.environ["ROS_DOMAIN_ID"]}', flush=True)
    return Launcher(stack, out=ErrorsOnly(print))


def _run_all(plan_list: list[tuple[str, int, Any]], args: Any, out: pathlib.Path) -> list[dict[str, Any]]:
    """Every run of `plan_list` in its order, runs.json rewritten after each one."""
    from mde_planner.client import PlannerClient
    from panda_bridge.client import BridgeClient
    from tqdm import tqdm
    runs: list[dict[str, Any]] = []
    with BridgeClient(node_name='eval_arm') as arm, PlannerClient(node_name='eval_planner') as planner:
        bar = tqdm(plan_list, desc='[eval]', unit='run', file=sys.stdout)
        for task_name, seed, spec in bar:
            bar.set_postfix_str(f'{task_name} {spec[0]} seed {seed}')
            runs.append(_one_run(arm, planner, task_name, seed, spec, args, out))
            (out / 'runs.json').write_text(json.dumps(runs, indent=1))
    return runs


def _one_run(arm: Any, planner: Any, task_name: str, seed: int, spec: tuple[str, str, list[str], bool],
             args: Any, out: pathlib.Path) -> dict[str, Any]:
    """One start state planned with one method (`spec`: methods_for's label, method, models,
    open_loop) and the plan executed: the run's entry of runs.json, its search record kept under
    `out` (None where there was none to read)."""
    from mde_core.tasks import load_task
    label, method, models, open_loop = spec
    task = load_task(task_name)
    start = arm.reset(task_name, seed)
    target = sorted(r.name for r in start.rods())[seed % len(start.rods())]
    load_start = load_average()
    t_goal = time.monotonic()
    o = planner.plan(task_name, method=method, models=models, execute=not args.no_execute, seed=seed,
                     timeout_s=args.timeout, target_rod=target, open_loop=open_loop)
    goal_time = time.monotonic() - t_goal
    load_end = load_average()
    executed = bool(not args.no_execute and o.plan_found and not o.aborted)
    true_goal = _true_goal_at_rest(arm, task, target, f'{task_name} {label} seed {seed}') if executed else None
    doc = _read_record(o.search_record)
    fig = doc.get('result', {})
    return {'task': task_name, 'seed': seed, 'method': label, 'target_rod': target,
            'status': o.status, 'message': o.message, 'plan_found': o.plan_found,
            'plan': [str(c) for c in o.plan], 'plan_models': o.plan_models,
            'plan_time_s': o.plan_time_s if o.status != 'time_limit' else max(o.plan_time_s, args.timeout),
            'expansions': o.expansions, 'evaluations': o.evaluations,
            'evaluations_by_skill': fig.get('evaluations_by_skill', {}),
            'model_time_s': fig.get('model_time_s', 0.0),
            'precondition_time_s': fig.get('precondition_time_s', 0.0),
            'overhead_s': fig.get('overhead_s', 0.0), 'executed': executed,
            'goal_reached': bool(o.goal_reached), 'goal_reached_true': true_goal,
            'open_loop': open_loop, 'replans': o.replans, 'replan_reasons': o.replan_reasons,
            'steps_executed': len(o.executed), 'goal_time_s': goal_time,
            'steps': [{'skill': c.skill, 'model': m, 'd': d, 'd_max': dm, 'd_hat': dh} for c, m, d, dm, dh in
                      zip(o.executed, o.executed_models, o.step_deviations, o.step_d_max, o.step_deviation_estimates)],
            'load_start': load_start, 'load_end': load_end,
            'search_record': o.search_record,
            'kept_record': keep_record(out, kept_name(task_name, seed, label), doc) if doc else None}


def _true_goal_at_rest(arm: Any, task: Any, target: str, run: str) -> bool | None:
    """Whether the target rod is in its container on the true world at rest: a skill ends when the
    arm is done, and a rod just dropped is still in its impact (or bouncing out of the box). None
    where the arm is still busy: that run's true goal is not judged."""
    try:
        return bool(task.in_container(arm.settle(), target))
    except ValueError as exc:
        print(f'[eval] {run}: no true state at rest ({exc})', flush=True)
        return None


def source_commit() -> str:
    """The commit the code under test is at (short hash), marked when tracked files differ from it."""
    from .setup_env import ROOT
    try:
        out = subprocess.run(['git', 'describe', '--always', '--dirty=+uncommitted', '--abbrev=7'], cwd=ROOT,
                             capture_output=True, text=True, timeout=10)
    except (OSError, subprocess.SubprocessError):
        return 'unknown'
    return out.stdout.strip() if out.returncode == 0 else 'unknown'


def _header(args: Any, t0: float, load_at_start: tuple[float, float, float], commit: str = 'unknown') -> list[str]:
    """results.md's first lines: the settings, the run's time and load, the command that reproduces it."""
    return ['# ./mde eval: methods side by side in the emulated world', '',
            f'{time.strftime("%Y-%m-%d %H:%M", time.gmtime(t0))} UTC, commit {commit}, {os.cpu_count()} cores; '
            f'{args.seeds} start states per task (seeds {args.seed_base}-'
            f'{args.seed_base + args.seeds - 1}), time limit {args.timeout:g} s per plan (a run at the limit counts '
            'at the limit: ratios over it are lower bounds), '
            f'{"no execution" if args.no_execute else "plans executed on the emulated arm"}'
            f'{f", disturbance {args.disturbance}" if getattr(args, "disturbance", "none") != "none" else ""}; '
            f'run took {time.time() - t0:.0f} s; methods interleaved start state by start state; load average '
            f'(1, 5, 15 min) {_loads(load_at_start)} at the start, {_loads(os.getloadavg())} at the end (each '
            'method\'s runs in the tables: the 1-minute load at their start and end).',
            f'Reproduce: `./mde eval --seeds {args.seeds} --timeout {args.timeout:g} --out {args.out}'
            f'{" --no-execute" if args.no_execute else ""}'
            f'{f" --disturbance {args.disturbance}" if getattr(args, "disturbance", "none") != "none" else ""}'
            f'{" --methods " + " ".join(args.methods) if args.methods else ""}'
            f'{f" --config {args.config}" if getattr(args, "config", DEFAULT_CONFIG) != DEFAULT_CONFIG else ""}`']
