"""Time per prediction through the model services against in process, batch sizes 1, 8, 64.

Starts one service node per model (separate processes, DDS on this machine), sends batched
PredictTransitions requests of pick calls from seeded rod_in_box states, and compares with the
same model called in this process, side by side in one run. Writes bench/results/model_services.md.

    ./mde env > /dev/null; eval "$(./mde env)"; python bench/bench_model_services.py [--repeats N]
"""
from __future__ import annotations

import argparse
import datetime
import os
import pathlib
import statistics
import sys
import time

ROOT = pathlib.Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
os.environ.setdefault('ROS_DOMAIN_ID', str(60 + os.getpid() % 30))
os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')

import numpy as np  # noqa: E402

from mdecli.launcher import Launcher, NodeSpec, StackSpec  # noqa: E402

BATCHES = (1, 8, 64)


def seeded_states(n: int, task_name: str = 'rod_in_box'):
    from mde_models import skills
    from mde_models.tasks import load_task, sample_rod_layout
    from mde_models.world import ObjectState, WorldState, quat_from_yaw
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


def timed(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--models', nargs='+', default=['analytical_pick_place', 'analytical_drawer', 'simulator'])
    ap.add_argument('--repeats', type=int, default=21)
    ap.add_argument('--out', default=str(ROOT / 'bench' / 'results' / 'model_services.md'))
    args = ap.parse_args()

    import rclpy
    from mde_interfaces.srv import PredictTransitions
    from mde_models import ros_convert
    from mde_models.models import make_model
    from panda_bridge.client import wait_future

    stack = StackSpec('bench', [NodeSpec(name=m, package='mde_models', executable='model_service', namespace='models',
                                         services=[f'/models/{m}/predict']) for m in args.models])
    task, states, calls = seeded_states(max(BATCHES))
    rows = []
    with Launcher(stack, out=lambda line: None):
        rclpy.init()
        node = rclpy.create_node('bench_model_services')
        from rclpy.executors import MultiThreadedExecutor
        import threading
        ex = MultiThreadedExecutor(num_threads=2)
        ex.add_node(node)
        threading.Thread(target=ex.spin, daemon=True).start()
        try:
            for m in args.models:
                model = make_model(m)
                client = node.create_client(PredictTransitions, f'/models/{m}/predict')
                assert client.wait_for_service(timeout_sec=30.0), m
                for b in BATCHES:
                    s, c = states[:b], calls[:b]

                    def via_service():
                        req = PredictTransitions.Request()
                        req.states = [ros_convert.state_to_msg(x) for x in s]
                        req.skills = [ros_convert.skill_to_msg(x) for x in c]
                        res = wait_future(client.call_async(req), 120.0)
                        assert res is not None and res.success, m
                        return [ros_convert.state_from_msg(x) for x in res.next_states]

                    in_proc = timed(lambda: model.predict(s, c, task), args.repeats)
                    via_service()  # warm the connection
                    svc = timed(via_service, args.repeats)
                    rows.append((m, b, in_proc / b * 1e3, svc / b * 1e3, (svc - in_proc) * 1e3, svc / max(in_proc, 1e-9)))
                    print(f'{m:24s} batch {b:3d}: in process {in_proc / b * 1e3:8.3f} ms/prediction, '
                          f'service {svc / b * 1e3:8.3f} ms/prediction, overhead {(svc - in_proc) * 1e3:7.2f} ms/call',
                          flush=True)
        finally:
            ex.shutdown()
            node.destroy_node()
            rclpy.shutdown()

    lines = [f'# Model services: time per prediction, in process vs. through the service',
             '', f'{datetime.date.today().isoformat()}, 2 cores, median of {args.repeats} calls; pick calls from seeded '
             'rod_in_box states; service = request conversion + DDS round trip + prediction + response conversion.',
             f'Reproduce: `eval "$(./mde env)" && python bench/bench_model_services.py`', '',
             '| model | batch | in process (ms/prediction) | service (ms/prediction) | service overhead (ms/call) | service / in process |',
             '|---|---:|---:|---:|---:|---:|']
    lines += [f'| {m} | {b} | {a:.3f} | {s:.3f} | {o:.2f} | {r:.1f}x |' for m, b, a, s, o, r in rows]
    out = pathlib.Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text('\n'.join(lines) + '\n')
    print(f'wrote {out}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
