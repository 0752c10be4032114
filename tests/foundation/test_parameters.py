"""Node parameters have one home: the node's own `declare_parameter(name, default)`. A stack's
parameter file (config/params/) sets only what that stack changes, and names only parameters its
node declares; the reference (docs/configuration.md) lists every declared parameter with the
default the code has. Read from the sources, so a default changed in one place fails here."""
from __future__ import annotations

import ast
import pathlib
import re

import pytest
import yaml

ROOT = pathlib.Path(__file__).resolve().parents[2]

# node -> (its source, the parameter files that set it, the docs section that lists it)
NODES = {
    'panda_bridge': ('src/panda_bridge/panda_bridge/node.py',
                     ['config/params/panda_bridge.yaml', 'config/params/panda_bridge_hardware.yaml'], 'panda_bridge'),
    'perception': ('src/mde_perception/mde_perception/node.py',
                   ['config/params/perception.yaml', 'config/params/perception_hardware.yaml'], 'perception'),
    'calibration_publisher': ('src/mde_perception/mde_perception/calibration_publisher.py', [], 'calibration_publisher'),
    'mde': ('src/mde_estimators/mde_estimators/mde_service.py', ['config/params/mde.yaml'], 'mde'),
    'transition_recorder': ('src/mde_estimators/mde_estimators/recorder_node.py', ['config/params/mde.yaml'],
                            'transition_recorder'),
    'mde_planner': ('src/mde_planner/mde_planner/node.py', ['config/params/planner.yaml'], 'mde_planner'),
    'viz': ('src/mde_viz/mde_viz/viz_node.py', ['config/params/viz.yaml'], 'viz'),
    'foxglove': ('src/mde_viz/mde_viz/foxglove_node.py', ['config/params/foxglove.yaml'], 'foxglove'),
    'lab': ('src/panda_lab/panda_lab/lab_node.py', ['config/params/lab.yaml'], 'lab'),
}


def declared(source: str) -> dict[str, object]:
    """{name: default} of every declare_parameter call with literal arguments in a node's source
    (also through an alias, `p = self.declare_parameter`)."""
    tree = ast.parse((ROOT / source).read_text())
    aliases = {'declare_parameter'}
    for node in ast.walk(tree):
        if (isinstance(node, ast.Assign) and isinstance(node.value, ast.Attribute)
                and node.value.attr == 'declare_parameter' and isinstance(node.targets[0], ast.Name)):
            aliases.add(node.targets[0].id)
    out: dict[str, object] = {}
    for node in ast.walk(tree):
        if not isinstance(node, ast.Call) or len(node.args) < 2:
            continue
        f = node.func
        name = f.attr if isinstance(f, ast.Attribute) else f.id if isinstance(f, ast.Name) else ''
        if name in aliases and isinstance(node.args[0], ast.Constant):
            try:
                out[node.args[0].value] = ast.literal_eval(node.args[1])
            except ValueError:
                out[node.args[0].value] = ...   # computed at run time (e.g. the artifacts' hash)
    return out


def file_values(path: str, node: str) -> dict[str, object]:
    doc = yaml.safe_load((ROOT / path).read_text()) or {}
    values: dict[str, object] = {}
    for key in ('/**', node, f'/{node}'):
        values.update(((doc.get(key) or {}).get('ros__parameters')) or {})
    return values


def documented(section: str) -> dict[str, str]:
    """{parameter: default as written} from docs/configuration.md's tables: a row names its node in
    the first column where the table has a node column, else it belongs to the heading's node."""
    text = (ROOT / 'docs' / 'configuration.md').read_text()
    out: dict[str, str] = {}
    heading = ''
    for line in text.splitlines():
        if line.startswith('### '):
            heading = line
            continue
        cells = [c.strip() for c in line.strip().strip('|').split('|')] if line.startswith('| `') else []
        if not cells:
            continue
        if len(cells) >= 4 and cells[0].strip('`') in NODES:       # | node | parameter | default | meaning |
            node, names, defaults = cells[0].strip('`'), cells[1], cells[2]
        elif re.search(rf'\b{re.escape(section)}\b', heading):
            node, names, defaults = section, cells[0], cells[1]
        else:
            continue
        if node != section:
            continue
        keys = [k.strip().strip('`') for k in names.split(',')]
        values = [v.strip() for v in defaults.split(', ')] if len(keys) > 1 else [defaults]
        out.update(zip(keys, values))
    return out


def as_written(value: object) -> str:
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, str):
        return f"`{value}`" if value else "`''`"
    if isinstance(value, list):
        return '`[' + ', '.join(str(v) for v in value) + ']`'
    return str(value)


@pytest.mark.parametrize('node', sorted(NODES))
def test_parameter_files_set_only_declared_parameters_and_never_repeat_a_default(node):
    source, files, _ = NODES[node]
    code = declared(source)
    assert code, f'no declare_parameter found in {source}'
    for path in files:
        for key, value in file_values(path, node).items():
            if node in ('mde', 'transition_recorder') and key not in code:
                continue   # mde.yaml holds both nodes' sections
            assert key in code, f'{path} sets {key!r}, which {node} does not declare ({sorted(code)})'
            assert value != code[key], (f'{path} repeats {node}\'s default {key}: {value!r}; the default\'s one '
                                        f'home is {source}: set only what this stack changes')


@pytest.mark.parametrize('node', sorted(NODES))
def test_the_reference_lists_every_parameter_with_the_code_default(node):
    source, _, section = NODES[node]
    code = {k: v for k, v in declared(source).items() if v is not ...}
    docs = documented(section)
    missing = sorted(set(code) - set(docs))
    assert not missing, f'docs/configuration.md does not list {node}\'s {missing}'
    for key, value in code.items():
        assert docs[key] == as_written(value), \
            f'docs/configuration.md gives {node}.{key} the default {docs[key]}, the code {as_written(value)}'


def test_the_check_sees_a_repeated_default_and_an_unknown_parameter(tmp_path, monkeypatch):
    (tmp_path / 'src').mkdir()
    (tmp_path / 'src' / 'n.py').write_text("class N:\n    def __init__(self):\n        p = self.declare_parameter\n"
                                           "        p('rate_hz', 2.0)\n")
    (tmp_path / 'p.yaml').write_text('/**:\n  ros__parameters: {rate_hz: 2.0, colour: red}\n')
    monkeypatch.setattr(__import__(__name__, fromlist=['ROOT']), 'ROOT', tmp_path)
    assert declared('src/n.py') == {'rate_hz': 2.0}
    assert file_values('p.yaml', 'n') == {'rate_hz': 2.0, 'colour': 'red'}
