"""Perception as on a real cell: camera poses from a calibration file (the overhead camera's
extrinsics, the hand camera's hand-eye transform composed with the robot state), none from the
emulation's per-frame pose topics. The perceived scene matches the true one, also with a rod held
in the hand (placed through the hand camera's calibrated pose); a bad calibration file stops the
node with one line. The file is `./mde calibrate`'s estimate of the d435 cell (cell seed 0, whose
cameras sit off their design poses): the bridge renders that cell."""
import time

import numpy as np
import pytest

from mdecli.launcher import NodeSpec

pytestmark = [pytest.mark.graph, pytest.mark.slow]

NODES = [
    NodeSpec(name='panda_bridge', package='panda_bridge', executable='bridge',
             params_file='config/params/panda_bridge.yaml', parameters={'camera_rate_hz': 1.0, 'sensor_model': 'd435'},
             services=['/panda_bridge/reset_scene'], actions=['/panda_bridge/execute_skill']),
    NodeSpec(name='perception', package='mde_perception', executable='perception',
             params_file='config/params/perception.yaml',
             parameters={'camera_poses': 'calibration', 'calibration_file': 'config/calibration/emulated.yaml'},
             topics=['/perception/world_state']),
]


def test_perception_from_the_calibration_file_matches_the_true_scene(launch, ros_node):
    from panda_bridge.client import BridgeClient

    from mde_core import skills
    launch(NODES, timeout=120)
    # the poses come from the file only: nothing listens to the emulation's pose topics
    assert ros_node.count_subscribers('/overhead_camera/pose') == 0
    assert ros_node.count_subscribers('/hand_camera/pose') == 0
    with BridgeClient(node_name='calibrated_test') as arm:
        for seed in (3, 8):
            truth = arm.reset('rod_in_box', seed)
            deadline, errors = time.monotonic() + 30.0, None
            while time.monotonic() < deadline:
                seen = arm.latest_state('/perception/world_state', timeout=5.0, newer_than=truth.stamp)
                if seen is not None and all(seen.get(r.name) is not None for r in truth.rods()):
                    errors = [float(np.linalg.norm(seen.object(r.name).position[:2] - r.position[:2])) for r in truth.rods()]
                    if max(errors) < 0.004:
                        break
            assert errors is not None and max(errors) < 0.004, f'seed {seed}: perceived rods off by {errors} m'
        state = arm.reset('rod_in_box', 6)
        out = arm.execute(skills.pick_calls(state, 'rod_1', n=1)[0])
        assert out.success, out.message
        seen = arm.latest_state('/perception/world_state', timeout=20.0, newer_than=out.final_state.stamp)
        assert seen is not None and seen.object('rod_1').held
        assert np.linalg.norm(seen.object('rod_1').position - out.final_state.object('rod_1').position) < 0.01


def test_a_bad_calibration_file_stops_perception_with_one_line(launch, tmp_path):
    from mdecli.launcher import LaunchError
    bad = tmp_path / 'cell.yaml'
    bad.write_text('overhead_camera: {mount: world, position: [0, 0, 1], quaternion: [1, 0, 0, 0]}\n')
    node = NodeSpec(name='perception', package='mde_perception', executable='perception',
                    params_file='config/params/perception.yaml',
                    parameters={'camera_poses': 'calibration', 'calibration_file': str(bad)},
                    topics=['/perception/world_state'])
    with pytest.raises(LaunchError) as err:
        launch([node], timeout=60)
    assert 'has no entry for hand_camera' in str(err.value), str(err.value)
