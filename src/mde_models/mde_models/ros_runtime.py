"""Process entry helper shared by every node: init, multi-threaded spin, clean shutdown on
SIGINT/SIGTERM (the launcher stops nodes with SIGINT)."""
from __future__ import annotations

import signal
import sys
from typing import Callable

import rclpy
from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor
from rclpy.node import Node


def run(make_node: Callable[[], Node], *, threads: int = 4, argv: list[str] | None = None) -> int:
    rclpy.init(args=argv if argv is not None else sys.argv)
    # SIGTERM gets the same orderly shutdown as SIGINT.
    signal.signal(signal.SIGTERM, lambda *_: rclpy.try_shutdown())
    node = None
    try:
        node = make_node()
        executor = MultiThreadedExecutor(num_threads=threads)
        executor.add_node(node)
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            close = getattr(node, 'close', None)
            if close:
                close()
            node.destroy_node()
        rclpy.try_shutdown()
    return 0
