"""The packages under src/ stand in layers, and no arrow points up: a package imports (or reads a
file of) only packages of a lower layer, declares each of them in its package.xml, and there is no
cycle; inside a package, no module imports another that imports it back. Read from the source
(every import statement and every `importlib.resources.files('...')`), not from what happens to be
imported at run time."""
from __future__ import annotations

import ast
import pathlib
import xml.etree.ElementTree as ET

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]
SRC = ROOT / 'src'

# The layers, bottom first. A package may use the ones below its own layer, never its own or above.
LAYERS: list[set[str]] = [
    {'mde_interfaces'},                                  # messages, services, actions (ros_ws)
    {'mde_core'},                                        # the vocabulary: world state, skill calls, tasks, ...
    {'mde_models', 'mde_perception', 'panda_emulation'},  # the transition models; what is seen; the emulated world
    {'mde_estimators', 'panda_bridge'},                  # deviation estimators (over the models); the arm (the emulated world or frankapy)
    {'mde_planner', 'panda_lab'},                        # search, problem, record, execution, node, client; the simulated lab
    {'mde_viz'},                                         # markers, search pictures, Foxglove
]
LAYER = {name: i for i, layer in enumerate(LAYERS) for name in layer}


def packages() -> list[str]:
    return sorted(p.name for p in SRC.iterdir() if (p / 'package.xml').is_file())


def uses(package: str) -> dict[str, set[str]]:
    """The project packages a package's code imports or reads files of: {package: {where, ...}}."""
    found: dict[str, set[str]] = {}
    for path in sorted((SRC / package / package).rglob('*.py')):
        tree = ast.parse(path.read_text(), str(path))
        where = str(path.relative_to(ROOT))
        for node in ast.walk(tree):
            names: list[str] = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names = [node.module]
            elif (isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute) and node.func.attr == 'files'
                  and node.args and isinstance(node.args[0], ast.Constant) and isinstance(node.args[0].value, str)):
                names = [node.args[0].value]      # importlib.resources.files('pkg'): a file of pkg
            for name in names:
                top = name.split('.')[0]
                if top in LAYER and top != package:
                    found.setdefault(top, set()).add(f'{where}:{node.lineno}')
    return found


def declared(package: str) -> set[str]:
    root = ET.parse(SRC / package / 'package.xml').getroot()
    return {e.text.strip() for tag in ('depend', 'exec_depend') for e in root.iter(tag) if e.text}


def test_every_package_under_src_has_a_layer():
    assert set(packages()) <= set(LAYER), f'no layer for {sorted(set(packages()) - set(LAYER))}: add it to LAYERS'
    for name in ('mde_core', 'mde_models', 'mde_estimators', 'mde_perception', 'panda_emulation', 'panda_bridge', 'panda_lab',
                 'mde_planner', 'mde_viz'):
        assert name in packages()


@pytest.mark.parametrize('package', packages())
def test_a_package_uses_only_packages_below_it_and_declares_them(package):
    found = uses(package)
    upward = {dep: sorted(where) for dep, where in found.items() if LAYER[dep] >= LAYER[package]}
    assert not upward, f'{package} (layer {LAYER[package]}) uses packages of its own layer or above: {upward}'
    missing = sorted(set(found) - declared(package))
    assert not missing, f'{package}/package.xml does not declare {missing} (used at {[sorted(found[m])[0] for m in missing]})'


def test_the_package_graph_has_no_cycle():
    graph = {p: set(uses(p)) for p in packages()}
    done: set[str] = set()

    def visit(p: str, path: list[str]) -> None:
        if p in path:
            pytest.fail(f'a cycle: {" -> ".join(path[path.index(p):] + [p])}')
        if p in done or p not in graph:
            return
        for q in sorted(graph[p]):
            visit(q, path + [p])
        done.add(p)
    for p in graph:
        visit(p, [])


