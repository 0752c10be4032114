"""The process launcher and the ./mde command line, exercised as a user would."""
import os
import pathlib
import re
import signal
import subprocess
import time

import pytest

from mdecli.launcher import LaunchError, load_stack

ROOT = pathlib.Path(__file__).resolve().parents[2]
MDE = str(ROOT / 'mde')


def alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    # a zombie has exited; count it as gone
    try:
        return pathlib.Path(f'/proc/{pid}/stat').read_text().split()[2] != 'Z'
    except OSError:
        return False


class Up:
    """`./mde up` in a subprocess, its output collected line by line."""

    def __init__(self, config: str):
        self.proc = subprocess.Popen([MDE, 'up', '--config', config], cwd=ROOT, stdout=subprocess.PIPE,
                                     stderr=subprocess.STDOUT, text=True, start_new_session=True)
        self.lines: list[str] = []

    def wait_for(self, pattern: str, timeout: float = 60.0) -> re.Match:
        deadline = time.monotonic() + timeout
        for line in self.proc.stdout:
            self.lines.append(line.rstrip())
            m = re.search(pattern, line)
            if m:
                return m
            assert time.monotonic() < deadline, f'no {pattern!r} in time; output:\n' + '\n'.join(self.lines)
        raise AssertionError(f'output ended without {pattern!r}:\n' + '\n'.join(self.lines))

    def rest(self, timeout: float = 20.0) -> str:
        out, _ = self.proc.communicate(timeout=timeout)
        self.lines += out.splitlines()
        return '\n'.join(self.lines)

    def pids(self) -> list[int]:
        return [int(m.group(1)) for ln in self.lines if (m := re.search(r'started \S+ \(pid (\d+)\)', ln))]

    def kill(self):
        if self.proc.poll() is None:
            os.killpg(self.proc.pid, signal.SIGKILL)


@pytest.mark.graph
@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM])
def test_up_reports_readiness_and_signal_stops_every_child(sig):
    up = Up('tests/stacks/peer.yaml')
    try:
        up.wait_for(r'all 2 nodes ready')
        text = '\n'.join(up.lines)
        assert 'contract_peer ready: /contract/predict' in text and 'second_peer ready' in text
        pids = up.pids()
        assert len(pids) == 2 and all(alive(p) for p in pids)
        t0 = time.monotonic()
        up.proc.send_signal(sig)
        out = up.rest()
        assert up.proc.returncode == 0, out
        assert time.monotonic() - t0 < 8.0
        assert 'all nodes stopped' in out
        assert not [p for p in pids if alive(p)], 'a child survived the launcher'
    finally:
        up.kill()


@pytest.mark.graph
def test_up_reports_a_node_that_exits_by_name_and_stops_the_rest():
    up = Up('tests/stacks/dies.yaml')
    try:
        out = up.rest(timeout=60)
        assert up.proc.returncode == 1
        assert 'node quitter died (exit code 3)' in out
        assert 'quitter: giving up' in out
        assert not [p for p in up.pids() if alive(p)]
    finally:
        up.kill()


def test_respawn_restarts_then_gives_up(capsys):
    up = Up('tests/stacks/respawn.yaml')
    try:
        out = up.rest(timeout=30)
        assert out.count('[flaky] flaky up') == 3, out           # first start + 2 respawns
        assert 'respawning flaky in 0.2 s (2/2)' in out
        assert 'node flaky died (exit code 4)' in out and up.proc.returncode == 1
    finally:
        up.kill()


