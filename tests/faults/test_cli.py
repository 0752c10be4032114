"""Small mistakes get one clear line, the same way from every subcommand; the shell exports work
in a strict shell."""
import os
import pathlib
import subprocess

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]
MDE = str(ROOT / 'mde')


def _run(*args, timeout=120):
    r = subprocess.run([MDE, *args], cwd=ROOT, capture_output=True, text=True, timeout=timeout, env=dict(os.environ))
    return r.returncode, r.stdout, r.stderr


@pytest.mark.parametrize('command', ['up', 'demo'])
@pytest.mark.parametrize('config, says', [('missing.yaml', 'stack file missing.yaml not found'),
                                          ('tests/stacks/malformed.yaml', 'is not valid YAML at line')])
def test_a_bad_stack_file_is_one_line_from_every_command(command, config, says):
    code, out, err = _run(command, '--config', config)
    assert code == 2, out + err
    assert 'Traceback' not in out + err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith(f'mde {command}: ') and says in lines[0], err


def test_demo_refuses_an_unknown_task_in_one_line_before_starting_a_node():
    code, out, err = _run('demo', '--task', 'rod_in_bin')
    assert code == 2, out + err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert lines == ["mde demo: unknown task 'rod_in_bin': expected one of rod_in_box, rod_in_drawer, rod_under_bar"], err
    assert 'bringing up' not in out


def test_every_subcommand_reports_a_missing_file_the_same_way(monkeypatch, capsys):
    """Whatever a subcommand's handler opens, a missing file ends as `mde <command>: ...`, exit
    code 2, without a traceback; an unexpected error keeps its traceback."""
    from mdecli import __main__ as cli
    commands = [name for name in cli._parser()._subparsers._group_actions[0].choices if name != 'setup']
    assert {'up', 'demo', 'plan', 'collect', 'train', 'eval'} <= set(commands)

    def opens_missing(argv):
        open('/nonexistent/' + argv[0] + '.yaml')
    monkeypatch.setattr(cli, '_main', opens_missing)
    for command in commands:
        assert cli.main([command]) == 2
        err = capsys.readouterr().err
        assert err == f'mde {command}: No such file or directory: /nonexistent/{command}.yaml\n'

    monkeypatch.setattr(cli, '_main', lambda argv: 1 / 0)
    with pytest.raises(ZeroDivisionError):
        cli.main(['demo'])


def test_props_prints_the_task_files_build_sheet_and_refuses_an_unknown_task():
    from mde_core.tasks import load_task
    code, out, err = _run('props', '--task', 'rod_in_drawer')
    assert code == 0, out + err
    drawer = load_task('rod_in_drawer').drawer
    assert 'chest 360 x 300 x 120 mm' in out and f'floor at z = {1000 * drawer["bottom_z"]:.0f} mm' in out, out
    assert 'rod_1 (blue): 260 mm long, 18 x 18 mm cross-section, 661 g' in out, out
    code, out, err = _run('props', '--task', 'rod_on_shelf')
    assert code == 2 and err.strip() == ("mde props: unknown task 'rod_on_shelf': expected one of rod_in_box, "
                                         'rod_in_drawer, rod_under_bar'), err


def test_props_lists_a_fixed_obstacle_for_the_lab_to_build():
    code, out, err = _run('props', '--task', 'rod_under_bar')
    assert code == 0, out + err
    assert 'fixed obstacle bar' in out and '360 x 60 x 20 mm (x, y, height); centre at (500 mm, 200 mm, 140 mm)' in out
    assert 'underside 130 mm above the table' in out
    code, out, _ = _run('props', '--task', 'rod_in_box')
    assert code == 0 and 'obstacle' not in out


def test_env_works_in_a_set_euo_pipefail_shell():
    """`eval "$(./mde env)"` in a strict shell with none of the variables it extends set: the
    workspace imports, and the shell's -u is back on afterwards."""
    script = ('set -euo pipefail; eval "$(./mde env)"; '
              '[[ $- == *u* ]] || { echo "set -u was lost"; exit 9; }; '
              'python -c "import rclpy, mde_interfaces.action, panda_bridge.node; print(\'imported\')"')
    env = {'PATH': '/usr/local/bin:/usr/bin:/bin', 'HOME': os.environ.get('HOME', '/tmp')}
    r = subprocess.run(['bash', '-c', script], cwd=ROOT, capture_output=True, text=True, env=env, timeout=60)
    assert r.returncode == 0 and r.stdout.strip().endswith('imported'), r.stdout + r.stderr


def test_env_leaves_a_lenient_shell_lenient():
    script = 'eval "$(./mde env)"; echo "flags $-"; echo "unset: ${NOT_SET_ANYWHERE}."'
    env = {'PATH': '/usr/local/bin:/usr/bin:/bin', 'HOME': os.environ.get('HOME', '/tmp')}
    r = subprocess.run(['bash', '-c', script], cwd=ROOT, capture_output=True, text=True, env=env, timeout=60)
    assert r.returncode == 0 and 'unset: .' in r.stdout, r.stdout + r.stderr
    assert 'u' not in r.stdout.split('flags ')[1].split()[0]


def test_mde_test_with_options_only_keeps_the_alone_modules_alone(monkeypatch):
    """CI calls `./mde test -q`: options alone must still run the `alone` modules after the rest,
    one at a time (run beside the others, the simulated lab's graph starved and failed); a path,
    a node id, -m or -k is one pytest run as given."""
    from mdecli import __main__ as cli

    calls = []
    monkeypatch.setattr('subprocess.call', lambda cmd, cwd=None: calls.append(cmd[3:]) or 0)
    assert cli._main(['test', '-q']) == 0
    assert calls == [['-q', '-m', 'not alone'], ['-q', '-m', 'alone', '-n', '0']]
    for picked in (['tests/faults/test_cli.py'], ['-q', 'tests/faults/test_cli.py::test_env_leaves_a_lenient_shell_lenient'],
                   ['-m', 'graph'], ['-kcli']):
        calls.clear()
        assert cli._main(['test', *picked]) == 0
        assert calls == [picked], picked
