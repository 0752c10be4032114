"""`mde_planner` node: the action `/mde_planner/plan_task` (PlanTask), a thin adapter over the search.

A goal is checked (task, method, models, target rod, timeout); the planner announces its task on
`/mde_planner/task` (latched `std_msgs/String`: perception perceives that task's scene, as a real
cell has no scene reset that says so), then takes a world state perception reports after that, of
the task's scene, searches (search.MultiModelSearch over problem.RodTaskProblem),
writes the goal's search record, and with `execute` sends each plan step to
`/panda_bridge/execute_skill`, each step starting from the state perception reports after the
last one. With `record`, each executed step goes out as a Transition on `/mde/transitions`.

Model predictions go to `/models/<model>/predict`, predicted deviations (the models'
preconditions) to `/mde/estimate_deviation` (service_evaluator.ServiceEvaluator): one request per
model and expansion, the requests to different services in flight at once, from the clients of a
second node in this process (`mde_planner_clients`, on a single-threaded executor of its own).
One goal at a time: a goal that arrives while one runs is aborted with a message saying so. A
goal the planner cannot serve is aborted with a message that names the problem; the node keeps
serving.
"""
from __future__ import annotations

import json
import math
import pathlib
import threading
import time
import traceback
import uuid
from collections.abc import Callable
from typing import Any

import numpy as np
import rclpy
from mde_core.ros_runtime import ActionClient, SpinThread, close_node
from mde_core.tasks import TASK_NAMES, load_task
from mde_core.world import SkillCall, WorldState
from mde_interfaces.action import ExecuteSkill, PlanTask
from mde_interfaces.msg import Transition as TransitionMsg
from mde_interfaces.msg import WorldState as WorldStateMsg
from mde_interfaces.srv import EstimateDeviation, PredictTransitions
from mde_models.models import MODEL_NAMES
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile
from std_msgs.msg import String

from mde_core import ros_convert

from .execution import Execution, GoalAborted, PlanExecutor, SearchReplanner, SkillRun, StepReport
from .problem import SAME_STATE_M, RodTaskProblem, RuleOracle, plan_request
from .record import SearchLog, execution_record, search_graph, write_record
from .search import MultiModelSearch, PlannerError, SearchResult, Step
from .service_evaluator import ServiceEvaluator, wait_all


class _Latest:
    """The latest WorldState of a topic, with a wait for one observed after a given time (its header
    stamp is the ROS time of the observation: a state computed late from an old camera frame is old)."""

    def __init__(self) -> None:
        self.msg: Any = None
        self.stamp = 0.0
        self.cond = threading.Condition()

    def put(self, msg: Any) -> None:
        with self.cond:
            self.msg, self.stamp = msg, msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec
            self.cond.notify_all()

    def wait_newer(self, after: float, timeout: float) -> Any:
        deadline = time.monotonic() + timeout
        with self.cond:
            while self.msg is None or self.stamp <= after:
                left = deadline - time.monotonic()
                if left <= 0:
                    return None
                self.cond.wait(left)
            return self.msg


class _InProcessMde:
    """The MDEs in the planner's process, answering as the oracle does (`deviations`)."""

    def __init__(self, estimator: Any) -> None:
        self.estimator = estimator
        self.name = f'the MDEs in process ({estimator.directory.name}, {estimator.hash[:12]})'

    def deviations(self, model: str, states: Any, calls: Any, task: str) -> np.ndarray:
        return self.estimator.predict(model, states, calls, task)


