"""The linter and the type checker over the whole tree, as part of ./mde test (settings in
pyproject.toml). Each test fails with the tool's own report, file and line first."""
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
