"""The planner node across real processes: the emulated arm, perception, the three model services
and the planner, each its own process. Goals go through `/mde_planner/plan_task` as a user's would."""
from __future__ import annotations

import json
import math
import pathlib
import time

import pytest
from mde_core.tasks import d_max_by_skill

from mdecli.launcher import NodeSpec

pytestmark = [pytest.mark.graph, pytest.mark.slow]


D_MAX = d_max_by_skill()


def bridge(**params):
    return NodeSpec(name='panda_bridge', package='panda_bridge', executable='bridge',
                    params_file='config/params/panda_bridge.yaml', parameters=params,
                    services=['/panda_bridge/reset_scene'], actions=['/panda_bridge/execute_skill'],
                    topics=['/panda_bridge/true_state'])


def model(name):
    return NodeSpec(name=name, package='mde_models', executable='model_service', namespace='models',
                    params_file='config/params/models.yaml', services=[f'/models/{name}/predict'])


def perception(task):
    return NodeSpec(name='perception', package='mde_perception', executable='perception',
                    params_file='config/params/perception.yaml', parameters={'task': task},
                    topics=['/perception/world_state'])


def planner(namespace='', **params):
    """A planner; in a namespace of its own, it plans for the root namespace's arm (the graph's one
    bridge and perception), as a second planner configuration beside the first."""
    ns = f'/{namespace}' if namespace else ''
    if namespace:
        params = {'bridge_namespace': '/panda_bridge', 'state_topic': '/perception/world_state', **params}
    return NodeSpec(name='mde_planner', package='mde_planner', executable='planner', namespace=namespace,
                    params_file='config/params/planner.yaml', parameters=params,
                    actions=[f'{ns}/mde_planner/plan_task'])


MODELS = ('analytical_pick_place', 'analytical_drawer', 'simulator')


@pytest.fixture(scope='module')
def box_graph(tmp_path_factory):
    from mde_planner.client import PlannerClient
    from panda_bridge.client import BridgeClient

    from mdecli.launcher import Launcher, StackSpec
    records = tmp_path_factory.mktemp('records')
    nodes = [bridge(), perception('rod_in_box'), *[model(m) for m in MODELS],
             planner(record_dir=str(records), state_timeout_s=5.0),
             planner('oracle', preconditions='rule_oracle', record_dir=str(records), model_timeout_s=4.0),
             planner('inproc', preconditions='in_process', record_dir=str(records))]
    with Launcher(StackSpec('planner', nodes, 180.0), out=print) as launcher:
        launcher.wait_ready(180.0)
        with BridgeClient(node_name='planner_test_arm') as arm, PlannerClient(node_name='planner_test') as pl, \
                PlannerClient(action='/oracle/mde_planner/plan_task', node_name='planner_test_oracle') as oracle:
            yield arm, pl, oracle, launcher


def test_single_model_and_random_find_plans_for_rod_in_box(box_graph):
    arm, pl, _, _ = box_graph
    for seed in (1, 2):
        for method, models in [('single_model', ['simulator']), ('single_model', ['analytical_pick_place']),
                               ('random', [])]:
            arm.reset('rod_in_box', seed)
            feedback = []
            out = pl.plan('rod_in_box', method=method, models=models, seed=seed, on_feedback=feedback.append)
            assert out.plan_found, (method, models, out.message)
            assert out.status == 'goal' and out.plan and len(out.plan) == len(out.plan_models)
            assert out.plan[0].skill == 'pick' and any(c.skill == 'lift_and_drop' for c in out.plan)
            used = set(out.plan_models)
            assert used <= set(models or ['simulator', 'analytical_pick_place'])
            assert sum(out.evaluations.values()) > 0 and out.expansions >= 1 and out.plan_time_s > 0
            assert out.evaluations_per_s == pytest.approx(sum(out.evaluations.values()) / out.plan_time_s, rel=1e-6)
            record = json.loads(pathlib.Path(out.search_record).read_text())
            assert record['result']['evaluations'] == out.evaluations
            assert record['goal']['method'] == method


