"""Plan execution (mde_planner.execution.PlanExecutor) without a graph: a plan found in process for
rod_in_box, executed against a fake arm whose world moves as a transition model says (or fails,
misses, goes silent, is canceled), a fake perception that reports the arm's world after each skill,
and a sink that keeps the transitions."""
from __future__ import annotations

import itertools

import numpy as np
import pytest
from mde_core.tasks import load_task
from mde_core.world import SkillCall, WorldState, held_object
from mde_models.models import make_model
from mde_planner.execution import GoalAborted, PlanExecutor, Replan, SkillRun
from mde_planner.problem import InProcessEvaluator, RodTaskProblem, RuleOracle, plan_request
from mde_planner.search import MultiModelSearch

TASK = load_task('rod_in_box')
MODEL = make_model('analytical_pick_place')


@pytest.fixture(scope='module')
def plan():
    start = TASK.start_state(np.random.default_rng(11))
    req = plan_request(task='rod_in_box', method='multi_queue', models=['analytical_pick_place'], seed=11,
                       rods=[r.name for r in start.rods()], timeout_s=60.0)
    found = MultiModelSearch(RodTaskProblem(req.task, start, req.target_rod),
                             InProcessEvaluator({'analytical_pick_place': MODEL}, 'rod_in_box', RuleOracle()),
                             req.config).run()
    assert found.plan_found and len(found.steps) >= 2
    return start, req.target_rod, found.steps


class FakeArm:
    """The world moves as the analytical model predicts, unless `outcomes` says otherwise for a step:
    'fail' (reported failed, world unchanged), 'miss' (reported done, world unchanged), 'cancel'."""

    name = '/fake_arm/execute_skill'

    def __init__(self, world: WorldState, outcomes: dict[int, str] | None = None, ready: bool = True) -> None:
        self.start = world.copy()
        self.world, self.outcomes, self._ready = world, outcomes or {}, ready
        self.calls: list[SkillCall] = []

    def ready(self, timeout_s: float) -> bool:
        return self._ready

    def run(self, call, should_cancel):
        self.calls.append(call)
        what = self.outcomes.get(len(self.calls), 'ok')
        if what == 'cancel':
            return None
        if what == 'fail':
            return SkillRun(False, 'the gripper closed on nothing')
        if what == 'fault':
            return SkillRun(False, 'libfranka: motion aborted by reflex', fault=True)
        if what == 'unavailable':
            return SkillRun(False, 'the arm takes no skill until it is recovered', fault=True, ran=False)
        held = held_object(self.world)
        if what in ('ok', 'slip', 'rim'):
            self.world = MODEL.predict([self.world], [call], TASK)[0].next_state
        if what == 'rim' and held is not None:   # dropped as predicted, but it came to rest on the rim
            rod = self.world.object(held.name)
            rod.position = rod.position + np.array([0.0, 0.0, TASK.box['size'][2]])
        if what == 'slip' and held is not None:   # the rod leaves the fingers on the way, lands where it started
            rod = self.world.object(held.name)
            rod.position, rod.quaternion = self.start.object(held.name).position.copy(), self.start.object(held.name).quaternion.copy()
            rod.held = False
        return SkillRun(True, 'done')


class FakePerception:
    def __init__(self, arm: FakeArm, silent_after: int | None = None) -> None:
        self.arm, self.silent_after = arm, silent_after
        self.clock = itertools.count(1)

    def now(self) -> float:
        return float(next(self.clock))

    def state_after(self, t, timeout_s):
        if self.silent_after is not None and len(self.arm.calls) > self.silent_after:
            return None
        return self.arm.world.copy()


class Sink:
    def __init__(self) -> None:
        self.started: list[int] = []
        self.rows: list[tuple] = []

    def step_started(self, step):
        self.started.append(step)

    def transition(self, step, state, call, next_state, plan_step, succeeded, t_done, report):
        assert report.step == step and report.call is call
        self.rows.append((step, state, call, next_state, plan_step, succeeded, report))


