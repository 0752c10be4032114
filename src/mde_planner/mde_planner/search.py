"""Planning with multiple models: the multi-queue search of LaGrassa and Kroemer (Section 4.2).

Plain Python, no ROS, and no knowledge of rods or drawers: a `Problem` says what a state's actions
are, what the goal and the heuristic are and how two states compare; an `Evaluator` predicts
transitions with a named model and estimates a model's deviation (its precondition is
deviation < d_max). Tests drive the search with small synthetic problems; `problem.py` builds the
rod tasks on top of mde_models.

Models are ordered slowest to fastest: models[0] is the most general (the simulator),
models[K-1] the fastest. There are K queues:
- queue 0, the anchor: *full expansion*. Every action of the node is evaluated with the fastest
  model whose precondition holds for it; no model holds, no successor. The node is then closed
  in every queue.
- queue i > 0: *partial expansion* with model i only. The actions in model i's precondition are
  evaluated with it; the others wait in the node's set of unevaluated actions, for another queue.
  The node is closed in queue i.
Each queue orders its nodes by f = g + eps * h; the queue to expand from is
i = argmin_i w_i * OPEN_i.MINKEY() (w decreasing: slower models are penalised), ties going to the
faster model. Successors are shared by every graph; a node reached again by a cheaper path is
re-parented, and the cheaper cost is passed on to the nodes already reached through it.

What this does better than the authors' code (pinned by tests): a node reached by a cheaper path
is reconnected (theirs keeps the first parent), and only evaluations that were made are counted
(theirs counts actions it never evaluated).

Methods (`SearchConfig.method`):
- multi_queue: the K queues above;
- one_queue: the anchor alone (full expansion with preconditions);
- random: one queue, each successor from a uniformly random model, no preconditions;
- single_model: one queue, one model, no preconditions.
"""
from __future__ import annotations

import heapq
import itertools
import math
import random as _random
import time
from collections.abc import Callable, Hashable, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np
from mde_core.world import vector_distance

METHODS = ('multi_queue', 'one_queue', 'random', 'single_model')


class PlannerError(ValueError):
    """A planning request that cannot be served (the message says why)."""


class ModelFailure(RuntimeError):
    """A model (or its service) failed, as opposed to a skill that does not apply."""

    def __init__(self, model: str, message: str) -> None:
        super().__init__(f'{model}: {message}')
        self.model = model


@dataclass
class Outcome:
    """One predicted transition, as the search needs it."""
    next_state: Any
    cost: float
    applicable: bool
    reason: str = ''
    failed: bool = False   # the model itself failed on this entry (not the same as "not applicable")


class Problem(Protocol):
    start: Any

    def actions(self, state: Any) -> list[Any]: ...
    def is_goal(self, state: Any) -> bool: ...
    def heuristic(self, state: Any) -> float: ...
    def signature(self, state: Any) -> Hashable: ...       # must match exactly for two states to be one node
    def vector(self, state: Any) -> np.ndarray: ...        # blocks of 3 numbers, each within the tolerance
    def skill_of(self, action: Any) -> str: ...
    def d_max(self, model: str, action: Any) -> float: ...
    def describe(self, action: Any) -> str: ...


class Evaluator(Protocol):
    """Batched model calls. Each dict maps a model to the (states, actions) to evaluate with it;
    an implementation may send the batches of different models at once."""

    def predict(self, batches: dict[str, tuple[list[Any], list[Any]]]) -> dict[str, list[Outcome]]: ...
    def deviations(self, batches: dict[str, tuple[list[Any], list[Any]]]) -> dict[str, np.ndarray]: ...


class SpeculatingEvaluator(Evaluator, Protocol):
    """An Evaluator whose deviation exchange can carry predictions along: a model cheap enough
    (`speculable`) is asked for every action whose deviation is being asked, in the same exchange,
    so that an expansion waits for one round trip instead of two. Predictions whose precondition
    then fails are discarded (counted in `SearchResult.speculative`)."""

    def speculable(self, model: str) -> bool: ...
    def deviations_and_predictions(self, deviation_batches: dict[str, tuple[list[Any], list[Any]]],
                                   predict_batches: dict[str, tuple[list[Any], list[Any]]]
                                   ) -> tuple[dict[str, np.ndarray], dict[str, list[Outcome]]]: ...


