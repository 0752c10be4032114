"""The franky lab's stack files as the graph tests start them."""
from mdecli.launcher import ROOT, load_stack


def exact_franky_stack(name: str):
    """A franky lab stack file with exact cameras at their design poses (these tests are about the
    arm's path), its world at full speed (the tests marked alone run with nothing beside them)."""
    stack = load_stack(ROOT / 'config' / 'stack' / name, without=['viz', 'foxglove'])
    for n in stack.nodes:
        if n.name == 'lab':
            n.parameters.update({'sensor_model': 'none', 'overhead_camera_rate_hz': 2.0, 'hand_camera_rate_hz': 2.0,
                                 'real_time_factor': 1.0})   # alone on the machine: the world keeps real time
        if n.name == 'calibration_publisher':
            n.parameters['calibration_file'] = 'config/calibration/nominal.yaml'
    return stack
