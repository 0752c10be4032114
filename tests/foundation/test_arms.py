"""Several arms on one domain, without a graph: the stack expanded per arm (names, namespaces,
readiness, remappings), the arms found in a graph's names, and episodes spread over arms, one
of which goes away."""
from __future__ import annotations

import threading
import time

import pytest

from mdecli import arms as armlib
from mdecli.launcher import LaunchError, expand_arms, load_stack


def test_the_stack_is_expanded_per_arm_and_the_shared_nodes_run_once():
    stack = load_stack('config/stack/emulated.yaml', check_executables=False)
    two = expand_arms(stack, 2)
    names = [n.name for n in two.nodes]
    for shared in ('analytical_pick_place', 'analytical_drawer', 'simulator', 'mde', 'foxglove'):
        assert names.count(shared) == 1
    for part in ('panda_bridge', 'perception', 'mde_planner', 'viz'):
        assert f'arm_0/{part}' in names and f'arm_1/{part}' in names and part not in names
    bridge = next(n for n in two.nodes if n.name == 'arm_1/panda_bridge')
    assert bridge.namespace == '/arm_1' and bridge.actions == ['/arm_1/panda_bridge/execute_skill']
    assert '/arm_1/joint_states' in bridge.topics
    argv = bridge.argv()
    assert '__node:=panda_bridge' in argv and '__ns:=/arm_1' in argv
    # another host's arms: numbered on, without the shared services
    more = expand_arms(stack, 2, first=2, shared=False)
    assert sorted(n.name for n in more.nodes if n.name.endswith('planner')) == ['arm_2/mde_planner', 'arm_3/mde_planner']
    assert not any(n.name == 'mde' for n in more.nodes)
    assert expand_arms(stack, 0) is stack
    with pytest.raises(LaunchError, match='negative'):
        expand_arms(stack, -1)
    with pytest.raises(LaunchError, match='arms-only needs'):
        expand_arms(stack, 0, shared=False)


def test_a_stack_without_per_arm_nodes_cannot_run_several_arms(tmp_path):
    f = tmp_path / 'one.yaml'
    f.write_text('name: one\nnodes:\n  - {name: mde, package: mde_estimators, executable: mde_service}\n')
    with pytest.raises(LaunchError, match='marks no node per_arm'):
        expand_arms(load_stack(str(f), check_executables=False), 2)


def test_the_arms_are_found_in_the_graph_names():
    names = ['/mde_planner/plan_task/_action/send_goal', '/arm_10/mde_planner/plan_task/_action/send_goal',
             '/arm_2/mde_planner/plan_task/_action/send_goal', '/arm_2/panda_bridge/reset_scene',
             '/models/simulator/predict', '/x/arm_3/mde_planner/plan_task/_action/send_goal']
    assert armlib.arms_in(names) == ['', 'arm_2', 'arm_10']
    assert armlib.arms_in(names[1:]) == ['arm_2', 'arm_10']
    assert armlib.namespace('') == '' and armlib.namespace('arm_2') == '/arm_2'


def test_episodes_go_to_whichever_arm_is_free_and_a_lost_arm_gives_its_episode_back():
    ran: list[tuple[str, int]] = []
    lock = threading.Lock()

    def run(arm, ep):
        if arm == 'arm_1' and ep >= 2:
            raise armlib.ArmLost('arm_1 went away')
        time.sleep(0.01 if arm == 'arm_0' else 0.03)
        with lock:
            ran.append((arm, ep))
    out = armlib.spread_episodes(['arm_0', 'arm_1'], range(12), run)
    assert sorted(ep for _, ep in ran) == list(range(12))          # every episode once, none lost
    assert out.left == [] and out.lost == {'arm_1': 'arm_1 went away'} and out.errors == []
    assert sorted(out.done['arm_0'] + out.done['arm_1']) == list(range(12))
    assert out.done['arm_1'] and len(out.done['arm_0']) > len(out.done['arm_1'])


def test_with_every_arm_lost_the_episodes_left_are_reported():
    def run(arm, ep):
        if ep >= 3:
            raise RuntimeError('the bridge said no')
    out = armlib.spread_episodes(['arm_0', 'arm_1'], range(6), run)
    assert out.left == [3, 4, 5]
    assert set(out.lost) == {'arm_0', 'arm_1'} and all('the bridge said no' in e for e in out.errors)
