"""Two graphs on one ROS domain: a second bridge refuses to start, naming the domain, and the
first keeps serving; the leftover of a killed bridge does not stop its respawn."""
import os
import signal
import time

import pytest

from mdecli.launcher import Launcher, NodeSpec, StackSpec

pytestmark = [pytest.mark.graph, pytest.mark.slow]

BRIDGE = NodeSpec(name='panda_bridge', package='panda_bridge', executable='bridge',
                  params_file='config/params/panda_bridge.yaml', parameters={'publish_cameras': False},
                  services=['/panda_bridge/reset_scene'], actions=['/panda_bridge/execute_skill'])


def test_a_second_bridge_on_the_domain_refuses_to_start_and_the_first_keeps_serving(launch):
    from panda_bridge.client import BridgeClient
    launch([BRIDGE])
    domain = os.environ['ROS_DOMAIN_ID']
    lines = []
    second = Launcher(StackSpec('second', [BRIDGE], 60.0), out=lines.append)
    try:
        second.start()   # (its readiness cannot tell: the first bridge's names are all there)
        code = second.children[0].proc.wait(timeout=60)
        second.children[0].wait_output()
    finally:
        second.stop()
    out = '\n'.join(lines)
    assert code == 1, out
    assert f'another /panda_bridge/execute_skill server is running on ROS_DOMAIN_ID={domain}' in out, out
    assert 'Traceback' not in out
    with BridgeClient(node_name='two_graphs_client') as arm:   # the first graph's arm still answers
        state = arm.reset('rod_in_box', 4)
        assert {o.name for o in state.rods()} == {'rod_0', 'rod_1'}


def test_a_killed_bridges_leftover_does_not_stop_the_next_one(launch):
    """DDS may list a SIGKILLed bridge's action for about 20 s: a bridge started at once (as the
    launcher's respawn does) finds it silent, or not at all, and starts."""
    from panda_bridge.client import BridgeClient
    first = launch([BRIDGE])
    os.killpg(first.children[0].proc.pid, signal.SIGKILL)
    first.children[0].proc.wait(timeout=10)
    again = launch([BRIDGE])
    # (readiness alone cannot tell: the leftover's names may be what the launcher saw)
    deadline = time.monotonic() + 30
    while sum('scene rod_in_box reset with seed 0' in ln for ln in again.lines) < 2 and time.monotonic() < deadline:
        time.sleep(0.2)
    assert again.children[0].poll() is None, '\n'.join(again.lines)
    assert not any('another /panda_bridge/execute_skill server is running' in ln for ln in again.lines)
    with BridgeClient(node_name='leftover_client') as arm:
        assert arm.reset('rod_in_box', 2).rods()
