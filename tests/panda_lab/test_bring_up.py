"""A lab's first day (docs/real-robot.md, "A lab's first day"), walked on the simulated lab from a
cell with no calibration file: the props' sheet, the adapter, the stack, `./mde check-cell`
naming the missing calibration, `./mde calibrate --cell` writing one through the stack's topics
and the bridge, the check passing with it, a first goal executed and judged by the lab, its
transitions recorded, and MDEs refined with that bag (a single-seed artifact: the shipped ensemble
is refused with what to do). Each step is the command the
docs give, run as a user runs it."""
from __future__ import annotations

import subprocess
import sys
import time

import pytest
from mde_core.tasks import load_task

from mdecli.launcher import ROOT, Launcher, StackSpec, load_stack

pytestmark = [pytest.mark.graph, pytest.mark.slow, pytest.mark.alone]   # a real-time control PC and a calibration


def mde(*args: str, timeout: float = 600.0) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, '-m', 'mdecli', *args], cwd=ROOT, capture_output=True, text=True,
                          timeout=timeout, stdin=subprocess.DEVNULL)


def test_a_labs_first_day_on_the_simulated_lab(tmp_path):
    from mde_planner.client import PlannerClient
    from panda_bridge.client import BridgeClient

    # 1. the props, as the task file has them
    sheet = mde('props', '--task', 'rod_in_box')
    assert sheet.returncode == 0, sheet.stdout + sheet.stderr
    for rod in load_task('rod_in_box').rods:
        assert f'{rod.name} ({rod.color}): {1000 * rod.size[0]:.0f} mm long' in sheet.stdout, sheet.stdout
    assert 'box (open top)' in sheet.stdout

    # 2. the stack: the lab (the control PC, the cameras, the table), the frankapy adapter, the
    # hardware stack; no calibration file yet, so no calibration_publisher
    cell_file = tmp_path / 'cell.yaml'
    bag_dir = tmp_path / 'bags'
    stack = load_stack(ROOT / 'config' / 'stack' / 'lab_exact.yaml', without=['viz', 'foxglove', 'calibration_publisher'])
    # 6's recorder is in from the start, as hardware_record.yaml has it
    recorder, = [n for n in load_stack(ROOT / 'config' / 'stack' / 'lab_record.yaml').nodes
                 if n.name == 'transition_recorder']
    recorder.parameters.update({'bag_dir': str(bag_dir), 'bag_name': 'first_day'})
    publisher, = [n for n in load_stack(ROOT / 'config' / 'stack' / 'lab_exact.yaml').nodes
                  if n.name == 'calibration_publisher']
    publisher.parameters['calibration_file'] = str(cell_file)
    lines: list[str] = []

    def out(line: str) -> None:
        lines.append(line)
        print(line)

    with Launcher(StackSpec('lab', stack.nodes + [recorder], 180.0), out=out) as launcher:
        launcher.wait_ready(180.0)
        with BridgeClient(namespace='/lab', node_name='bring_up_table') as table, \
                PlannerClient(node_name='bring_up_planner') as planner:
            assert table.latest_state('/panda_bridge/robot_state', timeout=60.0) is not None, 'no robot state'

            # 4 before 3: the check names the missing calibration and what to run
            check = mde('check-cell', '--listen', '3', '--calibration', str(cell_file), timeout=120)
            assert check.returncode != 0, check.stdout
            line, = [ln for ln in check.stdout.splitlines() if 'calibration file' in ln]
            assert 'FAIL' in line and './mde calibrate --cell' in check.stdout, check.stdout
            assert any('frankapy connection' in ln and 'ok' in ln for ln in check.stdout.splitlines()), check.stdout

            # 3. calibrate: the board on the table, the wrist camera moved over it by the bridge
            table.reset('calibration', 0)
            cal = mde('calibrate', '--cell', '--out', str(cell_file), timeout=900)
            assert cal.returncode == 0, cal.stdout + cal.stderr
            assert cell_file.is_file() and 'residuals' in cal.stdout, cal.stdout
            text = cell_file.read_text()
            assert 'overhead_camera' in text and 'hand_camera' in text and 'date' in text

            with Launcher(StackSpec('calibration', [publisher], 60.0), out=print) as cal_launcher:
                cal_launcher.wait_ready(60.0)
                # 4. the check passes with the cell's own file
                check = mde('check-cell', '--listen', '4', '--calibration', str(cell_file), timeout=120)
                assert check.returncode == 0 and 'FAIL' not in check.stdout, check.stdout

                # 5. a first goal, planned, executed, judged by the lab
                table.reset('rod_in_box', 41)
                goal = planner.plan('rod_in_box', method='multi_queue', seed=41, execute=True, record=True,
                                    timeout_s=90.0)
                assert goal.executed, goal.message
                rod = next(c.target for c in reversed(goal.executed) if c.skill == 'pick')
                later = table.state_at_rest('/lab/true_state')
                assert later is not None and load_task('rod_in_box').in_container(later, rod), goal.message
                assert goal.goal_reached, goal.message
                assert not launcher.dead() and not cal_launcher.dead()
                # 6. recorded: the last step's transition may reach the recorder after the goal's result
                want = f'recorded {len(goal.executed)} transitions'
                deadline = time.monotonic() + 30.0
                while not any(want in ln for ln in lines) and time.monotonic() < deadline:
                    time.sleep(0.05)
                assert any(want in ln for ln in lines), want
    # the stack is down: the recorder closed its bag
    from mde_estimators.bags import read_transitions
    bags = sorted(bag_dir.iterdir())
    assert len(read_transitions(bags)) == len(goal.executed)

    # 7. MDEs refined with the lab's bag. The shipped set is an ensemble, which --init refuses,
    # naming its members; a single-seed artifact (here one trained from the test bags) is refined
    shipped = mde('train', '--bags', *map(str, bags), '--init', 'src/mde_estimators/mde_estimators/mde_default',
                  '--out', str(tmp_path / 'refused'), timeout=300)
    assert shipped.returncode == 2 and 'an ensemble (./mde ensemble); refine each of its members' in shipped.stderr, \
        shipped.stderr
    base = tmp_path / 'mde_base'
    first = mde('train', '--bags', 'tests/mde/data/box_small', '--test-bags', 'tests/mde/data/box_small_test',
                '--out', str(base), timeout=900)
    assert first.returncode == 0, first.stdout + first.stderr
    refined = tmp_path / 'mde_lab'
    train = mde('train', '--bags', *map(str, bags), '--init', str(base), '--out', str(refined), timeout=900)
    assert train.returncode == 0, train.stdout + train.stderr
    import json
    meta, given = (json.loads((d / 'metadata.json').read_text()) for d in (refined, base))
    assert meta['training_data']['refined_from']['weights_sha256'] == given['weights_sha256']
    assert meta['training_data']['bags'] == [b.name for b in bags]
    # a first day's few transitions leave every MDE of the given artifact in place
    assert {(e['skill'], e['model']) for e in meta['estimators']} == {(e['skill'], e['model']) for e in given['estimators']}
