"""`./mde demo` end to end, as a user runs it: the whole default graph comes up, a goal goes
through the planner action with execution, the plan runs on the emulated arm, the rod ends in
the box, and the graph shuts down leaving no process behind."""
import os
import pathlib
import re
import subprocess

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]

pytestmark = [pytest.mark.graph, pytest.mark.slow]


def test_demo_puts_the_rod_in_the_box_and_shuts_down():
    r = subprocess.run([str(ROOT / 'mde'), 'demo'], cwd=ROOT, capture_output=True, text=True, timeout=240,
                       env=dict(os.environ))
    out = r.stdout + r.stderr
    assert r.returncode == 0, out
    # the default graph serves the shipped MDEs: the demo plans with the models' learned preconditions
    assert re.search(r'planning with multi_queue', out), out
    assert re.search(r'1\. pick\(rod_\d.*<- \w+', out) and re.search(r'\d\. lift_and_drop\(box.*<- \w+', out), out
    assert 'IN the box' in out and 'perceived: in the box' in out
    assert 'graph shut down' in out
    # a clean run and a clean stop: no node logged an error or died with a traceback
    assert not [line for line in out.splitlines() if '[ERROR]' in line or 'Traceback' in line], out
    pids = [int(p) for p in re.findall(r'started \S+ \(pid (\d+)\)', out)]
    assert len(pids) == 9   # bridge, three models, perception, MDE service, planner, viz, foxglove
    for pid in pids:
        assert not pathlib.Path(f'/proc/{pid}').exists() or \
            pathlib.Path(f'/proc/{pid}/stat').read_text().split()[2] == 'Z'


def test_demo_output_passes_a_node_traceback_whole_and_hides_info():
    from mdecli.demo import ErrorsOnly
    shown = []
    f = ErrorsOnly(lambda line, **_: shown.append(line))
    for line in ['[mde up] started perception (pid 7)',
                 '[perception] [INFO] [1.0] [perception]: waiting for camera frames',
                 '[perception] Traceback (most recent call last):',
                 '[panda_bridge] [INFO] [1.1] [panda_bridge]: executing pick',
                 '[perception]   File "node.py", line 3, in main',
                 '[perception]     run(PerceptionNode)',
                 '[perception] RuntimeError: no camera',
                 '[perception] [WARN] [1.2] [perception]: hand_camera: no frame',
                 '[panda_bridge] [ERROR] [1.3] [panda_bridge]: rendering failed: x']:
        f(line)
    assert shown == ['[mde up] started perception (pid 7)',
                     '[perception] Traceback (most recent call last):',
                     '[perception]   File "node.py", line 3, in main',
                     '[perception]     run(PerceptionNode)',
                     '[perception] RuntimeError: no camera',
                     '[panda_bridge] [ERROR] [1.3] [panda_bridge]: rendering failed: x']


def test_demo_runs_the_third_task_with_the_simulator_planning_its_end_grasp():
    """`./mde demo --task rod_under_bar`: the bar leaves only end grasps, which pivot; the task's own
    MDEs do not trust the analytical pick there, so the simulator plans it (seed 79100, of the
    task_design range)."""
    r = subprocess.run([str(ROOT / 'mde'), 'demo', '--task', 'rod_under_bar', '--seed', '79100', '--without', 'foxglove,viz'],
                       cwd=ROOT, capture_output=True, text=True, timeout=300, env=dict(os.environ))
    out = r.stdout + r.stderr
    assert r.returncode == 0, out
    assert 'reset rod_under_bar (seed 79100)' in out, out
    assert re.search(r'1\. pick\(rod_\d.*<- simulator', out), out
    assert re.search(r'\d\. lift_and_drop\(box.*<- \w+', out), out
    assert 'graph shut down' in out
    assert not [line for line in out.splitlines() if '[ERROR]' in line or 'Traceback' in line], out
