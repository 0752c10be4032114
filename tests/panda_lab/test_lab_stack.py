"""The real-robot path, run end to end on the simulated lab: the hardware stack as a real cell runs
it (config/stack/hardware.yaml through config/stack/lab.yaml: the bridge's franka backend, which
reaches the lab's control PC where it would reach franka-interface; perception on RealSense-style
camera topics with its camera poses from /tf_static), planning and executing goals that the lab's
own true state judges; the recorded transitions are a bag `./mde train` reads; a reflex and a
cancel during a skill each end the goal with a clear message and leave the stack serving.

The lab here has exact cameras (config/stack/lab_exact.yaml): these tests are about the arm's path.
With the D435 model (lab.yaml, the default) the lab process renders and degrades both cameras at
3 Hz beside its control PC; under the suite's two workers that starved the control PC, and the
bridge saw the arm silent for 3 s after a reflex. The D435 lab is measured by bench/bench_lab.py."""
from __future__ import annotations

import subprocess
import sys
import threading
import time

import pytest
from mde_core.tasks import load_task

from mdecli.launcher import ROOT, load_stack

pytestmark = [pytest.mark.graph, pytest.mark.slow, pytest.mark.alone]   # a real-time control PC: starved beside another graph on two cores


@pytest.fixture(scope='module')
def lab(tmp_path_factory):
    from mde_planner.client import PlannerClient
    from panda_bridge.client import BridgeClient

    from mdecli.launcher import Launcher, StackSpec
    stack = load_stack(ROOT / 'config' / 'stack' / 'lab_exact.yaml', without=['viz', 'foxglove'])
    records = tmp_path_factory.mktemp('records')
    for n in stack.nodes:
        if n.name == 'mde_planner':
            n.parameters['record_dir'] = str(records)
    with Launcher(StackSpec('lab', stack.nodes, 180.0), out=print) as launcher:
        launcher.wait_ready(180.0)
        with BridgeClient(namespace='/lab', node_name='lab_test_table') as table, \
                PlannerClient(node_name='lab_test_planner') as planner:
            # the arm is up once the bridge's robot state comes (read from the control PC), not when
            # its topics are listed: once, a bridge listed as ready sent none for its first 8 s
            assert table.latest_state('/panda_bridge/robot_state', timeout=60.0) is not None, \
                'the bridge sent no robot state within 60 s of starting'
            yield table, planner, launcher


def judged(table, task: str, rod: str):
    """The lab's verdict: is the rod in its container in the true state, once the rods are at rest?"""
    later = table.state_at_rest('/lab/true_state')
    assert later is not None, 'no /lab/true_state'
    return load_task(task).in_container(later, rod), later


@pytest.mark.parametrize('task, seed', [('rod_in_box', 31), ('rod_in_drawer', 32)])
def test_the_hardware_stack_on_the_simulated_lab_plans_and_acts_and_the_lab_sees_the_goal_reached(lab, task, seed):
    table, planner, _ = lab
    table.reset(task, seed)
    out = planner.plan(task, method='multi_queue', seed=seed, execute=True, timeout_s=60.0)
    assert out.plan_found, out.message
    assert out.executed, out.message
    rod = out.executed[-1].target if out.executed[-1].skill == 'pick' else next(
        c.target for c in reversed(out.executed) if c.skill == 'pick')
    reached, truth = judged(table, task, rod)
    where = {r.name: [round(float(v), 3) for v in r.position] for r in truth.rods()}
    assert reached, f'{task} seed {seed}: the lab sees {rod} outside its container ({where}); planner: {out.message}'
    assert out.goal_reached, f'the lab sees the goal reached, perception does not: {out.message}'


