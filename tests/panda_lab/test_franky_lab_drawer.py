"""The hardware stack on the franky lab with the rod_in_drawer scene (config/stack/franky_lab_drawer.yaml:
franky-sim compiles one scene per lab process): the drawer pulled open by the FR3 over libfranka's
protocol, a rod put in it, judged on /lab/true_state at rest. Exact cameras, as test_franky_lab.py."""
from __future__ import annotations

import pytest
from franky_stacks import exact_franky_stack, recover
from mde_core.tasks import load_task

pytestmark = [pytest.mark.graph, pytest.mark.slow, pytest.mark.alone]


def test_the_franky_lab_reaches_a_rod_in_drawer_goal_judged_on_its_true_state():
    from mde_planner.client import PlannerClient
    from panda_bridge.client import BridgeClient

    from mdecli.launcher import Launcher, StackSpec
    stack = exact_franky_stack('franky_lab_drawer.yaml')
    task = load_task('rod_in_drawer')
    with Launcher(StackSpec('franky_lab_drawer', stack.nodes, 180.0), out=print) as launcher:
        launcher.wait_ready(180.0)
        with BridgeClient(namespace='/lab', node_name='franky_drawer_table') as table, \
                PlannerClient(node_name='franky_drawer_planner') as planner:
            assert table.latest_state('/panda_bridge/robot_state', timeout=60.0) is not None
            # another task than the lab's scene is refused with what to do
            with pytest.raises(ValueError, match='franky_lab'):
                table.reset('rod_in_box', 1)
            messages = []
            for seed in (32, 35, 37):
                recover(table)        # a reflex on the FR3 in the seed before: the operator's call
                start = table.reset('rod_in_drawer', seed)
                assert start.get('drawer') is not None
                out = planner.plan('rod_in_drawer', method='multi_queue', seed=seed, execute=True, timeout_s=90.0)
                assert out.plan_found, out.message
                messages.append(out.message)
                rod = next((c.target for c in reversed(out.executed) if c.skill == 'pick'), '')
                truth = table.state_at_rest('/lab/true_state')
                assert truth is not None, 'no /lab/true_state'
                if rod and task.in_container(truth, rod):
                    assert truth.object('drawer').joint_position > 0.05, 'a rod in a closed drawer?'
                    return
    pytest.fail(f'no rod_in_drawer goal reached on the franky lab in three seeds: {messages}')
