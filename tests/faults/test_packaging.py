"""Packaging that holds beyond this machine, checked without a Docker engine (none runs here):
where torch comes from, the Dockerfile's dependency layer before the code, what the build context
leaves out, and the EGL check on any architecture."""
import os
import pathlib
import shutil
import subprocess
import sys
import zipfile

import dockerfile
import pytest

from mdecli import setup_env

ROOT = pathlib.Path(__file__).resolve().parents[2]
CPU_INDEX = 'https://download.pytorch.org/whl/cpu'


def _dockerfile():
    return dockerfile.parse_file(str(ROOT / 'docker' / 'Dockerfile'))


# --- torch: CPU build by default in the image, CUDA on request; set-up here unchanged ------------

def test_setup_without_a_torch_index_installs_the_lock_as_before(monkeypatch):
    monkeypatch.delenv(setup_env.TORCH_INDEX_ENV, raising=False)
    cmds = setup_env.pip_install_commands('py', setup_env.LOCK, setup_env.torch_index())
    assert cmds == [['py', '-m', 'pip', 'install', '-q', '--disable-pip-version-check', '--no-deps',
                     '-r', str(setup_env.LOCK)]]
    # the stamp of an existing venv stays valid: nothing is reinstalled here
    assert setup_env._packages_digest() == setup_env._hash_files([setup_env.LOCK])


def test_a_torch_index_installs_the_pinned_torch_from_it_first(monkeypatch):
    monkeypatch.setenv(setup_env.TORCH_INDEX_ENV, CPU_INDEX)
    pin = next(ln for ln in setup_env.LOCK.read_text().splitlines() if ln.startswith('torch=='))
    first, rest = setup_env.pip_install_commands('py', setup_env.LOCK, setup_env.torch_index())
    assert first[-3:] == ['--index-url', CPU_INDEX, pin] and '--no-deps' in first
    assert rest[-2:] == ['-r', str(setup_env.LOCK)]
    # switching CPU <-> CUDA (or back to the default) reinstalls: the stamp differs
    cpu = setup_env._packages_digest()
    monkeypatch.setenv(setup_env.TORCH_INDEX_ENV, 'https://download.pytorch.org/whl/cu128')
    assert setup_env._packages_digest() not in (cpu, setup_env._hash_files([setup_env.LOCK]))


def _fake_wheel(folder: pathlib.Path, version: str) -> None:
    """A wheel with nothing in it but metadata: enough for pip to choose between builds."""
    dist = f'torch-{version}.dist-info'
    with zipfile.ZipFile(folder / f'torch-{version}-py3-none-any.whl', 'w') as z:
        z.writestr(f'{dist}/METADATA', f'Metadata-Version: 2.1\nName: torch\nVersion: {version}\n')
        z.writestr(f'{dist}/WHEEL', 'Wheel-Version: 1.0\nGenerator: test\nRoot-Is-Purelib: true\nTag: py3-none-any\n')
        z.writestr(f'{dist}/RECORD', '')