def test_preconditions_in_process_plan_without_the_mde_service(box_graph):
    """preconditions: in_process runs the shipped MDEs in the planner's process: no MDE service
    on this graph (the next test shows the default planner refusing), and still a plan whose
    steps the MDEs let the fast model take."""
    from mde_planner.client import PlannerClient
    with PlannerClient(action='/inproc/mde_planner/plan_task', node_name='planner_test_inproc') as inproc:
        out = inproc.plan('rod_in_box', method='multi_queue', seed=3)
    assert out.plan_found, out.message
    assert out.evaluations['analytical_pick_place'] > 0 and set(out.plan_models) <= {'analytical_pick_place', 'simulator'}


def test_multi_queue_needs_the_mde_service_and_says_so(box_graph):
    arm, pl, _, _ = box_graph
    arm.reset('rod_in_box', 3)
    for method in ('multi_queue', 'one_queue', ''):
        out = pl.plan('rod_in_box', method=method, seed=3)
        assert out.aborted and not out.plan_found
        assert '/mde/estimate_deviation' in out.message and 'single_model' in out.message


def test_multi_queue_with_the_oracle_uses_the_fast_model_where_trusted(box_graph):
    arm, _, oracle, _ = box_graph
    arm.reset('rod_in_box', 4)
    out = oracle.plan('rod_in_box', method='multi_queue', seed=4)
    assert out.plan_found, out.message
    # the oracle trusts Analytical (Pick & Place) away from the rods' ends: no simulation was needed
    assert out.evaluations['analytical_pick_place'] > 0 and out.evaluations['simulator'] == 0, out.evaluations
    assert set(out.plan_models) == {'analytical_pick_place'}, out.plan_models
    one = oracle.plan('rod_in_box', method='one_queue', seed=4)
    assert one.plan_found and one.evaluations['simulator'] >= out.evaluations['simulator']


def test_simulator_plans_executed_on_the_arm_reach_the_goal_at_least_once_as_perception_and_the_truth_agree(box_graph):
    arm, pl, _, _ = box_graph
    reached, tried, lines, disagree = 0, 0, [], []
    for seed in (5, 6, 7):
        arm.reset('rod_in_box', seed)
        steps = []
        out = pl.plan('rod_in_box', method='single_model', models=['simulator'], seed=seed, execute=True, open_loop=True,
                      on_feedback=lambda fb: steps.append((fb.phase, fb.step, fb.steps)))  # noqa: B023 - called in this iteration
        assert out.plan_found, out.message
        assert ('executing', 1, len(out.plan)) in steps
        # open loop: the plan as found, each step run monitored, no replan
        assert out.replans == 0 and out.executed and [str(c) for c in out.executed] == [str(c) for c in out.plan[:len(out.executed)]]
        assert len(out.step_deviations) == len(out.step_d_max) == len(out.executed_models) == len(out.executed)
        assert out.step_d_max == [D_MAX[c.skill] for c in out.executed]
        tried += 1
        reached += out.goal_reached
        true = arm.latest_state('/panda_bridge/true_state', timeout=5.0)
        lines.append(f'seed {seed}: {out.message}')
        assert out.goal_reached or 'NOT in the box' in out.message, out.message   # a miss says so
        rod = sorted(r.name for r in true.rods())[seed % 2]
        from mde_core.tasks import load_task
        if load_task('rod_in_box').in_container(true, rod) != out.goal_reached:
            disagree.append(seed)
    print(f'simulator-only plans executed: {reached} of {tried} reached the goal (perceived); perception and the '
          f'true state disagreed on seeds {disagree}', *lines, sep='\n')
    # Under the strict goal test (the rod's whole body in the box, issue 8) and honest skill results
    # (a pick that closes on nothing fails, issue 11), these simulator-only plans, which grasp near
    # a rod's end, reached the goal in 1 of 3 (2026-12-15): the pivoted rod leans on the wall and the
    # plan's re-pick from inside the box misses. The lenient centre test counted 2 or more.
    assert reached >= 1, lines
    # and the goal test on the perceived state said what the true state says, on every seed
    assert not disagree, f'perception and the true state disagreed on seeds {disagree}: {lines}'


