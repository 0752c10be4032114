"""What the backends of a real arm share (frankapy's, franky's): a skill as the steps an arm runs
(move, grasp, gripper, the width check), read from the skills' phases as the emulated controllers
read them, and the template that checks a call against the perceived world, runs the steps with
feedback and cancel between them, and reports faults without ever raising. Plain Python, no ROS."""
from __future__ import annotations

import abc
import time
from dataclasses import dataclass

import numpy as np
from mde_core.skills import SkillResult
from mde_core.tasks import Task, load_task
from mde_core.world import ROD, SkillCall, WorldState, held_object

from mde_core import skills as skill_defs

from .arm import ArmBackend, ShouldCancel

# A gripper that closed this far below the rod's width has nothing between its fingers (the
# Panda hand's width reading is good to about a millimetre).
HELD_WIDTH_TOL = 0.005


@dataclass(frozen=True)
class ArmStep:
    """One step of a skill on a real arm, read from the skill's phases (skills.PHASES):
    'move' (the grasp frame to `point` at heading `yaw`, at the phase's `speed`), 'grasp' (close on
    what is between the fingers; `width` the rod's, 0 for none), 'gripper' (open or move the
    fingers to `width`), or 'check' (the fingers still hold a rod of `width`: `outcome` 'missed'
    or 'lost' and what it says if not)."""
    kind: str
    phase: str
    point: tuple[float, float, float] = (0.0, 0.0, 0.0)
    yaw: float = 0.0
    speed: str = ''
    width: float = 0.0
    rod: str = ''
    outcome: str = ''


def arm_steps(call: SkillCall, state: WorldState | None, own: WorldState, task: Task,
              drawer_pregrasp_width: float) -> list[ArmStep]:
    """A skill as the steps a real arm runs, as the emulated controllers read the same phases."""
    here = own.ee_position.copy()
    yaw = own.ee_yaw
    # the rod between the fingers (if any), and its width: the grasp squeezes to it and the
    # width reading tells whether it is still there
    rod, rod_width = '', 0.0
    if call.skill in skill_defs.STARTS_HOLDING:
        held = held_object(state) if state is not None else None
        if held is not None:
            rod, rod_width = held.name, float(min(held.size[1:]))
    elif state is not None and state.get(call.target) is not None and state.object(call.target).kind == ROD:
        rod, rod_width = call.target, float(min(state.object(call.target).size[1:]))
    holding = call.skill in skill_defs.STARTS_HOLDING
    plan = skill_defs.executed(call, here, task)
    steps: list[ArmStep] = []
    for i, step in enumerate(plan):
        ph = step.phase
        if ph.action == 'move':
            yaw = yaw if step.yaw is None else step.yaw
            p = step.point
            assert p is not None   # every move of an executed skill has its point
            steps.append(ArmStep('move', ph.name, (float(p[0]), float(p[1]), float(p[2])), float(yaw), ph.speed))
            # checked once the hand is about to let go (or the skill ends): a width check
            # after every move would stop the arm between them
            if holding and rod and (i + 1 == len(plan) or plan[i + 1].phase.release):
                steps.append(ArmStep('check', ph.name, width=rod_width, rod=rod, outcome='lost'))
            continue
        if ph.grasp:
            steps.append(ArmStep('grasp', ph.name, width=rod_width if rod else 0.0, rod=rod))
            if rod:
                steps.append(ArmStep('check', ph.name, width=rod_width, rod=rod, outcome='missed'))
                holding = True
        else:
            steps.append(ArmStep('gripper', ph.name, width=float(skill_defs.width_of(ph, drawer_pregrasp_width))))
            if ph.release:
                holding = False
    return steps


def not_held_problem(step: ArmStep, width: float) -> tuple[str, str] | None:
    """The fingers stopped well short of the rod's width: nothing is between them."""
    if width >= step.width - HELD_WIDTH_TOL:
        return None
    what = 'the fingers closed on nothing' if step.outcome == 'missed' else f'{step.rod} was lost from the fingers'
    return step.outcome, (f'{step.rod} is not between the fingers after the {step.phase} '
                          f'(width {width:.3f} m, the rod is {step.width:.3f} m): {what}')


