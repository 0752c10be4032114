"""MDE service node: `/mde/estimate_deviation` (EstimateDeviation).

Loads the MDE artifacts once at start (parameter `artifacts`: a directory; empty: the shipped
defaults in the package; a task's own MDEs inside it, `tasks/<task>/`, answer that task's
requests) and answers batches in process through `inference.DeviationEstimator`: the
predicted deviation d_hat of `model` for each (states[i], skills[i]). It serves what the
artifacts hold and says so: the read-only parameter `artifacts_sha256` and a log line at start
name the weights' hash, the models and the skills. An unknown model or skill, lists of different
lengths, a non-finite state: `success: false` with a message; the node keeps serving. A served
answer's message says how many it estimated and the time the service spent on them, of it
featurisation and networks (`timing_message`; the planner's timing reads them back).
"""
from __future__ import annotations

import time
import traceback

import numpy as np
from mde_core.tasks import TaskError, load_task, task_for_state
from mde_interfaces.srv import EstimateDeviation
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.node import Node

from mde_core import ros_convert

from .errors import ArtifactError, MdeError
from .inference import DeviationEstimator


class MdeService(Node):
    def __init__(self) -> None:
        super().__init__('mde')
        path = self.declare_parameter('artifacts', '').value
        try:
            self.estimator = DeviationEstimator.load(path or None)
        except ArtifactError as exc:
            raise SystemExit(f'mde: cannot load the MDE artifacts: {exc}') from None
        self.declare_parameter('artifacts_sha256', self.estimator.hash, ParameterDescriptor(read_only=True))
        self.declare_parameter('artifacts_dir', str(self.estimator.directory), ParameterDescriptor(read_only=True))
        self.calls = 0
        # 1: a SingleThreadedExecutor (it answers one request at a time anyway, see below); more: a
        # MultiThreadedExecutor of that many, for comparison. A pool's hand-off cost about a
        # millisecond per request (bench/results/expansion.md).
        self.executor_threads = int(self.declare_parameter('executor_threads', 1).value)
        # torch's forward passes share module state: one request at a time
        self.create_service(EstimateDeviation, '/mde/estimate_deviation', self.estimate,
                            callback_group=MutuallyExclusiveCallbackGroup())
        self.get_logger().info(
            f'serving /mde/estimate_deviation from {self.estimator.directory} (weights sha256 '
            f'{self.estimator.hash[:16]}): models {", ".join(self.estimator.models)}; '
            f'skills {", ".join(self.estimator.skills)}')
        for name, own in self.estimator.by_task.items():
            self.get_logger().info(f'{name} answered by its own MDEs, {own.directory} (weights sha256 {own.hash[:16]}); '
                                   'a request must name the task for them')
        cal = self.estimator.metadata.get('precondition_calibration')
        self.get_logger().info(
            f'preconditions calibrated ({cal["method"]}) for a false-hold risk of {100 * cal["alpha"]:g} % at '
            f'{100 * cal["confidence"]:g} % confidence on {cal["calibration_transitions"]} transitions'
            if cal else 'preconditions not calibrated for a stated risk (./mde conformal): d_hat as the networks give it')

    def estimate(self, req: EstimateDeviation.Request, res: EstimateDeviation.Response) -> EstimateDeviation.Response:
        self.calls += 1
        t0 = time.perf_counter()
        try:
            if task_given_packed(req):
                # the planner's form: arrays in, arrays to the features, no WorldState per entry
                model, task, batch, call_batch = ros_convert.read_deviation_batch(req)
                bad = np.flatnonzero(~np.isfinite(batch.rows).all(axis=1))
                if len(bad):
                    raise MdeError(f'states[{int(bad[0])}]: holds NaN or infinite values')
                load_task(task)
                out = self.estimator.predict_batch(model, batch, call_batch, task).tolist()
                ros_convert.fill_deviation_response(res, out)
                res.message = self._timing_message(len(out), model, time.perf_counter() - t0)
                return res
            model, task, states, calls = ros_convert.read_deviation_request(req)
            for i, s in enumerate(states):
                try:
                    s.check_finite()
                except ValueError as exc:
                    raise MdeError(f'states[{i}]: {exc}') from None
            if task:
                load_task(task)
                groups = {task: list(range(len(states)))}
            else:
                groups = {}
                for i, s in enumerate(states):
                    groups.setdefault(task_for_state(s).name, []).append(i)
            out = [0.0] * len(states)
            for name, idx in groups.items():
                d = self.estimator.predict(model, [states[i] for i in idx], [calls[i] for i in idx], name)
                for i, v in zip(idx, d):
                    out[i] = float(v)
        except (MdeError, TaskError, ValueError) as exc:
            res.success, res.message = False, str(exc)
            self.get_logger().warn(f'estimate_deviation refused: {exc}')
            return res
        except Exception as exc:  # a bug must not take the service down
            self.get_logger().error(traceback.format_exc())
            res.success, res.message = False, f'mde failed: {type(exc).__name__}: {exc}'
            return res
        ros_convert.fill_deviation_response(res, out)
        res.success = True
        res.message = self._timing_message(len(out), model, time.perf_counter() - t0)
        return res

    def _timing_message(self, n: int, model: str, total_s: float) -> str:
        return timing_message(n, model, total_s, self.estimator.last_split)


def timing_message(n: int, model: str, total_s: float, split: tuple[float, float]) -> str:
    """What an answer's message says: how many, and the time the service spent on them (s), of it
    featurisation and networks (`split`, the estimator's last predict). The response has no field
    for them; mde_planner.service_evaluator.mde_timing reads them back."""
    feats, nets = split
    return f'{n} estimated for {model} in {1e3 * total_s:.3f} ms (features {1e3 * feats:.3f} ms, networks {1e3 * nets:.3f} ms)'


def task_given_packed(req: EstimateDeviation.Request) -> bool:
    """A packed request that names its task (what the planner sends)."""
    return bool(req.task) and bool(len(req.skill_names) or len(req.packed_states) or len(req.object_names)) \
        and not (len(req.states) or len(req.skills))


def main() -> int:
    from mde_core.ros_runtime import run
    return run(MdeService, threads=1)