def test_closed_loop_execution_reports_every_step_and_every_replan(box_graph, ros_node):
    """The default execution replans from the perceived state when a step goes wrong; whatever the
    arm did, the result lists each step run with its deviation and each replan with its reason, and
    the goal ends with a verdict, never in a loop. Each recorded transition carries the step's
    monitoring (observed d, the plan's d_hat, whether the MDE underestimated it)."""
    import threading

    from mde_interfaces.msg import Transition
    arm, pl, _, _ = box_graph
    got, lock = [], threading.Lock()

    def keep(m):
        with lock:
            got.append(m)
    ros_node.create_subscription(Transition, '/mde/transitions', keep, 50)
    arm.reset('rod_in_box', 5)
    out = pl.plan('rod_in_box', method='single_model', models=['simulator'], seed=5, execute=True, max_replans=2,
                  record=True)
    assert out.plan_found, out.message
    assert out.replans == len(out.replan_reasons) <= 2
    assert len(out.step_deviations) == len(out.executed) == len(out.executed_models) >= 1
    assert all(math.isfinite(d) for d in out.step_deviations), out.step_deviations   # all comparable here: both rods seen
    assert ('is in the box' in out.message) == out.goal_reached and ('is NOT in the box' in out.message) != out.goal_reached
    if out.replans == 0:
        assert [str(c) for c in out.executed] == [str(c) for c in out.plan[:len(out.executed)]]
    doc = json.loads(pathlib.Path(out.search_record).read_text())
    ex = doc['execution']
    assert ex['open_loop'] is False and len(ex['steps']) == len(out.executed) and len(ex['replans']) == out.replans
    assert [st['deviation'] for st in ex['steps']] == pytest.approx(out.step_deviations)
    deadline = time.monotonic() + 20.0
    while time.monotonic() < deadline and len(got) < len(out.executed):
        time.sleep(0.1)
    with lock:
        mine = [m for m in got if m.episode_id == got[-1].episode_id] if got else []
    assert [m.step for m in mine] == list(range(1, len(out.executed) + 1))
    assert [m.observed_deviation for m in mine] == pytest.approx(out.step_deviations)
    # each is the paper's d between the step's prediction and the state perceived after it
    from mde_estimators.deviation import state_deviation

    from mde_core import ros_convert
    again = [state_deviation(ros_convert.state_from_msg(m.predicted_next_state), ros_convert.state_from_msg(m.next_state))
             for m in mine]
    assert again == pytest.approx(out.step_deviations), (again, out.step_deviations)
    for m in mine:
        assert m.mde_underestimated == (m.observed_deviation > m.estimated_deviation)


def set_bridge_parameter(node, name, value):
    from rclpy.parameter import Parameter
    from rclpy.parameter_client import AsyncParameterClient
    client = AsyncParameterClient(node, '/panda_bridge')
    assert client.wait_for_services(timeout_sec=20.0), 'no parameter services on /panda_bridge'
    # a service's first reply can be lost ("failed to send response (timeout)", docs/notes.md: the
    # server applied the value, the client never heard): setting a value is idempotent, so it is
    # sent again until an answer comes back
    for _ in range(4):
        future = client.set_parameters([Parameter(name, value=value)])
        deadline = time.monotonic() + 5.0
        while not future.done() and time.monotonic() < deadline:
            time.sleep(0.05)
        if future.done():
            return future.result().results[0]
    raise AssertionError(f'setting {name} on /panda_bridge got no answer to four requests')


SLIP_SEEDS = (4, 6, 9)


def test_closed_loop_recovers_from_a_slipped_drop_that_ends_an_open_loop_goal(box_graph, ros_node):
    """The emulated grasp slips on each scene's first drop: open loop, the goal ends there, unreached;
    closed loop, the planner plans again from where the rod fell and reaches the goal (the oracle's
    planner: the same search, preconditions from the rule oracle, so the test does not hang on the
    MDEs' judgement of a rod lying anywhere)."""
    arm, _, oracle, _ = box_graph
    assert not set_bridge_parameter(ros_node, 'disturbance', 'earthquake').successful
    assert set_bridge_parameter(ros_node, 'disturbance', 'first_drop_slips').successful
    try:
        arm.reset('rod_in_box', 4)
        opened = oracle.plan('rod_in_box', method='multi_queue', seed=4, execute=True, open_loop=True)
        assert opened.plan_found and not opened.goal_reached and opened.replans == 0, opened.message
        assert 'lost from the fingers' in opened.message, opened.message
        # closed loop: a replan from where the rod fell, and the goal reached. The drops after it
        # are physics too (a rod can land standing in the box, which is not in it, on a loaded
        # machine once in a clean-clone run): a goal reached in one of three scenes, each of which
        # slips on its first drop and replans from there
        from mde_core.tasks import load_task
        messages = []
        for seed in SLIP_SEEDS:
            arm.reset('rod_in_box', seed)
            closed = oracle.plan('rod_in_box', method='multi_queue', seed=seed, execute=True)
            assert closed.plan_found, closed.message
            assert closed.replans >= 1 and 'failed on the arm' in closed.replan_reasons[0], closed.replan_reasons
            if closed.goal_reached:
                true = arm.latest_state('/panda_bridge/true_state', timeout=5.0)
                assert load_task('rod_in_box').in_container(true, sorted(r.name for r in true.rods())[seed % 2])
                break
            messages.append(closed.message)
        else:
            pytest.fail(f'no closed-loop goal reached after a slipped drop in seeds {SLIP_SEEDS}: {messages}')
    finally:
        assert set_bridge_parameter(ros_node, 'disturbance', 'none').successful
        arm.reset('rod_in_box', 4)