@pytest.mark.parametrize('args, message', [
    (['frobnicate'], "mde: unknown command 'frobnicate'"),
    (['up', '--config', 'tests/stacks/none.yaml'], 'mde up: stack file tests/stacks/none.yaml not found'),
    (['up', '--config', 'tests/stacks/malformed.yaml'], 'mde up: stack file tests/stacks/malformed.yaml is not valid YAML at line'),
    (['up', '--config', 'tests/stacks/unknown_exe.yaml'],
     "mde up: node 'ghost': unknown executable 'no_such_node' in package 'panda_bridge'"),
])
def test_bad_input_gets_one_line_error(args, message):
    r = subprocess.run([MDE, *args], cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert r.returncode != 0
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1, r.stderr
    assert lines[0].startswith(message), r.stderr


def test_stack_schema_errors_name_the_problem(tmp_path):
    f = tmp_path / 's.yaml'
    f.write_text('nodes:\n  - name: a\n    command: [python]\n    colour: red\n')
    with pytest.raises(LaunchError, match=r"node 'a' has unknown keys \['colour'\]"):
        load_stack(f)
    f.write_text('nodes:\n  - name: a\n    command: [python]\n  - name: a\n    command: [python]\n')
    with pytest.raises(LaunchError, match="node name 'a' appears twice"):
        load_stack(f)
    f.write_text('nodes: []\n')
    with pytest.raises(LaunchError, match='non-empty "nodes" list'):
        load_stack(f)
    f.write_text('nodes:\n  - name: a\n    command: [python]\n    params: config/params/none.yaml\n')
    with pytest.raises(LaunchError, match='parameter file config/params/none.yaml not found'):
        load_stack(f)


def test_a_stack_file_extends_another_with_include(tmp_path):
    base = tmp_path / 'base.yaml'
    base.write_text('name: base\nready_timeout: 30\nnodes:\n  - name: a\n    command: [python]\n    respawn: true\n'
                    '  - name: b\n    command: [python]\n')
    over = tmp_path / 'sub' / 'over.yaml'
    over.parent.mkdir()
    over.write_text('name: over\ninclude: ../base.yaml\nremove: [b]\nnodes:\n  - name: a\n    respawn: false\n'
                    '  - name: c\n    command: [python, -V]\n')
    spec = load_stack(over)
    assert spec.name == 'over' and spec.ready_timeout == 30.0
    assert [(n.name, n.respawn, n.command) for n in spec.nodes] == [('a', False, ['python']), ('c', False, ['python', '-V'])]
    assert [n.name for n in load_stack(over, only=['c']).nodes] == ['c']
    with pytest.raises(LaunchError, match='has no node zz to keep'):
        load_stack(over, only=['zz'])
    (tmp_path / 'loop.yaml').write_text('include: loop.yaml\nnodes: []\n')
    with pytest.raises(LaunchError, match='includes itself'):
        load_stack(tmp_path / 'loop.yaml')
    (tmp_path / 'bad_remove.yaml').write_text('include: base.yaml\nremove: [q]\n')
    with pytest.raises(LaunchError, match=r"cannot remove \['q'\]"):
        load_stack(tmp_path / 'bad_remove.yaml')


def test_a_node_takes_remappings_from_its_stack_entry(tmp_path):
    f = tmp_path / 's.yaml'
    f.write_text('nodes:\n  - name: perception\n    command: [python]\n'
                 '    remap: {/overhead_camera/image_raw: /overhead/color/image_raw}\n')
    spec = load_stack(f).nodes[0]
    argv = spec.argv()
    i = argv.index('/overhead_camera/image_raw:=/overhead/color/image_raw')
    assert argv[i - 1] == '-r' and argv.index('--ros-args') < i
    f.write_text('nodes:\n  - name: perception\n    command: [python]\n    remap: [a, b]\n')
    with pytest.raises(LaunchError, match='"remap" must map topic names'):
        load_stack(f)


def test_a_process_that_is_no_ros_node_runs_its_command_as_written(tmp_path):
    f = tmp_path / 's.yaml'
    f.write_text('nodes:\n  - name: adapter\n    command: [python, adapter.py, --listen, a.sock]\n    ros: false\n')
    argv = load_stack(f).nodes[0].argv()
    assert argv[1:] == ['adapter.py', '--listen', 'a.sock'] and '--ros-args' not in argv
    f.write_text('nodes:\n  - name: adapter\n    command: [python, adapter.py]\n    ros: false\n'
                 '    parameters: {x: 1}\n    ready: {topics: [/a]}\n')
    with pytest.raises(LaunchError, match="'adapter' is no ROS node .* takes no parameters, topics"):
        load_stack(f)
    f.write_text('nodes:\n  - name: adapter\n    package: panda_bridge\n    executable: bridge\n    ros: false\n')
    with pytest.raises(LaunchError, match='needs a "command"'):
        load_stack(f, check_executables=False)
    # the simulated lab starts the frankapy adapter so, beside the bridge that talks to it
    lab = {n.name: n for n in load_stack(ROOT / 'config' / 'stack' / 'lab.yaml', check_executables=False).nodes}
    adapter = lab['frankapy_adapter']
    assert not adapter.ros and adapter.respawn and 'panda_lab.frankapy' in adapter.command
    where = adapter.command[adapter.command.index('--listen') + 1]
    assert lab['panda_bridge'].parameters['frankapy_adapter'] == where


def test_the_recording_stack_is_the_default_one_plus_the_recorder():
    default = load_stack(ROOT / 'config' / 'stack' / 'emulated.yaml')
    record = load_stack(ROOT / 'config' / 'stack' / 'emulated_record.yaml')
    assert record.nodes[:-1] == default.nodes and record.ready_timeout == default.ready_timeout
    assert (record.nodes[-1].name, record.nodes[-1].package) == ('transition_recorder', 'mde_estimators')


def test_the_hardware_stack_is_the_default_one_with_the_real_arm_and_can_plan_and_record():
    default = {n.name: n for n in load_stack(ROOT / 'config' / 'stack' / 'emulated.yaml').nodes}
    hw = {n.name: n for n in load_stack(ROOT / 'config' / 'stack' / 'hardware.yaml', check_executables=False).nodes}
    # the default stack, plus the calibration on /tf_static that perception takes the camera poses from
    assert set(hw) == set(default) | {'calibration_publisher'} and {'mde_planner', 'mde', 'perception'} <= set(hw)
    bridge = hw['panda_bridge']
    assert bridge.params_file == 'config/params/panda_bridge_hardware.yaml' and not bridge.respawn
    assert bridge.services == [] and '/panda_bridge/true_state' not in bridge.topics   # no emulation-only names
    # perception reads realsense-style drivers and /tf_static
    assert hw['perception'].params_file == 'config/params/perception_hardware.yaml'
    assert hw['calibration_publisher'].topics == ['/tf_static'] and hw['calibration_publisher'].parameters['calibration_file']
    for name in set(default) - {'panda_bridge', 'perception'}:
        assert hw[name] == default[name], name
    rec = load_stack(ROOT / 'config' / 'stack' / 'hardware_record.yaml', check_executables=False).nodes
    assert [n.name for n in rec] == list(hw) + ['transition_recorder']


def test_shipped_stack_files_load():
    for stack in sorted((ROOT / 'config' / 'stack').glob('*.yaml')):
        spec = load_stack(stack, check_executables=stack.stem == 'emulated')
        assert spec.nodes, stack


def test_env_prints_exports_a_shell_can_eval():
    r = subprocess.run(['bash', '-c', f'eval "$({MDE} env)" && python -c "import rclpy, mde_interfaces.msg; print(42)"'],
                       capture_output=True, text=True, timeout=60, cwd='/')
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip().endswith('42')


def test_second_setup_is_fast():
    t0 = time.monotonic()
    r = subprocess.run([MDE, 'setup'], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert 'ready' in r.stdout
    assert time.monotonic() - t0 < 15.0
