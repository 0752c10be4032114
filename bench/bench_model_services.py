"""Time per prediction through the model services against in process, batch sizes 1, 8, 64.

Starts the service nodes (separate processes, DDS on this machine), sends batched
PredictTransitions requests of pick calls from seeded rod_in_box states, and compares, side by side
in one run (interleaved: each repeat runs every variant once):
- in process: `model.predict(states, calls, task)` (WorldState lists in and out);
- nested: the contract's WorldState[] form through the service, with the client this benchmark
  used before (a MultiThreadedExecutor spinning in a thread, the caller polling the future);
- packed: the planner's form (ros_convert.fill_predict_request / read_predict_response, a
  reused request object) with a SingleThreadedExecutor in a thread and the caller woken by the
  future's done callback; overhead = packed - in process;
- round trips at batch 1 with each client variant and with a single- and a multi-threaded
  executor in the service node;
- the simulator service spread over worker processes (default: one per core) against serial.
The figures of the previous implementation (bench/results/model_services.md of 2026-12-13) are
printed beside them. Writes bench/results/model_services.md.

    eval "$(./mde env)" && python bench/bench_model_services.py [--repeats N]
"""
from __future__ import annotations

import argparse
import datetime
import os
import pathlib
import statistics
import sys
import threading
import time

ROOT = pathlib.Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
os.environ.setdefault('ROS_DOMAIN_ID', str(60 + os.getpid() % 30))
os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')

import numpy as np  # noqa: E402

from mdecli.launcher import Launcher, NodeSpec, StackSpec  # noqa: E402

BATCHES = (1, 8, 64)
# bench/results/model_services.md before the fast path (2026-12-13, same machine, same inputs):
# (model, batch) -> (service ms/prediction, overhead ms/call), nested WorldState[] requests
BEFORE = {
    ('analytical_pick_place', 1): (5.590, 5.33), ('analytical_pick_place', 8): (0.833, 5.58),
    ('analytical_pick_place', 64): (0.601, 30.27), ('analytical_drawer', 1): (5.608, 5.52),
    ('analytical_drawer', 8): (1.515, 11.03), ('analytical_drawer', 64): (0.759, 38.95),
    ('simulator', 1): (10.883, 6.81), ('simulator', 8): (6.362, 12.30), ('simulator', 64): (5.758, 55.87),
}


def seeded_states(n: int, task_name: str = 'rod_in_box'):
    from mde_core.geometry import quat_from_yaw
    from mde_core.tasks import load_task, sample_rod_layout
    from mde_core.world import ObjectState, WorldState

    from mde_core import skills
    task = load_task(task_name)
    rng = np.random.default_rng(0)
    states, calls = [], []
    while len(states) < n:
        layout = sample_rod_layout(task, rng)
        rods = [ObjectState(spec.name, 'rod', [x, y, spec.size[2] / 2], quat_from_yaw(yaw), spec.size)
                for spec, (x, y, yaw) in zip(task.rods, layout)]
        extra = [task.box_object()] if task.box is not None else [task.drawer_object(0.02)]
        s = WorldState([0.4, 0.0, 0.3], [0, 1, 0, 0], 0.08, rods + extra)
        for c in skills.pick_calls(s, 'rod_0') + skills.pick_calls(s, 'rod_1'):
            states.append(s)
            calls.append(c)
    return task, states[:n], calls[:n]


def timed(fn, repeats: int) -> list[float]:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return times


def interleaved(fns: dict, repeats: int) -> dict[str, list[float]]:
    """Each function timed `repeats` times, round-robin: a burst of load from the machine's other
    users falls on all of them alike, so their ratios hold better than their absolute values."""
    out: dict[str, list[float]] = {k: [] for k in fns}
    for _ in range(repeats):
        for k, fn in fns.items():
            t0 = time.perf_counter()
            fn()
            out[k].append(time.perf_counter() - t0)
    return out


def median(times: list[float]) -> float:
    return statistics.median(times)


def p90(times: list[float]) -> float:
    return float(np.percentile(times, 90))


