"""The model service nodes, started as separate processes: batched predictions cross DDS, bad
requests get success false or applicable false with a message, and the node keeps serving."""
import math

import pytest
from mde_core.ros_runtime import wait_until_service_answers
from panda_bridge.client import result_of as wait

from mdecli.launcher import NodeSpec

pytestmark = pytest.mark.graph

MODELS = ['analytical_pick_place', 'analytical_drawer']


@pytest.fixture
def services(launch, ros_node):
    from mde_interfaces.srv import PredictTransitions
    launch([NodeSpec(name=m, package='mde_models', executable='model_service', namespace='models',
                     services=[f'/models/{m}/predict']) for m in MODELS])
    clients = {m: ros_node.create_client(PredictTransitions, f'/models/{m}/predict') for m in MODELS}
    for c in clients.values():
        assert wait_until_service_answers(c, PredictTransitions.Request(), 30.0)
    return clients


def request(states, calls):
    from mde_interfaces.srv import PredictTransitions

    from mde_core import ros_convert
    req = PredictTransitions.Request()
    req.states = [ros_convert.state_to_msg(s) for s in states]
    req.skills = [ros_convert.skill_to_msg(c) for c in calls]
    return req


def test_batched_predictions_match_the_model_in_process(services):
    from helpers import rod, scene
    from mde_core.tasks import load_task
    from mde_models.models import make_model

    from mde_core import ros_convert, skills

    task = load_task('rod_in_box')
    state = scene(task, [rod(task, 'rod_0', 0.50, 0.10, 0.3), rod(task, 'rod_1', 0.45, 0.18, -0.4)])
    calls = skills.pick_calls(state, 'rod_0') + skills.pick_calls(state, 'rod_1')
    res = wait(services['analytical_pick_place'].call_async(request([state] * len(calls), calls)))
    assert res.success, res.message
    assert len(res.next_states) == len(calls) == len(res.costs) == len(res.applicable) == 10
    expected = make_model('analytical_pick_place').predict([state] * len(calls), calls, task)
    for msg, cost, ok, exp in zip(res.next_states, res.costs, res.applicable, expected):
        got = ros_convert.state_from_msg(msg)
        assert ok == exp.applicable and cost == pytest.approx(exp.cost)
        for o, e in zip(got.objects, exp.next_state.objects):
            assert o.position == pytest.approx(e.position, abs=1e-9)
    # the picked rod left the table with the gripper
    assert ros_convert.state_from_msg(res.next_states[0]).object('rod_0').position[2] > 0.1


def test_bad_requests_are_answered_and_the_service_keeps_serving(services):
    from helpers import rod, scene
    from mde_core.tasks import load_task
    from mde_core.world import SkillCall

    task = load_task('rod_in_box')
    state = scene(task, [rod(task, 'rod_0', 0.50, 0.10, 0.0), rod(task, 'rod_1', 0.45, 0.18, 0.0)])
    client = services['analytical_pick_place']

    res = wait(client.call_async(request([state, state], [SkillCall('pick', 'rod_0', [0.5, 0.1, 0.01, 0.0])])))
    assert not res.success and '2 states but 1 skills' in res.message

    bad = [SkillCall('push', 'rod_0', [0.5, 0.1, 0.01, 0.0]),
           SkillCall('pick', 'rod_9', [0.5, 0.1, 0.01, 0.0]),
           SkillCall('pick', 'rod_0', [0.5, math.nan, 0.01, 0.0]),
           SkillCall('pick', 'rod_0', [0.5, 0.1, 0.01]),
           SkillCall('pick', 'rod_0', [0.5, 0.1, math.inf, 0.0]),
           SkillCall('pick', 'rod_0', [0.5, 0.1, 0.01, 0.0])]
    res = wait(client.call_async(request([state] * len(bad), bad)))
    assert res.success
    assert list(res.applicable) == [False, False, False, False, False, True]
    reasons = list(res.reasons)
    assert "unknown skill 'push'" in reasons[0]
    assert "unknown target 'rod_9'" in reasons[1]
    assert 'NaN or infinite' in reasons[2] and 'y' in reasons[2]
    assert 'takes 4 params' in reasons[3]
    assert 'NaN or infinite' in reasons[4]

    broken = state.copy()
    broken.ee_position[0] = math.nan
    res = wait(client.call_async(request([broken], [bad[-1]])))
    assert res.success and not res.applicable[0] and 'NaN' in res.reasons[0]

    res = wait(services['analytical_drawer'].call_async(request([state], [bad[-1]])))
    assert res.success and res.applicable[0]


