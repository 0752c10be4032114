"""Faults across the whole graph, each node its own process, the launcher respawning what dies:
a model service killed mid-plan, the bridge killed during execution, perception going silent
during execution, goals arriving while one runs. Each fault ends the goal with a message within a
bounded time, the rest of the graph stays up, and after the respawn the next goal is served."""
from __future__ import annotations

import os
import re
import signal
import threading
import time

import pytest

from mdecli.launcher import Launcher, NodeSpec, StackSpec

pytestmark = [pytest.mark.graph, pytest.mark.slow]

MODEL_TIMEOUT = 5.0
STATE_TIMEOUT = 5.0
ARM_SILENCE = 3.0
MODELS = ('analytical_pick_place', 'analytical_drawer', 'simulator')


def _nodes(records):
    bridge = NodeSpec(name='panda_bridge', package='panda_bridge', executable='bridge', respawn=True,
                      params_file='config/params/panda_bridge.yaml',
                      services=['/panda_bridge/reset_scene'], actions=['/panda_bridge/execute_skill'],
                      topics=['/panda_bridge/true_state'])
    perception = NodeSpec(name='perception', package='mde_perception', executable='perception', respawn=True,
                          params_file='config/params/perception.yaml', parameters={'task': 'rod_in_box'},
                          topics=['/perception/world_state'])
    models = [NodeSpec(name=m, package='mde_models', executable='model_service', namespace='models', respawn=True,
                       params_file='config/params/models.yaml', services=[f'/models/{m}/predict']) for m in MODELS]
    planner = NodeSpec(name='mde_planner', package='mde_planner', executable='planner', respawn=True,
                       params_file='config/params/planner.yaml',
                       parameters={'record_dir': str(records), 'model_timeout_s': MODEL_TIMEOUT,
                                   'state_timeout_s': STATE_TIMEOUT, 'arm_silence_s': ARM_SILENCE},
                       actions=['/mde_planner/plan_task'])
    mde = NodeSpec(name='mde', package='mde_estimators', executable='mde_service', respawn=True,
                   params_file='config/params/mde.yaml', services=['/mde/estimate_deviation'])
    return [bridge, perception, *models, mde, planner]


@pytest.fixture(scope='module')
def graph(tmp_path_factory):
    from mde_planner.client import PlannerClient
    from panda_bridge.client import BridgeClient
    lines: list[str] = []
    launcher = Launcher(StackSpec('faults', _nodes(tmp_path_factory.mktemp('records')), 180.0),
                        out=lambda ln: (lines.append(ln), print(ln)))
    launcher.lines = lines
    stop = threading.Event()
    with launcher:
        supervisor = threading.Thread(target=launcher.supervise, args=(stop,), daemon=True)
        supervisor.start()   # respawns what dies, as ./mde up does
        try:
            with BridgeClient(node_name='faults_arm') as arm, PlannerClient(node_name='faults_planner') as pl:
                yield arm, pl, launcher
        finally:
            stop.set()
            supervisor.join(timeout=10)


def _child(launcher, name):
    return next(c for c in launcher.children if c.spec.name == name)


def _kill(launcher, name):
    child = _child(launcher, name)
    pid = child.proc.pid
    os.killpg(pid, signal.SIGKILL)
    child.proc.wait(timeout=10)
    return pid


def _respawned(launcher, name, old_pid, timeout=60.0):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        child = _child(launcher, name)
        if child.proc.pid != old_pid and child.poll() is None:
            return child
        time.sleep(0.2)
    raise AssertionError(f'{name} was not respawned within {timeout:.0f} s')


def _model_answers(name, timeout=60.0):
    """Wait until the (respawned) model service answers a real request."""
    import numpy as np
    import rclpy
    from mde_core.ros_runtime import close_node
    from mde_core.tasks import load_task
    from mde_interfaces.srv import PredictTransitions
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor

    from mde_core import ros_convert, skills
    state = load_task('rod_in_box').start_state(np.random.default_rng(0))
    ctx = Context()
    rclpy.init(context=ctx)
    node = rclpy.create_node('faults_model_probe', context=ctx)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    try:
        cli = node.create_client(PredictTransitions, f'/models/{name}/predict')
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            req = PredictTransitions.Request(states=[ros_convert.state_to_msg(state)],
                                             skills=[ros_convert.skill_to_msg(skills.pick_calls(state, 'rod_0', n=1)[0])])
            fut = cli.call_async(req)
            ex.spin_until_future_complete(fut, timeout_sec=2.0)
            if fut.done() and fut.result().success:
                return
        raise AssertionError(f'/models/{name}/predict did not answer within {timeout:.0f} s')
    finally:
        close_node(node, ex, context=ctx)


