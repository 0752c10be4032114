"""An outside client's path to a model service: one batch-1 prediction from one's own rclpy node,
written as docs/interfaces.md shows it (bench/outside_client.py), beside the other ways a user
might write it, side by side in one run (round-robin: each round calls every variant once).

Starts the analytical pick-and-place model service (a process of its own, as the stack runs it, on
a ROS domain of its own) and calls it with pick calls from seeded rod_in_box states:

- docs: `outside_client.ModelClient`: packed request (ros_convert helpers, the request reused), the
  client's own SingleThreadedExecutor spinning in a thread of its own, the caller woken by the
  future's done callback (what mde_planner's clients do);
- the same executor spun in the calling thread instead, `spin_once` with one timeout until the
  future is done (no hand-off between threads);
- multi-threaded, packed: the same with a MultiThreadedExecutor (the issue's user);
- multi-threaded, nested: WorldState messages (the contract's nested form) and a MultiThreadedExecutor;
- the client's own SingleThreadedExecutor's `spin_until_future_complete` in the calling thread (what
  the docs' client does, but with rclpy's call, which rebuilds its wait set every call);
- rclpy.spin_until_future_complete(node, future): rclpy's convenience call, which makes an
  executor for every call;
- in process: `model.predict` on the same inputs (what the service's model costs, no ROS).

Each result is checked against the in-process prediction (same applicability, next states within
1e-12). Writes bench/results/outside_client.md and .json.

    eval "$(./mde env)" && python bench/bench_outside_client.py [--calls 300]
"""
from __future__ import annotations

import argparse
import json
import os
import pathlib
import statistics
import sys
import threading
import time
from typing import Any

ROOT = pathlib.Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / 'bench'))
os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')

