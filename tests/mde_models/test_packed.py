"""The packed wire format and the request/response helpers of ros_convert (no graph): both forms
carry the same batch and give the same answers, stamps survive, a model's own failure is told
apart from "not applicable", and predict returns one result per input."""
import math

import numpy as np
import pytest
from helpers import call, holding, rod, scene
from mde_core.skills import drawer_calls, pick_calls
from mde_core.tasks import load_task
from mde_core.world import SkillCall, WorldState
from mde_models.models import make_model
from mde_models.models.base import TransitionModel

pytest.importorskip('mde_interfaces', reason='the ROS workspace environment is needed (./mde test)')

BOX = load_task('rod_in_box')
DRAWER = load_task('rod_in_drawer')


def _mixed_batch():
    rng = np.random.default_rng(5)
    states, calls = [], []
    for _ in range(3):
        s = DRAWER.start_state(rng)
        s.stamp = 1765790000.123456789 + len(states)
        cs = pick_calls(s, 'rod_0') + drawer_calls(s, DRAWER) + [call('pick', 'rod_0', 0.5, math.nan, 0.0, 0.0),
                                                                  call('open_drawer', 'drawer', 0.5, 0.1, 0.09, 0.0)]
        states += [s] * len(cs)
        calls += cs
    held = holding(DRAWER, 'rod_0', [0.45, 0.05, 0.18], offset=0.03, opening=0.12)   # same objects, same order
    held.object('rod_0').held = True
    states.append(held)
    calls.append(call('lift_and_drop', 'drawer', 0.5, -0.1, 0.13, 0.0))
    return states, calls


def _answer(model, req, res):
    """What the service node does with a request, without the node (ros_convert + the model)."""
    from mde_core import ros_convert
    task_name, states, calls, packed = ros_convert.read_predict_request(req)
    result = model.predict_batch(states, calls, task_name) if packed else model.predict(states, calls, task_name)
    return ros_convert.fill_predict_response(res, result, packed=packed)


def _round_trip(msg_type, msg):
    """Through rclpy's serialisation, as over DDS."""
    from rclpy.serialization import deserialize_message, serialize_message
    return deserialize_message(serialize_message(msg), msg_type)


@pytest.mark.parametrize('name', ['analytical_pick_place', 'analytical_drawer'])
def test_packed_and_nested_requests_give_the_same_answers(name):
    from mde_interfaces.srv import PredictTransitions

    from mde_core import ros_convert
    model = make_model(name)
    states, calls = _mixed_batch()
    packed_req = ros_convert.fill_predict_request(PredictTransitions.Request(), states, calls, 'rod_in_drawer')
    assert len(packed_req.packed_states) == len(states) * (9 + 13 * 3) and not packed_req.states
    nested_req = PredictTransitions.Request(task='rod_in_drawer', states=[ros_convert.state_to_msg(s) for s in states],
                                            skills=[ros_convert.skill_to_msg(c) for c in calls])
    packed_req = _round_trip(PredictTransitions.Request, packed_req)
    packed_res = _round_trip(PredictTransitions.Response, _answer(model, packed_req, PredictTransitions.Response()))
    nested_res = _round_trip(PredictTransitions.Response, _answer(model, nested_req, PredictTransitions.Response()))
    assert packed_res.success and nested_res.success
    assert len(packed_res.packed_next_states) and not packed_res.next_states
    assert len(nested_res.next_states) == len(states) and not len(nested_res.packed_next_states)
    a, b = ros_convert.read_predict_response(packed_res), ros_convert.read_predict_response(nested_res)
    direct = model.predict(states, calls, DRAWER)
    assert len(a) == len(b) == len(direct) == len(states)
    assert sum(p.applicable for p in a) >= 5 and sum(not p.applicable for p in a) >= 4
    for x, y, z in zip(a, b, direct):
        assert (x.applicable, x.reason, x.model_error) == (y.applicable, y.reason, y.model_error) == \
            (z.applicable, z.reason, z.model_error)
        assert x.cost == y.cost == z.cost
        for sx, sy, sz in ((x.next_state, y.next_state, z.next_state),):
            assert sx.names() == sy.names() == sz.names()
            np.testing.assert_array_equal(sx.ee_position, sz.ee_position)
            np.testing.assert_allclose(sy.ee_position, sz.ee_position, atol=1e-12)
            for ox, oy, oz in zip(sx.objects, sy.objects, sz.objects):
                np.testing.assert_array_equal(ox.position, oz.position)
                np.testing.assert_allclose(oy.position, oz.position, atol=1e-12)
                np.testing.assert_allclose(oy.quaternion, oz.quaternion, atol=1e-12)
                assert ox.joint_position == oz.joint_position and ox.held == oy.held == oz.held
    # the lift_and_drop cleared the held flag; the pick set the rod between the fingers
    assert not any(o.held for o in a[-1].next_state.objects)