def _reset(arm, seed, timeout=90.0):
    """A reset, retried while a respawned bridge comes up."""
    from panda_bridge.client import BridgeUnavailable
    deadline = time.monotonic() + timeout
    while True:
        try:
            return arm.reset('rod_in_box', seed, timeout=10.0)
        except BridgeUnavailable:
            if time.monotonic() > deadline:
                raise
            time.sleep(0.5)


def _bridge_parameter(arm, name, value, timeout=20.0):
    """Set one of the running bridge's parameters; fails with the bridge's reason if it refuses."""
    from rclpy.parameter import Parameter
    from rclpy.parameter_client import AsyncParameterClient
    client = AsyncParameterClient(arm.node, '/panda_bridge')
    assert client.wait_for_services(timeout_sec=timeout), 'no parameter services on /panda_bridge'
    # a service's first reply can be lost (docs/notes.md): setting is idempotent, so it is sent
    # again until an answer comes back
    for _ in range(4):
        future = client.set_parameters([Parameter(name, value=value)])
        deadline = time.monotonic() + timeout / 4
        while not future.done() and time.monotonic() < deadline:
            time.sleep(0.02)
        if future.done():
            break
    assert future.done(), f'setting {name} on /panda_bridge got no answer to four requests'
    result = future.result().results[0]
    assert result.successful, f'{name} = {value!r} refused: {result.reason}'


def _send_until(pl, event, timeout=120.0, **goal):
    """Send a goal and wait for `event` (set from its feedback); fails with the goal's own result
    when it ends first."""
    handle = pl.send('rod_in_box', **goal)
    assert handle is not None, 'the planner rejected the goal'
    result = handle.get_result_async()
    deadline = time.monotonic() + timeout
    while not event.wait(0.05):
        if result.done():
            raise AssertionError(f'the goal ended before the fault could be injected: {result.result().result.message}')
        assert time.monotonic() < deadline, f'no such feedback within {timeout:.0f} s'
    return handle


def test_a_model_service_killed_mid_plan_aborts_the_goal_naming_it_and_its_respawn_serves_the_next(graph):
    arm, pl, launcher = graph
    _reset(arm, 21)
    planning = threading.Event()
    handle = _send_until(pl, planning, method='single_model', models=['simulator'], seed=21,
                         on_feedback=lambda fb: fb.phase == 'planning' and fb.expansions > 0 and planning.set())
    old = _kill(launcher, 'simulator')
    t0 = time.monotonic()
    out = pl.result(handle, timeout=MODEL_TIMEOUT + 30.0)
    waited = time.monotonic() - t0
    assert out.aborted and not out.plan_found, out.message
    assert '/models/simulator/predict' in out.message and 'did not answer' in out.message, out.message
    print(f'model service killed mid-plan: goal aborted {waited:.1f} s later (model_timeout_s {MODEL_TIMEOUT:g})')
    assert waited < MODEL_TIMEOUT + 5.0, waited   # the call timeout, not a hang
    # the launcher respawns it; once it answers, the next goal uses it
    _respawned(launcher, 'simulator', old)
    _model_answers('simulator')
    _reset(arm, 21)
    again = pl.plan('rod_in_box', method='single_model', models=['simulator'], seed=21, timeout=120.0)
    assert again.plan_found, again.message
    assert again.evaluations['simulator'] > 0 and set(again.plan_models) == {'simulator'}


