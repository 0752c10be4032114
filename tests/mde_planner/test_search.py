"""The multi-queue search on small synthetic problems (plain Python, no ROS, no rods)."""
from __future__ import annotations

import math

import numpy as np
import pytest
from mde_planner.search import MultiModelSearch, Outcome, PlannerError, SearchConfig


class GraphProblem:
    """States are named points in the plane; an action is an edge (src, dst). `dev[(model, src, dst)]`
    is a model's deviation on that edge (0 where absent); every model predicts dst exactly unless
    `wrong[(model, src, dst)]` names another state."""

    def __init__(self, points, edges, goal, *, dev=None, wrong=None, start='s', h=None):
        self.points = points
        self.edges = edges          # src -> [(dst, cost)]
        self.goal = goal
        self.dev = dev or {}
        self.wrong = wrong or {}
        self.start = start
        self.h = h or {}

    def actions(self, state):
        return [(state, dst) for dst, _ in self.edges.get(state, [])]

    def is_goal(self, state):
        return state == self.goal

    def heuristic(self, state):
        return self.h.get(state, 0.0)

    def signature(self, state):
        return 'point'

    def vector(self, state):
        x, y = self.points[state]
        return np.array([x, y, 0.0])

    def skill_of(self, action):
        return 'move'

    def d_max(self, model, action):
        return 0.5

    def describe(self, action):
        return f'{action[0]}->{action[1]}'

    def cost(self, action):
        return dict(self.edges[action[0]])[action[1]]


class CountingEvaluator:
    def __init__(self, problem):
        self.p = problem
        self.predicted = []     # (model, action) in call order
        self.asked = []
        self.calls = 0

    def predict(self, batches):
        self.calls += 1
        out = {}
        for m, (states, actions) in batches.items():
            res = []
            for _s, a in zip(states, actions):
                self.predicted.append((m, a))
                nxt = self.wrong.get((m, *a), a[1]) if hasattr(self, 'wrong') else self.p.wrong.get((m, *a), a[1])
                res.append(Outcome(nxt, self.p.cost(a), True))
            out[m] = res
        return out

    def deviations(self, batches):
        out = {}
        for m, (_states, actions) in batches.items():
            self.asked += [(m, a) for a in actions]
            out[m] = np.array([self.p.dev.get((m, *a), 0.0) for a in actions])
        return out


def run(problem, **cfg):
    cfg.setdefault('models', ('slow', 'fast'))
    cfg.setdefault('weights', (10.0, 1.0))
    ev = CountingEvaluator(problem)
    search = MultiModelSearch(problem, ev, SearchConfig(**cfg))
    return search, ev, search.run()


def line(n=4):
    pts = {f'n{i}': (float(i), 0.0) for i in range(n)}
    pts['s'] = pts.pop('n0')
    names = ['s'] + [f'n{i}' for i in range(1, n)]
    edges = {a: [(b, 1.0)] for a, b in zip(names, names[1:])}
    return pts, edges, names[-1]


def test_select_queue_follows_the_weighted_min_key_rule():
    pts, edges, goal = line()
    search = MultiModelSearch(GraphProblem(pts, edges, goal), CountingEvaluator(None),
                              SearchConfig(models=('slow', 'mid', 'fast'), weights=(10.0, 2.0, 1.0)))
    a = search._new_node('s', 1.0, None)      # f = 1
    b = search._new_node('n1', 4.0, None)     # f = 4
    c = search._new_node('n2', 30.0, None)    # f = 30
    search._push(0, a)   # 10 * 1 = 10
    search._push(1, b)   # 2 * 4 = 8
    search._push(2, c)   # 1 * 30 = 30
    assert search.select_queue() == 1
    search._push(2, search._new_node('n3', 7.9, None))   # 7.9 < 8
    assert search.select_queue() == 2
    # ties go to the faster model
    search2 = MultiModelSearch(GraphProblem(pts, edges, goal), CountingEvaluator(None),
                               SearchConfig(models=('slow', 'fast'), weights=(2.0, 1.0)))
    search2._push(0, search2._new_node('s', 1.0, None))   # 2
    search2._push(1, search2._new_node('n1', 2.0, None))  # 2
    assert search2.select_queue() == 1
    # an empty queue is never chosen; all empty: None
    search3 = MultiModelSearch(GraphProblem(pts, edges, goal), CountingEvaluator(None),
                               SearchConfig(models=('slow', 'fast'), weights=(10.0, 1.0)))
    assert search3.select_queue() is None
    search3._push(0, search3._new_node('s', 100.0, None))
    assert search3.select_queue() == 0


