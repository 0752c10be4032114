"""Executing a plan on the arm, step by step: plain Python, the ROS adapters live in node.py.

For each step of a found plan the executor
1. stops early if the goal already holds (the target rod in its container, nothing held);
2. checks the step's skill against the state perception reports now (`skills.validate` and
   `skills.precondition`: the one place that decides whether a skill can run from a state; the
   bridge and the emulator call the same function again only to refuse a bad call sent by other
   clients);
3. runs the skill on the arm and waits for a world state perceived after it ended: never acting on
   a stale state;
4. hands the transition (state, call, next state, the step's model and prediction, success) to
   the transition sink.
A step that fails on the arm, or whose precondition does not hold, ends the execution with a
message saying which and why; a missing arm, a silent arm or a missing state aborts the goal
(`GoalAborted`, with a status); a cancel request ends it as `canceled`.

The arm, perception and the sink are interfaces (`Arm`, `Perception`, `TransitionSink`), so this
runs the same against the graph (node.py) and against fakes in the tests.
"""
from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Protocol

from mde_core.skills import SkillError, precondition, validate
from mde_core.tasks import Task
from mde_core.world import SkillCall, WorldState, held_object

from .search import Step


class GoalAborted(Exception):
    """The goal cannot go on; the message says why, `status` names the kind (no_arm, no_state, ...)."""

    def __init__(self, message: str, status: str = 'aborted') -> None:
        super().__init__(message)
        self.status = status


@dataclass
class SkillRun:
    """What the arm reported for one skill: success and its message."""
    succeeded: bool
    message: str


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
                   plan_step: Step, succeeded: bool, t_done: float) -> None:
        ...


@dataclass
class Execution:
    """How an execution ended: `status` '' (ran to its end or stopped with a reason in `notes`) or
    'canceled'; `notes` the sentences for the goal's message; the last perceived state."""
    status: str = ''
    notes: list[str] = field(default_factory=list)
    state: WorldState | None = None
    steps_run: int = 0
    goal_reached: bool = False


class PlanExecutor:
    def __init__(self, arm: Arm, perception: Perception, sink: TransitionSink | None = None, *,
                 state_timeout_s: float = 3.0, arm_timeout_s: float = 2.0) -> None:
        self.arm = arm
        self.perception = perception
        self.sink = sink
        self.state_timeout_s = state_timeout_s
        self.arm_timeout_s = arm_timeout_s

    def execute(self, task: Task, target_rod: str, steps: Sequence[Step], start: WorldState, *,
                should_cancel: Callable[[], bool] = lambda: False,
                on_step: Callable[[int, int, SkillCall], None] | None = None) -> Execution:
        if not self.arm.ready(self.arm_timeout_s):
            raise GoalAborted(f'{self.arm.name} is not available: the plan was not executed', 'no_arm')
        out = Execution(state=start)
        state, n = start, len(steps)
        for k, step in enumerate(steps, 1):
            call = step.action
            if should_cancel():
                out.status = 'canceled'
                out.notes.append(f'canceled before step {k} of {n}')
                return out
            if on_step is not None:
                on_step(k, n, call)
            if k > 1 and held_object(state) is None and task.in_container(state, target_rod):
                out.notes.append(f'the goal was reached after step {k - 1} of {n}: the rest is not needed')
                break
            try:
                validate(call, state, task)
                holds, why = precondition(call, state, task)
            except (SkillError, KeyError) as exc:
                holds, why = False, str(exc)
            if not holds:
                out.notes.append(f'stopped before step {k} of {n} ({call}): the perceived state does not meet '
                                 f'its precondition: {why}')
                break
            if self.sink is not None:
                self.sink.step_started(k)
            run = self.arm.run(call, should_cancel)
            if run is None:
                out.status = 'canceled'
                out.notes.append(f'canceled during step {k} of {n}')
                return out
            t_done = self.perception.now()
            nxt = self.perception.state_after(t_done, self.state_timeout_s)
            if nxt is None:
                raise GoalAborted(f'perception gave no new world state within {self.state_timeout_s:g} s after step {k} '
                                  f'of {n}: not acting on a stale state', 'no_state')
            out.steps_run = k
            if self.sink is not None:
                self.sink.transition(k, state, call, nxt, step, run.succeeded, t_done)
            state = out.state = nxt
            if not run.succeeded:
                out.notes.append(f'step {k} of {n} ({call}) failed on the arm: {run.message}')
                break
        else:
            out.notes.append(f'executed {n} steps')
        out.goal_reached = bool(held_object(state) is None and task.in_container(state, target_rod))
        out.notes.append(f'{target_rod} is in the {task.container}' if out.goal_reached
                         else f'{target_rod} is NOT in the {task.container}')
        return out


__all__ = ['Arm', 'Execution', 'GoalAborted', 'Perception', 'PlanExecutor', 'SkillRun', 'TransitionSink']
