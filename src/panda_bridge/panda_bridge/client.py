"""A small client facade for the bridge, for scripts, the demo and tests.

    with BridgeClient() as arm:
        state = arm.reset('rod_in_box', seed=3)
        outcome = arm.execute(SkillCall('pick', 'rod_0', [x, y, z, yaw]), on_feedback=print)

It owns its rclpy context and node and spins them in a background thread, so the calls read
like the task. Failures come back as values with a message (`SkillOutcome.message`); only a
missing server raises `BridgeUnavailable`.
"""
from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

import rclpy
from action_msgs.msg import GoalStatus
from mde_core.ros_runtime import ActionClient, SpinThread, close_node
from mde_core.world import SkillCall, WorldState
from mde_interfaces.action import ExecuteSkill
from mde_interfaces.msg import WorldState as WorldStateMsg
from mde_interfaces.srv import ResetScene, SettleWorld
from rclpy.context import Context
from rclpy.executors import MultiThreadedExecutor

from mde_core import ros_convert

RESEND_S = 10.0   # a reset takes 0.1-1 s; one unanswered this long was lost


class BridgeUnavailable(RuntimeError):
    pass


@dataclass
class SkillOutcome:
    accepted: bool
    success: bool
    canceled: bool
    message: str
    final_state: WorldState | None
    duration_s: float
    status: int
    ended_at: float | None = None   # the final state's stamp: when the skill ended, on the bridge's clock


def wait_future(future, timeout: float, *, poll_s: float = 0.1):
    """The future's result, or None when it has none within `timeout` s. Woken by the future's done
    callback (the spinning executor runs it); the poll is only a guard, so a waiting client costs
    nothing between wake-ups (several clients of a collection share one process)."""
    if future.done():
        return future.result()
    done = threading.Event()
    future.add_done_callback(lambda _f: done.set())
    deadline = time.monotonic() + timeout
    while not future.done():
        left = deadline - time.monotonic()
        if left <= 0:
            return None
        done.wait(min(left, poll_s))
    return future.result()


def result_of(future, timeout: float = 30.0):
    """The future's result, or TimeoutError when it has none in time."""
    if not future.done() and wait_future(future, timeout) is None and not future.done():
        raise TimeoutError(f'no answer in {timeout:.0f} s')
    return future.result()


