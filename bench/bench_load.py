"""Load: many planning goals in a row, and the memory of the planner and the services over them.

Brings up the graph (emulated bridge, perception, the three model services, the planner with the
rule oracle for preconditions, so the multi-queue search calls two model services per expansion;
each its own process, on a ROS domain of its own) and sends N planning goals one after another
without execution, alternating multi_queue and single_model (simulator), each with its own seed.
The resident memory (VmRSS) of the planner, each model service and perception is read after
goals 1, 10, 25, 50, 100, ... N. Growth is measured from goal 10 (after the warm-up: imports, first
MuJoCo data, DDS history buffers filling) to goal N. Writes bench/results/load.md.

    eval "$(./mde env)"; python bench/bench_load.py [--goals 200]
"""
from __future__ import annotations

import argparse
import datetime
import os
import pathlib
import statistics
import sys
import tempfile
import time

ROOT = pathlib.Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')

MODELS = ('analytical_pick_place', 'analytical_drawer', 'simulator')
WATCHED = ('mde_planner', *MODELS, 'perception')


def rss_mb(pid: int) -> float:
    for line in pathlib.Path(f'/proc/{pid}/status').read_text().splitlines():
        if line.startswith('VmRSS:'):
            return int(line.split()[1]) / 1024.0
    raise RuntimeError(f'no VmRSS for pid {pid}')


def nodes(records: str, planner_params: dict[str, str]):
    from mdecli.launcher import NodeSpec
    return [
        NodeSpec(name='panda_bridge', package='panda_bridge', executable='bridge',
                 params_file='config/params/panda_bridge.yaml',
                 services=['/panda_bridge/reset_scene'], actions=['/panda_bridge/execute_skill']),
        NodeSpec(name='perception', package='mde_perception', executable='perception',
                 params_file='config/params/perception.yaml', parameters={'task': 'rod_in_box'},
                 topics=['/perception/world_state']),
        *[NodeSpec(name=m, package='mde_models', executable='model_service', namespace='models',
                   params_file='config/params/models.yaml', services=[f'/models/{m}/predict']) for m in MODELS],
        NodeSpec(name='mde_planner', package='mde_planner', executable='planner',
                 params_file='config/params/planner.yaml',
                 parameters={'preconditions': 'rule_oracle', 'record_dir': records, **planner_params},
                 actions=['/mde_planner/plan_task']),
    ]


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument('--goals', type=int, default=200)
    ap.add_argument('--planner-param', action='append', default=[], metavar='NAME=VALUE',
                    help='a planner parameter over config/params/planner.yaml (e.g. result_timeout_s=900.0, rclpy\'s default)')
    args = ap.parse_args()
    planner_params: dict[str, str] = {}
    for item in args.planner_param:
        name, sep, value = item.partition('=')
        if not sep or not name:
            ap.error(f'--planner-param takes NAME=VALUE, got {item!r}')
        planner_params[name] = value
    from mdecli.domains import own_domain
    os.environ['ROS_DOMAIN_ID'] = str(own_domain())   # before rclpy starts in this process

    from mde_planner.client import PlannerClient
    from panda_bridge.client import BridgeClient

    from mdecli.launcher import Launcher, StackSpec

    checkpoints = sorted(k for k in {1, 10, 25, 50, *range(100, args.goals + 1, 50), args.goals} if k <= args.goals)
    samples: dict[int, dict[str, float]] = {}
    times: list[float] = []
    failures: list[str] = []
    with tempfile.TemporaryDirectory() as records:
        launcher = Launcher(StackSpec('load', nodes(records, planner_params), 180.0), out=lambda _l: None)
        with launcher:
            pids = {c.spec.name: c.proc.pid for c in launcher.children}
            with BridgeClient(node_name='load_arm') as arm, PlannerClient(node_name='load_planner') as pl:
                arm.reset('rod_in_box', 3)
                for k in range(1, args.goals + 1):
                    method, models = (('multi_queue', []) if k % 2 else ('single_model', ['simulator']))
                    t0 = time.monotonic()
                    out = pl.plan('rod_in_box', method=method, models=models, seed=k, timeout=300.0)
                    times.append(time.monotonic() - t0)
                    if not out.plan_found:
                        failures.append(f'goal {k} ({method}): {out.message}')
                    if k in checkpoints:
                        samples[k] = {n: rss_mb(pids[n]) for n in WATCHED}
                        print(f'goal {k}: ' + ', '.join(f'{n} {v:.1f} MB' for n, v in samples[k].items()), flush=True)
            dead = [c.spec.name for c in launcher.children if c.poll() is not None]

    first, last = 10 if args.goals >= 10 else 1, args.goals
    command = f'python bench/bench_load.py --goals {args.goals}' + ''.join(f' --planner-param {p}' for p in args.planner_param)
    span = last - first
    lines = [
        '# Load: planning goals in a row, memory of the planner and the services',
        '',
        f'{datetime.date.today().isoformat()}, `{command}`, one machine '
        f'({os.cpu_count()} cores, shared). The graph: emulated bridge, perception, three model services, the '
        'planner (rule oracle for the preconditions); goals alternate multi_queue and single_model (simulator), '
        'no execution, one after another, each its own seed. Resident memory (VmRSS) after the goal named.',
        '',
        '| process | ' + ' | '.join(f'goal {k}' for k in checkpoints) + f' | growth, goal {first} to {last} |',
        '|---|' + '---:|' * (len(checkpoints) + 1),
    ]
    for n in WATCHED:
        grow = samples[last][n] - samples[first][n]
        per = grow * 1024.0 / span if span else 0.0
        lines.append(f'| {n} | ' + ' | '.join(f'{samples[k][n]:.1f} MB' for k in checkpoints)
                     + f' | {grow:+.1f} MB ({per:+.1f} KB a goal) |')
    lines += [
        '',
        f'Goals: {args.goals}, plans found: {args.goals - len(failures)}; time a goal: median '
        f'{statistics.median(times):.2f} s, max {max(times):.2f} s, total {sum(times):.0f} s. '
        f'Processes that died: {", ".join(dead) or "none"}.',
    ]
    if failures:
        lines += ['', 'Goals without a plan:', *[f'- {f}' for f in failures[:20]]]
    text = '\n'.join(lines) + '\n'
    out_path = ROOT / 'bench' / 'results' / 'load.md'
    out_path.write_text(text)
    print(text)
    return 0 if not dead else 1


if __name__ == '__main__':
    sys.exit(main())
