"""Two arms on one domain, started as `./mde up --arms 2` starts them: each arm's bridge,
perception and planner under /arm_0 and /arm_1, the model and MDE services once for both. A goal
goes to the arm it names and moves only that arm's world; `./mde collect --attach` finds both arms,
spreads its episodes over them and writes one bag per arm, which `./mde train` reads as one
collection; a second /arm_0 bridge on the domain is refused while /arm_1 serves on."""
from __future__ import annotations

import os
import pathlib
import subprocess

import pytest

from mdecli.launcher import NodeSpec, expand_arms, load_stack

pytestmark = [pytest.mark.graph, pytest.mark.alone]   # two arms' graph: nothing beside it (./mde test)

ROOT = pathlib.Path(__file__).resolve().parents[2]
MDE = str(ROOT / 'mde')


@pytest.fixture(scope='module')
def two_arms(ros_domain):
    from mdecli.launcher import Launcher
    # as light as two arms get on the suite's two cores: one model service (the goals use it
    # alone), frames only after each event and every 2 s between
    stack = expand_arms(load_stack('config/stack/emulated.yaml',
                                   without=['viz', 'foxglove', 'analytical_drawer', 'simulator']), 2)
    for n in stack.nodes:
        if n.name.endswith('panda_bridge'):
            n.parameters['camera_rate_hz'] = 0.5
        if n.name.endswith('mde_planner'):   # two arms' perception on two busy cores: frames come late
            n.parameters['state_timeout_s'] = 15.0
    lines: list[str] = []
    launcher = Launcher(stack, out=lines.append)
    launcher.lines = lines
    try:
        launcher.start()
        launcher.wait_ready(180.0)
        yield launcher
    finally:
        launcher.stop()


def test_a_goal_goes_to_the_arm_it_names_and_moves_only_that_arm(two_arms):
    from mde_planner.client import PlannerClient
    from panda_bridge.client import BridgeClient
    with BridgeClient(namespace='/arm_0/panda_bridge', node_name='t0') as a0, \
            BridgeClient(namespace='/arm_1/panda_bridge', node_name='t1') as a1:
        a0.reset('rod_in_box', 3)
        a1.reset('rod_in_box', 3)
        before0 = a0.latest_state('/arm_0/panda_bridge/true_state', timeout=30.0)
        with PlannerClient(action='/arm_1/mde_planner/plan_task', node_name='t_plan') as planner:
            o = planner.plan('rod_in_box', method='single_model', models=['analytical_pick_place'], execute=True,
                             seed=3, timeout_s=30.0, open_loop=True)
        assert o.plan_found and o.executed, o.message
        after0 = a0.latest_state('/arm_0/panda_bridge/true_state', timeout=30.0)
        after1 = a1.latest_state('/arm_1/panda_bridge/true_state', timeout=30.0)
        moved = [r.name for r in after1.rods()
                 if ((r.position - before0.object(r.name).position) ** 2).sum() ** 0.5 > 0.02]
        assert moved, 'the goal sent to /arm_1 moved no rod of arm_1'
        for r in after0.rods():   # arm_0's world is as it was reset
            assert ((r.position - before0.object(r.name).position) ** 2).sum() ** 0.5 < 0.005


def test_collect_attach_spreads_the_episodes_over_both_arms_one_bag_each(two_arms, tmp_path):
    out = tmp_path / 'two'
    r = subprocess.run([MDE, 'collect', '--attach', '--arms', '2', '--task', 'rod_in_box', '--episodes', '4', '--seed', '500',
                        '--methods', 'single_model:analytical_pick_place', '--out', str(out)],
                       cwd=ROOT, capture_output=True, text=True, timeout=600, env=dict(os.environ))
    assert r.returncode == 0, r.stdout + r.stderr
    assert 'arm_0: ' in r.stdout and 'arm_1: ' in r.stdout, r.stdout
    from mde_estimators.bags import bag_paths, read_transitions
    bags = bag_paths([out])
    assert [b.name for b in bags] == ['arm_0', 'arm_1']
    per_bag = {b.name: read_transitions([b]) for b in bags}
    assert all(per_bag.values()), {k: len(v) for k, v in per_bag.items()}      # both arms recorded
    everything = read_transitions([out])     # the directory stands for its bags (./mde train --bags DIR)
    assert len(everything) == sum(len(v) for v in per_bag.values()) >= 4


def test_a_second_arm_0_bridge_is_refused_and_arm_1_serves_on(two_arms):
    from panda_bridge.client import BridgeClient

    from mdecli.launcher import Launcher, StackSpec
    dup = NodeSpec(name='dup', node='panda_bridge', namespace='/arm_0', package='panda_bridge', executable='bridge',
                   params_file='config/params/panda_bridge.yaml', parameters={'publish_cameras': False})
    lines: list[str] = []
    launcher = Launcher(StackSpec('dup', [dup], 60.0), out=lines.append)
    try:
        launcher.start()
        code = launcher.children[0].proc.wait(timeout=90)
        launcher.children[0].wait_output()
    finally:
        launcher.stop()
    text = '\n'.join(lines)
    assert code != 0 and 'another /arm_0/panda_bridge/execute_skill server is running' in text, text
    with BridgeClient(namespace='/arm_1/panda_bridge', node_name='t_after') as a1:
        a1.reset('rod_in_box', 4)
