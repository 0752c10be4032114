"""Test-wide setup.

- The repository root and the src packages go on sys.path, so plain-Python tests run without a
  built workspace.
- Every test module runs on a ROS domain of its own (`ros_domain`), with localhost discovery: one
  that no other process on this machine is on or has claimed when the module starts (a second
  `./mde test` run, a demo, a user's graph), a different one for each module of a run, and given
  back only once every participant on it is gone (its ports free), so no node of one module
  ever meets the next module's.
- A `launch` fixture starts nodes in separate processes through the project's launcher and
  always tears them down; a `ros_node` fixture is an rclpy node in the test process.
- `bench_script(name)` loads a script of bench/ (not a package) as a module.
"""
import importlib.util
import os
import pathlib
import sys

import pytest

ROOT = pathlib.Path(__file__).resolve().parent.parent
for p in [ROOT, *(ROOT / 'src').iterdir()]:
    if p.is_dir() and str(p) not in sys.path:
        sys.path.insert(0, str(p))

from mdecli import domains  # noqa: E402

os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
# Until the first module claims its own, a domain no graph should be on (a user's is 0): nothing
# started at collection time may land on a user's graph.
os.environ['ROS_DOMAIN_ID'] = str(domains.TEST_CANDIDATES[-1])
os.environ.setdefault('MUJOCO_GL', 'egl')
os.environ.setdefault('PYOPENGL_PLATFORM', 'egl')


# after the launcher's SIGINT-SIGTERM-SIGKILL (9 s at most) a node is gone
EMPTY_TIMEOUT_S = float(os.environ.get('MDE_TEST_EMPTY_TIMEOUT_S', 30.0))
# where the next module's search for a free domain starts: pid-derived, so that runs side by side
# look at different domains first (the locks decide anyway)
_next = [int(os.environ.get('MDE_TEST_DOMAIN_START', os.getpid()))]
_quarantined: list[domains.DomainClaim] = []   # domains left with participants on them: never reused


@pytest.fixture(scope='module', autouse=True)
def ros_domain(request):
    """The module's own ROS domain, in ROS_DOMAIN_ID for this process and every node it starts.
    At the end, every participant on it must be gone (ports free) before it is given back; a
    module whose nodes outlive it fails, and its domain is never used again by this run."""
    claim = domains.claim_free_domain(domains.TEST_CANDIDATES, start=_next[0] % len(domains.TEST_CANDIDATES))
    _next[0] = domains.TEST_CANDIDATES.index(claim.domain) + 1   # the next module takes another one
    os.environ['ROS_DOMAIN_ID'] = str(claim.domain)
    yield claim.domain
    held = domains.wait_until_empty(claim.domain, timeout=EMPTY_TIMEOUT_S)
    if held:
        _quarantined.append(claim)
        who = domains.holders(claim.domain)
        pytest.fail(f'{request.module.__name__}: participants still on ROS_DOMAIN_ID={claim.domain} '
                    f'{EMPTY_TIMEOUT_S:.0f} s after its last test (ports {held[:6]}): {who or "unknown processes"}; '
                    f'the domain is not reused in this run', pytrace=False)
    claim.release()


@pytest.fixture(scope='module')
def rclpy_context(ros_domain):
    """rclpy for this process, on the module's domain (one context per module: a context keeps
    its domain for life)."""
    rclpy = pytest.importorskip('rclpy', reason='the ROS workspace environment is needed (./mde test)')
    from rclpy.context import Context
    ctx = Context()
    rclpy.init(context=ctx, domain_id=ros_domain)
    yield ctx
    rclpy.shutdown(context=ctx)
    ctx.destroy()   # its DDS participant leaves the domain now, not when the collector finds it


@pytest.fixture
def ros_node(rclpy_context, request):
    """An rclpy node in the test process, spun by a background executor."""
    import rclpy
    from mde_core.ros_runtime import SpinThread, close_node
    from rclpy.executors import MultiThreadedExecutor
    name = 'test_' + ''.join(ch if ch.isalnum() else '_' for ch in request.node.name)[:40]
    node = rclpy.create_node(name, context=rclpy_context)
    executor = MultiThreadedExecutor(num_threads=4, context=rclpy_context)
    executor.add_node(node)
    thread = SpinThread(executor)
    thread.start()
    yield node
    close_node(node, executor, thread)   # action clients a test made on it included


@pytest.fixture
def launch():
    """launch(nodes_or_stack_path, timeout=60) -> a ready Launcher; every one is stopped at teardown,
    even when the test fails."""
    from mdecli.launcher import Launcher, StackSpec, load_stack
    started = []
    lines: list[str] = []

    def start(nodes, *, timeout: float = 90.0):
        stack = load_stack(nodes) if isinstance(nodes, (str, pathlib.Path)) else StackSpec('test', list(nodes), timeout)
        launcher = Launcher(stack, out=lambda line: (lines.append(line), print(line)))
        launcher.lines = lines
        started.append(launcher)
        launcher.start()
        launcher.wait_ready(timeout)
        return launcher

    yield start
    for launcher in started:
        launcher.stop()


@pytest.fixture
def bench_script():
    """bench/<name>.py as a module: bench/ holds scripts, not a package."""
    def load(name: str):
        spec = importlib.util.spec_from_file_location(name, ROOT / 'bench' / f'{name}.py')
        mod = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(mod)
        return mod
    return load
