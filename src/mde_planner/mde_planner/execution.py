"""Executing a plan on the arm, step by step, open or closed loop: plain Python, the ROS adapters
live in node.py.

For each step the executor
1. stops early if the goal already holds (the target rod in its container, nothing held);
2. checks the step's skill against the state perception reports now (`skills.validate` and
   `skills.precondition`: the one place that decides whether a skill can run from a state; the
   bridge and the emulator call the same function again only to refuse a bad call sent by other
   clients);
3. runs the skill on the arm and waits for a world state perceived after it ended: never acting on
   a stale state;
4. monitors it: the deviation d between the step's prediction and the state perceived after it
   (the measure that labels the MDEs, mde_estimators.deviation), beside the step's d_max and the
   MDE's estimate d_hat when it was planned;
5. hands the transition (state, call, next state, the step's model and prediction, success) to
   the transition sink.

Open loop (the paper's execution): a step that fails on the arm, or whose precondition does not
hold, ends the execution with a message saying which and why. Closed loop (with a `Replanner`):
on such a step, on one whose observed d exceeds its d_max, and when the plan's last step leaves
the goal unreached (a rod that bounced off the rim), the planner plans again from the
perceived state with the time left, and execution goes on with the new plan, at most
`max_replans` times. Every call that went wrong (failed on the arm, or deviated over its d_max)
is handed to the replanner with the state it was sent from, and the replan offers none of them
again where it meets the same situation (problem.same_situation: its target where it was, within
problem.SAME_STATE_M, perception's noise with margin): a
grasp that closed on nothing is not resent from the same scene, another one is tried. A replan that
finds no plan, or proposes such a call anyway, ends it; so does a state nothing can be done from
(the target rod not perceived).
A missing or silent arm or a missing state aborts the goal (`GoalAborted`, with a status); a
cancel request ends it as `canceled`.

The arm, perception, the sink and the replanner are interfaces, so this runs the same against the
graph (node.py) and against fakes in the tests.
"""
from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
from mde_core.skills import SkillError, precondition, validate
from mde_core.tasks import Task
from mde_core.world import SkillCall, WorldState, held_object
from mde_estimators.deviation import state_deviation

from .problem import SAME_STATE_M, RodTaskProblem, same_situation, similar_calls
from .search import Evaluator, MultiModelSearch, PlannerError, SearchConfig, SearchResult, Step


class GoalAborted(Exception):
    """The goal cannot go on; the message says why, `status` names the kind (no_arm, no_state, ...)."""

    def __init__(self, message: str, status: str = 'aborted') -> None:
        super().__init__(message)
        self.status = status


@dataclass
class SkillRun:
    """What the arm reported for one skill: success and its message; `fault`: the arm stopped
    itself (a reflex): nothing more is sent to it for this goal."""
    succeeded: bool
    message: str
    fault: bool = False
    # when the skill ended, on the clock that stamps the arm's camera frames (the bridge's final
    # state's stamp): the state perceived next is one newer than that; None: the arm did not say,
    # and the time the result arrived stands in (later, so at worst one frame more is waited for)
    ended_at: float | None = None
    # False: the arm took nothing (unreachable, or refusing until recovered after a fault): no
    # transition happened, so none is recorded
    ran: bool = True


class Arm(Protocol):
    name: str   # how messages name it (e.g. its action)

    def ready(self, timeout_s: float) -> bool:
        """True once the arm answers requests (waits at most timeout_s)."""
        ...

    def run(self, call: SkillCall, should_cancel: Callable[[], bool]) -> SkillRun | None:
        """Run one skill to its end: its outcome, None if canceled meanwhile; GoalAborted if the
        arm does not accept it, goes silent or overruns."""
        ...


class Perception(Protocol):
    def now(self) -> float:
        """The clock the perceived states are stamped with (s)."""
        ...

    def state_after(self, t: float, timeout_s: float) -> WorldState | None:
        """The first state perceived after time t, None if none comes within timeout_s."""
        ...