@dataclass
class SearchConfig:
    method: str = 'multi_queue'
    models: tuple[str, ...] = ()            # slowest to fastest
    weights: tuple[float, ...] = ()         # one per model, decreasing (multi_queue)
    eps: float = 1.0
    time_limit_s: float = 300.0
    max_expansions: int = 10000
    duplicate_tolerance: float = 0.05       # per block of the state vector (see Problem.vector)
    seed: int = 0

    def check(self) -> None:
        if self.method not in METHODS:
            raise PlannerError(f'unknown method {self.method!r}: expected one of {", ".join(METHODS)}')
        if not self.models:
            raise PlannerError('no models given')
        if len(set(self.models)) != len(self.models):
            raise PlannerError(f'a model is named twice in {list(self.models)}')
        if self.method == 'single_model' and len(self.models) != 1:
            raise PlannerError(f'single_model takes exactly one model, got {len(self.models)}: {list(self.models)}')
        if self.method == 'multi_queue' and len(self.weights) != len(self.models):
            raise PlannerError(f'multi_queue needs one weight per model: {len(self.models)} models, '
                               f'{len(self.weights)} weights')
        if not self.time_limit_s > 0:
            raise PlannerError(f'the time limit must be positive, got {self.time_limit_s}')
        if self.max_expansions < 1:
            raise PlannerError(f'the expansion limit must be at least 1, got {self.max_expansions}')
        if not (self.eps >= 1.0 and math.isfinite(self.eps)):
            raise PlannerError(f'eps must be at least 1, got {self.eps}')


@dataclass
class Edge:
    parent: int
    action: Any
    model: str
    cost: float
    deviation: float | None   # the predicted deviation of the model that made it (None: not asked)
    # what the model predicted this action does from the parent: the node it reaches may be a
    # duplicate first found by another path, whose state is up to duplicate_tolerance away
    predicted: Any = None


@dataclass
class SearchNode:
    id: int
    state: Any
    g: float
    h: float
    edge: Edge | None                      # the cheapest known way here
    actions: list[Any] | None = None       # generated once, at the node's first expansion
    pending: list[int] = field(default_factory=list)   # indices into `actions` not evaluated yet
    closed: set[int] = field(default_factory=set)
    out_edges: list[tuple[int, Edge]] = field(default_factory=list)   # (child id, edge) made from here
    version: int = 0                       # bumped when g changes (stale heap entries are skipped)
    asked: dict[tuple[int, str], float] = field(default_factory=dict)   # (action index, model) -> d_hat
    # predictions that came with a deviation exchange (SpeculatingEvaluator), used when chosen
    predicted: dict[tuple[int, str], Outcome] = field(default_factory=dict)


@dataclass
class Step:
    action: Any
    model: str
    predicted: Any
    cost: float
    deviation: float | None


@dataclass
class SearchResult:
    plan_found: bool
    status: str                     # goal | time_limit | expansion_limit | exhausted | canceled | model_failure
    message: str
    steps: list[Step]
    cost: float
    expansions: int
    evaluations: dict[str, int]                    # per model
    evaluations_by_skill: dict[tuple[str, str], int]   # (skill, model) -> count
    deviation_queries: dict[str, int]              # per model: (state, action) pairs asked
    plan_time_s: float
    model_time_s: float                            # inside Evaluator.predict
    precondition_time_s: float                     # inside Evaluator.deviations (and the predictions sent with it)
    nodes: int
    # per model: predictions sent along with a deviation exchange, and of them those the search
    # used (counted in `evaluations` too); the rest were discarded (their precondition failed)
    speculative: dict[str, int] = field(default_factory=dict)
    speculative_used: dict[str, int] = field(default_factory=dict)

    @property
    def overhead_s(self) -> float:
        """The planner's own time: everything outside the model and precondition calls."""
        return max(0.0, self.plan_time_s - self.model_time_s - self.precondition_time_s)


class SearchRecord(Protocol):
    def expansion(self, **info: Any) -> None: ...