class Spun:
    """An rclpy node of this process spun by an executor in a background thread."""

    def __init__(self, context, name: str, executor: str) -> None:
        import rclpy
        from mde_core.ros_runtime import SpinThread
        from rclpy.executors import MultiThreadedExecutor, SingleThreadedExecutor
        self.node = rclpy.create_node(name, context=context)
        self.executor = (MultiThreadedExecutor(num_threads=2, context=context) if executor == 'multi'
                         else SingleThreadedExecutor(context=context))
        self.executor.add_node(self.node)
        self.thread = SpinThread(self.executor)
        self.thread.start()

    def close(self) -> None:
        from mde_core.ros_runtime import close_node
        close_node(self.node, self.executor, self.thread)


def call_polling(client, req, timeout: float = 120.0):
    """The caller sleeps in 5 ms steps until the future is done (panda_bridge.client.wait_future)."""
    from panda_bridge.client import wait_future
    return wait_future(client.call_async(req), timeout)


def call_event(client, req, timeout: float = 120.0):
    """The caller is woken by the future's done callback."""
    done = threading.Event()
    future = client.call_async(req)
    future.add_done_callback(lambda _f: done.set())
    if not done.wait(timeout):
        raise TimeoutError('no answer')
    return future.result()


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--models', nargs='+', default=['analytical_pick_place', 'analytical_drawer', 'simulator'])
    ap.add_argument('--repeats', type=int, default=21)
    ap.add_argument('--sim-repeats', type=int, default=15)
    ap.add_argument('--out', default=str(ROOT / 'bench' / 'results' / 'model_services.md'))
    args = ap.parse_args()

    import rclpy
    from mde_interfaces.srv import PredictTransitions
    from mde_models.models import make_model
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor

    from mde_core import ros_convert

    def spec(name, model, **params):
        return NodeSpec(name=name, package='mde_models', executable='model_service', namespace='models',
                        parameters={'model': model, **params}, services=[f'/models/{name}/predict'])

    nodes = [spec(m, m) for m in args.models]
    if 'analytical_pick_place' in args.models:
        nodes.append(spec('pick_place_multithreaded', 'analytical_pick_place', executor_threads=2))
    if 'simulator' in args.models:
        nodes.append(spec('simulator_serial', 'simulator', workers=1))
    echo_modes = ('single', 'multi', 'loop')
    nodes += [NodeSpec(name=f'bench_echo_{m}', command=['python', str(ROOT / 'bench' / 'echo_service.py'), m],
                       services=[f'/bench_echo/{m}']) for m in echo_modes]
    task, states, calls = seeded_states(max(BATCHES))
    cores = len(os.sched_getaffinity(0))
    load_before = os.getloadavg()
    rows, trips, sim_rows = [], [], []
    with Launcher(StackSpec('bench', nodes, 120.0), out=lambda line: None):
        ctx = Context()
        rclpy.init(context=ctx)
        old = Spun(ctx, 'bench_old_client', 'multi')       # the client this benchmark used before
        new = Spun(ctx, 'bench_new_client', 'single')
        clients = {}
        try:
            for n in nodes:
                if n.name.startswith('bench_echo'):
                    continue
                for side in (old, new):
                    c = side.node.create_client(PredictTransitions, f'/models/{n.name}/predict')
                    assert c.wait_for_service(timeout_sec=60.0), n.name
                    clients[(n.name, side is new)] = c
            reused = PredictTransitions.Request()

            def packed_call(name, s, c, caller=call_event, client_new=True):
                ros_convert.fill_predict_request(reused, s, c, task.name)
                res = caller(clients[(name, client_new)], reused)
                out = ros_convert.read_predict_response(res)
                assert len(out) == len(s) and all(p.applicable for p in out), name
                return out

            def nested_call(name, s, c):
                req = PredictTransitions.Request()
                req.states = [ros_convert.state_to_msg(x) for x in s]
                req.skills = [ros_convert.skill_to_msg(x) for x in c]
                res = call_polling(clients[(name, False)], req)
                assert res is not None and res.success, name
                return [ros_convert.state_from_msg(x) for x in res.next_states]

            for m in args.models:
                model = make_model(m)   # the simulator as its service runs it: over every core
                reps = args.repeats if m != 'simulator' else args.sim_repeats
                for b in BATCHES:
                    s, c = states[:b], calls[:b]
                    # the same answers both ways (and as in process)
                    want = model.predict(s, c, task)
                    got = packed_call(m, s, c)
                    assert all(np.allclose(g.next_state.object('rod_0').position, w.next_state.object('rod_0').position,
                                           atol=1e-9) for g, w in zip(got, want))
                    nested_call(m, s, c)
                    got = interleaved({'in_proc': lambda: model.predict(s, c, task), 'nested': lambda: nested_call(m, s, c),
                                       'packed': lambda: packed_call(m, s, c)}, reps)
                    in_proc, nested, packed = (median(got[k]) for k in ('in_proc', 'nested', 'packed'))
                    fast_overhead = min(got['packed']) - min(got['in_proc'])   # the least disturbed repeats
                    rows.append((m, b, in_proc / b * 1e3, nested / b * 1e3, packed / b * 1e3, (packed - in_proc) * 1e3,
                                 (packed - in_proc) / b * 1e3, fast_overhead * 1e3, fast_overhead / b * 1e3))
                    print(f'{m:22s} batch {b:3d}: in process {in_proc / b * 1e3:7.3f} ms/pred, nested {nested / b * 1e3:7.3f}, '
                          f'packed {packed / b * 1e3:7.3f} ms/pred, packed overhead {(packed - in_proc) * 1e3:6.2f} ms/call',
                          flush=True)
                model.close()

            if 'analytical_pick_place' in args.models:
                s, c = states[:1], calls[:1]
                reps = max(args.repeats, 41)
                model = make_model('analytical_pick_place')
                empty = PredictTransitions.Request()
                variants = {'in process (no service)': lambda: model.predict(s, c, task)}
                for mode, what in (('single', 'SingleThreadedExecutor'), ('multi', 'MultiThreadedExecutor (2 threads)'),
                                   ('loop', 'a dedicated wait loop (bench/echo_service.py)')):
                    echo = new.node.create_client(PredictTransitions, f'/bench_echo/{mode}')
                    assert echo.wait_for_service(timeout_sec=30.0)
                    variants[f'empty request to an empty service on {what}: the bare round trip'] = \
                        (lambda e: lambda: call_event(e, empty))(echo)
                # spin_until_future_complete in the calling thread: no executor thread at all
                own = rclpy.create_node('bench_own_thread', context=ctx)
                own_client = own.create_client(PredictTransitions, '/models/analytical_pick_place/predict')
                assert own_client.wait_for_service(timeout_sec=30.0)
                ex = SingleThreadedExecutor(context=ctx)
                ex.add_node(own)

                def in_caller_thread():
                    ros_convert.fill_predict_request(reused, s, c, task.name)
                    f = own_client.call_async(reused)
                    ex.spin_until_future_complete(f, timeout_sec=30.0)
                    assert len(ros_convert.read_predict_response(f.result())) == 1

                variants.update({
                    'nested form, old client (multi-threaded executor, polling caller)':
                        lambda: nested_call('analytical_pick_place', s, c),
                    'packed, old client (multi-threaded executor, polling caller)':
                        lambda: packed_call('analytical_pick_place', s, c, call_polling, False),
                    'packed, multi-threaded client executor, caller woken by the future':
                        lambda: packed_call('analytical_pick_place', s, c, call_event, False),
                    'packed, single-threaded client executor, caller woken by the future (the default)':
                        lambda: packed_call('analytical_pick_place', s, c),
                    'packed, as the default, service node on a multi-threaded executor (2 threads)':
                        lambda: packed_call('pick_place_multithreaded', s, c),
                    'packed, spin_until_future_complete in the calling thread': in_caller_thread,
                    'packed, as the default, a new request object per call':
                        lambda: ros_convert.read_predict_response(call_event(
                            clients[('analytical_pick_place', True)],
                            ros_convert.fill_predict_request(PredictTransitions.Request(), s, c, task.name))),
                })
                for f in variants.values():
                    f()   # warm every connection
                trips = list(interleaved(variants, reps).items())
                ex.shutdown()
                own.destroy_node()
                for what, tt in trips:
                    print(f'round trip batch 1: {what}: median {median(tt) * 1e3:.2f} ms, p90 {p90(tt) * 1e3:.2f} ms', flush=True)

            if 'simulator' in args.models:
                for b in BATCHES:
                    s, c = states[:b], calls[:b]
                    got = interleaved({'serial': lambda: packed_call('simulator_serial', s, c),
                                       'spread': lambda: packed_call('simulator', s, c)}, args.sim_repeats)
                    serial, spread = median(got['serial']), median(got['spread'])
                    sim_rows.append((b, serial / b * 1e3, spread / b * 1e3, serial / spread, min(got['serial']) / min(got['spread'])))
                    print(f'simulator service batch {b:3d}: serial {serial / b * 1e3:.3f} ms/pred, '
                          f'{cores} processes {spread / b * 1e3:.3f} ms/pred, {serial / spread:.2f}x', flush=True)
        finally:
            old.close()
            new.close()
            rclpy.shutdown(context=ctx)
    load_after = os.getloadavg()

    lines = ['# Model services: time per prediction, in process vs. through the service', '',
             f'{datetime.datetime.now(datetime.UTC):%Y-%m-%d %H:%M} UTC, {cores} cores, median of {args.repeats} calls '
             f'({args.sim_repeats} for the simulator); pick calls from seeded rod_in_box states. '
             f'Load average before / after the run: {load_before[0]:.1f} / {load_after[0]:.1f}: the machine is shared '
             'with other agents\' builds and tests, so figures are noisy (the ratios within this run are what to read).',
             'Reproduce: `eval "$(./mde env)" && python bench/bench_model_services.py`', '',
             '- in process: `model.predict` on WorldState lists; nested: WorldState[] requests with the old client '
             '(multi-threaded executor, caller polling every 5 ms); packed: `ros_convert.fill_predict_request` / '
             '`read_predict_response` (conversions included), single-threaded client executor, caller woken by the '
             'future; overhead = packed - in process (medians; "fastest repeats": the least disturbed repeat of each). '
             '"before": the same benchmark on the previous implementation '
             '(nested requests, multi-threaded service node, scalar models), 2026-12-13.', '',
             '| model | batch | in process (ms/pred) | nested (ms/pred) | packed (ms/pred) | packed overhead (ms/call) | '
             'packed overhead (ms/pred) | fastest repeats: overhead (ms/call) | (ms/pred) | before: service (ms/pred) | '
             'before: overhead (ms/call) |',
             '|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|']
    for m, b, a, nst, pk, o, op, fo, fop in rows:
        bs, bo = BEFORE.get((m, b), (float('nan'), float('nan')))
        lines.append(f'| {m} | {b} | {a:.3f} | {nst:.3f} | {pk:.3f} | {o:.2f} | {op:.3f} | {fo:.2f} | {fop:.3f} | {bs:.3f} | {bo:.2f} |')
    if trips:
        lines += ['', '## One round trip at batch 1 (analytical_pick_place): what the executors and the caller add', '',
                  '| variant | median (ms) | p90 (ms) | fastest (ms) |', '|---|---:|---:|---:|']
        lines += [f'| {what} | {median(t) * 1e3:.2f} | {p90(t) * 1e3:.2f} | {min(t) * 1e3:.2f} |' for what, t in trips]
    if sim_rows:
        lines += ['', f'## The simulator service: a batch over {cores} processes against serial (packed requests)', '',
                  '| batch | serial (ms/pred) | spread (ms/pred) | speed-up (medians) | speed-up (fastest repeats) |',
                  '|---:|---:|---:|---:|---:|']
        lines += [f'| {b} | {s:.3f} | {p:.3f} | {r:.2f}x | {fr:.2f}x |' for b, s, p, r, fr in sim_rows]
    out = pathlib.Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text('\n'.join(lines) + '\n')
    print(f'wrote {out}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