def test_packed_requests_with_a_task_give_what_the_nested_ones_give(services):
    """The planner's form (packed, task named) and the contract's (nested) through the same node."""
    from helpers import rod, scene
    from mde_core.tasks import load_task
    from mde_core.world import SkillCall
    from mde_interfaces.srv import PredictTransitions

    from mde_core import ros_convert, skills

    task = load_task('rod_in_drawer')
    state = scene(task, [rod(task, 'rod_0', 0.50, 0.10, 0.3), rod(task, 'rod_1', 0.45, 0.18, -0.4)], opening=0.03)
    calls = skills.pick_calls(state, 'rod_0') + skills.drawer_calls(state, task) + \
        [SkillCall('pick', 'rod_0', [0.5, 0.1, 0.01])]
    for name, client in services.items():
        req = ros_convert.fill_predict_request(PredictTransitions.Request(), [state] * len(calls), calls, 'rod_in_drawer')
        packed = ros_convert.read_predict_response(wait(client.call_async(req)))
        nested_res = wait(client.call_async(request([state] * len(calls), calls)))
        nested = ros_convert.read_predict_response(nested_res)
        assert len(packed) == len(nested) == len(calls)
        assert [p.applicable for p in packed] == [p.applicable for p in nested] == [True] * 8 + [False]
        assert list(nested_res.model_failed) == [False] * len(calls)
        for a, b in zip(packed, nested):
            assert a.cost == pytest.approx(b.cost, abs=1e-12) and a.reason == b.reason
            for oa, ob in zip(a.next_state.objects, b.next_state.objects):
                assert oa.position == pytest.approx(ob.position, abs=1e-12)
        if name == 'analytical_drawer':
            assert packed[5].next_state.object('drawer').joint_position > 0.15   # a pull at the handle opened it

    bad = ros_convert.fill_predict_request(PredictTransitions.Request(), [state], calls[:1], 'rod_in_cupboard')
    res = wait(services['analytical_pick_place'].call_async(bad))
    assert not res.success and "unknown task 'rod_in_cupboard'" in res.message
    short = ros_convert.fill_predict_request(PredictTransitions.Request(), [state], calls[:1], 'rod_in_drawer')
    short.packed_states = short.packed_states[:-2]
    res = wait(services['analytical_pick_place'].call_async(short))
    assert not res.success and 'packed states hold' in res.message
    res = wait(services['analytical_pick_place'].call_async(req))     # and it keeps serving
    assert res.success and len(res.costs) == len(calls)



def test_the_simulator_service_spreads_a_batch_over_workers_and_stops_cleanly(launch, ros_node):
    from helpers import rod, scene
    from mde_core.tasks import load_task
    from mde_interfaces.srv import PredictTransitions
    from mde_models.models import make_model

    from mde_core import ros_convert, skills

    graph = launch([NodeSpec(name='simulator', package='mde_models', executable='model_service', namespace='models',
                             parameters={'workers': 2}, services=['/models/simulator/predict'])])
    client = ros_node.create_client(PredictTransitions, '/models/simulator/predict')
    assert wait_until_service_answers(client, PredictTransitions.Request(), 30.0)
    task = load_task('rod_in_box')
    state = scene(task, [rod(task, 'rod_0', 0.50, 0.10, 0.3), rod(task, 'rod_1', 0.45, 0.25, -0.4)])
    calls = skills.pick_calls(state, 'rod_0', n=3) + skills.pick_calls(state, 'rod_1', n=1)
    req = ros_convert.fill_predict_request(PredictTransitions.Request(), [state] * 4, calls, 'rod_in_box')
    got = ros_convert.read_predict_response(wait(client.call_async(req), 120.0))
    want = make_model('simulator', workers=1).predict([state] * 4, calls, task)
    assert [p.applicable for p in got] == [p.applicable for p in want] == [True] * 4
    for a, b in zip(got, want):
        for oa, ob in zip(a.next_state.objects, b.next_state.objects):
            assert oa.position == pytest.approx(ob.position, abs=1e-9)
    graph.stop()
    assert not [line for line in graph.lines if 'Traceback' in line or 'Error' in line], graph.lines[-20:]


def test_model_options_come_from_the_stack_s_parameter_file(launch, ros_node, tmp_path):
    """config/params/models.yaml reaches the model: an option set in a node's parameter file
    changes its predictions exactly as make_model(**options) does."""
    from helpers import rod, scene
    from mde_core.tasks import load_task
    from mde_interfaces.srv import PredictTransitions
    from mde_models.models import make_model

    from mde_core import ros_convert, skills

    params = tmp_path / 'models.yaml'
    params.write_text('/**:\n  ros__parameters:\n    workers: 1\n    timestep: 0.004\n    close_time: 0.3\n')
    launch([NodeSpec(name='simulator', package='mde_models', executable='model_service', namespace='models',
                     params_file=str(params), services=['/models/simulator/predict'])])
    client = ros_node.create_client(PredictTransitions, '/models/simulator/predict')
    assert wait_until_service_answers(client, PredictTransitions.Request(), 30.0)
    task = load_task('rod_in_box')
    state = scene(task, [rod(task, 'rod_0', 0.50, 0.10, 0.3), rod(task, 'rod_1', 0.45, 0.25, -0.4)])
    calls = skills.pick_calls(state, 'rod_0', n=1)
    req = ros_convert.fill_predict_request(PredictTransitions.Request(), [state], calls, 'rod_in_box')
    got = ros_convert.read_predict_response(wait(client.call_async(req), 120.0))[0]
    want = make_model('simulator', workers=1, timestep=0.004, close_time=0.3).predict([state], calls, task)[0]
    default = make_model('simulator', workers=1).predict([state], calls, task)[0]
    assert got.applicable and want.applicable
    held = [o for o in want.next_state.objects if o.name == 'rod_0'][0].position
    other = [o for o in default.next_state.objects if o.name == 'rod_0'][0].position
    assert [o for o in got.next_state.objects if o.name == 'rod_0'][0].position == pytest.approx(held, abs=1e-9)
    assert max(abs(a - b) for a, b in zip(held, other)) > 1e-6   # the options did change the physics