def test_the_bridge_killed_during_execution_aborts_the_goal_in_bounded_time_and_a_reset_and_goal_work_after(graph):
    arm, pl, launcher = graph
    _reset(arm, 22)
    executing = threading.Event()
    # the arm at a tenth of real time: its skill is still under way when the bridge is killed (the
    # respawned bridge starts at the stack's own real-time factor)
    _bridge_parameter(arm, 'real_time_factor', 0.1)
    try:
        handle = _send_until(pl, executing, method='single_model', models=['analytical_pick_place'], seed=22,
                             execute=True, on_feedback=lambda fb: fb.phase == 'executing' and executing.set())
    except BaseException:
        _bridge_parameter(arm, 'real_time_factor', 0.0)   # the next tests' arm at full speed
        raise
    old = _kill(launcher, 'panda_bridge')
    t0 = time.monotonic()
    out = pl.result(handle, timeout=60.0)
    waited = time.monotonic() - t0
    assert out.aborted, out.message
    # the killed bridge answers nothing: its silence on the robot state, not a result, ends the wait
    assert 'the arm went silent' in out.message, out.message
    print(f'bridge killed during a skill: goal aborted {waited:.1f} s later (arm_silence_s {ARM_SILENCE:g})')
    assert waited < 10.0 + 2.0, waited   # the bound the README states
    # the rest of the graph stayed up
    for name in ('perception', 'mde_planner', *MODELS):
        assert _child(launcher, name).poll() is None, name
    # the launcher respawns the bridge: a reset, then a new goal, executed, succeed
    _respawned(launcher, 'panda_bridge', old, timeout=90.0)
    state = _reset(arm, 23)
    print(f'bridge respawned: a reset answered {time.monotonic() - t0:.1f} s after the kill')
    assert len(state.rods()) == 2
    n_lines = len(launcher.lines)
    # open loop: what is asked is that the respawned arm runs a plan's skills; closed loop, a goal
    # whose perceived start leads to replans (the sensor noise depends on how many frames came
    # before) can take minutes of simulator planning on a loaded machine and outlive the wait
    done = pl.plan('rod_in_box', method='single_model', models=['simulator'], seed=23, execute=True, timeout=240.0,
                   open_loop=True)
    assert done.plan_found and not done.aborted, done.message
    # (whether the whole plan reaches the goal is the planner's accuracy, not this fault's: the
    # respawned arm ran the plan's skills)
    ran = [ln for ln in launcher.lines[n_lines:] if re.match(r'\[panda_bridge\] .*\]: pick: ok', ln)]
    assert ran, done.message


def test_perception_going_silent_during_execution_stops_the_plan_after_the_stated_time(graph):
    arm, pl, launcher = graph
    _reset(arm, 24)
    steps = []
    executing = threading.Event()

    def on_feedback(fb):
        if fb.phase == 'executing':
            steps.append(fb.step)
            executing.set()
    n_lines = len(launcher.lines)
    handle = _send_until(pl, executing, method='single_model', models=['analytical_pick_place'], seed=24, execute=True,
                         on_feedback=on_feedback)
    perception = _child(launcher, 'perception')
    os.kill(perception.proc.pid, signal.SIGSTOP)   # alive, publishing nothing
    try:
        t0 = time.monotonic()
        out = pl.result(handle, timeout=60.0)
        waited = time.monotonic() - t0
        skills_sent = [ln for ln in launcher.lines[n_lines:] if re.match(r'\[panda_bridge\] .*executing ', ln)]
    finally:
        os.kill(perception.proc.pid, signal.SIGCONT)
    assert out.aborted, out.message
    assert 'not acting on a stale state' in out.message and f'{STATE_TIMEOUT:g} s' in out.message, out.message
    # the step under way finished; no further step went to the arm on a state from before it
    assert steps == [1] and len(skills_sent) == 1, (steps, skills_sent)
    print(f'perception stopped during a skill: goal aborted {waited:.1f} s later (state_timeout_s {STATE_TIMEOUT:g})')
    assert waited < 30.0 + STATE_TIMEOUT
    # perception is back: the next goal is served
    _reset(arm, 24)
    assert pl.plan('rod_in_box', method='single_model', models=['analytical_pick_place'], seed=24).plan_found