def test_expansion_order_matches_the_rule_at_every_step():
    """Replays a whole search: at every expansion, the queue taken is argmin_i w_i * minkey_i."""
    pts = {'s': (0, 0), 'a': (1, 0), 'b': (0, 1), 'c': (1, 1), 'g': (2, 2)}
    edges = {'s': [('a', 1.0), ('b', 1.0)], 'a': [('c', 1.0)], 'b': [('c', 3.0)], 'c': [('g', 1.0)]}
    dev = {('fast', 's', 'b'): 0.9, ('fast', 'c', 'g'): 0.9}
    problem = GraphProblem(pts, edges, 'g', dev=dev, h={'s': 2, 'a': 1.5, 'b': 1.5, 'c': 1, 'g': 0})
    ev = CountingEvaluator(problem)
    chosen = []

    class Spy(MultiModelSearch):
        def select_queue(self):
            keys = [self.weights[q] * self.min_key(q) for q in range(self.n_queues)]
            q = super().select_queue()
            if q is not None:
                best = min(keys)
                assert keys[q] == best and all(keys[j] > best for j in range(q + 1, self.n_queues))
            chosen.append(q)
            return q

    res = Spy(problem, ev, SearchConfig(models=('slow', 'fast'), weights=(3.0, 1.0), eps=1.0)).run()
    assert res.plan_found and [s.action for s in res.steps] == [('s', 'a'), ('a', 'c'), ('c', 'g')]
    assert 0 in chosen and 1 in chosen
    # c -> g is outside the fast model's precondition: the slow model made that edge
    assert [s.model for s in res.steps] == ['fast', 'fast', 'slow']


def test_partial_expansion_leaves_actions_outside_the_precondition_for_other_queues():
    pts = {'s': (0, 0), 'a': (1, 0), 'b': (0, 1), 'g': (3, 3)}
    edges = {'s': [('a', 1.0), ('b', 1.0)], 'a': [('g', 1.0)], 'b': []}
    problem = GraphProblem(pts, edges, 'g', dev={('fast', 's', 'b'): 0.9})
    search, ev, res = run(problem, max_expansions=1)   # stop right after the first expansion
    start = search.nodes[0]
    assert res.status == 'expansion_limit'
    assert ('fast', ('s', 'a')) in ev.predicted
    assert not any(a == ('s', 'b') for _, a in ev.predicted)      # not evaluated by anyone yet
    assert [start.actions[i] for i in start.pending] == [('s', 'b')]
    assert start.closed == {1}                                    # closed in the fast queue only
    assert res.evaluations == {'slow': 0, 'fast': 1}
    # where the goal lies behind s->b, the anchor evaluates it with the slow model (the fast one is
    # not trusted there), and the plan takes it with the slow model and the rest with the fast one
    edges = {'s': [('a', 1.0), ('b', 1.0)], 'a': [], 'b': [('g', 1.0)]}
    problem = GraphProblem(pts, edges, 'g', dev={('fast', 's', 'b'): 0.9})
    search, ev, res = run(problem, weights=(1.0, 1.0))
    assert res.plan_found and res.status == 'goal'
    assert ('slow', ('s', 'b')) in ev.predicted and ('fast', ('s', 'b')) not in ev.predicted
    assert [(s.action, s.model) for s in res.steps] == [(('s', 'b'), 'slow'), (('b', 'g'), 'fast')]
    assert ('fast', ('s', 'b')) not in ev.predicted


