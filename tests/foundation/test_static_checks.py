"""The linter (ruff, over the whole tree) and the type checker (mypy, over the plain-Python packages
and the command line) as part of ./mde test; their settings are in pyproject.toml. Each test fails
with the tool's own report, file and line first. Run them alone with
`./mde test tests/foundation/test_static_checks.py`, or the tools themselves: `ruff check .`, `mypy`."""
from __future__ import annotations

import pathlib
import subprocess
import sys

ROOT = pathlib.Path(__file__).resolve().parents[2]


def _run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, '-m', *args], cwd=ROOT, capture_output=True, text=True, timeout=240)


def test_ruff_finds_nothing_in_the_tree():
    out = _run('ruff', 'check', '--no-cache', '--output-format', 'concise', '.')
    assert out.returncode == 0, out.stdout + out.stderr


def test_ruff_catches_what_it_is_configured_for(tmp_path):
    """The configuration is read and bites: an unused import and an undefined name in a file
    under the tree's rules are reported (a linter silently checking nothing would pass above)."""
    bad = tmp_path / 'bad.py'
    bad.write_text('import os\n\n\ndef f():\n    return undefined_name\n')
    out = _run('ruff', 'check', '--no-cache', '--config', str(ROOT / 'pyproject.toml'), '--output-format', 'concise', str(bad))
    assert out.returncode == 1
    assert 'F401' in out.stdout and 'F821' in out.stdout, out.stdout


def test_mypy_finds_nothing_in_the_packages(tmp_path):
    """The plain-Python packages and the command line (pyproject.toml's [tool.mypy] packages), from a
    cold cache as on a fresh clone."""
    out = _run('mypy', '--cache-dir', str(tmp_path / 'cache'))
    assert out.returncode == 0, out.stdout + out.stderr
    assert 'no issues found' in out.stdout, out.stdout


def test_mypy_catches_a_wrong_type_under_the_tree_settings(tmp_path):
    """The settings are read and bite: an untyped function body is checked (check_untyped_defs),
    and a WorldState built with the wrong argument types is an error."""
    bad = tmp_path / 'bad_types.py'
    bad.write_text('from mde_core.world import WorldState\n\n\n'
                   'def f():\n    return WorldState([0.0, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0], "wide")\n\n\n'
                   'def g() -> int:\n    return "three"\n')
    out = _run('mypy', '--config-file', str(ROOT / 'pyproject.toml'), '--cache-dir', str(tmp_path / 'cache'), str(bad))
    assert out.returncode == 1, out.stdout
    assert 'bad_types.py:5' in out.stdout and 'bad_types.py:9' in out.stdout, out.stdout