class SearchReplanner:
    """Plans again in process, from the state it is given (as the node does over the graph)."""

    def __init__(self, target: str, ignore_avoid: bool = False) -> None:
        self.target, self.ignore_avoid = target, ignore_avoid
        self.starts: list[WorldState] = []
        self.avoided: list[list] = []
        self.distrusted: list[list] = []

    def replan(self, state, time_left_s, avoid=(), distrust=()):
        self.starts.append(state)
        self.avoided.append(list(avoid))
        self.distrusted.append(list(distrust))
        req = plan_request(task='rod_in_box', models=['analytical_pick_place'], rods=[r.name for r in state.rods()],
                           target_rod=self.target, timeout_s=min(60.0, time_left_s))
        found = MultiModelSearch(RodTaskProblem(req.task, state, req.target_rod, avoid=[] if self.ignore_avoid else avoid),
                                 InProcessEvaluator({'analytical_pick_place': MODEL}, 'rod_in_box', RuleOracle()),
                                 req.config).run()
        return Replan(list(found.steps), found.message, found.plan_time_s)


def d_max(call):
    return TASK.raw['planner']['d_max'][call.skill]


def run(plan, outcomes=None, *, ready=True, silent_after=None, cancel=lambda: False, closed=False, max_replans=3):
    start, target, steps = plan
    arm = FakeArm(start.copy(), outcomes, ready)
    sink = Sink()
    seen = []
    ex = PlanExecutor(arm, FakePerception(arm, silent_after), sink, state_timeout_s=0.1, d_max=d_max)
    replanner = SearchReplanner(target) if closed else None
    out = ex.execute(TASK, target, steps, start, should_cancel=cancel, on_step=lambda k, n, c: seen.append((k, n)),
                     replanner=replanner, max_replans=max_replans)
    return out, arm, sink, seen


def test_a_plan_whose_world_follows_the_model_reaches_the_goal_and_every_step_is_a_transition(plan):
    start, target, steps = plan
    out, arm, sink, seen = run(plan)
    assert out.status == '' and out.goal_reached and out.steps_run == len(steps)
    assert [c for c in arm.calls] == [s.action for s in steps]
    assert seen == [(k, len(steps)) for k in range(1, len(steps) + 1)]
    assert sink.started == list(range(1, len(steps) + 1)) == [r[0] for r in sink.rows]
    assert out.notes[-2:] == [f'executed {len(steps)} steps', f'{target} is in the box']
    # each transition starts where the previous one ended, carries its step's model and prediction
    assert sink.rows[0][1] is start
    for (_, _, _, after, _, _, _), (_, before, _, _, _, _, _) in zip(sink.rows, sink.rows[1:]):
        assert after is before
    for row, step in zip(sink.rows, steps):
        assert row[4] is step and row[5] is True
    assert TASK.in_container(out.state, target)


def test_a_step_that_fails_on_the_arm_ends_the_execution_with_its_message(plan):
    out, arm, sink, _ = run(plan, {1: 'fail'})
    assert len(arm.calls) == 1 and out.steps_run == 1 and not out.goal_reached
    assert 'step 1 of' in out.notes[0] and 'failed on the arm: the gripper closed on nothing' in out.notes[0]
    assert sink.rows[0][5] is False   # the failed step is recorded too: it is data
    assert out.notes[-1].endswith('is NOT in the box')


def test_a_missed_pick_stops_before_the_next_step_whose_precondition_does_not_hold(plan):
    start, _, steps = plan
    assert steps[0].action.skill == 'pick'
    out, arm, _, _ = run(plan, {1: 'miss'})
    assert len(arm.calls) == 1, 'the drop must not be sent when nothing is held'
    assert out.notes[0].startswith(f'stopped before step 2 of {len(steps)}')
    assert 'does not meet its precondition' in out.notes[0]


def test_no_state_after_a_step_aborts_rather_than_acting_on_a_stale_one(plan):
    with pytest.raises(GoalAborted, match='no new world state within 0.1 s after step 1') as err:
        run(plan, silent_after=0)
    assert err.value.status == 'no_state'


def test_an_arm_that_does_not_answer_aborts_before_any_step(plan):
    with pytest.raises(GoalAborted, match='/fake_arm/execute_skill is not available') as err:
        run(plan, ready=False)
    assert err.value.status == 'no_arm'