def test_the_check_sees_an_upward_arrow(tmp_path, monkeypatch):
    """The checks above would fail on what they exist to catch: an import of a package above and a
    resource read of one."""
    pkg = tmp_path / 'mde_core' / 'mde_core'
    pkg.mkdir(parents=True)
    (pkg / 'bad.py').write_text("import importlib.resources\nfrom mde_planner.search import X\n"
                                "text = importlib.resources.files('panda_bridge') / 'config'\n")
    monkeypatch.setattr(__import__(__name__, fromlist=['SRC']), 'SRC', tmp_path)
    monkeypatch.setattr(__import__(__name__, fromlist=['ROOT']), 'ROOT', tmp_path)
    assert set(uses('mde_core')) == {'mde_planner', 'panda_bridge'}


def module_imports(package: str, src: pathlib.Path | None = None) -> dict[str, set[str]]:
    """{module: the modules of its own package it imports}, by dotted name. Every import statement
    counts, one under `if TYPE_CHECKING:` too: a reader follows it all the same. `from . import m`
    is an import of the module m, not of the package's __init__."""
    root = (src or SRC) / package
    modules = {}
    for path in sorted((root / package).rglob('*.py')):
        parts = path.relative_to(root).with_suffix('').parts
        modules['.'.join(parts[:-1] if parts[-1] == '__init__' else parts)] = path
    graph: dict[str, set[str]] = {}
    for name, path in modules.items():
        here = name.split('.') if path.name == '__init__.py' else name.split('.')[:-1]
        found = set()
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            targets: list[str] = []
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = '.'.join(here[:len(here) - node.level + 1] + ([node.module] if node.module else [])) \
                    if node.level else (node.module or '')
                targets = [f'{base}.{a.name}' if f'{base}.{a.name}' in modules else base for a in node.names]
            found |= {t for t in targets if t in modules and t != name}
        graph[name] = found
    return graph


def first_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    done: set[str] = set()

    def visit(n: str, path: list[str]) -> list[str] | None:
        if n in path:
            return path[path.index(n):] + [n]
        if n in done:
            return None
        for m in sorted(graph.get(n, ())):
            cycle = visit(m, path + [n])
            if cycle:
                return cycle
        done.add(n)
        return None
    for n in sorted(graph):
        cycle = visit(n, [])
        if cycle:
            return cycle
    return None


@pytest.mark.parametrize('package', packages())
def test_no_module_imports_one_that_imports_it_back(package):
    """A circle of imports inside a package (emulator <-> emulated_cameras, node <-> scene_services
    were two) means neither module can be read, or tested, without the other: pass what is needed
    in, name it with a Protocol, or move the shared piece into a module of its own."""
    cycle = first_cycle(module_imports(package))
    assert cycle is None, f'{package}: an import circle {" -> ".join(cycle or [])}'


def test_the_check_sees_an_import_circle(tmp_path):
    """The check above catches a circle closed by an import that runs only under TYPE_CHECKING,
    and reads `from . import b` as an import of the module b."""
    pkg = tmp_path / 'demo' / 'demo'
    pkg.mkdir(parents=True)
    (pkg / '__init__.py').write_text('')
    (pkg / 'a.py').write_text('from . import b\n')
    (pkg / 'b.py').write_text('from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from .a import A\n')
    (pkg / 'c.py').write_text('from .b import B\nfrom demo import a\n')
    graph = module_imports('demo', tmp_path)
    assert graph == {'demo': set(), 'demo.a': {'demo.b'}, 'demo.b': {'demo.a'}, 'demo.c': {'demo.a', 'demo.b'}}
    assert first_cycle(graph) == ['demo.a', 'demo.b', 'demo.a']
    (pkg / 'b.py').write_text('B = 1\n')
    assert first_cycle(module_imports('demo', tmp_path)) is None


def test_no_class_grows_past_about_300_lines():
    """A class that outgrows a screenful of screens is doing two jobs: split it (the emulated world
    gave its cameras to emulated_cameras.py and its skill phases to its _Run)."""
    limit = 320
    big = []
    for path in sorted(SRC.rglob('*.py')):
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.ClassDef) and node.end_lineno is not None and node.end_lineno - node.lineno + 1 > limit:
                big.append(f'{path.relative_to(ROOT)}:{node.lineno} {node.name} ({node.end_lineno - node.lineno + 1} lines)')
    assert not big, f'classes over {limit} lines: {big}'
