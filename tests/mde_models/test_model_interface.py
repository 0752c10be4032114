"""The shared model interface: batching, bad input, the registry."""
import math

import numpy as np
import pytest
from helpers import call, rod, scene
from mde_core.tasks import load_task
from mde_models.models import MODEL_NAMES, NOT_APPLICABLE_COST, make_model

BOX = load_task('rod_in_box')
ANALYTICAL = ['analytical_pick_place', 'analytical_drawer']


def _state():
    return scene(BOX, [rod(BOX, 'rod_0', 0.50, 0.10, 0.0), rod(BOX, 'rod_1', 0.45, 0.25, 0.0)])


@pytest.mark.parametrize('name', ANALYTICAL)
def test_lists_of_different_lengths_raise_value_error(name):
    m = make_model(name)
    with pytest.raises(ValueError, match='same length'):
        m.predict([_state(), _state()], [call('pick', 'rod_0', 0.5, 0.1, 0.01, 0.0)], BOX)


@pytest.mark.parametrize('name', ANALYTICAL)
@pytest.mark.parametrize('bad, words', [
    (call('push', 'rod_0', 0.5, 0.1, 0.01, 0.0), ['unknown skill', 'push']),
    (call('pick', 'rod_7', 0.5, 0.1, 0.01, 0.0), ['unknown target', 'rod_7']),
    (call('pick', 'box', 0.5, -0.27, 0.01, 0.0), ['cannot act on', 'box']),
    (call('pick', 'rod_0', 0.5, 0.1, 0.01), ['takes 4 params', 'got 3']),
    (call('pick', 'rod_0', 0.5, math.nan, 0.01, 0.0), ['NaN', 'y']),
    (call('pick', 'rod_0', 0.5, 0.1, math.inf, 0.0), ['NaN or infinite', 'z']),
    (call('pick', 'rod_0', 1.5, 0.1, 0.01, 0.0), ['outside the workspace', 'x=1.500']),
])
def test_invalid_calls_are_not_applicable_with_a_message(name, bad, words):
    m = make_model(name)
    good = call('pick', 'rod_0', 0.5, 0.1, 0.01, 0.0)
    preds = m.predict([_state(), _state(), _state()], [good, bad, good], BOX)
    assert [p.applicable for p in preds] == [True, False, True]
    assert all(w in preds[1].reason for w in words), preds[1].reason
    assert preds[1].cost == NOT_APPLICABLE_COST


@pytest.mark.parametrize('name', ANALYTICAL)
def test_non_finite_states_are_not_applicable(name):
    s = _state()
    s.object('rod_1').position[0] = math.nan
    p = make_model(name).predict_one(s, call('pick', 'rod_0', 0.5, 0.1, 0.01, 0.0), BOX)
    assert not p.applicable and 'rod_1' in p.reason and 'NaN' in p.reason
    s = _state()
    s.gripper_width = math.inf
    p = make_model(name).predict_one(s, call('pick', 'rod_0', 0.5, 0.1, 0.01, 0.0), BOX)
    assert not p.applicable and 'gripper_width' in p.reason


def test_predict_does_not_change_its_input_and_accepts_a_task_name():
    s = _state()
    before = s.copy()
    p = make_model('analytical_pick_place').predict([s], [call('pick', 'rod_0', 0.5, 0.1, 0.01, 0.0)], 'rod_in_box')[0]
    assert p.applicable
    np.testing.assert_array_equal(s.object('rod_0').position, before.object('rod_0').position)
    np.testing.assert_array_equal(s.ee_position, before.ee_position)
    assert p.next_state.object('rod_0').position[2] > 0.1


def test_empty_batch():
    assert make_model('analytical_drawer').predict([], [], BOX) == []


def test_registry():
    assert set(MODEL_NAMES) == {'analytical_pick_place', 'analytical_drawer', 'simulator'}
    m = make_model('analytical_drawer', handle_tolerance_y=0.01)
    assert m.name == 'analytical_drawer' and m.options['handle_tolerance_y'] == 0.01
    with pytest.raises(ValueError, match='unknown model'):
        make_model('kinematic')
    with pytest.raises(ValueError, match='unknown option'):
        make_model('analytical_pick_place', handle_tolerance_y=0.01)