def test_cancel_before_and_during_a_step(plan):
    out, arm, sink, _ = run(plan, {1: 'cancel'})
    assert out.status == 'canceled' and out.notes == [f'canceled during step 1 of {len(plan[2])}']
    assert sink.rows == []
    out, arm, _, _ = run(plan, cancel=lambda: True)
    assert out.status == 'canceled' and arm.calls == [] and out.notes[0].startswith('canceled before step 1')


def test_steps_after_the_goal_holds_are_not_run(plan):
    start, target, steps = plan
    # the plan once more after itself: the goal holds after the first copy, the second is not needed
    out, arm, _, _ = run((start, target, list(steps) + list(steps)))
    assert len(arm.calls) == len(steps) and out.goal_reached
    assert f'the goal was reached after step {len(steps)} of {2 * len(steps)}' in out.notes[0]


# --- monitoring and closed loop -------------------------------------------------------------------
def test_every_executed_step_is_monitored_against_its_prediction_and_d_max(plan):
    out, _, _, _ = run(plan)
    assert [r.step for r in out.reports] == list(range(1, len(plan[2]) + 1))
    for r, step in zip(out.reports, plan[2]):
        # the fake world does exactly what the model predicted: no deviation at all
        assert r.deviation == pytest.approx(0.0, abs=1e-9) and not r.exceeded
        assert r.d_max == d_max(step.action) and r.model == step.model
    out, _, _, _ = run(plan, {2: 'slip'})
    slipped = out.reports[1]
    assert slipped.exceeded and slipped.deviation > slipped.d_max and slipped.succeeded
    # the plan's d_hat came from the rule oracle (0.02 where it trusts the model): the step is marked
    assert slipped.underestimated and not out.reports[0].underestimated
    assert not out.replans and not out.goal_reached   # open loop: noticed, not acted on


def test_closed_loop_replans_after_a_drop_that_went_elsewhere_and_reaches_the_goal(plan):
    start, target, steps = plan
    out, arm, sink, _ = run(plan, {2: 'slip'}, closed=True)
    assert out.goal_reached, out.notes
    assert len(out.replans) == 1 and out.replans[0].after_step == 2 and out.replans[0].steps >= 2
    assert 'deviated' in out.replans[0].reason and 'over its d_max' in out.replans[0].reason
    assert len(arm.calls) == 2 + out.replans[0].steps
    assert [r[0] for r in sink.rows] == list(range(1, len(arm.calls) + 1))   # steps numbered on through the replan
    assert out.notes[-2:] == [f'executed {len(arm.calls)} steps (1 replans)', f'{target} is in the box']


def test_closed_loop_replans_when_the_next_precondition_fails_after_a_missed_pick(plan):
    # a pick the arm reports done that grasped nothing: the monitor sees it at once (the hand is not
    # where the model put it) and the planner plans again from there
    out, arm, _, _ = run(plan, {1: 'miss'}, closed=True)
    assert out.goal_reached and len(out.replans) == 1 and out.replans[0].after_step == 1
    assert 'over its d_max' in out.replans[0].reason
    assert [c.skill for c in arm.calls] == ['pick', 'pick', 'lift_and_drop']
    # open loop, the next step's precondition stops it (test_a_missed_pick_... above)


def test_a_call_that_failed_is_not_sent_again_from_the_same_state_another_is_tried(plan):
    from mde_planner.problem import similar_calls
    out, arm, _, _ = run(plan, {1: 'fail'}, closed=True)
    assert out.goal_reached and len(out.replans) == 1 and [c.skill for c in arm.calls] == ['pick', 'pick', 'lift_and_drop']
    assert not similar_calls(arm.calls[0], arm.calls[1])      # another grasp, not the one that failed
    out, arm, _, _ = run(plan, {1: 'fail', 2: 'fail', 3: 'fail'}, closed=True)
    # three grasps fail in turn: each replan offers one not tried yet; the rod's two others are end
    # grasps no precondition trusts, and the search says so (before any fourth call is sent)
    picks = arm.calls
    assert [c.skill for c in picks] == ['pick'] * 3 and len(out.replans) == 3 and not out.goal_reached
    assert all(not similar_calls(a, b) for i, a in enumerate(picks) for b in picks[i + 1:])
    assert out.notes[0].startswith('replanning after step 3 found no plan: the search space is exhausted')


