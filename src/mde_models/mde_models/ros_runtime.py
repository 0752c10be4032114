"""Process entry helper shared by every node: init, multi-threaded spin, clean shutdown on
SIGINT/SIGTERM (the launcher stops nodes with SIGINT).

Signals are handled here, not by rclpy. With rclpy's handlers a signal shuts the context down at
once, from a signal handler, and Python's default SIGINT handler then raises KeyboardInterrupt in
the main thread at whatever line it is on. Either can land in the middle of building the node or
the executor (a timer created on a dead context, a half-built executor that fails again when it is
collected): a traceback and exit code 1 instead of a clean stop. Here a signal only sets a flag;
the main thread, which does nothing but wait for that flag while a second thread spins, then shuts
the context down in order. A signal that arrives while the node is being built takes effect once it
is built.
"""
from __future__ import annotations

import signal
import sys
import threading
from collections.abc import Callable

import rclpy
from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions


def run(make_node: Callable[[], Node], *, threads: int = 4, argv: list[str] | None = None) -> int:
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    rclpy.init(args=argv if argv is not None else sys.argv, signal_handler_options=SignalHandlerOptions.NO)
    node = None
    failure: list[BaseException] = []
    try:
        node = make_node()
        if not stop.is_set():
            threads = int(getattr(node, 'executor_threads', threads))   # a node may choose (a parameter)
            # threads=1: a SingleThreadedExecutor (no hand-off to a pool thread per callback)
            executor = SingleThreadedExecutor() if threads == 1 else MultiThreadedExecutor(num_threads=threads)
            executor.add_node(node)

            def spin() -> None:
                try:
                    executor.spin()
                except ExternalShutdownException:
                    pass
                except BaseException as exc:
                    # A callback raised: the node dies with it, loudly. Not when it is the stop
                    # itself: the context shut down under a callback in flight (its publish
                    # fails), or between the executor's check of the context and its building of
                    # the next wait set (RCLError "context is not valid", about one stop in 25).
                    if not stop.is_set():
                        failure.append(exc)

            spinner = threading.Thread(target=spin, name='executor', daemon=True)
            spinner.start()
            # Event.wait wakes for signals: their handlers run in this thread
            while spinner.is_alive() and not stop.wait(0.2):
                pass
            # in-flight callbacks see the context go (the bridge stops the arm as a cancel would)
            rclpy.try_shutdown()
            spinner.join(timeout=10.0)
    finally:
        if node is not None:
            close = getattr(node, 'close', None)
            if close:
                close()
            node.destroy_node()
        rclpy.try_shutdown()
    if failure:
        raise failure[0]
    return 0
