"""The hardware stack's bridge with no frankapy adapter running: it comes up and serves, refuses
each skill with what to start, and names the adapter in its log (its own module, so that no
emulated bridge from another test answers on the same names)."""
import pytest

pytestmark = pytest.mark.graph


def test_the_hardware_bridge_without_its_adapter_serves_and_says_what_to_start(launch, tmp_path):
    from mde_core.world import SkillCall
    from panda_bridge.client import BridgeClient

    from mdecli.launcher import load_stack
    stack = load_stack('config/stack/hardware.yaml')
    bridge, = [n for n in stack.nodes if n.name == 'panda_bridge']
    where = str(tmp_path / 'no_adapter.sock')
    bridge.parameters['frankapy_adapter'] = where
    bridge.topics = []                      # no arm, no /joint_states: ready once its action is up
    launcher = launch([bridge], timeout=60)
    with BridgeClient(node_name='no_adapter_client') as client:
        out = client.execute(SkillCall('pick', 'rod_0', [0.45, 0.05, 0.01, 0.0]), timeout=60.0)
    assert out.accepted and not out.success
    assert f'no frankapy adapter answers at {where}' in out.message and 'frankapy_adapter.py' in out.message, out.message
    assert not launcher.dead(), 'the bridge died without its adapter'
    assert any('no frankapy adapter answers' in line for line in launcher.lines), 'the log does not say why'
