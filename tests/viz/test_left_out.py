"""The visual part is optional: `./mde up --without foxglove,viz` starts none of it, a typo in the
names is an error, and the nodes that stay do not load foxglove-sdk or matplotlib."""
import subprocess
import sys

import pytest

from mdecli.launcher import ROOT, LaunchError, load_stack

VISUAL = {'foxglove', 'viz'}


@pytest.mark.parametrize('stack', ['config/stack/emulated.yaml', 'config/stack/hardware.yaml'])
def test_the_default_stacks_have_the_visual_nodes_and_leave_them_out_on_request(stack):
    full = load_stack(ROOT / stack, check_executables=False)
    assert VISUAL <= {n.name for n in full.nodes}
    fox, = [n for n in full.nodes if n.name == 'foxglove']
    assert (fox.package, fox.executable) == ('mde_viz', 'foxglove')
    lean = load_stack(ROOT / stack, check_executables=False, without=['foxglove', 'viz'])
    assert not VISUAL & {n.name for n in lean.nodes}
    assert not [n for n in lean.nodes if n.executable in VISUAL]
    assert len(lean.nodes) == len(full.nodes) - 2


def test_leaving_out_a_node_the_stack_does_not_have_is_an_error():
    with pytest.raises(LaunchError, match="no node foxglov to leave out"):
        load_stack(ROOT / 'config/stack/emulated.yaml', check_executables=False, without=['foxglov'])


def test_up_parses_the_without_option():
    from mdecli.__main__ import _parser
    args = _parser().parse_args(['up', '--without', 'foxglove, viz'])
    assert args.without == 'foxglove, viz'


def test_the_planner_node_does_not_load_the_visual_libraries():
    code = ('import sys; import mde_planner.node, mde_viz.markers; '
            'print(sorted(m for m in ("foxglove", "matplotlib") if m in sys.modules))')
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True, cwd=str(ROOT), timeout=120,
                         env={**__import__('os').environ, 'PYTHONPATH': ':'.join(
                             [str(ROOT / 'src' / p) for p in ('mde_core', 'mde_models', 'mde_planner', 'mde_viz')] +
                             [__import__('os').environ.get('PYTHONPATH', '')])})
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == '[]'
