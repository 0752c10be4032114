"""The search record: for every goal, what the planner did and why, in a file a person can read.

One JSON document per goal: the goal and the search settings, then every expansion in order
(queue, node, g, h, f) with every action of it (the model that evaluated it and its predicted
deviation, or why it was left unevaluated: which model's d_hat was above d_max), then the result
(the plan, the model per step, the figures). `summarize` turns it into the few lines that
`./mde plan --explain` prints.
"""
from __future__ import annotations

import json
import math
import pathlib
import re
import time
from collections import Counter
from typing import Any

import numpy as np
from mde_core.world import ObjectState, SkillCall, WorldState

from .search import SearchResult


def _clean(value: Any) -> Any:
    """JSON has no infinities or NaNs: write them as strings."""
    if isinstance(value, float) and not math.isfinite(value):
        return str(value)
    if isinstance(value, dict):
        return {str(k): _clean(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_clean(v) for v in value]
    if hasattr(value, 'item') and callable(value.item):   # numpy scalars
        return _clean(value.item())
    return value


class SearchLog:
    """Collects a goal's search events (the search calls `expansion`) and writes them once."""

    def __init__(self, goal: dict[str, Any]) -> None:
        self.goal = goal
        self.events: list[dict[str, Any]] = []
        self.created = time.time()

    def expansion(self, **info: Any) -> None:
        self.events.append(info)

    def document(self, result: SearchResult, *, models: list[str], extra: dict[str, Any] | None = None) -> dict[str, Any]:
        expansions: list[dict[str, Any]] = []
        for e in self.events:
            if e.get('kind') == 'expand':
                expansions.append({k: v for k, v in e.items() if k != 'kind'})
            elif e.get('kind') == 'actions' and expansions and expansions[-1]['node'] == e['node']:
                expansions[-1]['actions'] = e['actions']
        return _clean({
            'goal': self.goal,
            'models': models,
            'expansions': expansions,
            'result': {
                'plan_found': result.plan_found, 'status': result.status, 'message': result.message,
                'plan': [{'action': str(s.action), 'model': s.model, 'cost': s.cost, 'deviation': s.deviation}
                         for s in result.steps],
                'cost': result.cost, 'expansions': result.expansions, 'nodes': result.nodes,
                'evaluations': result.evaluations,
                'evaluations_by_skill': {f'{k[0]}/{k[1]}': v for k, v in sorted(result.evaluations_by_skill.items())},
                'deviation_queries': result.deviation_queries,
                # predictions sent with the deviations (one round trip): how many, how many used
                'speculative': result.speculative, 'speculative_used': result.speculative_used,
                'plan_time_s': result.plan_time_s, 'model_time_s': result.model_time_s,
                'precondition_time_s': result.precondition_time_s, 'overhead_s': result.overhead_s,
            },
            **(extra or {}),
        })

    def write(self, directory: str | pathlib.Path, name: str, result: SearchResult, *, models: list[str],
              extra: dict[str, Any] | None = None) -> pathlib.Path:
        return write_record(directory, name, self.document(result, models=models, extra=extra))


def write_record(directory: str | pathlib.Path, name: str, doc: dict[str, Any]) -> pathlib.Path:
    """A record document as `<directory>/<name>.json`, whole or not at all (written aside, then renamed)."""
    path = pathlib.Path(directory) / f'{name}.json'
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix('.json.tmp')
    tmp.write_text(json.dumps(doc, indent=1))
    tmp.replace(path)
    return path


def _num(v: Any) -> str:
    return f'{v:.3f}' if isinstance(v, (int, float)) else str(v)


def execution_record(run: Any, *, open_loop: bool) -> dict[str, Any]:
    """The execution of a goal's plan (mde_planner.execution.Execution) for its record: every step
    run, monitored (d against d_max and the MDE's d_hat), every replan, how it ended."""
    return _clean({
        'open_loop': open_loop, 'status': run.status, 'goal_reached': run.goal_reached, 'notes': list(run.notes),
        'steps': [{'step': r.step, 'action': str(r.call), 'model': r.model, 'succeeded': r.succeeded,
                   'deviation': r.deviation, 'd_max': r.d_max, 'd_hat': r.d_hat, 'exceeded': r.exceeded,
                   'arm': r.arm_message} for r in run.reports],
        'replans': [{'after_step': r.after_step, 'reason': r.reason, 'steps': r.steps, 'plan_time_s': r.plan_time_s,
                     'fallback': r.fallback} for r in run.replans],
    })


def load(path: str | pathlib.Path) -> dict[str, Any]:
    p = pathlib.Path(path)
    try:
        return json.loads(p.read_text())
    except FileNotFoundError:
        raise FileNotFoundError(f'no search record at {p}') from None
    except json.JSONDecodeError as exc:
        raise ValueError(f'{p} is not a search record (bad JSON: {exc})') from None


def summarize(doc: dict[str, Any], *, top: int = 6) -> str:
    """A short text: the goal, the queues expanded, who evaluated what, what was skipped and why."""
    goal, res = doc.get('goal', {}), doc.get('result', {})
    lines = [f"goal: {goal.get('task')} {goal.get('method')} target {goal.get('target_rod')} "
             f"(models {', '.join(doc.get('models', []))})",
             f"result: {res.get('status')}: {res.get('message')}"]
    queues = Counter(e.get('queue') for e in doc.get('expansions', []))
    models = doc.get('models', [])

    def qname(q: Any) -> str:
        if not isinstance(q, int) or len(models) <= 1 and q == 0:
            return f'queue {q}'
        return 'anchor' if q == 0 else f'queue {q} ({models[q]})'
    lines.append('expansions by queue: ' + ', '.join(f'{qname(q)} {n}' for q, n in sorted(queues.items(), key=lambda kv: str(kv[0]))))
    lines.append('evaluations by skill and model: ' + ', '.join(
        f'{k} {v}' for k, v in res.get('evaluations_by_skill', {}).items()) or 'none')
    skipped: Counter[str] = Counter()
    deferred: Counter[str] = Counter()
    for e in doc.get('expansions', []):
        for a in e.get('actions', []):
            skill = str(a.get('action', '')).split('(')[0]
            if a.get('result') == 'skipped':
                skipped[skill] += 1
            elif a.get('result') == 'deferred':
                reason = str(a.get('reason', ''))
                deferred[f"{skill}: {reason.split(' d_hat')[0]}"] += 1
    if deferred:
        lines.append('left for slower queues (d_hat >= d_max): ' + ', '.join(f'{k} x{v}' for k, v in deferred.most_common(top)))
    if skipped:
        lines.append('no model trusted (no successor): ' + ', '.join(f'{k} x{v}' for k, v in skipped.most_common(top)))
    for i, step in enumerate(res.get('plan', []), 1):
        dev = step.get('deviation')
        dev_text = f', d_hat {dev:.3f}' if isinstance(dev, (int, float)) else ''
        lines.append(f"step {i}: {step.get('action')} by {step.get('model')} (cost {step.get('cost', 0):.3f}{dev_text})")
    t = res.get('plan_time_s', 0.0)
    lines.append(f"plan time {t:.3f} s: models {res.get('model_time_s', 0):.3f} s, preconditions "
                 f"{res.get('precondition_time_s', 0):.3f} s, planner {res.get('overhead_s', 0):.3f} s; "
                 f"{res.get('expansions')} expansions, {res.get('nodes')} nodes")
    spec = {m: n for m, n in (res.get('speculative') or {}).items() if n}
    if spec:
        used = res.get('speculative_used') or {}
        lines.append('predictions sent with the deviations: ' + ', '.join(
            f"{m} {n} ({used.get(m, 0)} used, {n - used.get(m, 0)} discarded)" for m, n in spec.items()))
    ex = doc.get('execution')
    if isinstance(ex, dict):
        mode = 'open loop' if ex.get('open_loop') else 'closed loop'
        lines.append(f"executed ({mode}): {len(ex.get('steps', []))} steps, {len(ex.get('replans', []))} replans, "
                     f"goal {'reached' if ex.get('goal_reached') else 'NOT reached'}")
        for st in ex.get('steps', []):
            d, dm, dh = st.get('deviation'), st.get('d_max'), st.get('d_hat')
            flag = '  OVER d_max' if st.get('exceeded') else ''
            lines.append(f"  ran {st.get('step')}: {st.get('action')} by {st.get('model')}: d {_num(d)} m "
                         f"(d_max {_num(dm)}, d_hat {_num(dh)}){'' if st.get('succeeded') else ', FAILED on the arm'}{flag}")
        for r in ex.get('replans', []):
            lines.append(f"  replan after step {r.get('after_step')}: {r.get('reason')} -> {r.get('steps')} steps "
                         f"({r.get('plan_time_s', 0):.2f} s)" + (f"; fallback: {r['fallback']}" if r.get('fallback') else ''))
    return '\n'.join(lines)


# --- the graph of a search, and reading a record back ---------------------------------------------
class RecordError(ValueError):
    """A search record that cannot be drawn (no graph in it, or malformed)."""


def state_to_dict(state: WorldState) -> dict[str, Any]:
    """A compact, JSON-able world state (what a search record keeps per node)."""
    return {'ee': [float(v) for v in state.ee_position], 'ee_q': [float(v) for v in state.ee_quaternion],
            'width': float(state.gripper_width),
            'objects': {o.name: {'kind': o.kind, 'p': [float(v) for v in o.position],
                                 'q': [float(v) for v in o.quaternion], 'size': [float(v) for v in o.size],
                                 'joint': float(o.joint_position), 'held': bool(o.held)} for o in state.objects}}


def state_from_dict(d: dict[str, Any]) -> WorldState:
    objects = [ObjectState(name, o['kind'], o['p'], o['q'], o['size'], float(o.get('joint', 0.0)), 1.0, bool(o.get('held')))
               for name, o in d.get('objects', {}).items()]
    return WorldState(np.asarray(d['ee'], float), np.asarray(d.get('ee_q', [0.0, 1.0, 0.0, 0.0]), float),
                      float(d.get('width', 0.0)), objects)


def search_graph(search: Any) -> dict[str, Any]:
    """The nodes of a finished search (mde_planner.search.MultiModelSearch) for its record: per node its
    state, g, h and the edge that reaches it (parent, action, model, cost), so the search can be drawn."""
    nodes = []
    for n in search.nodes:
        e = n.edge
        nodes.append({'id': n.id, 'g': float(n.g), 'h': float(n.h), 'state': state_to_dict(n.state),
                      'parent': e.parent if e is not None else None,
                      'action': str(e.action) if e is not None else None,
                      'model': e.model if e is not None else None,
                      'cost': float(e.cost) if e is not None else None})
    return {'nodes': nodes}


_CALL = re.compile(r'^(?P<skill>\w+)\((?P<target>[^,]*), \[(?P<params>[^\]]*)\]\)$')


def parse_call(text: str) -> SkillCall | None:
    """The SkillCall back from its record text `skill(target, [p0, p1, ...])`; None if it is not one."""
    m = _CALL.match(str(text).strip())
    if not m:
        return None
    try:
        params = [float(v) for v in m['params'].split(',') if v.strip()]
    except ValueError:
        return None
    return SkillCall(m['skill'], m['target'].strip(), params)
