"""The franky lab's stack files as the graph tests start them."""
from mdecli.launcher import ROOT, load_stack


def exact_franky_stack(name: str):
    """A franky lab stack file with exact cameras at their design poses (these tests are about the
    arm's path); its world at the stack file's half speed (the whole stack shares the two cores)."""
    stack = load_stack(ROOT / 'config' / 'stack' / name, without=['viz', 'foxglove'])
    for n in stack.nodes:
        if n.name == 'lab':
            n.parameters.update({'sensor_model': 'none', 'overhead_camera_rate_hz': 2.0, 'hand_camera_rate_hz': 2.0})
        if n.name == 'calibration_publisher':
            n.parameters['calibration_file'] = 'config/calibration/nominal.yaml'
    return stack


def recover(table):
    """The bridge's ~/recover, as the operator calls it after a reflex."""
    from panda_bridge.client import wait_future
    from std_srvs.srv import Trigger
    client = table.node.create_client(Trigger, '/panda_bridge/recover')
    assert client.wait_for_service(timeout_sec=10.0), 'no /panda_bridge/recover'
    res = wait_future(client.call_async(Trigger.Request()), 20.0)
    assert res is not None, '/panda_bridge/recover did not answer'
    return res
