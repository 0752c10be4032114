"""`./mde calibrate --cell` on the simulated labs, through the hardware stack's topics only: the
lab's camera drivers and the bridge's robot state and ~/move_tool (the franka backend to the lab's
control PC; franky's to the franky lab's FR3). The board lies on the table after the lab's
`calibration` reset; the estimate is judged against the lab's /lab/true_camera_poses, which the
calibration itself never uses: within 1 mm / 0.1 deg with exact cameras, 2 mm / 0.2 deg with the
D435 model's noise and mounting error. Before the board is there, --cell refuses; a second run
keeps the first file (replaced and renamed with its date, or left as it was)."""
from __future__ import annotations

import subprocess
import sys

import pytest
import yaml

from mdecli.launcher import ROOT, load_stack

pytestmark = [pytest.mark.graph, pytest.mark.slow, pytest.mark.alone]   # real-time arms: starved beside another graph

# what --cell needs of a stack: the lab (cameras, arm) and the bridge (and frankapy's adapter where the stack has one)
NEEDED = ('lab', 'panda_bridge', 'frankapy_adapter')


def lab_stack(name: str, **lab_parameters):
    full = load_stack(ROOT / 'config' / 'stack' / name)
    stack = load_stack(ROOT / 'config' / 'stack' / name, only=[n.name for n in full.nodes if n.name in NEEDED])
    for n in stack.nodes:
        if n.name == 'lab':
            n.parameters.update(lab_parameters)
    return stack


def calibrate(out, *args: str, timeout: float = 400.0) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, '-m', 'mdecli', 'calibrate', '--cell', '--out', str(out), *args],
                          cwd=ROOT, capture_output=True, text=True, timeout=timeout, stdin=subprocess.DEVNULL)


def run_on(stack, tmp_path, bound: tuple[float, float], *, poses: int, again: bool, speed: float = 0.0,
           timeout: float = 400.0):
    from panda_bridge.client import BridgeClient

    from mdecli.launcher import Launcher, StackSpec
    out = tmp_path / 'cell.yaml'
    with Launcher(StackSpec(stack.name, stack.nodes, 180.0), out=print) as launcher:
        launcher.wait_ready(180.0)
        with BridgeClient(namespace='/lab', node_name='calibration_test_table') as table:
            assert table.latest_state('/panda_bridge/robot_state', timeout=60.0) is not None, 'no robot state'
            # a task's scene: no board on the table
            run = calibrate(out, '--poses', str(poses), '--timeout', '60')
            assert run.returncode == 1, run.stdout + run.stderr
            assert 'the board was found in none of the fixed camera' in run.stderr, run.stderr
            assert not out.exists()
            table.reset('calibration', 0)
            run = calibrate(out, '--poses', str(poses), '--timeout', '60', '--speed', str(speed), timeout=timeout)
            assert run.returncode == 0, run.stdout + run.stderr
            doc = yaml.safe_load(out.read_text())
            meta = doc['calibration']
            assert meta['date'] and set(meta['residuals_px']) == {'overhead_camera', 'hand_camera'}
            for cam, err in meta['true_pose_error'].items():
                assert err['mm'] < bound[0] and err['deg'] < bound[1], (cam, err, run.stdout)
            assert 'calibrateHandEye' in meta['methods']['hand_camera'] or \
                'calibrateRobotWorldHandEye' in meta['methods']['hand_camera']
            assert 'solvePnP' in meta['methods']['overhead_camera']
            if not again:
                return
            first = out.read_text()
            run = calibrate(out, '--poses', str(poses), '--timeout', '60')
            kept = sorted(p for p in tmp_path.iterdir() if p.name.startswith('cell.') and p.name != 'cell.yaml')
            if run.returncode == 0:        # better on today's images: replaced, the first kept with its date
                assert len(kept) == 1 and kept[0].read_text() == first, run.stdout
            else:                          # worse: no terminal to ask, so nothing replaced
                assert run.returncode == 3 and '--yes' in run.stdout, run.stdout + run.stderr
                assert out.read_text() == first and not kept


def test_the_simulated_lab_with_exact_cameras_is_calibrated_within_a_millimetre_and_a_tenth_of_a_degree(ros_domain, tmp_path):
    run_on(lab_stack('lab_exact.yaml'), tmp_path, (1.0, 0.1), poses=8, again=True)


def test_the_simulated_lab_with_d435_cameras_is_calibrated_within_two_millimetres_and_a_fifth_of_a_degree(ros_domain, tmp_path):
    run_on(lab_stack('lab.yaml'), tmp_path, (2.0, 0.2), poses=10, again=False)


def test_the_franky_lab_is_calibrated_through_libfrankas_protocol(ros_domain, tmp_path):
    # the grasp frame the franky backend reports is the measured one (franky's Model on the measured
    # joints; franky-sim's O_T_EE follows the desired ones, 0.1 deg off at rest), and each move
    # waits for the arm to settle in its own time: with O_T_EE the overhead camera came 4 mm /
    # 0.26 deg off. --cell's default twelve poses: with six, one view's corners (one 2.4 px off) left the wrist
    # camera 0.12 deg off; with ten, the overhead camera 0.95-1.06 mm.
    run_on(lab_stack('franky_lab.yaml', sensor_model='none'), tmp_path, (1.0, 0.1), poses=12, again=False,
           speed=0.25, timeout=900.0)   # the world at half speed and slower under load: each move done well within franky's 30 s