def test_the_lock_pin_takes_the_cpu_build_an_index_offers(tmp_path):
    """What the Docker build does against PyTorch's index, against a local one: the lock's exact
    pin takes the index's `+cpu` build, and that build satisfies the lock's line, so the second
    pip call (the whole lock) leaves it in place."""
    pin = next(ln for ln in setup_env.LOCK.read_text().splitlines() if ln.startswith('torch=='))
    version = pin.split('==')[1]
    index = tmp_path / 'simple' / 'torch'
    index.mkdir(parents=True)
    _fake_wheel(index, f'{version}+cpu')
    (index / 'index.html').write_text(f'<a href="torch-{version}+cpu-py3-none-any.whl">x</a>\n')
    env = {k: v for k, v in os.environ.items() if not k.startswith('PIP_')}
    env['PIP_CONFIG_FILE'] = os.devnull   # this machine's local wheel cache stays out
    target = tmp_path / 'site'
    first, rest = setup_env.pip_install_commands(sys.executable, setup_env.LOCK, (tmp_path / 'simple').as_uri())
    r = subprocess.run([*first, '--target', str(target)], env=env, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stdout + r.stderr
    assert (target / f'torch-{version}+cpu.dist-info').is_dir()
    # the lock's own line is satisfied by that build (pip's own specifier rules)
    from pip._vendor.packaging.specifiers import SpecifierSet
    assert SpecifierSet(pin[len('torch'):]).contains(f'{version}+cpu')


def test_the_image_takes_torch_from_the_cpu_index_unless_told_otherwise():
    cmds = _dockerfile()
    args = [c.value[0] for c in cmds if c.cmd == 'ARG']
    assert f'TORCH_INDEX={CPU_INDEX}' in args
    setups = [c.value[0] for c in cmds if c.cmd == 'RUN' and './mde setup' in c.value[0]]
    assert setups and all(f'{setup_env.TORCH_INDEX_ENV}="${{TORCH_INDEX}}"' in r for r in setups)


def test_readme_says_how_to_get_either_build():
    readme = (ROOT / 'README.md').read_text()
    assert f'{setup_env.TORCH_INDEX_ENV}={CPU_INDEX} ./mde setup' in readme
    assert '--build-arg TORCH_INDEX=' in readme


# --- the dependency layer comes before the code ----------------------------------------------

def test_dependencies_are_installed_before_the_code_is_copied():
    cmds = _dockerfile()
    deps = next(i for i, c in enumerate(cmds) if c.cmd == 'RUN' and './mde setup --deps-only' in c.value[0])
    build = next(i for i, c in enumerate(cmds) if c.cmd == 'RUN' and c.value[0].rstrip().endswith('./mde setup'))
    assert deps < build
    before = [src for c in cmds[:deps] if c.cmd == 'COPY' for src in c.value[:-1]]
    after = [src for c in cmds[deps:build] if c.cmd == 'COPY' for src in c.value[:-1]]
    # only the lock and the set-up code go into the dependency layer; the packages' code after it
    assert set(before) <= {'requirements.lock', 'requirements.in', 'mde', 'mdecli/__init__.py',
                           'mdecli/__main__.py', 'mdecli/setup_env.py'}
    assert {'src', 'ros_ws/src', 'config', 'mdecli'} <= set(after)


def test_the_dependency_layer_has_what_setup_deps_only_needs(tmp_path, monkeypatch):
    """Those few files, on their own, make a working `setup --deps-only` entry point, and
    --deps-only leaves the workspace alone."""
    cmds = _dockerfile()
    deps = next(i for i, c in enumerate(cmds) if c.cmd == 'RUN' and '--deps-only' in c.value[0])
    for c in cmds[:deps]:
        if c.cmd != 'COPY':
            continue
        *srcs, dest = c.value
        for src in srcs:
            out = tmp_path / (dest.rstrip('/') + '/' + pathlib.Path(src).name if dest.endswith('/') else dest)
            out.parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(ROOT / src, out)
    boot = shutil.which('python3') or sys.executable
    r = subprocess.run([boot, '-m', 'mdecli', 'setup', '--help'], cwd=tmp_path, capture_output=True, text=True,
                       env={'PATH': os.environ['PATH']}, timeout=60)
    assert r.returncode == 0 and '--deps-only' in r.stdout, r.stdout + r.stderr

    calls = []
    for step in ('ensure_venv', 'ensure_packages', 'ensure_apt', 'ensure_workspace'):
        monkeypatch.setattr(setup_env, step, lambda *a, _s=step, **k: calls.append(_s))
    setup_env.setup(deps_only=True)
    assert calls == ['ensure_venv', 'ensure_packages', 'ensure_apt']


# --- the build context -----------------------------------------------------------------------

def _ignored(patterns: list[str], path: str) -> bool:
    """Docker's .dockerignore matching for the patterns used here (no '!' exceptions)."""
    import fnmatch
    parts = path.split('/')
    for pat in patterns:
        for i in range(1, len(parts) + 1):   # a pattern matching a folder excludes what is inside
            prefix = '/'.join(parts[:i])
            if fnmatch.fnmatchcase(prefix, pat) or (pat.startswith('**/') and fnmatch.fnmatchcase(parts[i - 1], pat[3:])):
                return True
    return False


def test_dockerignore_keeps_the_venv_and_build_outputs_out():
    patterns = [ln.strip() for ln in (ROOT / '.dockerignore').read_text().splitlines()
                if ln.strip() and not ln.startswith('#')]
    for path in ['.venv', '.venv/bin/python', 'ros_ws/build/mde_interfaces/x', 'ros_ws/install/setup.bash',
                 'ros_ws/log/latest', 'ros_ws/.mde-build', 'src/mde_models/mde_models/__pycache__/world.cpython-311.pyc',
                 '.git/HEAD', '.pytest_cache/v']:
        assert _ignored(patterns, path), path
    # what the image needs stays in
    for path in ['requirements.lock', 'mde', 'mdecli/setup_env.py', 'ros_ws/src/mde_interfaces/package.xml',
                 'src/panda_bridge/panda_bridge/node.py', 'config/stack/emulated.yaml', 'docker/compose.yaml']:
        assert not _ignored(patterns, path), path
    # every build output git ignores is ignored for Docker too
    for line in (ROOT / '.gitignore').read_text().splitlines():
        entry = line.strip().strip('/')
        if entry and not entry.startswith('#'):
            sample = entry.replace('*', 'x') if '*' in entry else entry + ('/f' if line.rstrip().endswith('/') else '')
            assert _ignored(patterns, sample if '/' in sample or '*' not in entry else 'a/' + sample), entry


# --- EGL on any architecture -----------------------------------------------------------------

def test_egl_check_names_no_architecture():
    import inspect
    source = inspect.getsource(setup_env.egl_missing) + inspect.getsource(setup_env.dri_dirs) + \
        inspect.getsource(setup_env.ensure_apt)
    assert 'x86_64' not in source and 'aarch64' not in source


@pytest.mark.parametrize('triplet', ['x86_64-linux-gnu', 'aarch64-linux-gnu', None])
def test_egl_check_finds_mesa_on_each_layout(tmp_path, triplet):
    lib = tmp_path / 'usr' / 'lib'
    (lib / triplet / 'dri' if triplet else tmp_path / 'usr' / 'lib64' / 'dri').mkdir(parents=True)
    roots = [str(lib), str(tmp_path / 'usr' / 'lib64')]
    have = {'EGL': 'libEGL.so.1', 'EGL_mesa': 'libEGL_mesa.so.0', 'gbm': 'libgbm.so.1'}
    assert setup_env.egl_missing(find_library=have.get, roots=roots) == []
    assert setup_env.egl_missing(find_library={'EGL': 'libEGL.so.1'}.get, roots=roots) == ['libEGL_mesa', 'libgbm']
    assert setup_env.egl_missing(find_library=have.get, roots=[str(tmp_path / 'nothing')]) == ['Mesa DRI drivers']


def test_egl_check_passes_on_this_machine():
    assert setup_env.egl_missing() == []