class _NullRecord:
    def expansion(self, **info: Any) -> None:
        pass


class _StateIndex:
    """Duplicate detection: states with the same signature (names, what is held) whose vectors
    differ by at most `tolerance` in every block of 3 numbers (a position, part of a quaternion)
    are the same node. Exact-key hits go through a dict; near misses through a vectorised scan of
    the nodes with the same signature."""

    def __init__(self, tolerance: float) -> None:
        self.tol = tolerance
        self.groups: dict[Hashable, tuple[list[int], list[np.ndarray]]] = {}
        self._stacked: dict[Hashable, np.ndarray] = {}

    def find(self, signature: Hashable, vector: np.ndarray) -> int | None:
        group = self.groups.get(signature)
        if group is None:
            return None
        ids, vectors = group
        mat = self._stacked.get(signature)
        if mat is None or len(mat) != len(vectors):
            mat = np.stack(vectors)
            self._stacked[signature] = mat
        blocks = vector_distance(vector, mat)
        best = int(np.argmin(blocks))
        return ids[best] if blocks[best] <= self.tol else None

    def add(self, signature: Hashable, vector: np.ndarray, node_id: int) -> None:
        ids, vectors = self.groups.setdefault(signature, ([], []))
        ids.append(node_id)
        vectors.append(np.asarray(vector, dtype=float))


