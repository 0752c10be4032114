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
                     services=['/lab/reset_scene'], topics=['/camera/overhead_camera/color/image_raw']),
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
    assert status('/camera/overhead_camera/color/image_raw') == 'ok'
    assert status('/tf_static world -> overhead_camera_color_optical_frame') == 'ok'
    assert status('/camera/hand_camera/color/image_raw') == 'FAIL'
    assert status('camera names') == 'ok'        # both drivers are named right; one sends nothing
    assert status('frankapy connection') == 'FAIL'
    assert status('/mde_planner/plan_task') == 'FAIL'
    # each failure says what to do
    assert 'start the hand_camera driver' in out and 'franka-interface' in out


def test_cameras_under_other_names_are_named_with_the_parameters_to_set():
    from mdecli.check_cell import CameraNames, names_check
    seen = {'/camera/camera/color/image_raw', '/camera/hand_camera/color/image_raw', '/perception/world_state'}
    check = names_check(CameraNames(), seen)
    assert not check.ok and '/camera/camera' in check.detail and '/camera/overhead_camera' in check.detail
    assert 'overhead_camera_name' in check.fix and 'name camera' in check.fix, check.fix
    ok = names_check(CameraNames('camera', {'overhead_camera': 'camera', 'hand_camera': 'hand_camera'}), seen)
    assert ok.ok, ok.detail
    assert not names_check(CameraNames(), set()).ok
