"""Ten clients call one model service at once, each with its own scene: every one gets the
answer to its own request (no mixed-up replies, none lost), for an analytical model and for the
simulator, whose service owns a single MuJoCo data buffer."""
import threading

import numpy as np
import pytest

from mdecli.launcher import NodeSpec

pytestmark = pytest.mark.graph

CLIENTS = 10


def _scenes(n):
    from mde_core.tasks import load_task

    from mde_core import skills
    task = load_task('rod_in_box')
    out = []
    for i in range(n):
        state = task.start_state(np.random.default_rng(100 + i))
        calls = skills.pick_calls(state, 'rod_0', n=3) + skills.pick_calls(state, 'rod_1', n=2)
        out.append((state, calls))
    return task, out


@pytest.mark.parametrize('model', ['analytical_pick_place', 'simulator'])
def test_ten_clients_at_once_each_get_their_own_answer(launch, model):
    import rclpy
    from mde_core.ros_runtime import SpinThread, close_node
    from mde_interfaces.srv import PredictTransitions
    from mde_models.models import make_model
    from panda_bridge.client import result_of
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor

    from mde_core import ros_convert

    launch([NodeSpec(name=model, package='mde_models', executable='model_service', namespace='models',
                     params_file='config/params/models.yaml', services=[f'/models/{model}/predict'])])
    task, scenes = _scenes(CLIENTS)
    expected = [make_model(model).predict([s] * len(c), c, task) for s, c in scenes]

    # ten clients, each its own context (its own DDS participant), node and executor
    clients = []
    for i in range(CLIENTS):
        ctx = Context()
        rclpy.init(context=ctx, args=['--ros-args', '--log-level', 'warn'])
        node = rclpy.create_node(f'load_client_{i}', context=ctx)
        ex = SingleThreadedExecutor(context=ctx)
        ex.add_node(node)
        spin = SpinThread(ex)
        spin.start()
        cli = node.create_client(PredictTransitions, f'/models/{model}/predict')
        clients.append((ctx, node, ex, spin, cli))
    try:
        for *_, cli in clients:
            assert cli.wait_for_service(timeout_sec=20.0)
        start = threading.Barrier(CLIENTS)
        answers = [None] * CLIENTS
        errors = []

        def call(i):
            state, calls = scenes[i]
            req = PredictTransitions.Request()
            req.states = [ros_convert.state_to_msg(state)] * len(calls)
            req.skills = [ros_convert.skill_to_msg(c) for c in calls]
            start.wait()
            try:
                answers[i] = result_of(clients[i][4].call_async(req), timeout=60.0)
            except Exception as exc:   # a lost reply shows as a timeout
                errors.append(f'client {i}: {exc!r}')
        threads = [threading.Thread(target=call, args=(i,)) for i in range(CLIENTS)]
        for t in threads:
            t.start()
        for t in threads:
            t.join(timeout=90)
        assert not errors, errors
        for i, (res, exp) in enumerate(zip(answers, expected)):
            assert res.success, res.message
            assert len(res.next_states) == len(exp)
            for msg, cost, ok, e in zip(res.next_states, res.costs, res.applicable, exp):
                got = ros_convert.state_from_msg(msg)
                assert ok == e.applicable and cost == pytest.approx(e.cost), f'client {i}'
                for o, eo in zip(got.objects, e.next_state.objects):
                    assert o.name == eo.name
                    assert o.position == pytest.approx(eo.position, abs=1e-6), f'client {i}: {o.name}'
        # the scenes differ, so a reply meant for another client could not have passed
        assert len({tuple(np.round(scenes[i][0].object('rod_0').position, 4)) for i in range(CLIENTS)}) == CLIENTS
    finally:
        for ctx, node, ex, spin, _ in clients:
            close_node(node, ex, spin, context=ctx)
