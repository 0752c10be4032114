"""The hardware stack's bridge on a machine without frankapy: it stops with one clear line
(its own module, so that no emulated bridge from another test answers on the same names)."""
import pytest

pytestmark = pytest.mark.graph


def test_hardware_backend_without_frankapy_fails_with_a_clear_message(launch):
    from mdecli.launcher import LaunchError, load_stack
    stack = load_stack('config/stack/hardware.yaml')
    bridge = [n for n in stack.nodes if n.name == 'panda_bridge']
    with pytest.raises(LaunchError) as err:
        launch(bridge, timeout=60)
    text = str(err.value)
    assert 'node panda_bridge died (exit code 1)' in text
    assert 'cannot start the franka_interface backend' in text and 'frankapy' in text