def test_goals_arriving_while_one_runs_are_aborted_with_a_message_never_interleaved(graph):
    from mde_planner.client import PlannerClient
    arm, pl, launcher = graph
    n = 4   # while the first goal runs on the arm, four more arrive at once
    # the rush's clients exist and are answered by the planner before the first goal is sent, and
    # the first goal's skill is held running (the emulated arm at a twentieth of real time) until
    # every rush goal has its answer: what is tested is what happens while a goal runs, not a race
    clients = [PlannerClient(node_name=f'faults_rush_{i}') for i in range(n)]
    try:
        for c in clients:
            assert c._action.wait_until_answering(60.0), 'a rush client never saw the planner'
        _reset(arm, 25)
        _bridge_parameter(arm, 'real_time_factor', 0.05)
        try:
            executing = threading.Event()
            first = _send_until(pl, executing, method='single_model', models=['analytical_pick_place'], seed=25,
                                execute=True, on_feedback=lambda fb: fb.phase == 'executing' and executing.set())
            start = threading.Barrier(n)
            outs = [None] * n

            def go(i):
                start.wait()
                outs[i] = clients[i].plan('rod_in_box', method='single_model', models=['simulator'], seed=25,
                                          timeout=120.0)
            threads = [threading.Thread(target=go, args=(i,)) for i in range(n)]
            for t in threads:
                t.start()
            for t in threads:
                t.join(timeout=150)
            # every rush goal was answered while the first still ran (held by the slow arm)
            from action_msgs.msg import GoalStatus
            assert first.status in (GoalStatus.STATUS_ACCEPTED, GoalStatus.STATUS_EXECUTING), first.status
        finally:
            _bridge_parameter(arm, 'real_time_factor', 0.0)   # the held goal runs on at full speed
    finally:
        for c in clients:
            c.close()
    assert all(o is not None for o in outs), outs
    assert all(o.aborted and 'another goal is running' in o.message for o in outs), [o.message for o in outs]
    # the running goal was not disturbed by them
    done = pl.result(first, timeout=240.0)
    assert done.plan_found and not done.aborted, done.message


def test_the_mde_service_killed_mid_plan_aborts_what_needs_it_single_model_goes_on_and_the_respawn_serves(graph):
    arm, pl, launcher = graph
    _reset(arm, 26)
    mde = _child(launcher, 'mde')
    mde.spec.respawn_delay = 25.0   # a window in which it is gone
    try:
        planning = threading.Event()
        handle = _send_until(pl, planning, method='multi_queue', seed=26,
                             on_feedback=lambda fb: fb.phase == 'planning' and fb.expansions > 0 and planning.set())
        old = _kill(launcher, 'mde')
        t0 = time.monotonic()
        out = pl.result(handle, timeout=MODEL_TIMEOUT + 30.0)
        waited = time.monotonic() - t0
        print(f'MDE service killed mid-plan: goal aborted {waited:.1f} s later (model_timeout_s {MODEL_TIMEOUT:g})')
        assert out.aborted and not out.plan_found, out.message
        assert '/mde/estimate_deviation' in out.message, out.message
        assert waited < MODEL_TIMEOUT + 5.0, waited
        # while it is gone: goals that need it are aborted with a message, single_model goals are served
        assert _child(launcher, 'mde').poll() is not None
        _reset(arm, 26)
        ok = pl.plan('rod_in_box', method='single_model', models=['analytical_pick_place'], seed=26)
        assert ok.plan_found and not ok.aborted, ok.message
        refused = pl.plan('rod_in_box', method='multi_queue', seed=26, timeout=MODEL_TIMEOUT + 30.0)
        assert refused.aborted and '/mde/estimate_deviation' in refused.message, refused.message
    finally:
        mde.spec.respawn_delay = 1.0
    # once the respawned MDE service answers, multi_queue goals are served again
    _respawned(launcher, 'mde', old, timeout=90.0)
    deadline = time.monotonic() + 60.0
    while True:
        _reset(arm, 26)
        again = pl.plan('rod_in_box', method='multi_queue', seed=26, timeout=120.0)
        if again.plan_found or time.monotonic() > deadline:
            break
    assert again.plan_found and again.evaluations.get('analytical_pick_place', 0) > 0, again.message
