"""MDE inference speed: (state, skill call) pairs per second in process and through the service.

    eval "$(./mde env)" && python bench/bench_mde.py [--artifacts DIR] [--out bench/results/mde.md]

In process: `DeviationEstimator.predict(model, states, calls, task)` over batches of 1 to 100,000
pairs, timed whole (features, standardisation, the MLP under torch.inference_mode, de-scaling),
median of the repeats. Two kinds of batch: what a planner's expansion sends (each state object
with all the calls the skills' generators offer for it, 5 to 13 per state) and every pair with a
state object of its own (the worst case: every state is read). Inputs: seeded start states of both
tasks, and states holding rod_0 for lift_and_drop.
Service: the same batches through `/mde/estimate_deviation` (the node started as its own process,
a client in this one, nested WorldState messages), median of the calls.
"""
from __future__ import annotations

import argparse
import datetime
import os
import pathlib
import platform
import statistics
import sys
import time

ROOT = pathlib.Path(__file__).resolve().parent.parent
for p in [ROOT, *(ROOT / 'src').iterdir()]:
    sys.path.insert(0, str(p))

import numpy as np  # noqa: E402
from mde_core.tasks import load_task  # noqa: E402
from mde_estimators.inference import DeviationEstimator  # noqa: E402
from mde_models.models import make_model  # noqa: E402

from mde_core import skills  # noqa: E402

MODEL = 'simulator'


def planner_batch(task_name: str, n: int, seed: int = 0, *, distinct: bool = False):
    """n pairs: start states with every generated call, and (box) states holding rod_0 with every drop."""
    task = load_task(task_name)
    rng = np.random.default_rng(seed)
    grasp = make_model('analytical_pick_place')
    states, calls = [], []
    while len(states) < n:
        s = task.start_state(rng)
        cs = skills.generate_calls(s, task)
        held = grasp.predict_one(s, skills.pick_calls(s, 'rod_0', n=1)[0], task).next_state
        for state, batch in ((s, cs), (held, skills.generate_calls(held, task))):
            for c in batch:
                states.append(state.copy() if distinct else state)
                calls.append(c)
    return states[:n], calls[:n]


def time_in_process(est: DeviationEstimator, task: str, n: int, repeats: int, distinct: bool) -> tuple[float, float]:
    """(wall, CPU) seconds of one predict call over the batch, medians. The CPU time of this
    process leaves out the time spent waiting for a core on a shared machine."""
    states, calls = planner_batch(task, n, distinct=distinct)
    est.predict(MODEL, states[:8], calls[:8], task)
    wall, cpu = [], []
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        d = est.predict(MODEL, states, calls, task)
        wall.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
        assert d.shape == (n,) and np.all(np.isfinite(d))
    return statistics.median(wall), statistics.median(cpu)


