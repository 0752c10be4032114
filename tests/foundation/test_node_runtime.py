"""The process entry every node shares (mde_core.ros_runtime.run): SIGINT and SIGTERM end a node
with exit code 0 and no Python traceback, also when they arrive while the executor is busy or while
the node is still being built.

With Python's default SIGINT handler the KeyboardInterrupt landed at an arbitrary line, now and then
inside rclpy (a wait set built on a context already shut down, exit code 1): about one stop in
fifteen with a busy executor. Several processes are stopped at staggered moments here.
"""
import os
import signal
import subprocess
import sys
import textwrap
import time

import pytest

pytestmark = [pytest.mark.graph]
pytest.importorskip('rclpy', reason='the ROS workspace environment is needed (./mde test)')

NODE = textwrap.dedent('''
    import sys, time
    from rclpy.node import Node
    from std_msgs.msg import String
    from mde_core.ros_runtime import run

    class Busy(Node):
        def __init__(self):
            super().__init__('busy_' + sys.argv[1])
            print('building', flush=True)
            time.sleep(float(sys.argv[2]))            # a slow start (the bridge loads MuJoCo and EGL)
            pub = self.create_publisher(String, '~/chatter', 10)
            for _ in range(8):   # keep the executor busy, publishing (also at the moment of the stop)
                self.create_timer(0.001, lambda: pub.publish(String(data=str(sum(range(200))))))
            self.create_timer(0.01, self.slow)   # a callback that is usually in flight at the stop
            self.pub = pub

        def slow(self):
            time.sleep(0.03)                     # (perception takes about 10 ms per frame)
            self.pub.publish(String(data='slow'))
            print('ready', flush=True)

    sys.exit(run(Busy))
''')


def _wait_for(p, word, timeout=20.0):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        line = p.stdout.readline()
        if line.strip() == word:
            return
        if not line and p.poll() is not None:
            break
    raise AssertionError(f'the node never printed {word!r}: {p.stderr.read() if p.poll() is not None else ""}')


@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM])
def test_a_signal_stops_a_node_cleanly_at_any_moment(sig):
    # (build time, the line to wait for, then the delay before the signal): stopped while the node
    # is being built, right after it is, and at a few moments of a busy executor
    plan = [(1.0, 'building', 0.3), (0.0, 'ready', 0.0), (0.0, 'ready', 0.15), (0.0, 'ready', 0.4),
            (0.0, 'ready', 0.7)]
    procs = [subprocess.Popen([sys.executable, '-c', NODE, str(i), str(build)], stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE, text=True) for i, (build, _, _) in enumerate(plan)]
    try:
        for (_, word, after), p in zip(plan, procs):
            _wait_for(p, word)
            time.sleep(after)
            p.send_signal(sig)
        for i, p in enumerate(procs):
            _, err = p.communicate(timeout=10)
            assert p.returncode == 0, f'node {i} exited with {p.returncode}:\n{err}'
            # (DDS may log its own transport warnings there; Python's traces are what must not be)
            assert 'Traceback' not in err and 'Exception ignored' not in err, f'node {i} stopped with:\n{err}'
    finally:
        for p in procs:
            if p.poll() is None:
                os.kill(p.pid, signal.SIGKILL)


def test_a_spin_thread_stops_before_its_executor_goes_and_nothing_dies_in_it(rclpy_context):
    """close_node on a busy node (a 1 ms timer) stops its SpinThread first: the thread ends cleanly,
    no exception escapes it (rclpy's executor.shutdown() under a running spin() killed the spinning
    thread: "'NoneType' object has no attribute 'handle'", seen when a demo's client closed)."""
    import threading

    import rclpy
    from mde_core.ros_runtime import SpinThread, close_node
    from rclpy.executors import MultiThreadedExecutor
    escaped = []
    previous = threading.excepthook
    threading.excepthook = lambda args: escaped.append(args.exc_value)
    try:
        for i in range(10):
            node = rclpy.create_node(f'spin_test_{i}', context=rclpy_context)
            ticks = []
            node.create_timer(0.001, lambda t=ticks: t.append(1))
            executor = MultiThreadedExecutor(num_threads=2, context=rclpy_context)
            executor.add_node(node)
            thread = SpinThread(executor)
            thread.start()
            while len(ticks) < 5:
                pass
            close_node(node, executor, thread)
            assert not thread.is_alive()
    finally:
        threading.excepthook = previous
    assert escaped == []


def test_close_node_waits_for_a_callback_still_running_in_the_pool(rclpy_context):
    """A callback that a MultiThreadedExecutor handed to its pool and that is still running when the
    node is closed ends before the node is destroyed: its later use of the node's publisher works
    (rclpy 7.1's executor.shutdown() does not wait for the pool: the callback failed with "cannot
    use Destroyable because destruction was requested", printed at the end of `./mde eval`)."""
    import threading

    import rclpy
    from mde_core.ros_runtime import SpinThread, close_node
    from rclpy.executors import MultiThreadedExecutor
    from std_msgs.msg import String

    node = rclpy.create_node('close_waits', context=rclpy_context)
    pub = node.create_publisher(String, 'close_waits_topic', 1)
    started, outcome = threading.Event(), []

    def slow() -> None:
        if started.is_set():
            return
        started.set()
        time.sleep(0.3)    # the close below begins meanwhile
        try:
            pub.publish(String(data='after the close began'))
            outcome.append('published')
        except Exception as exc:   # what the test is about: recorded, then asserted on
            outcome.append(repr(exc))

    timer = node.create_timer(0.01, slow)
    executor = MultiThreadedExecutor(num_threads=2, context=rclpy_context)
    executor.add_node(node)
    thread = SpinThread(executor)
    thread.start()
    assert started.wait(5.0)
    close_node(node, executor, thread)
    assert outcome == ['published']
    del timer
