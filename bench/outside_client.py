"""Calling a model service from one's own rclpy node, the fastest way measured here
(bench/bench_outside_client.py; docs/interfaces.md shows this file): the packed form through
mde_core.ros_convert's helpers, one request object reused, the client on a node and a
SingleThreadedExecutor of its own spun in a thread of its own, and the caller woken by the future's
done callback. The spin thread (mde_core.ros_runtime.SpinThread) calls `spin_once` with one
constant timeout, so rclpy keeps its wait set between calls; `spin_until_future_complete` passes
other arguments on every call (the future's condition, the time left) and builds it anew each time.

    import rclpy
    from outside_client import ModelClient
    rclpy.init()
    with ModelClient('analytical_pick_place') as client:
        predictions = client.predict(states, calls, 'rod_in_box')   # list[mde_core.prediction.Prediction]

One call at a time per ModelClient (its request object is reused); several threads each use their
own. The same pattern serves `/mde/estimate_deviation` (EstimateDeviation, with
`ros_convert.fill_deviation_request` and `read_deviation_response`).
"""
from __future__ import annotations

import threading
from collections.abc import Sequence
from typing import Any

import rclpy
from mde_core.prediction import Prediction
from mde_core.ros_runtime import SpinThread, close_node
from mde_core.world import SkillCall, WorldState
from mde_interfaces.srv import PredictTransitions
from rclpy.executors import SingleThreadedExecutor

from mde_core import ros_convert


class ModelClient:
    """A PredictTransitions client on a node and an executor of its own, spun in a thread of its own."""

    def __init__(self, model: str, *, node_name: str = '', context: Any = None) -> None:
        self.node = rclpy.create_node(node_name or f'{model}_client', context=context)
        self.client = self.node.create_client(PredictTransitions, f'/models/{model}/predict')
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        self.spin = SpinThread(self.executor)
        self.spin.start()
        self.request = PredictTransitions.Request()    # reused: filling it costs less than making one

    def wait_for_service(self, timeout_s: float = 10.0) -> bool:
        return self.client.wait_for_service(timeout_sec=timeout_s)

    def predict(self, states: Sequence[WorldState], calls: Sequence[SkillCall], task: str, *,
                timeout_s: float = 5.0) -> list[Prediction]:
        """One prediction per (states[i], calls[i]); TimeoutError without an answer in time,
        ros_convert.ServiceError when the service refused the request (its message says why)."""
        req = ros_convert.fill_predict_request(self.request, states, calls, task)
        done = threading.Event()
        future = self.client.call_async(req)
        future.add_done_callback(lambda _f: done.set())
        if not done.wait(timeout_s):
            self.client.remove_pending_request(future)
            raise TimeoutError(f'{self.client.srv_name} did not answer within {timeout_s:g} s')
        return ros_convert.read_predict_response(future.result())

    def close(self) -> None:
        close_node(self.node, self.executor, self.spin)

    def __enter__(self) -> ModelClient:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()