class TransitionSink(Protocol):
    def step_started(self, step: int) -> None:
        """The arm is about to run step `step` (1-based): e.g. remember the true state now."""
        ...

    def transition(self, step: int, state: WorldState, call: SkillCall, next_state: WorldState,
                   plan_step: Step, succeeded: bool, t_done: float, report: StepReport) -> None:
        ...


@dataclass
class Replan:
    """A replanner's answer: the new plan's steps (empty: none found) and what the search said."""
    steps: list[Step]
    message: str
    plan_time_s: float = 0.0
    fallback: str = ''     # how the plan was found when the goal's own method found none ('' : it did)
    distrusted: list[tuple[str, str]] = field(default_factory=list)   # the (skill, model) pairs it did not trust


class Replanner(Protocol):
    def replan(self, state: WorldState, time_left_s: float,
               avoid: Sequence[tuple[SkillCall, WorldState]] = (),
               distrust: Sequence[tuple[str, str]] = ()) -> Replan:
        """Plan again for the same goal from `state`, within `time_left_s`, offering none of the
        `avoid` calls from a state similar to the one each went wrong from, and trusting none of
        the `distrust` (skill, model) pairs' preconditions (problem.RodTaskProblem's `avoid` and
        `distrust`)."""
        ...


class SearchReplanner:
    """A Replanner that runs the goal's search again from the perceived state, with the same task,
    target, method, models and settings, within the planning time the goal has left (`left_s`,
    shared by all its replans). `evaluator()` gives the search its models and preconditions (the
    node's over the graph, or in process).

    `fallback`: when the goal's method (multi_queue or one_queue) exhausts its search, no model's
    precondition holding on any way to the goal from here (a rod pivoted in the fingers that no
    MDE trusts a drop of), plan once more with the slowest of the goal's models alone and no
    precondition (single_model): the best prediction there is, instead of leaving the rod where it
    is. The Replan's `fallback` says so."""

    def __init__(self, task: Task, target_rod: str, config: SearchConfig, evaluator: Callable[[], Evaluator], *,
                 left_s: float, fallback: bool = True, same_state_m: float = SAME_STATE_M,
                 should_stop: Callable[[], bool] = lambda: False) -> None:
        self.task, self.target_rod, self.config, self.evaluator = task, target_rod, config, evaluator
        self.left_s, self.fallback, self.same_state_m, self.should_stop = float(left_s), fallback, same_state_m, should_stop
        self.distrust: list[tuple[str, str]] = []    # the replan's (skill, model) pairs not to trust

    def replan(self, state: WorldState, time_left_s: float,
               avoid: Sequence[tuple[SkillCall, WorldState]] = (),
               distrust: Sequence[tuple[str, str]] = ()) -> Replan:
        budget = min(self.left_s, time_left_s)
        if budget <= 0.05:
            return Replan([], f'no planning time left of the goal\'s {self.config.time_limit_s:g} s')
        # the goal's slowest model is the last resort: it stays trusted (the fallback plans with it
        # anyway where nothing holds), every faster one is distrusted as asked
        self.distrust = [(skill, model) for skill, model in distrust
                         if model in self.config.models and model != self.config.models[0]]
        found, problem = self._search(state, self.config, budget, avoid)
        if isinstance(found, str) or problem is None:
            return Replan([], str(found))
        avoided = (f' ({problem.avoided} offers of calls that went wrong in the same situation left out over the search)'
                   if problem.avoided else '')
        cfg = self.config
        if (found.plan_found or found.status != 'exhausted' or not self.fallback
                or cfg.method not in ('multi_queue', 'one_queue')):
            return Replan(list(found.steps) if found.plan_found else [], found.message + avoided, found.plan_time_s,
                          distrusted=list(self.distrust))
        slowest = cfg.models[0]
        single = dataclasses.replace(cfg, method='single_model', models=(slowest,), weights=())
        again, problem = self._search(state, single, min(self.left_s, time_left_s - found.plan_time_s), avoid)
        total = found.plan_time_s + (0.0 if isinstance(again, str) else again.plan_time_s)
        if isinstance(again, str) or not again.plan_found:
            why = again if isinstance(again, str) else again.message
            return Replan([], f'{found.message}; with {slowest} alone and no precondition: {why}', total)
        return Replan(list(again.steps), again.message + avoided, total,
                      fallback=(f'no model\'s precondition held on a way to the goal ({found.message}): planned with '
                                f'{slowest} alone, without precondition'), distrusted=list(self.distrust))

    def _search(self, state: WorldState, config: SearchConfig, budget: float,
                avoid: Sequence[tuple[SkillCall, WorldState]]) -> tuple[SearchResult | str, RodTaskProblem | None]:
        try:
            problem = RodTaskProblem(self.task, state, self.target_rod, avoid=avoid, same_state_m=self.same_state_m,
                                     distrust=self.distrust)
        except PlannerError as exc:
            return str(exc), None
        if budget <= 0.05:
            return 'no planning time left', problem
        found = MultiModelSearch(problem, self.evaluator(), dataclasses.replace(config, time_limit_s=budget),
                                 should_stop=self.should_stop).run()
        self.left_s -= found.plan_time_s
        if found.status == 'model_failure':
            raise GoalAborted(f'replanning: {found.message}', 'model_failure')
        return found, problem