class RealArmBackend(ArmBackend):
    """What a real arm's backends share: the call checked against the perceived world, the
    skill run step by step with feedback and cancel between steps, faults reported, never raised.
    Subclasses run the steps (`_run`) and stop the arm (`_stop`)."""
    emulated = False
    task: Task
    drawer_pregrasp_width: float

    class Fault(Exception):
        """The arm reported an error (a reflex, a motion aborted): the skill ends as a fault."""

    def set_task(self, task: str) -> None:
        """The scene the next skills act on (the planner announces it with each goal): targets
        and preconditions are checked against its objects."""
        if task != self.task.name:
            self.task = load_task(task)

    def _checked(self, call: SkillCall, state: WorldState | None, own: WorldState) -> str:
        """'' or why the call is refused before the arm moves."""
        try:
            if state is not None:
                merged = state.copy()
                merged.ee_position, merged.ee_quaternion, merged.gripper_width = own.ee_position, own.ee_quaternion, own.gripper_width
                skill_defs.validate(call, merged, self.task)
                # skills.precondition decides; asked here to refuse a bad call from any client
                ok, why = skill_defs.precondition(call, merged, self.task)
                if not ok:
                    return f'precondition of {call.skill} does not hold: {why}'
            else:
                skill_defs.validate_params(call, self.task)
        except (skill_defs.SkillError, ValueError, TypeError) as exc:
            return str(exc)
        return ''

    def refusal(self) -> str:
        """'' or why the arm takes no skill now (e.g. it is in a reflex until recovered)."""
        return ''

    def _state_or(self, fallback: WorldState) -> WorldState:
        """The arm's state, or `fallback` where the arm no longer answers (its error is the result's)."""
        try:
            return self.state()
        except Exception:   # the arm (or its link) is gone: the skill's result says so already
            return fallback

    def execute(self, call, *, feedback=None, should_cancel=None, state=None) -> SkillResult:
        t0 = time.time()
        try:
            own = self.state()
        except Exception as exc:   # an arm that does not answer takes nothing
            nowhere = WorldState(np.zeros(3), np.array([1.0, 0.0, 0.0, 0.0]), 0.0, [])
            return SkillResult(False, f'the arm does not answer ({exc}): check the arm and its network, then recover it '
                                      f'(ros2 service call /panda_bridge/recover std_srvs/srv/Trigger)', nowhere, 0.0,
                               outcome='unavailable')
        call = SkillCall(call.skill, call.target, call.params)
        refused = self.refusal()
        if refused:
            return SkillResult(False, refused, own, 0.0, outcome='unavailable')
        why = self._checked(call, state, own)
        if why:
            return SkillResult(False, why, own, 0.0)
        steps = arm_steps(call, state, own, self.task, self.drawer_pregrasp_width)
        problem: tuple[str, str] | None = None
        try:
            for i, step in enumerate(steps):
                if should_cancel is not None and should_cancel():
                    raise _Canceled(step.phase)
                if feedback is not None:
                    feedback(step.phase, i / len(steps))
                if step.kind == 'check':
                    if problem is None:
                        problem = not_held_problem(step, self.gripper_width())
                    continue
                self._run(step, should_cancel)
        except _Canceled as c:
            self._stop()
            return SkillResult(False, f'{call.skill} canceled during {c.phase}', self._state_or(own), time.time() - t0,
                               canceled=True)
        except Exception as exc:  # the arm's own error (a reflex, a lost connection): report, never crash the node
            return SkillResult(False, f'{call.skill} failed: {exc}', self._state_or(own), time.time() - t0, outcome='fault')
        if feedback is not None:
            feedback(steps[-1].phase, 1.0)
        if problem:
            return SkillResult(False, problem[1], self._state_or(own), time.time() - t0, outcome=problem[0])
        return SkillResult(True, f'{call.skill} completed', self._state_or(own), time.time() - t0)

    @abc.abstractmethod
    def _run(self, step: ArmStep, should_cancel: ShouldCancel | None) -> None:
        """Run one move, grasp or gripper step; raise _Canceled when should_cancel() turns true."""

    @abc.abstractmethod
    def _stop(self) -> None:
        """Stop the arm where it is (a cancel)."""

    @abc.abstractmethod
    def gripper_width(self) -> float:
        ...


class _Canceled(Exception):
    def __init__(self, phase: str):
        super().__init__(phase)
        self.phase = phase
