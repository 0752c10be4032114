"""What a batch keeps per row (the held rod's index) travels with the rows a model takes from it
(vector.take): the answers are those of the taken batch computed afresh, and a model's predictions
of a batch are the same with and without it."""
import numpy as np
import pytest
from mde_core.batch import CallBatch, StateBatch
from mde_core.tasks import load_task
from mde_models.models import make_model
from mde_models.models import vector as V
from test_vectorised import seeded_transitions


@pytest.mark.parametrize('task_name', ['rod_in_box', 'rod_in_drawer'])
def test_taken_rows_keep_their_held_index_and_the_predictions_do_not_change(task_name):
    task = load_task(task_name)
    states, calls = seeded_transitions(task, 5, n_states=6)
    batch, call_batch = StateBatch.from_states(states), CallBatch.from_calls(calls)
    held = V.held_index(batch)
    assert (held >= 0).any() and (held < 0).any()
    rng = np.random.default_rng(1)
    for _ in range(20):
        idx = rng.choice(len(batch), size=int(rng.integers(1, len(batch))), replace=False)
        taken = V.take(batch, idx)
        assert '_cache' in taken.__dict__
        np.testing.assert_array_equal(V.held_index(taken), V.held_index(batch.take(idx)))
    for name in ('analytical_pick_place', 'analytical_drawer'):
        model = make_model(name)
        warm = model.predict_batch(batch, call_batch, task)           # the batch's rows kept from before
        cold = model.predict_batch(StateBatch(batch.rows.copy(), batch.names, batch.kinds), call_batch, task)
        np.testing.assert_array_equal(warm.next.rows, cold.next.rows)
        np.testing.assert_array_equal(warm.cost, cold.cost)
        np.testing.assert_array_equal(warm.applicable, cold.applicable)
