"""Docker cannot run here; check what can be checked: the Dockerfile parses (Docker's own parser),
it builds through the same ./mde setup as the tests, what it copies exists, and the compose file
runs one container per node of the default stack."""
import pathlib

import dockerfile
import yaml

from mdecli.launcher import load_stack

ROOT = pathlib.Path(__file__).resolve().parents[2]


def test_dockerfile_parses_and_runs_the_same_setup():
    cmds = dockerfile.parse_file(str(ROOT / 'docker' / 'Dockerfile'))
    kinds = [c.cmd for c in cmds]
    assert kinds[0] == 'FROM' and 'python:3.11' in cmds[0].value[0]
    runs = [c.value[0] for c in cmds if c.cmd == 'RUN']
    assert any(r.rstrip().endswith('./mde setup') for r in runs)
    for c in cmds:
        if c.cmd == 'COPY':
            for src in c.value[:-1]:
                assert (ROOT / src).exists(), f'COPY {src}: no such path in the repository'
    entry = [c.value for c in cmds if c.cmd == 'ENTRYPOINT']
    assert entry == [('./mde',)]


def test_compose_runs_one_container_per_node_of_the_default_stack():
    compose = yaml.safe_load((ROOT / 'docker' / 'compose.yaml').read_text())
    default = {n.name for n in load_stack(ROOT / 'config' / 'stack' / 'emulated.yaml').nodes}
    assert set(compose['services']) == default
    for name, svc in compose['services'].items():
        # the default stack's own entry for the node, not a copy of it: `up --only <node>`
        cmd = svc['command']
        assert cmd[:2] == ['up', '--only'] and '--config' not in cmd, cmd
        stack = load_stack(ROOT / 'config' / 'stack' / 'emulated.yaml', check_executables=False, only=[cmd[2]])
        assert [n.name for n in stack.nodes] == [name]
        assert svc['networks'] == ['mde']