@pytest.mark.parametrize('goal, text', [
    (dict(task='rod_in_cupboard'), 'unknown task'),
    (dict(task='rod_in_box', method='greedy'), 'unknown method'),
    (dict(task='rod_in_box', method='single_model', models=['physics_engine']), 'unknown model'),
    (dict(task='rod_in_box', method='single_model', models=['simulator', 'analytical_pick_place']), 'exactly one model'),
    (dict(task='rod_in_box', method='single_model', models=[]), 'exactly one model'),
    (dict(task='rod_in_box', method='random', target_rod='rod_7'), 'unknown target rod'),
    (dict(task='rod_in_box', method='random', timeout_s=-1.0), 'timeout_s'),
    (dict(task='rod_in_drawer', method='random'), 'needs a drawer'),
])
def test_bad_goals_are_aborted_with_a_message_and_the_next_goal_succeeds(box_graph, goal, text):
    arm, pl, _, _ = box_graph
    arm.reset('rod_in_box', 8)
    task = goal.pop('task')
    out = pl.plan(task, **goal)
    assert out.aborted and not out.plan_found and text in out.message, out.message
    ok = pl.plan('rod_in_box', method='single_model', models=['analytical_pick_place'], seed=8)
    assert ok.plan_found, ok.message


def test_a_goal_while_another_runs_is_aborted_and_the_running_one_is_not_disturbed(box_graph, ros_node):
    import threading

    from action_msgs.msg import GoalStatus
    from mde_planner.client import PlannerClient
    arm, pl, _, _ = box_graph
    arm.reset('rod_in_box', 9)
    # the second client sees the planner before the first goal goes, and the first goal is held
    # running (the arm at a twentieth of real time) until the second has its answer: no race
    with PlannerClient(node_name='planner_test_second') as other:
        assert other._action.wait_until_answering(60.0)
        assert set_bridge_parameter(ros_node, 'real_time_factor', 0.05).successful
        try:
            running = threading.Event()
            first = pl.send('rod_in_box', method='single_model', models=['simulator'], seed=9, execute=True,
                            on_feedback=lambda _fb: running.set())
            assert first is not None and running.wait(60.0), 'the first goal gave no feedback'
            second = other.plan('rod_in_box', method='random', seed=9)
            assert first.status in (GoalStatus.STATUS_ACCEPTED, GoalStatus.STATUS_EXECUTING), first.status
        finally:
            assert set_bridge_parameter(ros_node, 'real_time_factor', 0.0).successful
    assert second.aborted and 'another goal is running' in second.message
    done = pl.result(first)
    assert done.plan_found and not done.aborted, done.message


def test_cancel_during_planning_and_execution_is_prompt(box_graph, ros_node):
    import threading
    arm, pl, _, _ = box_graph
    arm.reset('rod_in_box', 10)
    # cancelled once the goal says it runs (planning or executing; the arm slowed so that the goal
    # cannot end first)
    assert set_bridge_parameter(ros_node, 'real_time_factor', 0.05).successful
    try:
        running = threading.Event()
        handle = pl.send('rod_in_box', method='single_model', models=['simulator'], seed=10, execute=True,
                         on_feedback=lambda _fb: running.set())
        assert handle is not None and running.wait(60.0), 'the goal gave no feedback'
        t0 = time.monotonic()
        assert pl.cancel(handle)
    finally:
        assert set_bridge_parameter(ros_node, 'real_time_factor', 0.0).successful
    out = pl.result(handle, timeout=30.0)
    assert time.monotonic() - t0 < 10.0
    # the planner's own verdict and the action's status both say canceled, whichever phase it met
    from action_msgs.msg import GoalStatus
    assert out.status == 'canceled' and out.action_status == GoalStatus.STATUS_CANCELED, (out.status, out.message)
    # the node keeps serving
    arm.reset('rod_in_box', 10)
    assert pl.plan('rod_in_box', method='single_model', models=['analytical_pick_place'], seed=10).plan_found