class PlannerNode(Node):
    def __init__(self) -> None:
        super().__init__('mde_planner')
        p = self.declare_parameter
        self.model_timeout = float(p('model_timeout_s', 30.0).value)
        # a model whose one prediction costs its server less than this (measured on its answers) is
        # asked for its predictions in the same exchange as the deviations (ServiceEvaluator.speculable):
        # one round trip per expansion instead of two; 0 turns it off
        self.speculate_below_s = float(p('speculate_below_s', 0.001).value)
        self.model_cost_s: dict[str, float] = {}   # per model: its server's least time per prediction seen
        # closed loop: when no model's precondition holds anywhere from the perceived state (a rod
        # pivoted in the fingers that no MDE trusts a drop of), plan once more with the slowest
        # model of the goal alone and no precondition (single_model): the best prediction there
        # is, rather than leaving the rod in the gripper; the result and the record say so
        self.replan_fallback = bool(p('replan_fallback', True).value)
        self.distrust_false_holds = bool(p('distrust_false_holds', True).value)
        # closed loop: two states within this d are "the same state" for not resending a call that
        # went wrong there (problem.SAME_STATE_M: perception's noise with margin)
        self.same_state_m = float(p('same_state_m', SAME_STATE_M).value)
        self.state_timeout = float(p('state_timeout_s', 3.0).value)
        self.skill_timeout = float(p('skill_timeout_s', 120.0).value)
        self.service_wait = float(p('service_wait_s', 2.0).value)
        # a bridge that dies mid-skill never sends the skill's result, and DDS keeps listing its action
        # for about 20 s: the planner notices the silence of the arm's state topic instead
        self.arm_silence = float(p('arm_silence_s', 3.0).value)
        self.skill_accept_timeout = float(p('skill_accept_timeout_s', 30.0).value)
        # how long a plan to execute waits for the arm's action to answer: longer than for a service,
        # since a bridge that has just started may be listed before it answers (DDS discovery; a real
        # arm's bridge first connects to its control PC)
        self.arm_wait = float(p('arm_wait_s', 10.0).value)
        mode = str(p('preconditions', 'service').value)
        if mode not in ('service', 'in_process', 'rule_oracle'):
            raise SystemExit(f"mde_planner: preconditions must be 'service', 'in_process' or 'rule_oracle', got {mode!r}")
        # the rule oracle is for tests: the graph's default asks the MDE service; in_process runs the
        # same MDEs (mde_artifacts, the service's default when empty) in this process: one exchange
        # less per expansion (bench/results/expansion.md)
        self.oracle: RuleOracle | _InProcessMde | None = RuleOracle() if mode == 'rule_oracle' else None
        artifacts = str(p('mde_artifacts', '').value)
        if mode == 'in_process':
            from mde_estimators.errors import ArtifactError
            from mde_estimators.inference import DeviationEstimator
            try:
                self.oracle = _InProcessMde(DeviationEstimator.load(artifacts or None))
            except ArtifactError as exc:
                raise SystemExit(f'mde_planner: preconditions in_process: {exc}') from None
        self.record_dir = pathlib.Path(str(p('record_dir', 'runs/search').value))
        bridge = str(p('bridge_namespace', 'panda_bridge').value)
        cb = ReentrantCallbackGroup()
        # The model and MDE clients live on a node of their own, spun by a SingleThreadedExecutor in a
        # thread of their own: an answer reaches the search without a hand-off through this node's
        # thread pool, which cost about a millisecond per exchange (bench/results/expansion.md). Its
        # own arguments only: the process's `__node:=` remapping would give it this node's name.
        self.client_node = rclpy.create_node(f'{self.get_name()}_clients', context=self.context,
                                             use_global_arguments=False, start_parameter_services=False)
        self.model_clients = {m: self.client_node.create_client(PredictTransitions, f'/models/{m}/predict')
                              for m in MODEL_NAMES}
        self.mde_client = self.client_node.create_client(EstimateDeviation, '/mde/estimate_deviation')
        self._client_executor = SingleThreadedExecutor(context=self.context)
        self._client_executor.add_node(self.client_node)
        self._client_spin = SpinThread(self._client_executor, name='planner-clients')
        self._client_spin.start()
        self.skill_client = ActionClient(self, ExecuteSkill, f'{bridge}/execute_skill', callback_group=cb)
        self.perceived = _Latest()
        self.true_state = _Latest()
        self.create_subscription(WorldStateMsg, str(p('state_topic', 'perception/world_state').value),
                                 self.perceived.put, 10, callback_group=cb)
        self.create_subscription(WorldStateMsg, f'{bridge}/true_state', self.true_state.put, 10, callback_group=cb)
        self.robot_state_topic = f'{bridge}/robot_state'   # published at the bridge's state rate, real arm too
        self.arm_heard = time.monotonic()
        self.create_subscription(WorldStateMsg, self.robot_state_topic,
                                 lambda _m: setattr(self, 'arm_heard', time.monotonic()), 10, callback_group=cb)
        self.transitions = self.create_publisher(TransitionMsg, 'mde/transitions', 50)
        # each goal's search record (the JSON document), latched: viz draws it (markers, PNG) wherever it runs
        self.record_pub = self.create_publisher(
            String, '~/search_record', QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL))
        # each accepted goal's task, latched: perception switches its scene model on it
        self.task_pub = self.create_publisher(
            String, '~/task', QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL))
        self._busy = threading.Lock()
        self.goals = 0
        # rclpy keeps every finished goal (its handle, its result, its entry in the status array sent
        # with every goal's status change) for result_timeout, 900 s by default: a node serving goals
        # back to back grows by each one's share for a quarter of an hour. Clients ask for the result
        # as soon as the goal is accepted, so a short time suffices.
        result_timeout = float(p('result_timeout_s', 60.0).value)
        if not (result_timeout > 0 and math.isfinite(result_timeout)):
            raise SystemExit(f'mde_planner: result_timeout_s must be positive, got {result_timeout}')
        self.server = ActionServer(self, PlanTask, '~/plan_task', execute_callback=self.execute,
                                   goal_callback=lambda _g: GoalResponse.ACCEPT,
                                   cancel_callback=lambda _g: CancelResponse.ACCEPT, callback_group=cb,
                                   result_timeout=result_timeout)
        self.get_logger().info(f'planning on {self.resolve_topic_name("~/plan_task")} '
                               f'(preconditions from {self._preconditions_source()})')

    def destroy_node(self) -> None:
        close_node(self.client_node, self._client_executor, self._client_spin)
        super().destroy_node()

    def _preconditions_source(self) -> str:
        if self.oracle is None:
            return self.mde_client.srv_name
        return str(getattr(self.oracle, 'name', 'the rule oracle'))

    def _now(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    # --- the action -------------------------------------------------------------------------------
    def execute(self, goal_handle: Any) -> PlanTask.Result:
        result = PlanTask.Result()
        if not self._busy.acquire(blocking=False):
            result.status, result.message = 'busy', 'another goal is running: one goal at a time (this one was not started)'
            self.get_logger().warn(result.message)
            goal_handle.abort()
            return result
        try:
            self.goals += 1
            return self._serve(goal_handle, result)
        except GoalAborted as exc:
            result.status = result.status or exc.status
            result.message = str(exc)
            self.get_logger().warn(f'goal aborted: {exc}')
            goal_handle.abort()
            return result
        except Exception as exc:  # a bug must not take the node down; say what happened
            self.get_logger().error(traceback.format_exc())
            result.status, result.message = 'error', f'planner error: {type(exc).__name__}: {exc}'
            goal_handle.abort()
            return result
        finally:
            self._busy.release()

    def _serve(self, goal_handle: Any, result: PlanTask.Result) -> PlanTask.Result:
        g = goal_handle.request
        task = str(g.task).strip()
        # the goal's instant, before the task goes out: the emulated bridge renders a frame on that
        # announcement, and the frame must count as one after the goal
        t_goal = self._now()
        if task in TASK_NAMES:   # an unknown one is refused below, with the goal's other faults
            self.task_pub.publish(String(data=task))
        # a state perceived after the goal arrived (never one from before a scene reset) and of the
        # goal's scene (not one perception made with the previous task's model before the switch)
        start_msg = self._state_of(task, t_goal)
        start = ros_convert.state_from_msg(start_msg)
        try:
            req = plan_request(task=g.task, method=g.method, models=list(g.models), timeout_s=g.timeout_s,
                               target_rod=g.target_rod, seed=g.seed, rods=[r.name for r in start.rods()],
                               available_models=MODEL_NAMES, objects=start.names())
        except PlannerError as exc:
            raise GoalAborted(str(exc), 'invalid') from None
        if req.needs_preconditions and self.oracle is None and not self.mde_client.wait_for_service(timeout_sec=self.service_wait):
            raise GoalAborted(f'{req.config.method} needs model preconditions from {self.mde_client.srv_name}, which is '
                              'not running: start the MDE service, or use method single_model or random', 'invalid')
        for m in req.config.models:
            client = self.model_clients[m]
            if not client.wait_for_service(timeout_sec=self.service_wait):
                raise GoalAborted(f'the model service {client.srv_name} is not available', 'model_failure')

        goal_id = f'{time.strftime("%Y%m%d-%H%M%S")}-{uuid.uuid4().hex[:6]}'
        models = list(req.config.models)
        log = SearchLog({'task': g.task, 'method': req.config.method, 'target_rod': req.target_rod, 'seed': int(g.seed),
                         'models': models, 'timeout_s': req.config.time_limit_s, 'execute': bool(g.execute),
                         'goal_id': goal_id})
        last_feedback = [0.0]

        def progress(search: MultiModelSearch) -> None:
            now = time.monotonic()
            if now - last_feedback[0] >= 0.2:
                last_feedback[0] = now
                fb = PlanTask.Feedback(phase='planning', elapsed_s=search.elapsed(), expansions=search.expansions,
                                       model_evaluations=[search.evaluations[m] for m in models],
                                       status=f'{search.expansions} expansions, {len(search.nodes)} nodes')
                goal_handle.publish_feedback(fb)

        try:
            problem = RodTaskProblem(req.task, start, req.target_rod)
        except PlannerError as exc:    # a target no skill can take (standing on an end): said, not searched
            raise GoalAborted(str(exc), 'unreachable') from None
        search = MultiModelSearch(problem, ServiceEvaluator(self, g.task), req.config, record=log,
                                  should_stop=lambda: goal_handle.is_cancel_requested, on_progress=progress)
        found = search.run()
        # the graph (every node's state and edge) lets viz_node and `./mde plan --explain` draw the search
        doc = log.document(found, models=models, extra={'graph': search_graph(search)})
        path = write_record(self.record_dir, goal_id, doc)
        self.record_pub.publish(String(data=json.dumps(doc)))
        self._fill(result, found, models, path)
        self.get_logger().info(f'{g.task} {req.config.method}: {found.message} ({found.plan_time_s:.2f} s); record {path}')
        if found.status == 'canceled':
            goal_handle.canceled()
            return result
        if found.status == 'model_failure':
            raise GoalAborted(found.message, 'model_failure')
        if g.execute and found.plan_found:
            execution = self._execute_plan(goal_handle, result, req, found, start, goal_id, bool(g.record), problem)
            # the record tells the whole goal: the execution, each step monitored, each replan
            doc['execution'] = execution_record(execution, open_loop=bool(g.open_loop))
            write_record(self.record_dir, goal_id, doc)
            self.record_pub.publish(String(data=json.dumps(doc)))
            if result.status == 'canceled':
                goal_handle.canceled()
                return result
        goal_handle.succeed()
        return result

    def _state_of(self, task: str, after: float) -> Any:
        """The first perceived state newer than `after` that holds the task's objects. Where none
        comes by state_timeout_s but another newer one did (an emulated scene reset to another task:
        the reset's announcement, not the goal's, is the scene's), that one: the request check then
        says the scene lacks the task's container."""
        expected = set(_task_objects(task)) if task in TASK_NAMES else set()
        deadline = time.monotonic() + self.state_timeout
        newest = None
        while True:
            msg = self.perceived.wait_newer(after, max(0.0, deadline - time.monotonic()))
            if msg is None:
                if newest is not None:
                    return newest
                raise GoalAborted(f'no world state from /perception/world_state within {self.state_timeout:g} s: '
                                  'is perception running?', 'no_state')
            if expected <= {o.name for o in msg.objects}:
                return msg
            newest, after = msg, msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec

    @staticmethod
    def _fill(result: PlanTask.Result, found: SearchResult, models: list[str], path: pathlib.Path) -> None:
        result.plan_found = found.plan_found
        result.status = found.status
        result.message = found.message
        result.plan = [ros_convert.skill_to_msg(s.action) for s in found.steps]
        result.plan_models = [s.model for s in found.steps]
        result.plan_time_s = float(found.plan_time_s)
        result.plan_cost = float(found.cost) if found.plan_found else 0.0
        result.expansions = int(found.expansions)
        result.model_names = models
        result.model_evaluations = [int(found.evaluations.get(m, 0)) for m in models]
        total = sum(found.evaluations.values())
        result.model_evaluations_per_s = total / found.plan_time_s if found.plan_time_s > 0 else 0.0
        result.search_record = str(path)

    # --- execution ----------------------------------------------------------------------------------
    def _execute_plan(self, goal_handle: Any, result: PlanTask.Result, req: Any, found: SearchResult,
                      start: WorldState, goal_id: str, record: bool, problem: RodTaskProblem) -> Execution:
        g = goal_handle.request
        sink = _TransitionPublisher(self, goal_id, req.task.name) if record else None
        executor = PlanExecutor(_GraphArm(self), _GraphPerception(self), sink, state_timeout_s=self.state_timeout,
                                arm_timeout_s=self.arm_wait, d_max=lambda call: problem.d_max('', call),
                                same_state_m=self.same_state_m, distrust_false_holds=self.distrust_false_holds)
        replanner = None if g.open_loop else _SearchReplanner(self, req, goal_handle, found.plan_time_s)

        def on_step(k: int, n: int, call: SkillCall) -> None:
            goal_handle.publish_feedback(PlanTask.Feedback(phase='executing', step=k, steps=n, status=f'step {k} of {n}: {call}'))
        run = executor.execute(req.task, req.target_rod, found.steps, start,
                               should_cancel=lambda: goal_handle.is_cancel_requested, on_step=on_step,
                               replanner=replanner, max_replans=int(g.max_replans) or DEFAULT_MAX_REPLANS)
        result.executed = [ros_convert.skill_to_msg(r.call) for r in run.reports]
        result.executed_models = [r.model for r in run.reports]
        result.step_deviations = [float(r.deviation) for r in run.reports]
        result.step_deviation_estimates = [float(r.d_hat) for r in run.reports]
        result.step_d_max = [float(r.d_max) for r in run.reports]
        result.replans = len(run.replans)
        result.replan_after_step = [int(r.after_step) for r in run.replans]
        result.replan_reasons = [r.reason for r in run.replans]
        for r in run.replans:
            self.get_logger().info(f'replanned after step {r.after_step}: {r.reason} -> {r.steps} steps ({r.plan_time_s:.2f} s)')
        if run.status == 'canceled':
            result.status, result.message = 'canceled', run.notes[-1]
            return run
        result.message = '; '.join([result.message] + run.notes)
        result.goal_reached = run.goal_reached
        return run


DEFAULT_MAX_REPLANS = 5


class _SearchReplanner(SearchReplanner):
    """The goal's search again over the graph (ServiceEvaluator), within the planning time the goal
    has left, stopped by a cancel request."""

    def __init__(self, node: PlannerNode, req: Any, goal_handle: Any, used_s: float) -> None:
        super().__init__(req.task, req.target_rod, req.config, lambda: ServiceEvaluator(node, req.task.name),
                         left_s=float(req.config.time_limit_s) - float(used_s), fallback=node.replan_fallback,
                         same_state_m=node.same_state_m, should_stop=lambda: goal_handle.is_cancel_requested)


class _GraphArm:
    """execution.Arm over the bridge's action."""

    def __init__(self, node: PlannerNode) -> None:
        self.node = node
        self.name = node.skill_client._action_name

    def ready(self, timeout_s: float) -> bool:
        return self.node.skill_client.wait_until_answering(timeout_s)

    def run(self, call: SkillCall, should_cancel: Callable[[], bool]) -> SkillRun | None:
        node = self.node
        send = node.skill_client.send_goal_async(ExecuteSkill.Goal(skill=ros_convert.skill_to_msg(call)))
        # a busy arm may take a while to accept (seen: over 10 s on a loaded machine); a dead one
        # goes silent, and that ends the wait within arm_silence_s
        deadline = time.monotonic() + node.skill_accept_timeout
        while not send.done():
            silent = time.monotonic() - node.arm_heard
            if silent > node.arm_silence:
                raise GoalAborted(f'the arm went silent before {call} started: nothing on {node.robot_state_topic} for '
                                  f'{silent:.1f} s (the bridge died or hangs)', 'no_arm')
            if time.monotonic() > deadline:
                raise GoalAborted(f'{self.name} did not answer a goal within {node.skill_accept_timeout:g} s', 'no_arm')
            time.sleep(0.01)
        handle = send.result()
        if not handle.accepted:
            return SkillRun(False, 'the arm rejected the skill')
        res_future = handle.get_result_async()
        deadline = time.monotonic() + node.skill_timeout
        while not res_future.done():
            if should_cancel():
                handle.cancel_goal_async()
                wait_all({'r': res_future}, 10.0)
                return None
            if time.monotonic() > deadline:
                handle.cancel_goal_async()
                raise GoalAborted(f'the arm did not finish {call} within {node.skill_timeout:g} s', 'no_arm')
            silent = time.monotonic() - node.arm_heard
            if silent > node.arm_silence:
                raise GoalAborted(f'the arm went silent during {call}: nothing on {node.robot_state_topic} for '
                                  f'{silent:.1f} s (the bridge died or hangs); the skill\'s outcome is unknown', 'no_arm')
            time.sleep(0.01)
        res = res_future.result().result
        outcome = str(res.outcome)
        return SkillRun(bool(res.success), str(res.message), fault=outcome in ('fault', 'unavailable'),
                        ended_at=ros_convert.time_or_none(res.final_state.header.stamp), ran=outcome != 'unavailable')


class _GraphPerception:
    """execution.Perception over /perception/world_state."""

    def __init__(self, node: PlannerNode) -> None:
        self.node = node

    def now(self) -> float:
        return self.node._now()

    def state_after(self, t: float, timeout_s: float) -> WorldState | None:
        msg = self.node.perceived.wait_newer(t, timeout_s)
        return None if msg is None else ros_convert.state_from_msg(msg)


class _TransitionPublisher:
    """execution.TransitionSink onto /mde/transitions, with the emulator's true states where there
    are (for evaluating the MDEs against what really happened)."""

    def __init__(self, node: PlannerNode, episode: str, task: str) -> None:
        self.node, self.episode, self.task = node, episode, task
        self.true_before: Any = None

    def step_started(self, step: int) -> None:
        self.true_before = self.node.true_state.msg   # published at the bridge's state rate: fresh

    def transition(self, step: int, state: WorldState, call: SkillCall, next_state: WorldState,
                   plan_step: Step, succeeded: bool, t_done: float, report: StepReport) -> None:
        node = self.node
        true_after = node.true_state.wait_newer(t_done, 1.0) if node.true_state.msg is not None else None
        m = TransitionMsg()
        m.header.stamp = node.get_clock().now().to_msg()
        m.header.frame_id = 'world'
        m.episode_id, m.step, m.task = self.episode, int(step), self.task
        m.state = ros_convert.state_to_msg(state)
        m.skill = ros_convert.skill_to_msg(call)
        m.next_state = ros_convert.state_to_msg(next_state)
        m.model = plan_step.model
        m.predicted_next_state = ros_convert.state_to_msg(plan_step.predicted)
        m.skill_succeeded = bool(succeeded)
        m.observed_deviation, m.estimated_deviation = float(report.deviation), float(report.d_hat)
        m.mde_underestimated = report.underestimated
        if self.true_before is not None:
            m.true_state = self.true_before
        if true_after is not None:
            m.true_next_state = true_after
        node.transitions.publish(m)


_TASK_OBJECTS: dict[str, list[str]] = {}


def _task_objects(task: str) -> list[str]:
    """The objects a perceived state of this task's scene holds (rods, and the box or the drawer)."""
    if task not in _TASK_OBJECTS:
        t = load_task(task)
        _TASK_OBJECTS[task] = [r.name for r in t.rods] + (['box'] if t.box is not None else []) + \
            (['drawer'] if t.drawer is not None else [])
    return _TASK_OBJECTS[task]


def main() -> int:
    from mde_core.ros_runtime import run
    return run(PlannerNode, threads=6)


__all__ = ['PlannerNode', 'main']
