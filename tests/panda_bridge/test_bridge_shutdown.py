"""Stopping the graph while a skill runs: the bridge stops the arm and exits cleanly (SIGINT from
the launcher, exit code 0, no traceback)."""
import threading

import pytest

from mdecli.launcher import NodeSpec

pytestmark = [pytest.mark.graph, pytest.mark.slow]


def test_stop_during_a_skill_exits_cleanly(launch):
    from panda_bridge.client import BridgeClient

    from mde_core import skills
    launcher = launch([NodeSpec(name='panda_bridge', package='panda_bridge', executable='bridge',
                                parameters={'publish_cameras': False, 'real_time_factor': 1.0},
                                services=['/panda_bridge/reset_scene'], actions=['/panda_bridge/execute_skill'])])
    with BridgeClient(node_name='shutdown_test_client') as arm:
        state = arm.reset('rod_in_box', 2)
        moving = threading.Event()
        handle = arm.send(skills.pick_calls(state, 'rod_0', n=1)[0], on_feedback=lambda ph, pr: moving.set())
        assert handle is not None and moving.wait(20.0)
        launcher.stop()
    child = launcher.children[0]
    assert child.proc.returncode == 0, '\n'.join(launcher.lines)
    assert not any('Traceback' in line or '[ERROR]' in line for line in launcher.lines), '\n'.join(launcher.lines)
