"""The rod tasks as search problems, in process: the analytical models and the rule oracle, the
search record and its summary."""
from __future__ import annotations

import json

import numpy as np
import pytest
from mde_core.tasks import load_task
from mde_models.models import make_model
from mde_planner.problem import InProcessEvaluator, RodTaskProblem, RuleOracle, plan_request
from mde_planner.record import SearchLog, load, summarize
from mde_planner.search import MultiModelSearch, PlannerError


def plan(task_name, method, models=(), seed=0, log=None):
    task = load_task(task_name)
    start = task.start_state(np.random.default_rng(seed))
    req = plan_request(task=task_name, method=method, models=models, seed=seed, rods=[r.name for r in start.rods()])
    ms = {m: make_model(m) for m in req.config.models}
    problem = RodTaskProblem(req.task, start, req.target_rod)
    return req, MultiModelSearch(problem, InProcessEvaluator(ms, task_name, RuleOracle()), req.config, record=log).run()


def test_plan_request_takes_the_task_settings_and_refuses_what_is_wrong():
    req = plan_request(task='rod_in_drawer', rods=['rod_0', 'rod_1'], seed=3)
    assert req.config.method == 'multi_queue' and req.target_rod == 'rod_1'
    assert req.config.models == ('simulator', 'analytical_pick_place', 'analytical_drawer')
    assert req.config.weights == (10.0, 1.1, 1.0) and req.config.eps == 10.0
    sub = plan_request(task='rod_in_drawer', method='one_queue', models=['analytical_drawer', 'simulator'])
    assert sub.config.models == ('simulator', 'analytical_drawer') and sub.config.weights == (10.0, 1.0)
    assert plan_request(task='rod_in_box', timeout_s=2.5).config.time_limit_s == 2.5
    assert plan_request(task='rod_in_box').config.time_limit_s == 300.0
    assert plan_request(task='rod_in_box', objects=['rod_0', 'rod_1', 'box']).task.container == 'box'
    for kw, text in [(dict(task='x'), 'unknown task'), (dict(task='rod_in_box', models=['analytical_drawer']), 'unknown model'),
                     (dict(task='rod_in_box', timeout_s=float('nan')), 'timeout_s'),
                     (dict(task='rod_in_box', target_rod='rod_3', rods=['rod_0']), 'unknown target rod'),
                     (dict(task='rod_in_drawer', objects=['rod_0', 'rod_1', 'box']), 'rod_in_drawer needs a drawer')]:
        with pytest.raises(PlannerError, match=text):
            plan_request(**kw)


def test_problem_vector_and_signature_tell_states_apart():
    task = load_task('rod_in_box')
    s = task.start_state(np.random.default_rng(0))
    p = RodTaskProblem(task, s, 'rod_0')
    moved = s.copy()
    moved.object('rod_0').position = moved.object('rod_0').position + [0.1, 0.0, 0.0]
    assert p.signature(s) == p.signature(moved)
    assert np.abs(p.vector(s) - p.vector(moved)).max() == pytest.approx(0.1)
    turned = s.copy()
    r = turned.object('rod_1')
    r.quaternion = np.array([r.quaternion[3], 0, 0, -r.quaternion[0]])  # the same rod, a half turn about z
    assert np.allclose(p.vector(s), p.vector(turned), atol=1e-9)
    with pytest.raises(PlannerError, match='unknown target rod'):
        RodTaskProblem(task, s, 'rod_9')


def test_a_target_standing_on_an_end_is_said_unreachable_and_the_other_rod_standing_is_no_matter():
    import math

    from mde_core.geometry import quat_from_yaw, quat_multiply
    task = load_task('rod_in_box')
    s = task.start_state(np.random.default_rng(0))
    r = s.object('rod_0')
    pitch = math.radians(85.0)
    r.quaternion = quat_multiply(quat_from_yaw(0.3), [math.cos(-pitch / 2), 0.0, math.sin(-pitch / 2), 0.0])
    r.position = np.array([r.position[0], r.position[1], r.size[0] / 2 * math.sin(pitch)])
    with pytest.raises(PlannerError, match=r'rod_0 cannot be reached: rod_0 stands on an end \(pitched 85 deg.*lay it down'):
        RodTaskProblem(task, s, 'rod_0')
    p = RodTaskProblem(task, s, 'rod_1')          # rod_0 standing aside: rod_1 is planned for as before
    assert p.actions(s) and all(c.target != 'rod_0' for c in p.actions(s) if c.skill == 'pick')


def test_multi_queue_plans_rod_in_box_with_the_fast_model_where_the_oracle_trusts_it():
    _, res = plan('rod_in_box', 'multi_queue', seed=0)
    assert res.plan_found and [s.action.skill for s in res.steps] == ['pick', 'lift_and_drop']
    assert set(s.model for s in res.steps) == {'analytical_pick_place'}
    assert res.evaluations['simulator'] == 0
    _, sim = plan('rod_in_box', 'single_model', ('simulator',), seed=0)
    assert sim.plan_found and res.plan_time_s < sim.plan_time_s


def test_rod_in_drawer_opens_the_drawer_with_the_drawer_model():
    _, res = plan('rod_in_drawer', 'multi_queue', seed=1)
    assert res.plan_found
    skills = [s.action.skill for s in res.steps]
    assert skills[0] == 'open_drawer' and skills[-1] == 'lift_and_drop'
    assert all(s.model == 'analytical_drawer' for s in res.steps if s.action.skill == 'open_drawer')


def test_the_search_record_says_what_was_evaluated_by_whom_and_what_was_left(tmp_path):
    log = SearchLog({'task': 'rod_in_box', 'method': 'multi_queue', 'target_rod': 'rod_0'})
    req, res = plan('rod_in_box', 'multi_queue', seed=0, log=log)
    path = log.write(tmp_path, 'goal', res, models=list(req.config.models))
    doc = load(path)
    assert doc['result']['evaluations'] == res.evaluations
    assert len(doc['expansions']) == res.expansions + 1          # and the goal's pop
    acts = [a for e in doc['expansions'] for a in e.get('actions', [])]
    assert sum(1 for a in acts if a['model']) == sum(res.evaluations.values())
    deferred = [a for a in acts if a['result'] == 'deferred']
    assert deferred and all('analytical_pick_place d_hat' in a['reason'] for a in deferred)
    text = summarize(doc)
    assert 'left for slower queues' in text and 'step 1: pick(' in text and 'by analytical_pick_place' in text
    json.dumps(doc)   # plain JSON all the way
    (tmp_path / 'bad.json').write_text('{nope')
    with pytest.raises(ValueError, match='not a search record'):
        load(tmp_path / 'bad.json')