TARGET_MS = 1.5
MODEL = 'analytical_pick_place'
LABELS = {
    'docs': 'docs: `ModelClient` (packed, its own SingleThreadedExecutor spun in a thread, the caller woken by the future)',
    'caller_spin_once': 'packed, its own SingleThreadedExecutor spun in the calling thread (spin_once, one timeout)',
    'multi_packed': 'multi-threaded, packed (a MultiThreadedExecutor of 2 in a thread, the caller woken by the future)',
    'multi_nested': 'multi-threaded, nested (WorldState messages, a MultiThreadedExecutor of 2 in a thread)',
    'own_spin_until': "packed, its own SingleThreadedExecutor's spin_until_future_complete in the calling thread",
    'rclpy_spin_until': 'packed, rclpy.spin_until_future_complete(node, future) (an executor made every call)',
    'in_process': 'in process: model.predict (no ROS)',
}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--calls', type=int, default=300, help='calls per variant')
    ap.add_argument('--out', default=str(ROOT / 'bench' / 'results'))
    args = ap.parse_args()
    from mdecli.domains import own_domain
    os.environ['ROS_DOMAIN_ID'] = str(own_domain())

    import numpy as np
    import rclpy
    from bench_model_services import seeded_states  # type: ignore[import-not-found]
    from mde_core.ros_runtime import SpinThread
    from mde_interfaces.srv import PredictTransitions
    from mde_models.models import make_model
    from outside_client import ModelClient  # type: ignore[import-not-found]  # bench/, put on the path above
    from rclpy.executors import MultiThreadedExecutor, SingleThreadedExecutor

    from mde_core import ros_convert
    from mdecli.launcher import Launcher, NodeSpec, StackSpec

    task, states, calls = seeded_states(16)
    task_name = task.name
    model = make_model(MODEL)
    pairs = [([s], [c]) for s, c in zip(states, calls)]
    load_start = os.getloadavg()
    t_all = time.time()
    spec = StackSpec('outside_client', [NodeSpec(name=MODEL, package='mde_models', executable='model_service',
                                                 namespace='models', params_file='config/params/models.yaml',
                                                 services=[f'/models/{MODEL}/predict'])], 120.0)
    times: dict[str, list[float]] = {}
    with Launcher(spec, out=lambda _l: None):
        rclpy.init()
        docs = ModelClient(MODEL, node_name='docs_client')
        threads: list[Any] = []

        def spun(name: str, executor: Any) -> Any:
            node = rclpy.create_node(name)
            executor.add_node(node)
            t = SpinThread(executor)
            t.start()
            threads.append((node, executor, t))
            return node.create_client(PredictTransitions, f'/models/{MODEL}/predict')

        caller_node = rclpy.create_node('caller_spin_client')
        caller = caller_node.create_client(PredictTransitions, f'/models/{MODEL}/predict')
        caller_executor = SingleThreadedExecutor()
        caller_executor.add_node(caller_node)
        multi_bg = spun('multi_bg_client', MultiThreadedExecutor(num_threads=2))
        plain_node = rclpy.create_node('plain_client')
        plain = plain_node.create_client(PredictTransitions, f'/models/{MODEL}/predict')
        for c in (docs.client, caller, multi_bg, plain):
            if not c.wait_for_service(timeout_sec=30.0):
                raise RuntimeError('the model service did not come up')
        req_caller = PredictTransitions.Request()

        def caller_spin(st: Any, cl: Any) -> Any:
            future = caller.call_async(ros_convert.fill_predict_request(req_caller, st, cl, task_name))
            deadline = time.monotonic() + 5.0
            while not future.done() and time.monotonic() < deadline:
                caller_executor.spin_once(timeout_sec=0.05)
            return ros_convert.read_predict_response(future.result())
        req_multi = PredictTransitions.Request()

        def woken(client: Any, req: Any) -> Any:
            done = threading.Event()
            future = client.call_async(req)
            future.add_done_callback(lambda _f: done.set())
            if not done.wait(5.0):
                raise TimeoutError('no answer')
            return future.result()

        def nested_request(st: Any, cl: Any) -> Any:
            req = PredictTransitions.Request()
            req.task = task_name
            req.states = [ros_convert.state_to_msg(s) for s in st]
            req.skills = [ros_convert.skill_to_msg(c) for c in cl]
            return req

        def spin_once_more(st: Any, cl: Any) -> Any:
            future = plain.call_async(ros_convert.fill_predict_request(PredictTransitions.Request(), st, cl, task_name))
            rclpy.spin_until_future_complete(plain_node, future, timeout_sec=5.0)
            return ros_convert.read_predict_response(future.result())

        own_node = rclpy.create_node('own_executor_client')
        own = own_node.create_client(PredictTransitions, f'/models/{MODEL}/predict')
        own_executor = SingleThreadedExecutor()
        own_executor.add_node(own_node)
        own.wait_for_service(timeout_sec=30.0)
        req_own = PredictTransitions.Request()

        def spin_own(st: Any, cl: Any) -> Any:
            future = own.call_async(ros_convert.fill_predict_request(req_own, st, cl, task_name))
            own_executor.spin_until_future_complete(future, timeout_sec=5.0)
            return ros_convert.read_predict_response(future.result())

        variants = {
            'docs':
                lambda st, cl: docs.predict(st, cl, task_name),
            'caller_spin_once': caller_spin,
            'multi_packed':
                lambda st, cl: ros_convert.read_predict_response(
                    woken(multi_bg, ros_convert.fill_predict_request(req_multi, st, cl, task_name))),
            'multi_nested':
                lambda st, cl: ros_convert.read_predict_response(woken(multi_bg, nested_request(st, cl))),
            'own_spin_until': spin_own,
            'rclpy_spin_until': spin_once_more,
            'in_process': lambda st, cl: model.predict(st, cl, task_name),
        }
        want = [model.predict(st, cl, task_name)[0] for st, cl in pairs]
        for name, fn in variants.items():   # warm-up, and every variant's answers checked
            for (st, cl), w in zip(pairs, want):
                got = fn(st, cl)[0]
                assert got.applicable == w.applicable, name
                for a, b in zip(got.next_state.objects, w.next_state.objects):
                    assert np.allclose(a.position, b.position, rtol=0, atol=1e-12), name
        times = {k: [] for k in variants}
        for i in range(args.calls):
            st, cl = pairs[i % len(pairs)]
            names = list(variants)
            k = i % len(names)
            for name in names[k:] + names[:k]:   # the order turned each round
                t0 = time.perf_counter()
                variants[name](st, cl)
                times[name].append(time.perf_counter() - t0)
        docs.close()
        for node, executor, t in threads:
            from mde_core.ros_runtime import close_node
            close_node(node, executor, t)
        plain_node.destroy_node()
        caller_executor.shutdown()
        caller_node.destroy_node()
        own_executor.shutdown()
        own_node.destroy_node()
        rclpy.try_shutdown()
    load_end = os.getloadavg()
    rows = {k: {'median_ms': 1e3 * statistics.median(v), 'p90_ms': 1e3 * float(np.percentile(v, 90)),
                'fastest_ms': 1e3 * min(v), 'n': len(v)} for k, v in times.items()}
    meta = {'date': time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime()), 'calls': args.calls, 'model': MODEL,
            'load_start': load_start, 'load_end': load_end, 'wall_s': time.time() - t_all,
            'command': f'python bench/bench_outside_client.py --calls {args.calls}', 'target_ms': TARGET_MS}
    out = pathlib.Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / 'outside_client.json').write_text(json.dumps({'meta': meta, 'rows': rows}, indent=1))
    docs_ms = rows['docs']['median_ms']
    lines = ['# An outside client: one batch-1 prediction from a node of its own', '',
             f'{meta["date"]}, {os.cpu_count()} cores, whatever else runs beside recorded by the load (noise that falls on every '
             f'variant alike, round-robin, not removed); load average (1, 5, 15 min) '
             f'{load_start[0]:.2f} {load_start[1]:.2f} {load_start[2]:.2f} at the start and {load_end[0]:.2f} '
             f'{load_end[1]:.2f} {load_end[2]:.2f} at the end. `/models/{MODEL}/predict` served by the stack\'s '
             f'model service node (its own process, SingleThreadedExecutor), one pick call from seeded rod_in_box '
             f'states a request, {args.calls} calls a variant, round-robin with the order turned each round, every '
             f'answer checked against the in-process prediction first. The run took {meta["wall_s"]:.0f} s.',
             f'Reproduce: `eval "$(./mde env)" && {meta["command"]}`', '',
             'Per call, conversions both ways included (ms):', '',
             '| variant | id in outside_client.json | median | p90 | fastest | vs docs (medians) |',
             '|---|---|---:|---:|---:|---:|']
    for name, r in rows.items():
        lines.append(f"| {LABELS[name]} | `{name}` | {r['median_ms']:.2f} | {r['p90_ms']:.2f} | {r['fastest_ms']:.2f} | "
                     f"{r['median_ms'] / docs_ms:.2f}x |")
    verdict = 'met' if docs_ms <= TARGET_MS else f'not met, by {docs_ms - TARGET_MS:.2f} ms ({docs_ms / TARGET_MS:.2f}x)'
    lines += ['', f'Target: batch-1 call from a client written as the docs show, median <= {TARGET_MS} ms: '
              f'**{verdict}** ({docs_ms:.2f} ms).']
    text = '\n'.join(lines) + '\n'
    (out / 'outside_client.md').write_text(text)
    print(text)
    return 0


if __name__ == '__main__':
    sys.exit(main())