def time_service(artifacts: pathlib.Path | None, sizes, calls_per_size: int) -> dict[int, float]:
    import os
    os.environ.setdefault('ROS_DOMAIN_ID', str(30 + os.getpid() % 60))
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    import rclpy
    from mde_interfaces.srv import EstimateDeviation
    from rclpy.executors import SingleThreadedExecutor

    from mde_core import ros_convert
    from mdecli.launcher import Launcher, NodeSpec, StackSpec
    params = {'artifacts': str(artifacts)} if artifacts else {}
    stack = StackSpec('bench', [NodeSpec(name='mde', package='mde_estimators', executable='mde_service',
                                         parameters=params, services=['/mde/estimate_deviation'])], 60.0)
    out: dict[int, float] = {}
    with Launcher(stack, out=lambda line: None) as _launcher:
        _launcher.wait_ready(60)
        rclpy.init()
        node = rclpy.create_node('bench_mde_client')
        ex = SingleThreadedExecutor()
        ex.add_node(node)
        client = node.create_client(EstimateDeviation, '/mde/estimate_deviation')
        assert client.wait_for_service(timeout_sec=20)
        try:
            for n in sizes:
                states, calls = planner_batch('rod_in_box', n)
                req = EstimateDeviation.Request()
                req.model = MODEL
                if hasattr(ros_convert, 'fill_deviation_request'):
                    try:
                        ros_convert.fill_deviation_request(req, MODEL, states, calls, task='rod_in_box')
                    except TypeError:
                        ros_convert.fill_deviation_request(req, MODEL, 'rod_in_box', states, calls)
                else:
                    req.states = [ros_convert.state_to_msg(s) for s in states]
                    req.skills = [ros_convert.skill_to_msg(c) for c in calls]
                times = []
                for _ in range(calls_per_size):
                    t0 = time.perf_counter()
                    fut = client.call_async(req)
                    ex.spin_until_future_complete(fut, timeout_sec=60)
                    times.append(time.perf_counter() - t0)
                    res = fut.result()
                    assert res is not None and res.success, getattr(res, 'message', 'no answer')
                out[n] = statistics.median(times)
        finally:
            node.destroy_node()
            rclpy.shutdown()
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--artifacts', default='')
    ap.add_argument('--repeats', type=int, default=7)
    ap.add_argument('--service-calls', type=int, default=11)
    ap.add_argument('--no-service', action='store_true')
    ap.add_argument('--out', default=str(ROOT / 'bench' / 'results' / 'mde.md'))
    args = ap.parse_args()
    import torch
    est = DeviationEstimator.load(args.artifacts or None)
    sizes = [1, 64, 1024, 10_000, 100_000]
    rows = []
    for task in ('rod_in_box', 'rod_in_drawer'):
        for distinct in (False, True):
            for n in sizes:
                t, c = time_in_process(est, task, n, args.repeats if n < 100_000 else 3, distinct)
                rows.append((task, 'own state object per pair' if distinct else 'planner expansion (shared states)',
                             n, t, c))
                print(f'in process {task:14s} {"distinct" if distinct else "shared  "} {n:7d}: '
                      f'{t * 1e3:9.2f} ms, {n / t:10.0f} pairs/s (CPU {c * 1e3:9.2f} ms, {n / max(c, 1e-9):10.0f} pairs/s)',
                      flush=True)
    service = {} if args.no_service else time_service(pathlib.Path(args.artifacts) if args.artifacts else None,
                                                      [1, 64, 1024], args.service_calls)
    for n, t in service.items():
        print(f'service rod_in_box {n:5d}: {t * 1e3:8.2f} ms, {n / t:8.0f} pairs/s', flush=True)
    inproc = {n: t for task, kind, n, t, _ in rows if task == 'rod_in_box' and kind.startswith('planner')}
    load = os.getloadavg()[0]
    lines = [
        '# MDE inference: pairs per second, in process and through the service', '',
        f'{datetime.date.today().isoformat()}, Python {platform.python_version()}, torch {torch.__version__} '
        f'(CPU, {torch.get_num_threads()} threads), {platform.machine()}, a 2-core machine shared with other jobs. '
        f'Artifacts {est.hash[:12]} (`{est.directory.name}`), model `{MODEL}` (every model\'s MDE has the same shape). '
        f'Median of {args.repeats} runs (3 at 100,000) of one `predict` call over the whole batch: wall time, and '
        f'the CPU time of this process (without the waits for a core; the load average was {load:.1f} at the end '
        'of the in-process part). '
        'Reproduce: `eval "$(./mde env)" && python bench/bench_mde.py`.', '',
        '| task | batch | pairs | wall per batch (ms) | pairs/s (wall) | CPU per batch (ms) | pairs/s (CPU) |',
        '|---|---|---:|---:|---:|---:|---:|']
    for task, kind, n, t, c in rows:
        lines.append(f'| {task} | {kind} | {n} | {t * 1e3:.2f} | {n / t:,.0f} | {c * 1e3:.2f} | {n / max(c, 1e-9):,.0f} |')
    if service:
        lines += ['', f'Through `/mde/estimate_deviation` (service node in its own process, client here, nested '
                  f'WorldState messages, rod_in_box planner batches, median of {args.service_calls} calls), beside '
                  'the same batch in process:', '',
                  '| pairs | service (ms) | service pairs/s | in process (ms) | service / in process |',
                  '|---:|---:|---:|---:|---:|']
        for n, t in service.items():
            lines.append(f'| {n} | {t * 1e3:.2f} | {n / t:,.0f} | {inproc[n] * 1e3:.2f} | {t / inproc[n]:.0f}x |')
    out = pathlib.Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text('\n'.join(lines) + '\n')
    print(f'wrote {out}')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