def test_the_same_scene_perceived_with_noise_is_the_same_state_for_the_failed_calls(plan):
    """Perception's noise moves the calls generated from a scene by millimetres: the failed grasp
    is still recognised and not offered again; a rod moved by centimetres makes a new state."""
    from mde_planner.problem import RodTaskProblem, similar_calls
    start, target, _ = plan
    calls = RodTaskProblem(TASK, start, target).actions(start)
    failed = calls[0]
    noisy = start.copy()
    for rod in noisy.rods():
        rod.position = rod.position + np.array([0.003, -0.002, 0.001])
    noisy.ee_position = noisy.ee_position + np.array([0.0, 0.15, 0.2])   # the arm back from a failed grasp
    problem = RodTaskProblem(TASK, noisy, target, avoid=[(failed, start)])
    offered = problem.actions(noisy)
    assert len(offered) == len(calls) - 1 and problem.avoided == 1
    assert not any(similar_calls(c, failed) for c in offered)
    moved = start.copy()
    rod = moved.object(failed.target)
    rod.position = rod.position + np.array([0.06, 0.0, 0.0])
    assert len(RodTaskProblem(TASK, moved, target, avoid=[(failed, start)]).actions(moved)) == len(calls)
    # the other rod nudged by the failed grasp: the grasp's own situation is as it was
    nudged = start.copy()
    other = next(r for r in nudged.rods() if r.name != failed.target)
    other.position = other.position + np.array([0.05, 0.03, 0.0])
    assert len(RodTaskProblem(TASK, nudged, target, avoid=[(failed, start)]).actions(nudged)) == len(calls) - 1


def test_a_replan_that_proposes_the_failed_call_again_from_the_same_state_stops(plan):
    start, target, steps = plan
    arm = FakeArm(start.copy(), {1: 'fail'})
    replanner = SearchReplanner(target, ignore_avoid=True)
    out = PlanExecutor(arm, FakePerception(arm), Sink(), state_timeout_s=0.1, d_max=d_max).execute(
        TASK, target, steps, start, replanner=replanner)
    assert len(arm.calls) == 1 and len(out.replans) == 1 and not out.goal_reached
    assert 'proposes pick' in out.notes[0] and 'again from a state where it went wrong' in out.notes[0]
    assert len(replanner.avoided[0]) == 1 and replanner.avoided[0][0][0] is arm.calls[0]


def test_an_arm_fault_ends_the_goal_without_a_replan_and_nothing_more_is_sent_to_the_arm(plan):
    # a reflex: the arm stopped itself; closed loop would replan a plain failure, but not this
    out, arm, sink, _ = run(plan, {1: 'fault'}, closed=True)
    assert len(arm.calls) == 1 and not out.replans and not out.goal_reached
    assert 'stopped by an arm fault' in out.notes[0] and 'reflex' in out.notes[0] and 'no replan' in out.notes[0]
    assert sink.rows[0][5] is False   # recorded: it is data too


def test_an_arm_that_took_nothing_ends_the_goal_and_no_transition_is_recorded(plan):
    # the arm refuses every skill until it is recovered (or is unreachable): nothing happened to learn from
    out, arm, sink, _ = run(plan, {1: 'unavailable'}, closed=True)
    assert len(arm.calls) == 1 and not out.replans and not out.goal_reached
    assert 'not taken by the arm' in out.notes[0] and 'recovered' in out.notes[0]
    assert sink.rows == []


def test_the_replans_are_bounded_and_zero_means_open_loop_behaviour(plan):
    out, arm, _, _ = run(plan, {2: 'slip', 4: 'slip', 6: 'slip'}, closed=True, max_replans=2)
    assert len(out.replans) == 2 and not out.goal_reached and out.notes[0] == 'no replan left (2 made)'
    out, _, _, _ = run(plan, {1: 'miss'}, closed=True, max_replans=0)
    assert out.replans == [] and out.notes[0] == 'no replan left (0 made)'