def test_deviation_helpers_carry_the_batch_both_ways():
    from mde_interfaces.srv import EstimateDeviation

    from mde_core import ros_convert
    states, calls = _mixed_batch()
    req = ros_convert.fill_deviation_request(EstimateDeviation.Request(), 'simulator', states, calls, 'rod_in_drawer')
    req = _round_trip(EstimateDeviation.Request, req)
    model, task, got_states, got_calls = ros_convert.read_deviation_request(req)
    assert (model, task) == ('simulator', 'rod_in_drawer') and len(got_states) == len(got_calls) == len(states)
    for s, g, c, gc in zip(states, got_states, calls, got_calls):
        assert g.names() == s.names() and g.stamp == pytest.approx(s.stamp, abs=1e-6)
        np.testing.assert_array_equal(g.object('rod_0').position, s.object('rod_0').position)
        np.testing.assert_array_equal(g.object('drawer').size, s.object('drawer').size)
        assert (gc.skill, gc.target) == (c.skill, c.target)
        np.testing.assert_array_equal(gc.params, c.params)
    assert got_states[-1].object('rod_0').held
    _, _, batch, call_batch = ros_convert.read_deviation_batch(req)
    assert batch.rows.shape == (len(states), 9 + 13 * 3) and len(call_batch) == len(states)
    res = ros_convert.fill_deviation_response(EstimateDeviation.Response(), np.linspace(0, 1, len(states)))
    out = ros_convert.read_deviation_response(_round_trip(EstimateDeviation.Response, res))
    np.testing.assert_array_equal(out, np.linspace(0, 1, len(states)))
    res.success, res.message = False, 'no such model'
    with pytest.raises(ros_convert.ServiceError, match='no such model'):
        ros_convert.read_deviation_response(res)
    # nested deviation requests are read the same way
    nested = EstimateDeviation.Request(model='simulator', states=[ros_convert.state_to_msg(s) for s in states[:2]],
                                       skills=[ros_convert.skill_to_msg(c) for c in calls[:2]])
    assert len(ros_convert.read_deviation_request(nested)[2]) == 2


def test_malformed_packed_requests_are_value_errors_naming_the_problem():
    from mde_interfaces.srv import PredictTransitions

    from mde_core import ros_convert
    states, calls = _mixed_batch()
    req = ros_convert.fill_predict_request(PredictTransitions.Request(), states[:4], calls[:4], 'rod_in_drawer')
    short = _round_trip(PredictTransitions.Request, req)
    short.packed_states = short.packed_states[:-1]
    with pytest.raises(ValueError, match='packed states hold'):
        ros_convert.read_predict_request(short)
    both = _round_trip(PredictTransitions.Request, req)
    both.states = [ros_convert.state_to_msg(states[0])]
    with pytest.raises(ValueError, match='both'):
        ros_convert.read_predict_request(both)
    kinds = _round_trip(PredictTransitions.Request, req)
    kinds.object_kinds = ['rod']
    with pytest.raises(ValueError, match='object kinds'):
        ros_convert.read_predict_request(kinds)


def test_states_with_different_objects_go_nested():
    from mde_interfaces.srv import PredictTransitions

    from mde_core import ros_convert
    a = scene(BOX, [rod(BOX, 'rod_0', 0.5, 0.1, 0.0), rod(BOX, 'rod_1', 0.45, 0.2, 0.0)])
    b = scene(BOX, [rod(BOX, 'rod_0', 0.5, 0.1, 0.0)])
    c = call('pick', 'rod_0', 0.5, 0.1, 0.01, 0.0)
    req = ros_convert.fill_predict_request(PredictTransitions.Request(), [a, b], [c, c], 'rod_in_box')
    assert len(req.states) == 2 and not len(req.packed_states)
    out = ros_convert.read_predict_response(_answer(make_model('analytical_pick_place'), req, PredictTransitions.Response()))
    assert [p.next_state.names() for p in out] == [a.names(), b.names()] and all(p.applicable for p in out)