def test_the_lab_records_transitions_into_a_bag_that_mde_train_reads(lab, launch, tmp_path):
    table, planner, _ = lab
    # the recorder as the lab's recording overlay has it (the same as hardware_record.yaml's)
    recorder = [n for n in load_stack(ROOT / 'config' / 'stack' / 'lab_record.yaml').nodes
                if n.name == 'transition_recorder'][0]
    recorder.parameters.update({'bag_dir': str(tmp_path / 'bags'), 'bag_name': 'lab'})
    rec = launch([recorder], timeout=60)
    table.reset('rod_in_box', 33)
    out = planner.plan('rod_in_box', method='multi_queue', seed=33, execute=True, record=True, timeout_s=60.0)
    assert out.executed, out.message
    # the last step's transition reaches the recorder after the goal's result may: wait for it
    want = f'recorded {len(out.executed)} transitions'
    deadline = time.monotonic() + 30.0
    while not any(want in line for line in rec.lines) and time.monotonic() < deadline:
        time.sleep(0.05)
    rec.stop()    # the bag is closed when its recorder stops
    from mde_estimators.bags import read_transitions
    bags = sorted((tmp_path / 'bags').iterdir())
    rows = read_transitions(bags)
    assert len(rows) == len(out.executed), (len(rows), [str(c) for c in out.executed])
    assert {r.transition.task for r in rows} == {'rod_in_box'}
    assert [str(r.transition.skill) for r in rows] == [str(c) for c in out.executed]
    # as on a real cell: perceived states only (the lab's truth is not the stack's to record)
    assert all(r.true_state is None for r in rows)
    # ./mde train reads it (too few rows to train on: it must say so, not fail to read it)
    run = subprocess.run([sys.executable, '-m', 'mdecli', 'train', '--bags', *map(str, bags), '--out', str(tmp_path / 'mde')],
                         cwd=ROOT, capture_output=True, text=True, timeout=300)
    text = run.stdout + run.stderr
    # every transition read and labelled for each of the three models; a handful is too few to train on
    n = 3 * len(rows)
    assert 'labels: 100%' in text and f'{n}/{n}' in text, text[-2000:]
    assert 'no (skill, model) has enough samples to train on' in text, text[-2000:]
    assert 'Traceback' not in text, text[-2000:]


def test_a_reflex_mid_skill_ends_the_goal_with_libfrankas_words_and_the_stack_goes_on(lab, ros_node):
    from std_msgs.msg import String
    table, planner, launcher = lab
    table.reset('rod_in_box', 34)
    pub = ros_node.create_publisher(String, '/lab/fault', 10)
    deadline = time.monotonic() + 10.0
    while pub.get_subscription_count() == 0 and time.monotonic() < deadline:
        time.sleep(0.05)
    pub.publish(String(data='reflex 0.4'))
    out = planner.plan('rod_in_box', method='multi_queue', seed=34, execute=True, timeout_s=60.0)
    assert not out.goal_reached
    assert 'reflex' in out.message, out.message
    assert not launcher.dead(), 'a node died after the reflex'
    # the stack goes on: the next goal is served and acts on the arm
    table.reset('rod_in_box', 35)
    again = planner.plan('rod_in_box', method='multi_queue', seed=35, execute=True, timeout_s=60.0)
    assert again.executed, again.message


def test_a_cancel_during_a_skill_stops_the_arm_and_the_stack_goes_on(lab):
    table, planner, launcher = lab
    table.reset('rod_in_box', 36)
    executing = threading.Event()
    handle = planner.send('rod_in_box', method='multi_queue', seed=36, execute=True, timeout_s=60.0,
                          on_feedback=lambda fb: fb.phase == 'executing' and executing.set())
    assert handle is not None
    assert executing.wait(60.0), 'no step started'
    # into the skill's motion: the lab sees the hand 2 cm from where it started
    import numpy as np
    start = table.latest_state('/lab/true_state', timeout=5.0)
    assert start is not None
    moving, last = None, start
    deadline = time.monotonic() + 30.0
    while moving is None and time.monotonic() < deadline:
        s = table.latest_state('/lab/true_state', timeout=5.0, newer_than=last.stamp)   # the next one
        last = s or last
        if s is not None and float(np.linalg.norm(s.ee_position - start.ee_position)) > 0.02:
            moving = s
    assert moving is not None, 'the arm never moved'
    assert planner.cancel(handle)
    out = planner.result(handle, timeout=60.0)
    from action_msgs.msg import GoalStatus
    assert out.status == 'canceled' and out.action_status == GoalStatus.STATUS_CANCELED, (out.status, out.message)
    # the arm holds still after the cancel
    a = table.latest_state('/lab/true_state', timeout=5.0, newer_than=time.time() + 0.5)
    b = table.latest_state('/lab/true_state', timeout=5.0, newer_than=time.time() + 1.0)
    assert a is not None and b is not None
    assert float(np.linalg.norm(a.ee_position - b.ee_position)) < 0.005
    assert not launcher.dead()
    table.reset('rod_in_box', 37)
    again = planner.plan('rod_in_box', method='multi_queue', seed=37, execute=True, timeout_s=60.0)
    assert again.executed, again.message