def test_a_state_without_the_target_rod_ends_the_goal_with_a_message_not_a_loop(plan):
    start, target, steps = plan

    class Vanish(FakeArm):
        def run(self, call, should_cancel):
            r = super().run(call, should_cancel)
            self.world.objects = [o for o in self.world.objects if o.name != target]
            return r
    arm = Vanish(start.copy())
    replanner = SearchReplanner(target)
    out = PlanExecutor(arm, FakePerception(arm), Sink(), state_timeout_s=0.1, d_max=d_max).execute(
        TASK, target, steps, start, replanner=replanner)
    assert len(arm.calls) == 1 and replanner.starts == [] and not out.goal_reached
    assert f'{target} is not perceived' in out.notes[0]


def test_a_cancel_during_replanning_ends_the_goal_as_canceled(plan):
    start, target, steps = plan
    flag = {'cancel': False}

    class CancelingReplanner(SearchReplanner):
        def replan(self, state, time_left_s, avoid=(), distrust=()):
            flag['cancel'] = True
            return super().replan(state, time_left_s, avoid, distrust)
    arm = FakeArm(start.copy(), {1: 'miss'})
    out = PlanExecutor(arm, FakePerception(arm), Sink(), state_timeout_s=0.1, d_max=d_max).execute(
        TASK, target, steps, start, replanner=CancelingReplanner(target), should_cancel=lambda: flag['cancel'])
    assert out.status == 'canceled' and len(arm.calls) == 1
    assert out.notes[-1] == 'canceled while replanning after step 1'


def test_the_execution_goes_into_the_search_record_and_explain_tells_it(plan):
    from mde_planner.record import execution_record, summarize
    out, _, _, _ = run(plan, {2: 'slip'}, closed=True)
    doc = {'goal': {'task': 'rod_in_box'}, 'expansions': [], 'result': {}, 'execution': execution_record(out, open_loop=False)}
    ex = doc['execution']
    assert len(ex['steps']) == len(out.reports) and ex['steps'][1]['exceeded'] and ex['replans'][0]['after_step'] == 2
    text = summarize(doc)
    assert f'executed (closed loop): {len(out.reports)} steps, 1 replans, goal reached' in text
    assert 'OVER d_max' in text and 'replan after step 2: step 2 of' in text


def test_a_perceived_state_whose_rods_swap_names_ends_the_goal_without_acting_on_it(plan):
    start, target, steps = plan

    class Swapping(FakeArm):
        def run(self, call, should_cancel):
            r = super().run(call, should_cancel)
            a, b = self.world.object('rod_0'), self.world.object('rod_1')
            a.name, b.name = 'rod_1', 'rod_0'
            return r
    arm = Swapping(start.copy())
    replanner = SearchReplanner(target)
    out = PlanExecutor(arm, FakePerception(arm), Sink(), state_timeout_s=0.1, d_max=d_max).execute(
        TASK, target, steps, start, replanner=replanner)
    assert len(arm.calls) == 1 and replanner.starts == [] and not out.goal_reached
    assert 'perception confused rods' in out.notes[0] and 'not acting on it' in out.notes[0]


def test_closed_loop_goes_on_when_the_last_step_ran_as_predicted_but_the_goal_is_not_there(plan):
    """The drop lands its rod on the rim, within d_max of the prediction: open loop ends unreached;
    closed loop plans again from there and reaches the goal."""
    start, target, steps = plan
    last = len(steps)
    out, arm, _, _ = run(plan, {last: 'rim'})
    assert not out.goal_reached and not out.replans and out.reports[-1].deviation < out.reports[-1].d_max
    out, arm, _, _ = run(plan, {last: 'rim'}, closed=True)
    assert out.goal_reached, out.notes
    assert len(out.replans) == 1 and f'with {target} not in the box' in out.replans[0].reason, out.replans
    assert len(arm.calls) > last


