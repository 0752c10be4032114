"""Test-wide setup.

- The repository root and the src packages go on sys.path, so plain-Python tests run without a
  built workspace.
- Graph tests (those that start nodes) get an isolated ROS_DOMAIN_ID with localhost discovery,
  a `launch` fixture that starts nodes in separate processes through the project's launcher and
  always tears them down, and a `ros_node` fixture: an rclpy node in the test process.
"""
import os
import pathlib
import sys

import pytest

ROOT = pathlib.Path(__file__).resolve().parent.parent
for p in [ROOT, *(ROOT / 'src').iterdir()]:
    if p.is_dir() and str(p) not in sys.path:
        sys.path.insert(0, str(p))

# One domain per test run, away from 0 (the default a user's graph is on); pid-derived so two
# runs on one machine rarely meet. Set before rclpy is imported anywhere.
os.environ['ROS_DOMAIN_ID'] = str(os.environ.get('MDE_TEST_DOMAIN_ID') or 20 + os.getpid() % 70)
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ.setdefault('MUJOCO_GL', 'egl')
os.environ.setdefault('PYOPENGL_PLATFORM', 'egl')


@pytest.fixture(scope='session')
def rclpy_context():
    rclpy = pytest.importorskip('rclpy', reason='the ROS workspace environment is needed (./mde test)')
    from rclpy.context import Context
    ctx = Context()
    rclpy.init(context=ctx)
    yield ctx
    rclpy.shutdown(context=ctx)


@pytest.fixture
def ros_node(rclpy_context, request):
    """An rclpy node in the test process, spun by a background executor."""
    import threading

    import rclpy
    from rclpy.executors import MultiThreadedExecutor
    name = 'test_' + ''.join(ch if ch.isalnum() else '_' for ch in request.node.name)[:40]
    node = rclpy.create_node(name, context=rclpy_context)
    executor = MultiThreadedExecutor(num_threads=4, context=rclpy_context)
    executor.add_node(node)
    thread = threading.Thread(target=executor.spin, daemon=True)
    thread.start()
    yield node
    executor.shutdown(timeout_sec=2.0)
    thread.join(timeout=2.0)   # no callback may still run when the node goes
    node.destroy_node()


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
