"""Plan execution (mde_planner.execution.PlanExecutor) without a graph: a plan found in process for
rod_in_box, executed against a fake arm whose world moves as a transition model says (or fails,
misses, goes silent, is canceled), a fake perception that reports the arm's world after each skill,
and a sink that keeps the transitions."""
from __future__ import annotations

import itertools

import numpy as np
import pytest
from mde_core.tasks import load_task
from mde_core.world import SkillCall, WorldState
from mde_models.models import make_model
from mde_planner.execution import GoalAborted, PlanExecutor, SkillRun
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
        if what == 'ok':
            self.world = MODEL.predict([self.world], [call], TASK)[0].next_state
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

    def transition(self, step, state, call, next_state, plan_step, succeeded, t_done):
        self.rows.append((step, state, call, next_state, plan_step, succeeded))


def run(plan, outcomes=None, *, ready=True, silent_after=None, cancel=lambda: False):
    start, target, steps = plan
    arm = FakeArm(start.copy(), outcomes, ready)
    sink = Sink()
    seen = []
    ex = PlanExecutor(arm, FakePerception(arm, silent_after), sink, state_timeout_s=0.1)
    out = ex.execute(TASK, target, steps, start, should_cancel=cancel, on_step=lambda k, n, c: seen.append((k, n)))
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
    for (_, _, _, after, _, _), (_, before, _, _, _, _) in zip(sink.rows, sink.rows[1:]):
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
