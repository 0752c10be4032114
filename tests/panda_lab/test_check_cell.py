"""The bring-up check names what is missing: the simulated lab with its wrist camera off and no
bridge (frankapy never connected), beside the calibration on /tf_static."""
import subprocess
import sys

import pytest

from mdecli.launcher import ROOT, NodeSpec

pytestmark = [pytest.mark.graph]


def test_a_missing_camera_and_arm_are_named_with_what_to_do(launch):
    launch([NodeSpec(name='lab', package='panda_lab', executable='lab', params_file='config/params/lab.yaml',
                     parameters={'hand_camera_rate_hz': 0.0, 'overhead_camera_rate_hz': 2.0, 'real_time_factor': 0.0},
                     services=['/lab/reset_scene'], topics=['/overhead_camera/color/image_raw']),
            NodeSpec(name='calibration_publisher', package='mde_perception', executable='calibration_publisher',
                     parameters={'calibration_file': 'config/calibration/emulated.yaml'}, topics=['/tf_static'])],
           timeout=90)
    run = subprocess.run([sys.executable, '-m', 'mdecli', 'check-cell', '--listen', '4',
                          '--calibration', 'config/calibration/emulated.yaml'], cwd=ROOT,
                         capture_output=True, text=True, timeout=120)
    out = run.stdout
    assert run.returncode == 1, out + run.stderr
    lines = {line.split(':', 1)[0].strip(): line for line in out.splitlines() if line.startswith(('ok', 'FAIL'))}

    def status(name):
        hit = [line for key, line in lines.items() if key.endswith(name)]
        assert hit, f'no line for {name}:\n{out}'
        return hit[0].split()[0]
    assert status('/overhead_camera/color/image_raw') == 'ok'
    assert status('/tf_static world -> overhead_camera_color_optical_frame') == 'ok'
    assert status('/hand_camera/color/image_raw') == 'FAIL'
    assert status('frankapy connection') == 'FAIL'
    assert status('/mde_planner/plan_task') == 'FAIL'
    # each failure says what to do
    assert 'start the hand_camera driver' in out and 'franka-interface' in out
