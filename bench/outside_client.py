"""Calling a model service from one's own rclpy node, the fastest way measured here
(bench/bench_outside_client.py; docs/interfaces.md shows this file): the packed form through
mde_core.ros_convert's helpers, one request object reused, and the answer waited for by spinning the
client's own SingleThreadedExecutor in the calling thread, so that the response is taken and
completed in the thread that waits for it (no hand-off to another thread). It spins with
`spin_once` and one constant timeout: rclpy keeps its wait set between calls made with the same
arguments, and `spin_until_future_complete` passes other ones (the future's own condition, the time
left) on every call, which rebuilds it each time.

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

import time
from collections.abc import Sequence
from typing import Any

import rclpy
from mde_core.prediction import Prediction
from mde_core.world import SkillCall, WorldState
from mde_interfaces.srv import PredictTransitions
from rclpy.executors import SingleThreadedExecutor

from mde_core import ros_convert

SPIN_SLICE_S = 0.05   # one spin's longest wait; the same every call (see above)


class ModelClient:
    """A PredictTransitions client on a node and an executor of its own."""

    def __init__(self, model: str, *, node_name: str = '', context: Any = None) -> None:
        self.node = rclpy.create_node(node_name or f'{model}_client', context=context)
        self.client = self.node.create_client(PredictTransitions, f'/models/{model}/predict')
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        self.request = PredictTransitions.Request()    # reused: filling it costs less than making one

    def wait_for_service(self, timeout_s: float = 10.0) -> bool:
        return self.client.wait_for_service(timeout_sec=timeout_s)

    def predict(self, states: Sequence[WorldState], calls: Sequence[SkillCall], task: str, *,
                timeout_s: float = 5.0) -> list[Prediction]:
        """One prediction per (states[i], calls[i]); TimeoutError without an answer in time,
        ros_convert.ServiceError when the service refused the request (its message says why)."""
        req = ros_convert.fill_predict_request(self.request, states, calls, task)
        future = self.client.call_async(req)
        deadline = time.monotonic() + timeout_s
        while not future.done():
            if time.monotonic() > deadline:
                self.client.remove_pending_request(future)
                raise TimeoutError(f'{self.client.srv_name} did not answer within {timeout_s:g} s')
            self.executor.spin_once(timeout_sec=SPIN_SLICE_S)
        return ros_convert.read_predict_response(future.result())

    def close(self) -> None:
        self.executor.remove_node(self.node)
        self.executor.shutdown()
        self.node.destroy_node()

    def __enter__(self) -> ModelClient:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()