def test_a_missing_or_silent_model_service_aborts_the_goal_naming_it(box_graph):
    import os
    import signal
    arm, _, oracle, launcher = box_graph
    arm.reset('rod_in_box', 11)
    # a planner looking for its models where there are none
    out = oracle.plan('rod_in_box', method='single_model', models=['nowhere_model'], seed=11)
    assert out.aborted and 'unknown model' in out.message
    child = next(c for c in launcher.children if c.spec.name == 'simulator')
    os.kill(child.proc.pid, signal.SIGSTOP)    # up, but it answers nothing
    try:
        t0 = time.monotonic()
        out = oracle.plan('rod_in_box', method='single_model', models=['simulator'], seed=11)
        waited = time.monotonic() - t0
    finally:
        os.kill(child.proc.pid, signal.SIGCONT)
    assert out.aborted and '/models/simulator/predict' in out.message and 'did not answer' in out.message, out.message
    assert waited < 4.0 + 10.0
    # it answers again: the next goal is served
    arm.reset('rod_in_box', 11)
    assert oracle.plan('rod_in_box', method='single_model', models=['simulator'], seed=11).plan_found


def test_a_finished_goal_is_forgotten_after_result_timeout_s(launch, ros_node):
    """rclpy keeps a finished goal (its handle, its result, its entry in the status array) for the
    server's result timeout; with rclpy's default of 900 s the planner grew with every goal served
    back to back (bench/results/load.md). The planner's is result_timeout_s."""
    from action_msgs.msg import GoalStatus, GoalStatusArray
    from mde_core.ros_runtime import ActionClient
    from mde_interfaces.action import PlanTask
    from panda_bridge.client import result_of
    from rclpy.qos import qos_profile_action_status_default

    # no perception: each goal ends at once, aborted for want of a world state
    launch([planner('forget', state_timeout_s=0.2, result_timeout_s=2.0)])
    name = '/forget/mde_planner/plan_task'
    statuses: list = []
    ros_node.create_subscription(GoalStatusArray, f'{name}/_action/status', statuses.append,
                                 qos_profile_action_status_default)
    client = ActionClient(ros_node, PlanTask, name)
    assert client.wait_until_answering(timeout_sec=30.0)

    def goal(seed: int):
        handle = result_of(client.send_goal_async(PlanTask.Goal(task='rod_in_box', seed=seed)))
        assert handle.accepted
        res = result_of(handle.get_result_async())
        # no world state here ('no_state'); a perception node of another test's graph still on the
        # domain gives one, and then the missing MDE service ends it ('invalid', seen in CI): aborted
        # either way, which is all this test needs
        assert res.status == GoalStatus.STATUS_ABORTED and res.result.status in ('no_state', 'invalid'), res.result.message
        return handle

    def ids(array) -> set[bytes]:
        return {bytes(s.goal_info.goal_id.uuid) for s in array.status_list}

    first = goal(1)
    first_id = bytes(first.goal_id.uuid)
    # kept while the timeout runs: its result can be asked for again
    assert result_of(first.get_result_async()).status == GoalStatus.STATUS_ABORTED
    time.sleep(4.0)
    # then forgotten: the server answers as for a goal it never had
    assert result_of(first.get_result_async()).status == GoalStatus.STATUS_UNKNOWN
    second = goal(2)
    deadline = time.monotonic() + 10.0
    while time.monotonic() < deadline and not (statuses and bytes(second.goal_id.uuid) in ids(statuses[-1])):
        time.sleep(0.05)
    assert statuses and bytes(second.goal_id.uuid) in ids(statuses[-1])
    assert first_id not in ids(statuses[-1]), 'the expired goal is still in the status array'