@dataclass
class StepReport:
    """One executed step, monitored: d between its prediction and the state perceived after it (NaN
    where the two cannot be compared, e.g. a rod no longer perceived), its d_max, the MDE's d_hat
    when it was planned (NaN: not asked), and what the arm said."""
    step: int
    call: SkillCall
    model: str
    succeeded: bool
    deviation: float
    d_max: float
    d_hat: float
    arm_message: str = ''

    @property
    def exceeded(self) -> bool:
        return bool(self.deviation > self.d_max)

    @property
    def underestimated(self) -> bool:
        """The MDE predicted less deviation than was seen (False where either is unknown)."""
        return bool(self.deviation > self.d_hat)


@dataclass
class ReplanReport:
    after_step: int          # the executed step it followed (0: before the first)
    reason: str
    steps: int               # the new plan's length (0: none found)
    plan_time_s: float
    fallback: str = ''


@dataclass
class Execution:
    """How an execution ended: `status` '' (ran to its end or stopped with a reason in `notes`) or
    'canceled'; `notes` the sentences for the goal's message; the last perceived state; every
    executed step monitored; every replan."""
    status: str = ''
    notes: list[str] = field(default_factory=list)
    state: WorldState | None = None
    steps_run: int = 0
    goal_reached: bool = False
    reports: list[StepReport] = field(default_factory=list)
    replans: list[ReplanReport] = field(default_factory=list)
    failures: list[tuple[SkillCall, WorldState]] = field(default_factory=list)   # (call, state it started from)
    # (skill, model) pairs whose precondition held for a step that went wrong on the arm: not
    # trusted again in this goal's replans (PlanExecutor's distrust_false_holds)
    false_holds: dict[tuple[str, str], tuple[int, float, float]] = field(default_factory=dict)   # (step, d_hat, d_max)
    told: set[tuple[str, str]] = field(default_factory=set)    # distrusted pairs the notes name already

    @property
    def distrusted(self) -> list[tuple[str, str]]:
        return list(self.false_holds)