def test_anchor_uses_the_fastest_model_whose_precondition_holds_and_drops_actions_none_holds():
    pts = {'s': (0, 0), 'a': (1, 0), 'b': (0, 1), 'c': (2, 0), 'g': (5, 5)}
    edges = {'s': [('a', 1.0), ('b', 1.0), ('c', 1.0)]}
    dev = {('fast', 's', 'b'): 0.9, ('fast', 's', 'c'): 0.9, ('slow', 's', 'c'): 0.7}
    problem = GraphProblem(pts, edges, 'g', dev=dev)
    search, ev, res = run(problem, method='one_queue', models=('slow', 'fast'))
    assert res.status == 'exhausted' and not res.plan_found
    assert sorted(ev.predicted) == [('fast', ('s', 'a')), ('slow', ('s', 'b'))]
    assert res.evaluations == {'slow': 1, 'fast': 1}
    assert 'no model could evaluate' in res.message


def test_a_cheaper_path_found_later_reparents_the_node_and_its_descendants():
    # s->x is cheap to reach but only the slow model may evaluate it; the fast path s->y->x costs more.
    pts = {'s': (0, 0), 'x': (1, 0), 'y': (0, 1), 'z': (2, 0), 'g': (3, 0)}
    edges = {'s': [('x', 1.0), ('y', 1.0)], 'y': [('x', 5.0)], 'x': [('z', 1.0)], 'z': [('g', 1.0)]}
    dev = {('fast', 's', 'x'): 0.9, ('fast', 'z', 'g'): 0.9}
    h = {'s': 3, 'x': 2, 'y': 2.5, 'z': 1, 'g': 0}
    problem = GraphProblem(pts, edges, 'g', dev=dev, h=h)
    search, ev, res = run(problem, weights=(50.0, 1.0), eps=1.0)
    assert res.plan_found
    x = next(n for n in search.nodes if n.state == 'x')
    z = next(n for n in search.nodes if n.state == 'z')
    # x was first reached through y (g = 6), then by the anchor's s->x (g = 1): re-parented
    assert ('slow', ('s', 'x')) in ev.predicted
    assert x.edge.parent == 0 and x.g == pytest.approx(1.0)
    assert z.g == pytest.approx(2.0)            # the saving was passed on to x's successor
    assert [s.action for s in res.steps] == [('s', 'x'), ('x', 'z'), ('z', 'g')]
    assert res.cost == pytest.approx(3.0)
    assert sum(1 for n in search.nodes if n.state == 'x') == 1


def branching():
    """A small tree with a goal, and the fast model distrusted on three of its edges."""
    pts = {f'p{i}': (float(i), float(i % 3)) for i in range(8)}
    pts['s'] = (-1.0, -1.0)
    pts['g'] = (9.0, 9.0)
    edges = {'s': [('p0', 1.0), ('p1', 2.0), ('p2', 1.5)], 'p0': [('p3', 1.0), ('p4', 1.0)],
             'p1': [('p5', 1.0)], 'p2': [('p6', 1.0)], 'p3': [('g', 1.0)], 'p4': [('p7', 1.0)]}
    dev = {('fast', 's', 'p1'): 0.9, ('fast', 'p0', 'p4'): 0.9, ('fast', 'p3', 'g'): 0.8}
    return pts, edges, dev


def test_evaluations_are_counted_exactly():
    pts, edges, dev = branching()
    for method in ('multi_queue', 'one_queue', 'random'):
        problem = GraphProblem(pts, edges, 'g', dev=dev)
        search, ev, res = run(problem, method=method, weights=(2.0, 1.0))
        assert res.plan_found, method
        for m in ('slow', 'fast'):
            assert res.evaluations[m] == sum(1 for mm, _ in ev.predicted if mm == m), method
        assert sum(res.evaluations_by_skill.values()) == len(ev.predicted)
        # every (action, model) pair evaluated at most once: nothing is evaluated twice
        assert len(set(ev.predicted)) == len(ev.predicted), method
        # each (state, action, model) deviation asked at most once, across queues
        assert len(set(ev.asked)) == len(ev.asked), method
        assert sum(res.deviation_queries.values()) == len(ev.asked)