def test_with_no_precondition_holding_the_replan_falls_back_to_the_slowest_model_alone(plan):
    """A rod held near its end (pivoted: no MDE trusts a drop of it): multi_queue's search is
    exhausted; the replanner plans once more with the goal's slowest model and no precondition,
    and says so. With the fallback off, no plan."""
    from mde_planner.execution import SearchReplanner
    start, target, _ = plan
    problem = RodTaskProblem(TASK, start, target)
    oracle = RuleOracle()
    end = next(c for c in problem.actions(start) if c.skill == 'pick' and c.target == target
               and oracle.deviations('analytical_pick_place', [start], [c], 'rod_in_box')[0] > 0.03)
    held = MODEL.predict([start], [end], TASK)[0].next_state
    assert held_object(held) is not None
    req = plan_request(task='rod_in_box', method='multi_queue', models=['analytical_pick_place'], seed=11,
                       rods=[r.name for r in start.rods()], target_rod=target, timeout_s=30.0)

    def evaluator():
        return InProcessEvaluator({'analytical_pick_place': MODEL}, 'rod_in_box', oracle)
    got = SearchReplanner(TASK, target, req.config, evaluator, left_s=30.0).replan(held, 30.0)
    assert got.steps and [s.action.skill for s in got.steps] == ['lift_and_drop']
    assert 'planned with analytical_pick_place alone, without precondition' in got.fallback
    assert 'exhausted' in got.fallback
    off = SearchReplanner(TASK, target, req.config, evaluator, left_s=30.0, fallback=False).replan(held, 30.0)
    assert not off.steps and not off.fallback and 'exhausted' in off.message


class _TrustAll:
    """Every precondition holds (d_hat 0): whichever model is tried first plans every step."""

    def deviations(self, model, states, calls, task):
        return np.zeros(len(calls))


def _two_model_replanner(target, timeout_s=30.0):
    """multi_queue over a slow and a fast model (the analytical model under both names: the test is
    about which one plans a step, not about what it predicts)."""
    from mde_planner.execution import SearchReplanner
    req = plan_request(task='rod_in_box', method='multi_queue', models=['simulator', 'analytical_pick_place'], seed=11,
                       rods=['rod_0', 'rod_1'], target_rod=target, timeout_s=timeout_s)

    def evaluator():
        return InProcessEvaluator({'simulator': MODEL, 'analytical_pick_place': MODEL}, 'rod_in_box', _TrustAll())
    return req, evaluator, SearchReplanner(TASK, target, req.config, evaluator, left_s=timeout_s)


def test_a_distrusted_pair_is_planned_by_the_slower_model_and_the_slowest_stays_trusted(plan):
    start, target, _ = plan
    _, _, replanner = _two_model_replanner(target)
    plain = replanner.replan(start, 30.0)
    assert [s.model for s in plain.steps] == ['analytical_pick_place'] * len(plain.steps) and not plain.distrusted
    got = replanner.replan(start, 30.0, distrust=[('pick', 'analytical_pick_place'), ('lift_and_drop', 'simulator')])
    assert [(s.action.skill, s.model) for s in got.steps] == [('pick', 'simulator'), ('lift_and_drop', 'analytical_pick_place')]
    assert got.distrusted == [('pick', 'analytical_pick_place')]     # the goal's slowest model is the last resort


@pytest.mark.parametrize('distrust', [True, False])
def test_a_step_that_went_wrong_where_its_precondition_held_is_not_trusted_to_that_model_again(plan, distrust):
    start, target, _ = plan
    req, evaluator, replanner = _two_model_replanner(target)
    found = MultiModelSearch(RodTaskProblem(TASK, start, target), evaluator(), req.config).run()
    assert found.steps[0].model == 'analytical_pick_place' and found.steps[0].deviation == 0.0
    arm = FakeArm(start.copy(), {1: 'fail'})
    out = PlanExecutor(arm, FakePerception(arm), Sink(), state_timeout_s=0.1, d_max=d_max,
                       distrust_false_holds=distrust).execute(TASK, target, found.steps, start, replanner=replanner)
    assert out.goal_reached and len(out.replans) == 1, out.notes
    models = [r.model for r in out.reports]
    told = [n for n in out.notes if 'do not trust analytical_pick_place for pick' in n]
    if distrust:
        assert models == ['analytical_pick_place', 'simulator', 'analytical_pick_place']
        assert out.distrusted == [('pick', 'analytical_pick_place')] and len(told) == 1
        assert 'was trusted for pick at step 1 (d_hat 0.000 < d_max 0.030 m)' in told[0]
    else:
        assert models == ['analytical_pick_place'] * 3 and not out.distrusted and not told