def test_the_frankapy_adapter_dying_mid_skill_ends_the_goal_as_a_fault_and_its_restart_is_found(lab):
    """The adapter process (frankapy's side of the link) is killed while the arm moves: the goal
    ends with the link's words, the bridge serves on, and the adapter started again (as its stack
    entry respawns it) takes the next goal."""
    import signal

    import numpy as np
    table, planner, launcher = lab
    adapter, = [c for c in launcher.children if c.spec.name == 'frankapy_adapter']
    table.reset('rod_in_box', 38)
    executing = threading.Event()
    handle = planner.send('rod_in_box', method='multi_queue', seed=38, execute=True, timeout_s=60.0,
                          on_feedback=lambda fb: fb.phase == 'executing' and executing.set())
    assert handle is not None and executing.wait(60.0), 'no step started'
    start = table.latest_state('/lab/true_state', timeout=5.0)
    assert start is not None
    moving, last = None, start
    deadline = time.monotonic() + 30.0
    while moving is None and time.monotonic() < deadline:
        s = table.latest_state('/lab/true_state', timeout=5.0, newer_than=last.stamp)
        last = s or last
        if s is not None and float(np.linalg.norm(s.ee_position - start.ee_position)) > 0.02:
            moving = s
    assert moving is not None, 'the arm never moved'
    adapter.signal(signal.SIGKILL)
    out = planner.result(handle, timeout=60.0)
    assert not out.goal_reached and 'the link to the frankapy adapter' in out.message, out.message
    assert [c.spec.name for c, _ in launcher.dead()] == ['frankapy_adapter'], 'another node died with the adapter'
    code = adapter.poll()
    assert code is not None and launcher.respawn(adapter, code)
    # franka-interface ends the skill it was given: the lab resets once the arm is still
    still, last = False, table.latest_state('/lab/true_state', timeout=5.0)
    deadline = time.monotonic() + 30.0
    while not still and last is not None and time.monotonic() < deadline:
        s = table.latest_state('/lab/true_state', timeout=5.0, newer_than=last.stamp + 0.3)
        still = s is not None and float(np.linalg.norm(s.ee_position - last.ee_position)) < 0.001
        last = s or last
    assert still, 'the arm did not come to rest after its skill'
    table.reset('rod_in_box', 39)
    again = planner.plan('rod_in_box', method='multi_queue', seed=39, execute=True, timeout_s=90.0)
    assert again.executed, again.message
    assert not launcher.dead()


def test_the_bring_up_check_passes_on_the_simulated_lab(lab):
    run = subprocess.run([sys.executable, '-m', 'mdecli', 'check-cell', '--listen', '4',
                          '--calibration', 'config/calibration/nominal.yaml'], cwd=ROOT,
                         capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stdout + run.stderr
    assert 'FAIL' not in run.stdout
    for what in ('/camera/overhead_camera/color/image_raw', '/camera/hand_camera/aligned_depth_to_color/image_raw',
                 '/tf_static world -> overhead_camera_color_optical_frame',
                 '/tf_static panda_hand_tcp -> hand_camera_color_optical_frame', 'frankapy connection', 'arm reach'):
        assert what in run.stdout, run.stdout
