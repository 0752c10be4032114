"""A client facade for `/mde_planner/plan_task`, for `./mde plan`, the demo, collection and tests.

    with PlannerClient() as planner:
        outcome = planner.plan('rod_in_box', method='single_model', models=['simulator'],
                               execute=True, on_feedback=print)
        print(outcome.plan_found, outcome.goal_reached, outcome.message)

It owns its rclpy context and node, spun in a background thread. A goal that cannot be served
comes back as a value with its message; only a missing action server raises PlannerUnavailable.
"""
from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import rclpy
from action_msgs.msg import GoalStatus
from mde_core.ros_runtime import ActionClient, SpinThread, close_node
from mde_core.world import SkillCall
from mde_interfaces.action import PlanTask
from panda_bridge.client import wait_future
from rclpy.context import Context
from rclpy.executors import MultiThreadedExecutor

from mde_core import ros_convert


class PlannerUnavailable(RuntimeError):
    pass


@dataclass
class PlanOutcome:
    accepted: bool
    status: str                 # the planner's status (goal, time_limit, invalid, ...), or the action's
    plan_found: bool = False
    goal_reached: bool = False
    message: str = ''
    plan: list[SkillCall] = field(default_factory=list)
    plan_models: list[str] = field(default_factory=list)
    plan_time_s: float = 0.0
    plan_cost: float = 0.0
    expansions: int = 0
    evaluations: dict[str, int] = field(default_factory=dict)
    evaluations_per_s: float = 0.0
    search_record: str = ''
    action_status: int = GoalStatus.STATUS_UNKNOWN
    executed: list[SkillCall] = field(default_factory=list)       # the steps run, replans included
    executed_models: list[str] = field(default_factory=list)
    step_deviations: list[float] = field(default_factory=list)    # d per executed step (m)
    step_d_max: list[float] = field(default_factory=list)
    replans: int = 0
    replan_reasons: list[str] = field(default_factory=list)
    step_deviation_estimates: list[float] = field(default_factory=list)   # d_hat when planned (NaN: not asked)

    @property
    def aborted(self) -> bool:
        return self.action_status == GoalStatus.STATUS_ABORTED


def outcome_from_result(r: Any, action_status: int) -> PlanOutcome:
    return PlanOutcome(True, r.status or ('aborted' if action_status == GoalStatus.STATUS_ABORTED else ''),
                       r.plan_found, r.goal_reached, r.message, [ros_convert.skill_from_msg(m) for m in r.plan],
                       list(r.plan_models), r.plan_time_s, r.plan_cost, r.expansions,
                       dict(zip(r.model_names, (int(v) for v in r.model_evaluations))), r.model_evaluations_per_s,
                       r.search_record, action_status, [ros_convert.skill_from_msg(m) for m in r.executed],
                       list(r.executed_models), [float(v) for v in r.step_deviations], [float(v) for v in r.step_d_max],
                       int(r.replans), list(r.replan_reasons), [float(v) for v in r.step_deviation_estimates])


class PlannerClient:
    def __init__(self, *, action: str = '/mde_planner/plan_task', node_name: str = 'planner_client',
                 wait_s: float = 30.0) -> None:
        self.context = Context()
        rclpy.init(context=self.context, args=['--ros-args', '--log-level', 'warn'])
        self.node = rclpy.create_node(node_name, context=self.context)
        self.executor = MultiThreadedExecutor(num_threads=2, context=self.context)
        self.executor.add_node(self.node)
        self._thread = SpinThread(self.executor)
        self._thread.start()
        self.action_name = action
        self.wait_s = wait_s
        self._action = ActionClient(self.node, PlanTask, action)

    def send(self, task: str, *, method: str = '', models: Sequence[str] = (), execute: bool = False,
             record: bool = False, seed: int = 0, timeout_s: float = 0.0, target_rod: str = '',
             open_loop: bool = False, max_replans: int = 0,
             on_feedback: Callable[[Any], None] | None = None) -> Any:
        """Send a goal; returns its handle (None when it was rejected). Executed plans are closed loop
        (replanned when a step goes wrong) unless `open_loop`."""
        if not self._action.wait_until_answering(self.wait_s):
            raise PlannerUnavailable(f'{self.action_name} is not available (is the graph up? ./mde up)')
        goal = PlanTask.Goal(task=task, method=method, models=list(models), execute=execute, record=record,
                             seed=int(seed), timeout_s=float(timeout_s), target_rod=target_rod,
                             open_loop=bool(open_loop), max_replans=int(max_replans))
        fb = (lambda m: on_feedback(m.feedback)) if on_feedback else None
        handle = wait_future(self._action.send_goal_async(goal, feedback_callback=fb), 10.0)
        return handle if handle is not None and handle.accepted else None

    def result(self, handle: Any, *, timeout: float = 900.0, gone_after_s: float = 0.0) -> PlanOutcome:
        """The goal's result. `gone_after_s` > 0: raise PlannerUnavailable when the planner's action
        has not been discoverable for that long while waiting (its process died, its host left)."""
        future = handle.get_result_async()
        deadline = time.monotonic() + timeout
        missing_since = None
        while not future.done():
            now = time.monotonic()
            if now > deadline:
                return PlanOutcome(True, 'no_result', message=f'no result from {self.action_name} in {timeout:.0f} s')
            if gone_after_s > 0:
                if self._action.server_is_ready():
                    missing_since = None
                elif missing_since is None:
                    missing_since = now
                elif now - missing_since > gone_after_s:
                    raise PlannerUnavailable(f'{self.action_name} went away during a goal (not discoverable for '
                                             f'{gone_after_s:g} s)')
            # woken at once by the result; the planner's presence is looked at twice a second
            wait_future(future, min(0.5, max(0.0, deadline - now)))
        res = future.result()
        return outcome_from_result(res.result, res.status)

    def plan(self, task: str, *, timeout: float = 900.0, gone_after_s: float = 0.0, **goal: Any) -> PlanOutcome:
        handle = self.send(task, **goal)
        if handle is None:
            return PlanOutcome(False, 'rejected', message='the planner rejected the goal')
        return self.result(handle, timeout=timeout, gone_after_s=gone_after_s)

    def cancel(self, handle: Any, *, timeout: float = 10.0) -> bool:
        res = wait_future(handle.cancel_goal_async(), timeout)
        return res is not None and len(res.goals_canceling) > 0

    def close(self) -> None:
        close_node(self.node, self.executor, self._thread, context=self.context)

    def __enter__(self) -> PlannerClient:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()
