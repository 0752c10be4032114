"""Model service node: `/models/<model>/predict` (PredictTransitions), one process per model.

The node name is the model name and its namespace is `models`, so the service `~/predict`
resolves to `/models/<model>/predict`. A request is a batch: states[i] with skills[i]. The task
(scene geometry) of each pair follows from its state (a drawer in the state: RodInDrawer).
"""
from __future__ import annotations

import time
import traceback

from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.node import Node

from mde_interfaces.srv import PredictTransitions

from . import ros_convert
from .models import MODEL_NAMES, make_model
from .tasks import task_for_state


class ModelService(Node):
    def __init__(self) -> None:
        super().__init__('model_service', namespace='models')
        name = self.declare_parameter('model', self.get_name()).value
        if name not in MODEL_NAMES:
            raise SystemExit(f'model_service: unknown model {name!r}; expected one of {", ".join(MODEL_NAMES)}')
        self.model = make_model(name)
        self.calls = 0
        # one request at a time: the simulator model owns a single MuJoCo data buffer
        self.create_service(PredictTransitions, '~/predict', self.predict,
                            callback_group=MutuallyExclusiveCallbackGroup())
        self.get_logger().info(f'model {name} serving {self.resolve_service_name("~/predict")}')

    def predict(self, req: PredictTransitions.Request, res: PredictTransitions.Response) -> PredictTransitions.Response:
        self.calls += 1
        if len(req.states) != len(req.skills):
            res.success = False
            res.message = f'{len(req.states)} states but {len(req.skills)} skills: the arrays must have the same length'
            self.get_logger().warn(res.message)
            return res
        try:
            states = [ros_convert.state_from_msg(m) for m in req.states]
            calls = [ros_convert.skill_from_msg(m) for m in req.skills]
            t0 = time.perf_counter()
            predictions = [None] * len(states)
            by_task: dict[str, list[int]] = {}
            for i, s in enumerate(states):
                by_task.setdefault(task_for_state(s).name, []).append(i)
            for task, idx in by_task.items():
                out = self.model.predict([states[i] for i in idx], [calls[i] for i in idx], task)
                for i, p in zip(idx, out):
                    predictions[i] = p
            res.compute_time_s = time.perf_counter() - t0
        except Exception as exc:
            self.get_logger().error(traceback.format_exc())
            res.success, res.message = False, f'{self.model.name} failed: {exc}'
            return res
        stamp = self.get_clock().now().to_msg()
        res.next_states = [ros_convert.state_to_msg(p.next_state, stamp=stamp) for p in predictions]
        res.costs = [float(p.cost) for p in predictions]
        res.applicable = [bool(p.applicable) for p in predictions]
        res.reasons = [p.reason for p in predictions]
        res.success = True
        bad = sum(not p.applicable for p in predictions)
        res.message = f'{len(predictions)} predicted' + (f', {bad} not applicable' if bad else '')
        return res


def main() -> int:
    from .ros_runtime import run
    return run(ModelService, threads=2)
