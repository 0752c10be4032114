"""Model service node: `/models/<model>/predict` (PredictTransitions), one process per model.

The node name is the model name and its namespace is `models`, so the service `~/predict`
resolves to `/models/<model>/predict`. A request is a batch: states[i] with skills[i], nested or
packed (ros_convert); the answer comes in the request's form. The request names its task; an
empty task is inferred from each state (a drawer in the state: RodInDrawer), with a deprecation
line in the log.

One thread serves the requests (a SingleThreadedExecutor, ros_runtime.run(threads=1)): the model
answers one request at a time anyway (the simulator owns its MuJoCo data), and a thread pool's
hand-off per call cost more than it gave (bench/results/model_services.md).
"""
from __future__ import annotations

import time
import traceback

from mde_core.batch import CallBatch, StateBatch
from mde_core.tasks import TASK_NAMES, Task, TaskError, load_task, task_for_state
from mde_core.world import SkillCall, WorldState
from mde_interfaces.srv import PredictTransitions
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node

from mde_core import ros_convert

from .models import MODEL_NAMES, make_model
from .models.base import BatchPrediction, Prediction, model_options


class ModelService(Node):
    def __init__(self) -> None:
        super().__init__('model_service', namespace='models')
        name = self.declare_parameter('model', self.get_name()).value
        if name not in MODEL_NAMES:
            raise SystemExit(f'model_service: unknown model {name!r}; expected one of {", ".join(MODEL_NAMES)}')
        # Every model option is a parameter of the node, its default from the package's models.yaml:
        # a stack sets its own in config/params/models.yaml (or a launch's parameters).
        options = {}
        for key, default in model_options(name).items():
            value = self.declare_parameter(key, default, ParameterDescriptor(dynamic_typing=True)).value
            try:
                options[key] = type(default)(value)
            except (TypeError, ValueError):
                raise SystemExit(f'model_service {name}: option {key} must be a {type(default).__name__}, '
                                 f'got {value!r}') from None
        # 1: a SingleThreadedExecutor; more: a MultiThreadedExecutor of that many (for comparison)
        self.executor_threads = int(self.declare_parameter('executor_threads', 1).value)
        self.model = make_model(name, **options)
        if name == 'simulator':
            from .models.simulator import SimulatorModel  # loaded by make_model already
            assert isinstance(self.model, SimulatorModel)   # make_model('simulator') builds one
            # workers started and scenes compiled before the service is announced, not on the first call
            self.model.start_workers([load_task(t) for t in TASK_NAMES])
        self.calls = 0
        self.create_service(PredictTransitions, '~/predict', self.predict)
        self.get_logger().info(f'model {name} serving {self.resolve_service_name("~/predict")}')

    def predict(self, req: PredictTransitions.Request, res: PredictTransitions.Response) -> PredictTransitions.Response:
        self.calls += 1
        try:
            task_name, states, calls, packed = ros_convert.read_predict_request(req)
            task = load_task(task_name) if task_name else None
        except (ValueError, TaskError) as exc:
            res.success, res.message = False, str(exc)
            self.get_logger().warn(res.message)
            return res
        if task is None:
            self.get_logger().warn('PredictTransitions request without a task: inferred from each state (deprecated; '
                                   'set the request\'s task)', once=True)
        try:
            t0 = time.perf_counter()
            if isinstance(states, StateBatch) and isinstance(calls, CallBatch):   # a packed request
                result: BatchPrediction | list[Prediction] = self.model.predict_batch(states, calls, task or _inferred(states))
            else:
                assert isinstance(states, list) and isinstance(calls, list)   # a nested request: both lists
                result = self._predict_nested(states, calls, task)
            res.compute_time_s = time.perf_counter() - t0
            ros_convert.fill_predict_response(res, result, packed=packed)
        except Exception as exc:
            self.get_logger().error(traceback.format_exc())
            res.success, res.message = False, f'{self.model.name} failed: {exc}'
        return res

    def close(self) -> None:
        self.model.close()

    def _predict_nested(self, states: list[WorldState], calls: list[SkillCall], task: Task | None) -> list[Prediction]:
        if task is not None:
            return self.model.predict(states, calls, task)
        by_task: dict[str, list[int]] = {}
        for i, s in enumerate(states):
            by_task.setdefault(task_for_state(s).name, []).append(i)
        predictions: dict[int, Prediction] = {}
        for name, idx in by_task.items():
            for i, p in zip(idx, self.model.predict([states[i] for i in idx], [calls[i] for i in idx], name)):
                predictions[i] = p
        return [predictions[i] for i in range(len(states))]


def _inferred(states: StateBatch) -> Task:
    """A packed batch's states all hold the same objects: the first one tells the task."""
    return task_for_state(states.state(0)) if len(states) else load_task('rod_in_box')


def main() -> int:
    from mde_core.ros_runtime import run
    return run(ModelService, threads=1)