def test_duplicates_within_the_tolerance_merge():
    pts = {'s': (0, 0), 'a': (1.0, 0), 'a2': (1.03, 0.0), 'far': (1.2, 0.0), 'g': (2, 0)}
    edges = {'s': [('a', 1.0), ('a2', 1.5), ('far', 1.0)], 'a': [('g', 1.0)], 'a2': [('g', 1.0)], 'far': []}
    problem = GraphProblem(pts, edges, 'g')
    search, _, res = run(problem, method='single_model', models=('slow',), duplicate_tolerance=0.05)
    states = [n.state for n in search.nodes]
    assert 'a' in states and 'a2' not in states     # a2 lies 0.03 from a: the same node
    assert 'far' in states                           # 0.2 away: its own node
    search, _, res = run(problem, method='single_model', models=('slow',), duplicate_tolerance=0.01)
    assert 'a2' in [n.state for n in search.nodes]


def test_the_limits_end_the_search_with_a_clear_result():
    # an endless chain: no goal is ever reached
    class Endless(GraphProblem):
        def actions(self, state):
            return [(state, state + 1)]

        def vector(self, state):
            return np.array([float(state), 0.0, 0.0])

        def cost(self, action):
            return 1.0

    p = Endless({}, {}, goal=-1, start=0)
    _, _, res = run(p, method='single_model', models=('slow',), max_expansions=25)
    assert not res.plan_found and res.status == 'expansion_limit' and res.expansions == 25
    assert '25 expansions' in res.message

    clock = iter(range(0, 10**6)).__next__    # one "second" per clock reading
    search = MultiModelSearch(p, CountingEvaluator(p), SearchConfig(models=('slow',), method='single_model',
                                                                     time_limit_s=30.0), clock=lambda: float(clock()))
    res = search.run()
    assert not res.plan_found and res.status == 'time_limit' and 'time limit of 30 s' in res.message
    assert res.expansions < 30

    stop_after = [3]
    search = MultiModelSearch(p, CountingEvaluator(p), SearchConfig(models=('slow',), method='single_model'),
                              should_stop=lambda: stop_after.__setitem__(0, stop_after[0] - 1) or stop_after[0] < 0)
    res = search.run()
    assert res.status == 'canceled' and not res.plan_found


def test_model_failure_is_not_a_missing_successor():
    pts, edges, goal = line()
    problem = GraphProblem(pts, edges, goal)

    class Failing(CountingEvaluator):
        def predict(self, batches):
            out = super().predict(batches)
            return {m: [Outcome(o.next_state, o.cost, False, 'simulator crashed', failed=True) for o in outs]
                    for m, outs in out.items()}

    res = MultiModelSearch(problem, Failing(problem), SearchConfig(models=('slow',), method='single_model')).run()
    assert res.status == 'model_failure' and 'slow' in res.message and 'crashed' in res.message


@pytest.mark.parametrize('cfg, text', [
    (dict(method='best_first', models=('a',)), 'unknown method'),
    (dict(method='single_model', models=('a', 'b')), 'exactly one model'),
    (dict(method='multi_queue', models=('a', 'b'), weights=(1.0,)), 'one weight per model'),
    (dict(method='one_queue', models=('a',), time_limit_s=-1.0), 'time limit'),
    (dict(method='one_queue', models=()), 'no models'),
    (dict(method='one_queue', models=('a', 'a')), 'named twice'),
])
def test_bad_configurations_are_refused_with_a_message(cfg, text):
    with pytest.raises(PlannerError, match=text):
        SearchConfig(**cfg).check()