def test_stamps_survive_the_conversion_both_ways():
    """WorldState.stamp is the ROS time of the observation: header.stamp on the wire, the same
    number back (nested and packed); the emulator's simulated time stays a field of its own."""
    from builtin_interfaces.msg import Time
    from mde_interfaces.msg import WorldState as WorldStateMsg
    from mde_interfaces.srv import PredictTransitions

    from mde_core import ros_convert
    s = scene(BOX, [rod(BOX, 'rod_0', 0.5, 0.1, 0.0), rod(BOX, 'rod_1', 0.45, 0.2, 0.0)])
    s.stamp, s.sim_time = 1765790123.25, 3.5
    m = _round_trip(WorldStateMsg, ros_convert.state_to_msg(s))
    assert (m.header.stamp.sec, m.header.stamp.nanosec) == (1765790123, 250_000_000)
    back = ros_convert.state_from_msg(m)
    assert back.stamp == pytest.approx(s.stamp, abs=1e-9) and back.sim_time == 0.0
    # a node that publishes what it reads now stamps it itself
    assert ros_convert.state_to_msg(s, stamp=Time(sec=7)).header.stamp.sec == 7
    assert ros_convert.state_to_msg(WorldState([0, 0, 0], [1, 0, 0, 0], 0.08)).header.stamp.sec == 0
    pick = SkillCall('pick', 'rod_0', [0.5, 0.1, 0.01, 0.0])
    req = _round_trip(PredictTransitions.Request,
                      ros_convert.fill_predict_request(PredictTransitions.Request(), [s], [pick], 'rod_in_box'))
    _, batch, _, _ = ros_convert.read_predict_request(req)
    assert batch.state(0).stamp == s.stamp
    res = _round_trip(PredictTransitions.Response, _answer(make_model('analytical_pick_place'), req, PredictTransitions.Response()))
    assert ros_convert.read_predict_response(res)[0].next_state.stamp == s.stamp   # predicted from that observation
    assert s.copy().sim_time == 3.5


class _Fragile(TransitionModel):
    """A per-state model that raises on one particular entry."""
    name = 'fragile'

    def _predict_valid(self, state, call, task):
        if call.params[0] > 0.55:
            raise ZeroDivisionError('boom')
        return state.copy()


class _FragileVectorised(type(make_model('analytical_pick_place'))):
    """The vectorised model, broken on rows whose grasp x is beyond 0.55."""

    def _predict_rows(self, states, calls, task):
        if np.any(calls.params[:, 0] > 0.55):
            raise FloatingPointError('blew up')
        return super()._predict_rows(states, calls, task)

    def _predict_valid(self, state, call, task):   # batches below scalar_below
        if call.params[0] > 0.55:
            raise FloatingPointError('blew up')
        return super()._predict_valid(state, call, task)


@pytest.mark.parametrize('model', [_Fragile(), _FragileVectorised(scalar_below=1), _FragileVectorised(scalar_below=10)],
                         ids=['per_state', 'vectorised', 'vectorised_small_batch'])
def test_a_model_failing_on_one_entry_is_a_model_error_not_a_missing_result(model):
    from mde_interfaces.srv import PredictTransitions

    from mde_core import ros_convert
    s = scene(BOX, [rod(BOX, 'rod_0', 0.50, 0.10, 0.0), rod(BOX, 'rod_1', 0.60, 0.25, 0.0)])
    calls = [call('pick', 'rod_0', 0.50, 0.10, 0.01, 0.0), call('pick', 'rod_1', 0.60, 0.25, 0.009, 0.0),
             call('pick', 'rod_0', 0.5, 0.1, 0.01), call('pick', 'rod_0', 0.52, 0.10, 0.01, 0.0)]
    preds = model.predict([s] * 4, calls, BOX)
    assert len(preds) == 4                                 # one result per input, in order
    assert [p.applicable for p in preds] == [True, False, False, True]
    assert [bool(p.model_error) for p in preds] == [False, True, False, False]
    assert 'boom' in preds[1].model_error or 'blew up' in preds[1].model_error
    assert preds[1].reason == preds[1].model_error and preds[1].cost == math.inf
    assert 'takes 4 params' in preds[2].reason and not preds[2].model_error
    # the service says which entries failed inside the model, beside applicable and reasons
    req = ros_convert.fill_predict_request(PredictTransitions.Request(), [s] * 4, calls, 'rod_in_box')
    res = _answer(model, req, PredictTransitions.Response())
    assert res.success and list(res.model_failed) == [False, True, False, False]
    assert list(res.applicable) == [True, False, False, True] and 'failed inside the model' in res.message
    back = ros_convert.read_predict_response(res)
    assert [bool(p.model_error) for p in back] == [False, True, False, False]


def test_a_non_finite_prediction_is_a_model_error():
    class Diverging(_Fragile):
        def _predict_valid(self, state, call, task):
            out = state.copy()
            out.object('rod_0').position[2] = math.nan
            return out

    s = scene(BOX, [rod(BOX, 'rod_0', 0.50, 0.10, 0.0), rod(BOX, 'rod_1', 0.60, 0.25, 0.0)])
    p = Diverging().predict_one(s, call('pick', 'rod_0', 0.50, 0.10, 0.01, 0.0), BOX)
    assert not p.applicable and 'NaN' in p.model_error
