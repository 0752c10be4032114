"""An empty PredictTransitions service, for bench_model_services: what a round trip costs
without conversions or a model, served three ways (argv[1]):

  single   rclpy's SingleThreadedExecutor (what the model service node uses)
  multi    rclpy's MultiThreadedExecutor, 2 threads (what it used before)
  loop     a thread that waits on a wait set holding only this service, built once, and answers
           in place (no executor task per request); the node's other entities (parameter
           services) stay on a SingleThreadedExecutor. Uses rclpy's private _rclpy wait set:
           an experiment, not a pattern for the nodes.

    python bench/echo_service.py single|multi|loop   # serves /bench_echo/<mode>
"""
from __future__ import annotations

import sys
import threading

import rclpy
from mde_interfaces.srv import PredictTransitions
from rclpy.callback_groups import CallbackGroup
from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor, SingleThreadedExecutor
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node


class _NotForExecutors(CallbackGroup):
    """Keeps the service out of every executor's wait set (the loop serves it)."""

    def can_execute(self, entity) -> bool:
        return False

    def beginning_execution(self, entity) -> bool:
        return False

    def ending_execution(self, entity) -> None:
        pass


def answer(req, res):
    res.success = True
    return res


def main() -> int:
    mode = sys.argv[1] if len(sys.argv) > 1 else 'single'
    rclpy.init()
    node = Node(f'bench_echo_{mode}')
    name = f'/bench_echo/{mode}'
    if mode == 'loop':
        srv = node.create_service(PredictTransitions, name, answer, callback_group=_NotForExecutors())
        ctx = node.context

        def serve() -> None:
            ws = _rclpy.WaitSet(0, 0, 0, 0, 1, 0, ctx.handle)
            while ctx.ok():
                ws.clear_entities()
                with srv.handle:
                    ws.add_service(srv.handle)
                    ws.wait(200_000_000)
                    if srv.handle.pointer in ws.get_ready_entities('service'):
                        req, header = srv.handle.service_take_request(PredictTransitions.Request)
                        if header is not None:
                            srv.send_response(answer(req, PredictTransitions.Response()), header)
        threading.Thread(target=serve, daemon=True).start()
        executor = SingleThreadedExecutor()
    else:
        node.create_service(PredictTransitions, name, answer)
        executor = SingleThreadedExecutor() if mode == 'single' else MultiThreadedExecutor(num_threads=2)
    executor.add_node(node)
    try:
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