class PlanExecutor:
    def __init__(self, arm: Arm, perception: Perception, sink: TransitionSink | None = None, *,
                 state_timeout_s: float = 3.0, arm_timeout_s: float = 2.0,
                 d_max: Callable[[SkillCall], float] = lambda call: math.inf,
                 same_state_m: float = SAME_STATE_M, distrust_false_holds: bool = True) -> None:
        self.same_state_m = float(same_state_m)
        # closed loop: a step whose MDE said its model would be right (d_hat < d_max) and that then
        # failed on the arm or deviated over d_max is a false hold seen on this very goal: its (skill,
        # model) precondition is not trusted again in the goal's replans, which plan that skill
        # with a slower model (or, none left, the replan fallback). Seen without it: the same
        # trusted-and-wrong drop sent four times in one goal (docs/results.md, rod_under_bar)
        self.distrust_false_holds = bool(distrust_false_holds)
        self.arm = arm
        self.perception = perception
        self.sink = sink
        self.state_timeout_s = state_timeout_s
        self.arm_timeout_s = arm_timeout_s
        self.d_max = d_max

    def execute(self, task: Task, target_rod: str, steps: Sequence[Step], start: WorldState, *,
                should_cancel: Callable[[], bool] = lambda: False,
                on_step: Callable[[int, int, SkillCall], None] | None = None,
                replanner: Replanner | None = None, max_replans: int = 3,
                deadline: float = math.inf) -> Execution:
        """Execute `steps` from `start`. With a replanner (closed loop), replan at most max_replans
        times, each with the time left to `deadline` (time.monotonic())."""
        if not self.arm.ready(self.arm_timeout_s):
            raise GoalAborted(f'{self.arm.name} is not available: the plan was not executed', 'no_arm')
        out = Execution(state=start)
        plan, state, done = list(steps), start, 0
        i = 0
        while i < len(plan):
            step, k = plan[i], done + 1
            total = done + len(plan) - i
            call = step.action
            if should_cancel():
                out.status = 'canceled'
                out.notes.append(f'canceled before step {k} of {total}')
                return out
            if on_step is not None:
                on_step(k, total, call)
            stop = _reason_to_stop_before(task, target_rod, state, done, k, total)
            if stop:
                out.notes.append(stop)
                break
            unmet = _unmet_precondition(task, call, state)
            if unmet is not None:
                reason = f'step {k} of {total} ({call}): the perceived state does not meet its precondition: {unmet}'
                new = self._replan(out, replanner, max_replans, deadline, done, reason, state, (call, state), should_cancel)
                if new is None:
                    return self._ended(out, f'stopped before {reason}', task, target_rod, state)
                plan, i = new, 0
                continue
            ran = self._run_step(out, call, k, total, should_cancel)
            if ran is None:
                return out
            run, nxt, t_done = ran
            done = out.steps_run = k
            swapped = _swapped_rods(state, nxt)
            if swapped:
                out.notes.append(f'stopped after step {k}: the perceived state jumped ({swapped}); not acting on it')
                out.state = nxt
                return self._finish(out, task, target_rod, nxt)
            if not run.ran:
                out.state = nxt
                out.notes.append(f'step {k} of {total} ({call}) was not taken by the arm, the goal ends here '
                                 f'(nothing recorded): {run.message}')
                return self._finish(out, task, target_rod, nxt)
            report = self._monitor(out, k, step, run, state, nxt, t_done)
            before, state = state, nxt
            out.state = state
            i += 1
            if run.fault:
                # a reflex or another robot error: a person looks before the arm moves again
                out.notes.append(f'step {k} of {total} ({call}) stopped by an arm fault, the goal ends here '
                                 f'(no replan: check the cell before the next goal): {run.message}')
                return self._finish(out, task, target_rod, state)
            reason = _reason_to_replan(task, target_rod, state, step, run, report, k, total,
                                       plan_ended=i == len(plan), closed_loop=replanner is not None)
            if reason:
                if replanner is None and run.succeeded:
                    continue    # open loop: a deviation alone does not stop the plan (the next precondition may)
                if self.distrust_false_holds and replanner is not None:
                    self._distrust(out, step, report)
                new = self._replan(out, replanner, max_replans, deadline, done, reason, state, (call, before), should_cancel)
                if new is None:
                    return self._ended(out, reason, task, target_rod, state)
                plan, i = new, 0
        else:
            out.notes.append(f'executed {done} steps' + (f' ({len(out.replans)} replans)' if out.replans else ''))
        return self._finish(out, task, target_rod, state)

    def _run_step(self, out: Execution, call: SkillCall, k: int, total: int,
                  should_cancel: Callable[[], bool]) -> tuple[SkillRun, WorldState, float] | None:
        """Step k on the arm: what the arm said, the state perceived after it ended and when it
        ended; None (noted in `out`) when it was canceled meanwhile."""
        if self.sink is not None:
            self.sink.step_started(k)
        run = self.arm.run(call, should_cancel)
        if run is None:
            out.status = 'canceled'
            out.notes.append(f'canceled during step {k} of {total}')
            return None
        t_done = run.ended_at if run.ended_at is not None else self.perception.now()
        nxt = self.perception.state_after(t_done, self.state_timeout_s)
        if nxt is None:
            raise GoalAborted(f'perception gave no new world state within {self.state_timeout_s:g} s after step {k} '
                              f'of {total}: not acting on a stale state', 'no_state')
        return run, nxt, t_done

    def _monitor(self, out: Execution, k: int, step: Step, run: SkillRun, state: WorldState, nxt: WorldState,
                 t_done: float) -> StepReport:
        """Step k's report (its deviation beside its d_max and d_hat), kept in `out` and handed with
        the transition to the sink."""
        call = step.action
        report = StepReport(k, call, step.model, run.succeeded, _deviation(step.predicted, nxt),
                            float(self.d_max(call)), float('nan') if step.deviation is None else float(step.deviation),
                            run.message)
        out.reports.append(report)
        if self.sink is not None:
            self.sink.transition(k, state, call, nxt, step, run.succeeded, t_done, report)
        return report

    @staticmethod
    def _distrust(out: Execution, step: Step, report: StepReport) -> None:
        """Step `report` went wrong (failed, or deviated over d_max): where its model's MDE had
        held for it, that (skill, model) is distrusted for the rest of the goal, and the goal's
        message says so."""
        pair = (report.call.skill, step.model)
        went_wrong = (not report.succeeded) or report.exceeded
        if not (went_wrong and math.isfinite(report.d_hat) and report.d_hat < report.d_max) or pair in out.false_holds:
            return
        out.false_holds[pair] = (report.step, report.d_hat, report.d_max)

    def _ended(self, out: Execution, note: str, task: Task, target_rod: str, state: WorldState) -> Execution:
        """The end where no new plan goes on: a canceled one as it is, any other with `note`."""
        if out.status == 'canceled':
            return out
        out.notes.append(note)
        return self._finish(out, task, target_rod, state)

    def _replan(self, out: Execution, replanner: Replanner | None, max_replans: int, deadline: float, done: int,
                reason: str, state: WorldState, failed: tuple[SkillCall, WorldState],
                should_cancel: Callable[[], bool]) -> list[Step] | None:
        """A new plan from `state` after `reason` (`failed`: the call that went wrong and the state it
        started from), or None (noted in `out`) when there is none to go on with."""
        if replanner is None:
            return None
        if len(out.replans) >= max_replans:
            out.notes.append(f'no replan left ({max_replans} made)')
            return None
        if should_cancel():
            out.status = 'canceled'
            out.notes.append(f'canceled before replanning after step {done}')
            return None
        left = deadline - time.monotonic()
        if left <= 0:
            out.notes.append('no time left to replan')
            return None
        # what went wrong so far, this one included: the replan offers none of them again from
        # where it went wrong (the arm would do the same again; on a real arm perception
        # would have to be wrong in the same way twice for it to help)
        out.failures.append(failed)
        new = replanner.replan(state, left, list(out.failures), list(out.distrusted))
        out.replans.append(ReplanReport(done, reason, len(new.steps), float(new.plan_time_s), new.fallback))
        for pair in new.distrusted:
            if pair in out.false_holds and pair not in out.told:
                out.told.add(pair)
                k, d_hat, d_max = out.false_holds[pair]
                out.notes.append(f'{pair[1]} was trusted for {pair[0]} at step {k} (d_hat {d_hat:.3f} < d_max {d_max:.3f} m) '
                                 f'and the step went wrong: the replans after it do not trust {pair[1]} for {pair[0]}')
        if should_cancel():
            out.status = 'canceled'
            out.notes.append(f'canceled while replanning after step {done}')
            return None
        if not new.steps:
            out.notes.append(f'replanning after step {done} found no plan: {new.message}')
            return None
        if new.fallback:
            out.notes.append(f'replan after step {done}: {new.fallback}')
        first = new.steps[0].action
        if any(similar_calls(first, call) and same_situation(call, where, state, self.same_state_m)
               for call, where in out.failures):
            # a replanner that does not honour `avoid`: sending it again would repeat the failure
            out.notes.append(f'the replan after step {done} proposes {first} again from a state where it went wrong: stopped')
            return None
        return list(new.steps)

    @staticmethod
    def _finish(out: Execution, task: Task, target_rod: str, state: WorldState) -> Execution:
        out.goal_reached = _goal_reached(task, target_rod, state)
        out.notes.append(f'{target_rod} is in the {task.container}' if out.goal_reached
                         else f'{target_rod} is NOT in the {task.container}')
        return out


