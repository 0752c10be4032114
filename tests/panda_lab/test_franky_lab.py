"""The hardware stack on the franky lab: the bridge's franky backend speaks libfranka's protocol to
franky-sim's FR3 with the task's scene (config/stack/franky_lab.yaml), perception reads the lab's
RealSense-style topics with the calibration file, and the planner plans with the shipped MDEs. A goal
is judged on /lab/true_state at rest; a reflex ends the goal as a fault with no replan, and the next
goal is refused until the operator's recovery, then served; a cancel mid-skill stops the arm.

Exact cameras here (as test_lab_stack.py: these tests are about the arm's path; the D435 franky lab
is measured by bench/bench_lab.py)."""
from __future__ import annotations

import subprocess
import sys
import threading
import time

import numpy as np
import pytest
from franky_stacks import exact_franky_stack
from franky_stacks import recover as _recover
from mde_core.tasks import load_task

from mdecli.launcher import ROOT

pytestmark = [pytest.mark.graph, pytest.mark.slow, pytest.mark.alone]   # a 1 kHz loop: starved beside another graph


@pytest.fixture(scope='module')
def lab():
    from mde_planner.client import PlannerClient
    from panda_bridge.client import BridgeClient

    from mdecli.launcher import Launcher, StackSpec
    stack = exact_franky_stack('franky_lab.yaml')
    with Launcher(StackSpec('franky_lab', stack.nodes, 180.0), out=print) as launcher:
        launcher.wait_ready(180.0)
        with BridgeClient(namespace='/lab', node_name='franky_test_table') as table, \
                PlannerClient(node_name='franky_test_planner') as planner:
            assert table.latest_state('/panda_bridge/robot_state', timeout=60.0) is not None, \
                'the bridge sent no robot state within 60 s of starting'
            yield table, planner, launcher


def test_the_franky_lab_reaches_a_rod_in_box_goal_judged_on_its_true_state(lab):
    table, planner, _ = lab
    task = load_task('rod_in_box')
    for seed in (31, 36, 38):
        _recover(table)        # a reflex on the FR3 in the seed before: the operator's call
        table.reset('rod_in_box', seed)
        out = planner.plan('rod_in_box', method='multi_queue', seed=seed, execute=True, timeout_s=90.0)
        assert out.plan_found, out.message
        rod = next((c.target for c in reversed(out.executed) if c.skill == 'pick'), '')
        truth = table.state_at_rest('/lab/true_state')
        assert truth is not None, 'no /lab/true_state'
        if rod and task.in_container(truth, rod):
            return
    pytest.fail(f'no rod_in_box goal reached on the franky lab in three seeds: {out.message}')


def test_a_reflex_ends_the_goal_as_a_fault_and_the_next_is_served_after_recovery(lab):
    from std_msgs.msg import String
    table, planner, _ = lab
    table.reset('rod_in_box', 33)
    pub = table.node.create_publisher(String, '/lab/fault', 10)
    deadline = time.monotonic() + 10.0
    while pub.get_subscription_count() == 0 and time.monotonic() < deadline:
        time.sleep(0.05)
    pub.publish(String(data='reflex 0.3'))
    out = planner.plan('rod_in_box', method='multi_queue', seed=33, execute=True, timeout_s=90.0)
    assert not out.goal_reached
    assert 'reflex' in out.message.lower(), out.message
    assert len(out.executed) <= 1, f'the planner went on after the fault: {out.executed}'   # no replan
    # nothing runs before the operator's recovery; the refusal says what to do
    refused = planner.plan('rod_in_box', method='multi_queue', seed=33, execute=True, timeout_s=60.0)
    assert 'recover' in refused.message, refused.message
    res = _recover(table)
    assert res.success, res.message
    table.reset('rod_in_box', 33)
    out = planner.plan('rod_in_box', method='multi_queue', seed=33, execute=True, timeout_s=90.0)
    # served: the arm takes skills again (the FR3 may meet a reflex of its own later in the goal)
    assert out.plan_found and out.executed, out.message
    assert 'until it is recovered' not in out.message, out.message
    _recover(table)      # leave the arm able to move, whatever this goal met


def test_a_cancel_mid_skill_stops_the_arm(lab):
    from panda_bridge.client import BridgeClient

    from mde_core import skills
    table, _, _ = lab
    assert _recover(table).success      # an arm that met a reflex in an earlier goal moves again
    start = table.reset('rod_in_box', 34)
    with BridgeClient(node_name='franky_cancel') as arm:
        descending = threading.Event()
        phases: list[str] = []

        def on_feedback(phase: str, _progress: float) -> None:
            if not phases or phases[-1] != phase:
                phases.append(phase)
            if phase == 'descend':
                descending.set()
        handle = arm.send(skills.pick_calls(start, 'rod_0')[0], on_feedback=on_feedback)
        assert handle is not None, 'the bridge rejected the pick'
        # a bound that tells a hang from a slow machine: the FR3 keeps about half of real time here,
        # less beside the rest of the stack on two cores
        if not descending.wait(120.0):
            done = arm.result(handle, timeout=1.0)
            pytest.fail(f'the pick never began its descent in 120 s; phases {phases}; result {done.message!r}')
        # into the descent: the lab sees the hand 2 cm lower than where it started
        top = table.latest_state('/lab/true_state', timeout=10.0, newer_than=time.time())
        assert top is not None, 'no /lab/true_state'
        now, deadline = top, time.monotonic() + 60.0
        while now.ee_position[2] > top.ee_position[2] - 0.02 and time.monotonic() < deadline:
            now = table.latest_state('/lab/true_state', timeout=10.0, newer_than=now.stamp) or now
        assert now.ee_position[2] <= top.ee_position[2] - 0.02, 'the hand never went down'
        assert arm.cancel(handle)
        out = arm.result(handle, timeout=30.0)
        assert out.canceled, out.message
    # the impedance-controlled arm comes to rest at the last commanded pose, and stays there
    a = table.latest_state('/lab/true_state', timeout=10.0, newer_than=time.time() + 0.5)
    b = table.latest_state('/lab/true_state', timeout=10.0, newer_than=a.stamp + 0.5)
    assert np.linalg.norm(a.ee_position - b.ee_position) < 0.002, 'the arm kept moving after the cancel'
    assert b.ee_position[2] > start.object('rod_0').position[2] + 0.02, 'the cancel did not stop the descent'


def test_the_bring_up_check_passes_on_the_franky_lab_and_names_the_arm_it_talks_to(lab):
    run = subprocess.run([sys.executable, '-m', 'mdecli', 'check-cell', '--listen', '4',
                          '--calibration', 'config/calibration/nominal.yaml'], cwd=ROOT,
                         capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stdout + run.stderr
    assert 'FAIL' not in run.stdout
    assert 'franky connection' in run.stdout and 'frankapy' not in run.stdout, run.stdout


def test_the_bring_up_check_says_what_to_do_when_no_franky_arm_answers():
    from mdecli.check_cell import Bridge, evaluate
    checks = evaluate({}, {}, None, 'no file', False, set(), set(), (1, []), 'rod_in_box', 2.0,
                      Bridge('franky', '127.0.9.77', False))
    arm = next(c for c in checks if c.name == 'franky connection')
    assert not arm.ok and '127.0.9.77' in arm.fix and 'FCI' in arm.fix and 'franky_lab' in arm.fix
    assert not any(c.name == '/tf arm frames' for c in checks)   # the franky lab publishes none
    assert 'franky reaches the arm' in next(c for c in checks if c.name == '/joint_states').fix