class MultiModelSearch:
    """One search over one problem. `run()` returns a SearchResult."""

    def __init__(self, problem: Problem, evaluator: Evaluator, config: SearchConfig, *,
                 record: SearchRecord | None = None,
                 should_stop: Callable[[], bool] | None = None,
                 on_progress: Callable[[MultiModelSearch], None] | None = None,
                 clock: Callable[[], float] = time.perf_counter) -> None:
        config.check()
        self.problem = problem
        self.evaluator = evaluator
        self.config = config
        self.models = list(config.models)
        self.record = record or _NullRecord()
        self._keeps_record = not isinstance(self.record, _NullRecord)
        self.should_stop = should_stop or (lambda: False)
        self.on_progress = on_progress
        self.clock = clock
        self.rng = _random.Random(config.seed)
        if config.method == 'multi_queue':
            self.weights = [float(w) for w in config.weights]
            self.n_queues = len(self.models)
        else:
            self.weights = [1.0]
            self.n_queues = 1
        self.nodes: list[SearchNode] = []
        self.index = _StateIndex(config.duplicate_tolerance)
        self.queues: list[list[tuple[float, int, int, int]]] = [[] for _ in range(self.n_queues)]
        self._tie = itertools.count()
        self.expansions = 0
        self.evaluations = {m: 0 for m in self.models}
        self.evaluations_by_skill: dict[tuple[str, str], int] = {}
        self.deviation_queries = {m: 0 for m in self.models}
        self.speculative = {m: 0 for m in self.models}
        self.speculative_used = {m: 0 for m in self.models}
        self.model_time = 0.0
        self.precondition_time = 0.0
        self.t0 = 0.0

    # --- public -----------------------------------------------------------------------------------
    def run(self) -> SearchResult:
        self.t0 = self.clock()
        start = self._new_node(self.problem.start, 0.0, None)
        for q in range(self.n_queues):
            self._push(q, start)
        try:
            return self._loop()
        except ModelFailure as exc:
            return self._result(False, 'model_failure', f'model {exc.model} failed: {exc}', None)

    def elapsed(self) -> float:
        return self.clock() - self.t0

    # --- the loop ---------------------------------------------------------------------------------
    def _loop(self) -> SearchResult:
        cfg = self.config
        while True:
            if self.should_stop():
                return self._result(False, 'canceled', f'canceled after {self.expansions} expansions', None)
            if self.elapsed() > cfg.time_limit_s:
                return self._result(False, 'time_limit', f'no plan within the time limit of {cfg.time_limit_s:g} s '
                                    f'({self.expansions} expansions)', None)
            if self.expansions >= cfg.max_expansions:
                return self._result(False, 'expansion_limit', f'no plan within {cfg.max_expansions} expansions', None)
            q = self.select_queue()
            if q is None:
                return self._result(False, 'exhausted', f'the search space is exhausted after {self.expansions} '
                                    'expansions: no model could evaluate a path to the goal', None)
            _, _, node_id, _ = heapq.heappop(self.queues[q])
            node = self.nodes[node_id]
            goal = self.problem.is_goal(node.state)
            self.record.expansion(kind='expand', queue=q, node=node.id, g=node.g, h=node.h,
                                  f=node.g + cfg.eps * node.h, goal=goal, t=self.elapsed())
            if goal:
                return self._result(True, 'goal', f'plan found after {self.expansions} expansions', node)
            self.expansions += 1
            if q == 0:
                self._expand_full(node)
            else:
                self._expand_partial(node, q)
            if self.on_progress is not None:
                self.on_progress(self)

    def min_key(self, q: int) -> float:
        """The smallest f of queue q's live entries (inf when it has none); drops stale entries."""
        heap = self.queues[q]
        while heap:
            f, _, node_id, version = heap[0]
            node = self.nodes[node_id]
            if q in node.closed or version != node.version:
                heapq.heappop(heap)
                continue
            return f
        return math.inf

    def select_queue(self) -> int | None:
        """i = argmin_i w_i * OPEN_i.MINKEY(); ties to the faster model (the higher i)."""
        best, best_key = None, math.inf
        for q in range(self.n_queues):
            key = self.weights[q] * self.min_key(q)
            if key < math.inf and (best is None or key <= best_key):
                best, best_key = q, key
        return best

    # --- expansions -------------------------------------------------------------------------------
    def _pending(self, node: SearchNode) -> list[int]:
        if node.actions is None:
            node.actions = list(self.problem.actions(node.state))
            node.pending = list(range(len(node.actions)))
        return list(node.pending)

    def _expand_full(self, node: SearchNode) -> None:
        todo = self._pending(node)
        actions = node.actions
        assert actions is not None   # generated by _pending
        node.pending = []
        chosen: dict[str, list[int]] = {}
        devs: dict[int, float] = {}
        skipped: dict[int, str] = {}
        method = self.config.method
        if method == 'single_model':
            chosen[self.models[0]] = todo
        elif method == 'random':
            for i in todo:
                chosen.setdefault(self.rng.choice(self.models), []).append(i)
        else:
            d = self._deviations(node, todo, self.models, speculate=self.models)
            for i in todo:
                a = actions[i]
                for m in reversed(self.models):   # fastest first
                    if d[m][i] < self.problem.d_max(m, a):
                        chosen.setdefault(m, []).append(i)
                        devs[i] = d[m][i]
                        break
                else:
                    skipped[i] = 'no model: ' + ', '.join(
                        f'{m} d_hat {d[m][i]:.3f} >= {self.problem.d_max(m, a):.3f}' for m in self.models) \
                        if self._keeps_record else ''
        self._evaluate(node, chosen, devs, skipped, queue=0)
        node.closed.update(range(self.n_queues))
        node.predicted.clear()   # speculated predictions of actions no model was chosen for

    def _expand_partial(self, node: SearchNode, q: int) -> None:
        model = self.models[q]
        todo = self._pending(node)
        actions = node.actions
        assert actions is not None   # generated by _pending
        d = self._deviations(node, todo, [model], speculate=[model])[model]
        inside = [i for i in todo if d[i] < self.problem.d_max(model, actions[i])]
        taken = set(inside)
        node.pending = [i for i in todo if i not in taken]
        left = {i: f'{model} d_hat {d[i]:.3f} >= {self.problem.d_max(model, actions[i]):.3f}'
                for i in node.pending} if self._keeps_record else {}
        self._evaluate(node, {model: inside} if inside else {}, {i: d[i] for i in inside}, left, queue=q, deferred=True)
        for i in node.pending:   # this model's speculated predictions of the actions it declined
            node.predicted.pop((i, model), None)
        node.closed.add(q)
        if not node.pending:
            # every action has been evaluated: no other queue has anything left to do here
            node.closed.update(range(self.n_queues))

    def _deviations(self, node: SearchNode, todo: list[int], models: Sequence[str],
                    speculate: Sequence[str] = ()) -> dict[str, dict[int, float]]:
        """Predicted deviations of `models` for the node's actions `todo`, each pair asked once: what
        another queue asked before comes from the node's cache. One batch per model, all models at once.
        Of `speculate`, the models the evaluator finds cheap enough (SpeculatingEvaluator) are asked
        for the same actions' predictions in the same exchange (kept in the node for `_evaluate`)."""
        assert node.actions is not None
        ask = {m: [i for i in todo if (i, m) not in node.asked] for m in models}
        ask = {m: idx for m, idx in ask.items() if idx}
        if ask:
            batch = lambda idx: ([node.state] * len(idx), [node.actions[i] for i in idx])   # noqa: E731
            cheap = getattr(self.evaluator, 'speculable', None)
            spec = {m: [i for i in ask[m] if (i, m) not in node.predicted] for m in speculate
                    if m in ask and cheap is not None and cheap(m)}
            spec = {m: idx for m, idx in spec.items() if idx}
            t = self.clock()
            if spec:
                answers, preds = self.evaluator.deviations_and_predictions(  # type: ignore[attr-defined]
                    {m: batch(idx) for m, idx in ask.items()}, {m: batch(idx) for m, idx in spec.items()})
                for m, idx in spec.items():
                    outs = preds.get(m, [])
                    if len(outs) != len(idx):
                        raise ModelFailure(m, f'answered {len(outs)} predictions for {len(idx)} actions')
                    self.speculative[m] += len(idx)
                    node.predicted.update({(i, m): o for i, o in zip(idx, outs)})
            else:
                answers = self.evaluator.deviations({m: batch(idx) for m, idx in ask.items()})
            self.precondition_time += self.clock() - t
            for m, idx in ask.items():
                vals = np.asarray(answers.get(m, ()), dtype=float).reshape(-1)
                if len(vals) != len(idx):
                    raise ModelFailure(m, f'the deviation estimator answered {len(vals)} values for {len(idx)} pairs')
                self.deviation_queries[m] += len(idx)
                for i, v in zip(idx, vals):
                    # no estimate (NaN) never satisfies d_hat < d_max
                    node.asked[(i, m)] = float(v) if math.isfinite(v) else math.inf
        return {m: {i: node.asked[(i, m)] for i in todo} for m in models}

    def _evaluate(self, node: SearchNode, chosen: dict[str, list[int]], devs: dict[int, float],
                  skipped: dict[int, str], *, queue: int, deferred: bool = False) -> None:
        assert node.actions is not None
        actions = node.actions
        # what came with the deviations is not asked again
        missing = {m: [i for i in idx if (i, m) not in node.predicted] for m, idx in chosen.items() if idx}
        batches = {m: ([node.state] * len(idx), [actions[i] for i in idx]) for m, idx in missing.items() if idx}
        if batches:
            t = self.clock()
            answered = self.evaluator.predict(batches)
            self.model_time += self.clock() - t
            for m, (_, batch_actions) in batches.items():
                outs = answered.get(m, [])
                if len(outs) != len(batch_actions):
                    raise ModelFailure(m, f'answered {len(outs)} predictions for {len(batch_actions)} actions')
                node.predicted.update({(i, m): o for i, o in zip(missing[m], outs)})
        for m, idx in chosen.items():
            self.speculative_used[m] = self.speculative_used.get(m, 0) + sum(1 for i in idx if i not in missing.get(m, ()))
        results = {m: [node.predicted.pop((i, m)) for i in idx] for m, idx in chosen.items() if idx}
        # the expansion's report, in words: only for a record that keeps it (describing every action
        # costs more than a fast model's prediction of it)
        keep = self._keeps_record
        report = []
        for m, idx in chosen.items():
            if not idx:
                continue
            self.evaluations[m] += len(idx)
            for i, out in zip(idx, results[m]):
                a = actions[i]
                key = (self.problem.skill_of(a), m)
                self.evaluations_by_skill[key] = self.evaluations_by_skill.get(key, 0) + 1
                entry: dict[str, Any] = {'action': self.problem.describe(a) if keep else '', 'model': m,
                                         'deviation': devs.get(i)}
                if out.failed:
                    raise ModelFailure(m, out.reason or 'failed without a reason')
                if not out.applicable:
                    entry.update(result='not applicable', reason=out.reason)
                elif not (out.cost >= 0.0 and math.isfinite(out.cost)):
                    raise ModelFailure(m, f'cost {out.cost} for {self.problem.describe(a)}')
                else:
                    child, how = self._add_successor(node, a, m, out, devs.get(i))
                    entry.update(result=how, child=child)
                report.append(entry)
        if not keep:
            return
        for i, why in skipped.items():
            report.append({'action': self.problem.describe(actions[i]), 'model': None,
                           'result': 'deferred' if deferred else 'skipped', 'reason': why})
        self.record.expansion(kind='actions', queue=queue, node=node.id, actions=report)

    # --- the graph --------------------------------------------------------------------------------
    def _new_node(self, state: Any, g: float, edge: Edge | None, key: tuple[Hashable, np.ndarray] | None = None) -> SearchNode:
        """`key`: the state's (signature, vector) where the caller has them already."""
        node = SearchNode(len(self.nodes), state, g, float(self.problem.heuristic(state)), edge)
        self.nodes.append(node)
        signature, vector = key if key is not None else (self.problem.signature(state), self.problem.vector(state))
        self.index.add(signature, vector, node.id)
        return node

    def _push(self, q: int, node: SearchNode) -> None:
        f = node.g + self.config.eps * node.h
        heapq.heappush(self.queues[q], (f, next(self._tie), node.id, node.version))

    def _add_successor(self, parent: SearchNode, action: Any, model: str, out: Outcome,
                       deviation: float | None) -> tuple[int, str]:
        cost = float(out.cost)
        g = parent.g + cost
        edge = Edge(parent.id, action, model, cost, deviation, out.next_state)
        key = (self.problem.signature(out.next_state), self.problem.vector(out.next_state))
        found = self.index.find(*key)
        if found is None:
            child = self._new_node(out.next_state, g, edge, key)
            parent.out_edges.append((child.id, edge))
            for q in range(self.n_queues):
                self._push(q, child)
            return child.id, 'new'
        child = self.nodes[found]
        parent.out_edges.append((child.id, edge))
        # costs are never negative, so a strictly cheaper path cannot run through the node itself
        if g < child.g - 1e-12:
            self._improve(child, g, edge)
            return child.id, 'duplicate, re-parented (cheaper)'
        return child.id, 'duplicate'

    def _improve(self, node: SearchNode, g: float, edge: Edge) -> None:
        """A cheaper path to `node`: re-parent it, requeue it where it is still open, and pass the
        saving on to the nodes reached from it (their cheapest known path may now run through it)."""
        stack = [(node, g, edge)]
        while stack:
            n, g_new, e = stack.pop()
            if g_new >= n.g - 1e-12:
                continue
            n.g, n.edge = g_new, e
            n.version += 1
            for q in range(self.n_queues):
                if q not in n.closed:
                    self._push(q, n)
            for child_id, out in n.out_edges:
                stack.append((self.nodes[child_id], g_new + out.cost, out))

    # --- results ----------------------------------------------------------------------------------
    def path_to(self, node: SearchNode) -> list[Step]:
        steps: list[Step] = []
        seen = set()
        while node.edge is not None and node.id not in seen:
            seen.add(node.id)
            e = node.edge
            steps.append(Step(e.action, e.model, node.state if e.predicted is None else e.predicted, e.cost, e.deviation))
            node = self.nodes[e.parent]
        return steps[::-1]

    def _result(self, found: bool, status: str, message: str, goal: SearchNode | None) -> SearchResult:
        steps = self.path_to(goal) if goal is not None else []
        return SearchResult(found, status, message, steps, goal.g if goal is not None else math.inf,
                            self.expansions, dict(self.evaluations), dict(self.evaluations_by_skill),
                            dict(self.deviation_queries), self.elapsed(), self.model_time, self.precondition_time,
                            len(self.nodes), dict(self.speculative), dict(self.speculative_used))
