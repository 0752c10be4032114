"""One client of a model service in a process of its own, for test_concurrent_clients.

`python _predict_client.py MODEL INDEX`: builds scene INDEX's request (the test's scenes), waits
until the service answers this client (a first reply to a new client can be dropped: a request of
no transitions is resent until one answers), prints `ready`, sends the scene's request when a line
comes on stdin, and prints the answer as one JSON line. It leaves with os._exit: the process's end
takes its DDS participant off the domain, with no participant destroyed in process."""
import json
import os
import sys
import time


def main() -> None:
    model, index = sys.argv[1], int(sys.argv[2])
    sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
    import rclpy
    from mde_core.ros_runtime import SpinThread
    from mde_interfaces.srv import PredictTransitions
    from panda_bridge.client import wait_future
    from rclpy.executors import SingleThreadedExecutor
    from test_concurrent_clients import CLIENTS, scenes

    from mde_core import ros_convert
    _, all_scenes = scenes(CLIENTS)
    state, calls = all_scenes[index]
    rclpy.init(args=['--ros-args', '--log-level', 'warn'])
    node = rclpy.create_node(f'load_client_{index}')
    ex = SingleThreadedExecutor()
    ex.add_node(node)
    SpinThread(ex).start()
    cli = node.create_client(PredictTransitions, f'/models/{model}/predict')
    if not cli.wait_for_service(timeout_sec=30.0):
        print(json.dumps({'error': 'no service in 30 s'}), flush=True)
        os._exit(1)
    deadline = time.monotonic() + 30.0
    while wait_future(cli.call_async(PredictTransitions.Request(task='rod_in_box')), 0.5) is None:
        if time.monotonic() > deadline:
            print(json.dumps({'error': 'the service never answered this client'}), flush=True)
            os._exit(1)
    print('ready', flush=True)
    sys.stdin.readline()
    req = PredictTransitions.Request()
    req.states = [ros_convert.state_to_msg(state)] * len(calls)
    req.skills = [ros_convert.skill_to_msg(c) for c in calls]
    res = wait_future(cli.call_async(req), 60.0)
    if res is None:
        print(json.dumps({'error': 'no answer in 60 s'}), flush=True)
        os._exit(1)
    out = {'success': bool(res.success), 'message': res.message,
           'costs': [float(c) for c in res.costs], 'applicable': [bool(a) for a in res.applicable],
           'next_states': [[[o.name, [float(v) for v in o.position]] for o in ros_convert.state_from_msg(m).objects]
                           for m in res.next_states]}
    print(json.dumps(out), flush=True)
    os._exit(0)


if __name__ == '__main__':
    main()
