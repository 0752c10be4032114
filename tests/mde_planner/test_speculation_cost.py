"""Whether a model's predictions ride along with the deviations is decided on the least time per
prediction its server has reported: one slow answer on a loaded machine does not turn a fast model
into one that costs a second round trip per expansion."""
import numpy as np
from mde_core.batch import CallBatch, StateBatch
from mde_core.skills import generate_calls
from mde_core.tasks import load_task
from mde_interfaces.srv import PredictTransitions
from mde_models.models import make_model
from mde_planner.service_evaluator import ServiceEvaluator

from mde_core import ros_convert


class _Client:
    srv_name = '/models/analytical_pick_place/predict'


class _Node:
    def __init__(self) -> None:
        self.model_clients = {'analytical_pick_place': _Client()}
        self.mde_client = None
        self.model_timeout = 1.0
        self.model_cost_s: dict[str, float] = {}
        self.speculate_below_s = 0.001
        self.oracle = None


def test_the_least_cost_seen_decides_and_a_slow_answer_does_not_undo_it():
    task = load_task('rod_in_box')
    state = task.start_state(np.random.default_rng(20000))
    calls = generate_calls(state, task)[:4]
    model = make_model('analytical_pick_place')
    result = model.predict_batch(StateBatch.from_states([state] * len(calls)), CallBatch.from_calls(calls), task)
    node = _Node()
    evaluator = ServiceEvaluator(node, 'rod_in_box')
    batches = {'analytical_pick_place': ([state] * len(calls), calls)}
    assert not evaluator.speculable('analytical_pick_place')    # unknown before its first answer

    def answer(compute_time_s: float):
        res = ros_convert.fill_predict_response(PredictTransitions.Response(), result, packed=True)
        res.success = True
        res.compute_time_s = compute_time_s
        return {'analytical_pick_place': res}

    outcomes = evaluator._read_predict(answer(4 * 0.0002), batches)        # 0.2 ms a prediction
    assert len(outcomes['analytical_pick_place']) == len(calls)
    assert evaluator.speculable('analytical_pick_place')
    evaluator._read_predict(answer(4 * 0.005), batches)                     # 5 ms a prediction: a busy core
    assert node.model_cost_s['analytical_pick_place'] == 0.0002 * 4 / 4
    assert evaluator.speculable('analytical_pick_place')
    slow = _Node()
    ServiceEvaluator(slow, 'rod_in_box')._read_predict(answer(4 * 0.005), batches)
    assert not ServiceEvaluator(slow, 'rod_in_box').speculable('analytical_pick_place')   # a slow model stays slow