def _goal_reached(task: Task, target_rod: str, state: WorldState) -> bool:
    return bool(state.get(target_rod) is not None and held_object(state) is None and task.in_container(state, target_rod))


def _reason_to_stop_before(task: Task, target_rod: str, state: WorldState, done: int, k: int, total: int) -> str:
    """Why step k is not to run from the perceived state at all (the target rod not perceived, or
    the goal reached already), or ''."""
    if state.get(target_rod) is None:
        return (f'stopped before step {k}: {target_rod} is not perceived (off the table, or out of '
                'view): nothing to plan from')
    if done and _goal_reached(task, target_rod, state):
        return f'the goal was reached after step {done} of {total}: the rest is not needed'
    return ''


def _unmet_precondition(task: Task, call: SkillCall, state: WorldState) -> str | None:
    """Why the call cannot run from the perceived state (skills.validate, skills.precondition), or
    None where it can."""
    try:
        validate(call, state, task)
        holds, why = precondition(call, state, task)
    except (SkillError, KeyError) as exc:
        holds, why = False, str(exc)
    return None if holds else why


def _reason_to_replan(task: Task, target_rod: str, state: WorldState, step: Step, run: SkillRun, report: StepReport,
                      k: int, total: int, *, plan_ended: bool, closed_loop: bool) -> str:
    """Why step k, just run, calls for a new plan (it failed on the arm, it deviated over its d_max
    short of the goal, or, closed loop, the plan ended short of the goal), or ''."""
    call = step.action
    reached = _goal_reached(task, target_rod, state)
    if not run.succeeded:
        return f'step {k} of {total} ({call}) failed on the arm: {run.message}'
    if report.exceeded and not reached:
        return (f'step {k} of {total} ({call}) deviated {report.deviation:.3f} m from its prediction by {step.model}, '
                f'over its d_max {report.d_max:.3f} m')
    if plan_ended and not reached and closed_loop:
        # every step ran as predicted closely enough, and still the goal is not there (a rod
        # that bounced on the rim, a pose perceived a little off): closed loop goes on from here
        why = task.goal_problem(state, target_rod) if state.get(target_rod) is not None else ''
        return (f'the plan ended after step {k} of {total} with {target_rod} not in the {task.container}'
                + (f': {why}' if why else ''))
    return ''


def _deviation(predicted: WorldState, observed: WorldState) -> float:
    try:
        return float(state_deviation(predicted, observed))
    except (ValueError, KeyError):
        return float('nan')


def _swapped_rods(before: WorldState, after: WorldState, *, still: float = 0.01, jump: float = 0.05) -> str:
    """A rod perceived, after a step, where another rod was before it, while that other is gone from
    its place (two rods cannot share one): perception lost track of which is which (they traded
    names). The sentence that says so, or ''. `jump`: the two were at least this far apart."""
    rods = [r.name for r in before.rods() if after.get(r.name) is not None]
    for a in rods:
        for b in rods:
            if a == b:
                continue
            was_a, was_b = before.object(a).position, before.object(b).position
            if (np.linalg.norm(was_a - was_b) > jump and np.linalg.norm(after.object(a).position - was_b) < still
                    and np.linalg.norm(after.object(b).position - was_b) > still):
                return f'{a} is now perceived where {b} was: perception confused rods {a} and {b}'
    return ''


__all__ = ['Arm', 'Execution', 'GoalAborted', 'Perception', 'PlanExecutor', 'Replan', 'ReplanReport', 'Replanner',
           'SearchReplanner', 'SkillRun', 'StepReport', 'TransitionSink']