class BridgeClient:
    def __init__(self, *, namespace: str = '/panda_bridge', node_name: str = 'bridge_client', wait_s: float = 30.0):
        self.context = Context()
        rclpy.init(context=self.context, args=['--ros-args', '--log-level', 'warn'])
        self.node = rclpy.create_node(node_name, context=self.context)
        self.executor = MultiThreadedExecutor(num_threads=3, context=self.context)
        self.executor.add_node(self.node)
        self._thread = SpinThread(self.executor)
        self._thread.start()
        self.ns = namespace
        self.wait_s = wait_s
        self._reset = self.node.create_client(ResetScene, f'{namespace}/reset_scene')
        self._settle = self.node.create_client(SettleWorld, f'{namespace}/settle_world')
        self._action = ActionClient(self.node, ExecuteSkill, f'{namespace}/execute_skill')
        self._latest: dict[str, WorldStateMsg] = {}
        self._events: dict[str, threading.Event] = {}
        self.last_error = ''

    # --- state topics ----------------------------------------------------------------------------
    def subscribe_state(self, topic: str) -> None:
        if topic in self._events:
            return
        self._events[topic] = threading.Event()

        def cb(msg, topic=topic):
            self._latest[topic] = msg
            self._events[topic].set()
        self.node.create_subscription(WorldStateMsg, topic, cb, 10)

    def latest_state(self, topic: str = '/panda_bridge/true_state', *, timeout: float = 5.0,
                     newer_than: float | None = None) -> WorldState | None:
        """The latest message on a WorldState topic (optionally one stamped after `newer_than`)."""
        self.subscribe_state(topic)
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            msg = self._latest.get(topic)
            if msg is not None:
                state = ros_convert.state_from_msg(msg)
                if newer_than is None or state.stamp > newer_than:
                    return state
            self._events[topic].clear()
            self._events[topic].wait(0.05)
        return None

    def state_at_rest(self, topic: str = '/lab/true_state', *, tol: float = 2e-4, gap_s: float = 0.1,
                      tries: int = 100) -> WorldState | None:
        """The world once its rods are at rest: the first of two states on `topic`, `gap_s` or more
        apart, in which every rod has moved less than `tol` (m); after `tries` pairs, the last one.
        None if the topic is silent. (A real judge looks once the rods have stopped bouncing.)"""
        import numpy as np
        truth = self.latest_state(topic, timeout=10.0, newer_than=time.time())
        for _ in range(tries):
            if truth is None:
                return None
            later = self.latest_state(topic, timeout=10.0, newer_than=truth.stamp + gap_s)
            if later is None:
                return None
            if max((float(np.linalg.norm(a.position - b.position)) for a, b in zip(truth.rods(), later.rods())),
                   default=0.0) < tol:
                return later
            truth = later
        return truth

    def now(self) -> float:
        t = self.node.get_clock().now().nanoseconds
        return t * 1e-9

    # --- services and actions -------------------------------------------------------------------
    def _call(self, client, name: str, request, timeout: float):
        if not client.wait_for_service(timeout_sec=self.wait_s):
            raise BridgeUnavailable(f'{self.ns}/{name} is not available')
        # asked again when unanswered, since the first reply to a client the server has not
        # discovered yet is dropped (see ros_runtime.ActionClient.wait_until_answering); both
        # services may run twice: a reset is idempotent, and a world at rest stays at rest
        deadline = time.monotonic() + timeout
        res = None
        while res is None and time.monotonic() < deadline:
            res = wait_future(client.call_async(request), min(RESEND_S, max(0.0, deadline - time.monotonic())))
        if res is None:
            raise BridgeUnavailable(f'{self.ns}/{name} did not answer in {timeout:.0f} s')
        if not res.success:
            self.last_error = res.message
            raise ValueError(res.message)
        return ros_convert.state_from_msg(res.true_state)

    def reset(self, task: str, seed: int = 0, *, timeout: float = 60.0) -> WorldState:
        return self._call(self._reset, 'reset_scene', ResetScene.Request(task=task, seed=int(seed)), timeout)

    def settle(self, duration_s: float = 0.0, *, timeout: float = 60.0) -> WorldState:
        """Emulation only: the world run on with the arm still (duration_s simulated seconds; 0:
        the bridge's settle_s), rods at rest; the true state then."""
        return self._call(self._settle, 'settle_world', SettleWorld.Request(duration_s=float(duration_s)), timeout)

    def send(self, call: SkillCall, *, on_feedback: Callable[[str, float], None] | None = None):
        """Send a goal; returns the goal handle (None when rejected)."""
        if not self._action.wait_until_answering(self.wait_s):
            raise BridgeUnavailable(f'{self.ns}/execute_skill is not available')
        fb = (lambda m: on_feedback(m.feedback.phase, m.feedback.progress)) if on_feedback else None
        handle = wait_future(self._action.send_goal_async(ExecuteSkill.Goal(skill=ros_convert.skill_to_msg(call)),
                                                          feedback_callback=fb), 10.0)
        return handle if handle is not None and handle.accepted else None

    def result(self, handle, *, timeout: float = 120.0) -> SkillOutcome:
        res = wait_future(handle.get_result_async(), timeout)
        if res is None:
            return SkillOutcome(True, False, False, f'no result in {timeout:.0f} s', None, 0.0, GoalStatus.STATUS_UNKNOWN)
        r = res.result
        outcome = SkillOutcome(True, r.success, r.canceled, r.message, ros_convert.state_from_msg(r.final_state),
                               r.duration_s, res.status, ros_convert.time_or_none(r.final_state.header.stamp))
        if not r.success:
            self.last_error = r.message
        return outcome

    def execute(self, call: SkillCall, *, on_feedback: Callable[[str, float], None] | None = None,
                timeout: float = 120.0) -> SkillOutcome:
        handle = self.send(call, on_feedback=on_feedback)
        if handle is None:
            return SkillOutcome(False, False, False, 'goal rejected', None, 0.0, GoalStatus.STATUS_UNKNOWN)
        return self.result(handle, timeout=timeout)

    def cancel(self, handle, *, timeout: float = 10.0) -> bool:
        res = wait_future(handle.cancel_goal_async(), timeout)
        return res is not None and len(res.goals_canceling) > 0

    # --- lifetime ---------------------------------------------------------------------------------
    def close(self) -> None:
        close_node(self.node, self.executor, self._thread, context=self.context)

    def __enter__(self) -> BridgeClient:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