def test_multi_queue_prefers_the_fast_model_where_it_is_trusted():
    """On a grid with two equally short routes, one trusted to the fast model: multi-queue finds the
    plan with far fewer slow evaluations than the one-queue ablation would need if the slow model were
    preferred, and never more than one-queue."""
    n = 5
    pts = {(i, j): (float(i), float(j)) for i in range(n) for j in range(n)}
    problem_pts = {('s' if k == (0, 0) else k): v for k, v in pts.items()}

    def name(k):
        return 's' if k == (0, 0) else k
    edges = {}
    for (i, j) in pts:
        out = []
        if i + 1 < n:
            out.append((name((i + 1, j)), 1.0))
        if j + 1 < n:
            out.append((name((i, j + 1)), 1.0))
        edges[name((i, j))] = out
    # the fast model is not trusted on any edge that moves along j at i > 0
    dev = {('fast', a, b): 0.9 for a, outs in edges.items() for b, _ in outs
           if a != 's' and b != 's' and a[0] > 0 and b[1] != a[1]}
    h = {name(k): float((n - 1 - k[0]) + (n - 1 - k[1])) for k in pts}
    goal = (n - 1, n - 1)
    mq = run(GraphProblem(problem_pts, edges, goal, dev=dev, h=h), eps=2.0)[2]
    oq = run(GraphProblem(problem_pts, edges, goal, dev=dev, h=h), method='one_queue', eps=2.0)[2]
    assert mq.plan_found and oq.plan_found
    assert mq.evaluations['slow'] <= oq.evaluations['slow']
    assert mq.cost == pytest.approx(2 * (n - 1))
    assert not math.isinf(mq.cost)


class SpeculatingCounter(CountingEvaluator):
    """Predicts a cheap model's actions in the deviation exchange (SpeculatingEvaluator)."""

    def __init__(self, problem, cheap=('fast',)):
        super().__init__(problem)
        self.cheap = set(cheap)
        self.exchanges = 0      # round trips: deviation exchanges (with their predictions) and predict calls
        self.speculated = []

    def speculable(self, model):
        return model in self.cheap

    def deviations(self, batches):
        self.exchanges += 1
        return super().deviations(batches)

    def predict(self, batches):
        self.exchanges += 1
        return super().predict(batches)

    def deviations_and_predictions(self, deviation_batches, predict_batches):
        assert set(predict_batches) <= self.cheap, 'only a cheap model is speculated'
        for m, (_s, actions) in predict_batches.items():
            assert [(m, a) for a in actions] == [(m, a) for a in deviation_batches[m][1] if (m, a) not in self.predicted]
            self.speculated += [(m, a) for a in actions]
        self.exchanges += 1
        devs = CountingEvaluator.deviations(self, deviation_batches)
        preds = CountingEvaluator.predict(self, predict_batches)
        self.calls -= 1
        return devs, preds


@pytest.mark.parametrize('method', ['multi_queue', 'one_queue'])
def test_speculated_predictions_change_nothing_but_the_round_trips(method):
    """The same plan, the same evaluations counted and the same expansions with a cheap model's
    predictions sent along with the deviations; fewer round trips; the discarded ones counted."""
    pts, edges, dev = branching()
    cfg = dict(models=('slow', 'fast'), weights=(2.0, 1.0), method=method)
    plain_ev = SpeculatingCounter(GraphProblem(pts, edges, 'g', dev=dev), cheap=())
    plain = MultiModelSearch(plain_ev.p, plain_ev, SearchConfig(**cfg)).run()
    spec_ev = SpeculatingCounter(GraphProblem(pts, edges, 'g', dev=dev))
    spec = MultiModelSearch(spec_ev.p, spec_ev, SearchConfig(**cfg)).run()
    assert plain.plan_found and spec.plan_found
    assert [str(s.action) for s in spec.steps] == [str(s.action) for s in plain.steps]
    assert [s.model for s in spec.steps] == [s.model for s in plain.steps]
    assert spec.expansions == plain.expansions and spec.evaluations == plain.evaluations
    assert spec.cost == plain.cost
    assert spec_ev.exchanges < plain_ev.exchanges
    assert plain.speculative == {'slow': 0, 'fast': 0}
    # the slow model is never speculated; every speculated prediction is counted, used or not
    assert spec.speculative['slow'] == 0 and spec.speculative['fast'] == len(spec_ev.speculated) > 0
    used = spec.speculative_used['fast']
    assert 0 < used <= spec.evaluations['fast']
    # discarded ones are those whose precondition failed: asked of the fast model with d_hat >= d_max
    refused = {a for m, a in spec_ev.speculated if dev.get((m, *a), 0.0) >= 0.5}
    assert spec.speculative['fast'] - used >= len(refused) > 0
