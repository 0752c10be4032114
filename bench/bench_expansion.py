"""Where an expansion's time goes: the planner's search through the graph against in process, per phase.

Brings up the graph the search calls (the three model services and the MDE service with the
shipped artifacts, each its own process, on a ROS domain of its own; with --with-scene also the
emulated bridge and perception, as `./mde eval` runs them beside the planner) and runs, for each
held-out start state (seeds from --seed-base, 20000: neither the training seeds 0 on nor the
evaluation's 10000 on), each method once in each mode below, interleaved (state by state, method
by method, the modes in an order that turns by one each start state), so that a change of load
touches every variant alike:

- graph: `MultiModelSearch` over the planner node's own `ServiceEvaluator` (a `PlannerNode` in this
  process, its executor spinning as in the planner's process), the models and the MDE over DDS;
  the evaluator's `timing.PhaseStats` splits each call into requests built, sent, waited for (the
  servers' own work from PredictTransitions' compute_time_s and the MDE's answer), read back;
  an analytical model's predictions ride along with the deviation requests of the same
  expansion (`ServiceEvaluator.deviations_and_predictions`: one round trip, as the planner ships);
- graph, two exchanges: the same with `speculate_below_s` 0, the deviations first and then the
  predictions of the actions whose precondition held (two round trips: the planner before);
- graph, pool clients (not in the default --modes): the same with clients of the PlannerNode itself, answered through its
  6-thread executor (how the planner called the services before its clients got a node and a
  single-threaded executor of their own); `, MDE on 2 threads`: also a second MDE service beside
  the stack's on a multi-threaded executor of 2 (the MDE service's executor before). Together: the
  planner before bench/results/expansion.md's changes, side by side with it. Simulator-only asks
  no MDE: it runs through the graph as shipped and in process only;
- models through the graph, MDE in process: predictions over the planner's clients, deviations
  from the same MDEs in this process (not something the planner does: the cost of one exchange per
  expansion instead of two, the bound of merging them);
- in process: the same search over `InProcessEvaluator` with the same models and the same
  `DeviationEstimator` (the shipped MDEs), the MDE's featurisation and networks timed apart.

The planner's own work is plan time less the model and precondition calls (SearchResult.overhead_s).
Start states are the task's seeded distribution (`Task.start_state`), not perceived ones; nothing
is executed. Writes bench/results/expansion.md and expansion.json (with --with-scene:
expansion_with_scene.md and .json; --stem names others).

    eval "$(./mde env)" && python bench/bench_expansion.py [--seeds 8] [--with-scene]
"""
from __future__ import annotations

import argparse
import json
import os
import pathlib
import statistics
import sys
import tempfile
import threading
import time
from typing import Any

ROOT = pathlib.Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')

MODELS = ('analytical_pick_place', 'analytical_drawer', 'simulator')
METHODS = (('multi_queue', ()), ('one_queue', ()), ('single_model', ('simulator',)))
PHASES_GRAPH = ('mde.build', 'mde.send', 'mde.wait', 'mde.server', 'mde.features', 'mde.networks', 'mde.read',
                'predict.build', 'predict.send', 'predict.wait', 'predict.server', 'predict.read')


def label(method: str, models: tuple[str, ...]) -> str:
    return f'{method} ({models[0]})' if models else method


# the ways through the graph this bench compares, side by side in one run:
# mode -> (the planner's clients: 'planner' = the PlannerNode's as shipped (a node of their own on a
#          single-threaded executor), 'pool' = clients of the PlannerNode itself, answered through its
#          6-thread executor (the planner before); the MDE service's executor threads, None: the stack's)
#          6-thread executor (the planner before); the MDE service's executor threads, None: the stack's;
#          speculate_below_s: the analytical models' predictions sent with the deviations (one round
#          trip per expansion, as shipped) or 0, after them (two round trips, the planner before))
GRAPH_MODES = {'graph': ('planner', None, 0.001),
               'graph, two exchanges': ('planner', None, 0.0),
               'graph, pool clients': ('pool', None, 0.0),
               'graph, pool clients, MDE on 2 threads': ('pool', 2, 0.0)}
# the models through the graph, the MDE in this process: what one exchange per expansion would cost
HYBRID = 'models through the graph, MDE in process'
MODES = (*GRAPH_MODES, HYBRID, 'in process')
DEFAULT_MODES = ('graph', 'graph, two exchanges', HYBRID, 'in process')


def mde_service_name(threads: int | None) -> str:
    return '/mde/estimate_deviation' if threads is None else f'/mde_{threads}t/estimate_deviation'


def graph_nodes(with_scene: bool, mde_params: dict[str, Any], modes: list[str]) -> list[Any]:
    from mdecli.launcher import NodeSpec
    nodes = [NodeSpec(name=m, package='mde_models', executable='model_service', namespace='models',
                      params_file='config/params/models.yaml', services=[f'/models/{m}/predict']) for m in MODELS]
    nodes.append(NodeSpec(name='mde', package='mde_estimators', executable='mde_service',
                          params_file='config/params/mde.yaml', parameters=mde_params,
                          services=['/mde/estimate_deviation']))
    for threads in sorted({GRAPH_MODES[m][1] for m in modes if m in GRAPH_MODES} - {None}):  # type: ignore[type-var]
        # another MDE service beside the stack's, its executor set, on a name of its own
        nodes.append(NodeSpec(name=f'mde_{threads}t', package='mde_estimators', executable='mde_service',
                              params_file='config/params/mde.yaml', parameters={**mde_params, 'executor_threads': threads},
                              remap={'/mde/estimate_deviation': mde_service_name(threads)},
                              services=[mde_service_name(threads)]))
    if with_scene:
        nodes += [NodeSpec(name='panda_bridge', package='panda_bridge', executable='bridge',
                           params_file='config/params/panda_bridge.yaml',
                           services=['/panda_bridge/reset_scene'], actions=['/panda_bridge/execute_skill']),
                  NodeSpec(name='perception', package='mde_perception', executable='perception',
                           params_file='config/params/perception.yaml', topics=['/perception/world_state'])]
    return nodes


class Clients:
    """What ServiceEvaluator uses of the planner node: its clients, the call timeout, no oracle."""

    def __init__(self, model_clients: dict[str, Any], mde_client: Any, model_timeout: float,
                 speculate_below_s: float) -> None:
        self.model_clients, self.mde_client, self.model_timeout = model_clients, mde_client, model_timeout
        self.speculate_below_s = speculate_below_s
        self.model_cost_s: dict[str, float] = {}
        self.oracle = None


class HybridEvaluator:
    """Predictions through the model services (the planner's ServiceEvaluator), deviations from the
    MDE in this process: the cost of an expansion with one exchange instead of two."""

    def __init__(self, service: Any, in_process: Any) -> None:
        self.service, self.in_process = service, in_process

    def predict(self, batches: Any) -> Any:
        return self.service.predict(batches)

    def deviations(self, batches: Any) -> Any:
        return self.in_process.deviations(batches)


class TimedMde:
    """mde_planner's Preconditions over a DeviationEstimator in process, its featurisation and
    networks accumulated into a PhaseStats."""

    def __init__(self, estimator: Any, stats: Any) -> None:
        self.estimator, self.stats = estimator, stats

    def deviations(self, model: str, states: Any, calls: Any, task: str) -> Any:
        d = self.estimator.predict(model, states, calls, task)
        feats, nets = self.estimator.last_split
        self.stats.add('mde.features', feats)
        self.stats.add('mde.networks', nets)
        self.stats.count('mde.requests')
        return d


def per_expansion(run: dict[str, Any]) -> dict[str, float]:
    """A run's phases in ms per expansion (its expansions; a run of 0 expansions: per run)."""
    n = max(1, run['expansions'])
    sec = run['phases']
    out = {k: 1e3 * v / n for k, v in sec.items()}
    out['models'] = 1e3 * run['model_time_s'] / n
    out['preconditions'] = 1e3 * run['precondition_time_s'] / n
    out['planner'] = 1e3 * run['overhead_s'] / n
    out['plan'] = 1e3 * run['plan_time_s'] / n
    for kind in ('mde', 'predict'):
        if f'{kind}.wait' in sec:
            # the wire both ways and the servers' queues: the wait less the critical path's service
            out[f'{kind}.transport'] = 1e3 * (sec[f'{kind}.wait'] - sec.get(f'{kind}.server', 0.0)) / n
    if 'mde.features' in sec and run['mode'] == 'in process':
        out['mde.other'] = out['preconditions'] - out['mde.features'] - out['mde.networks']
    for kind in ('mde', 'predict', 'combined'):
        out[f'{kind}.exchanges'] = run['counts'].get(f'{kind}.exchanges', 0) / n
    # a combined exchange carries MDE and model requests: one round trip, not two
    out['round_trips'] = out['mde.exchanges'] + out['predict.exchanges'] - out['combined.exchanges']
    return out


def _med(xs: list[float]) -> float:
    return statistics.median(xs) if xs else float('nan')


def summarise(runs: list[dict[str, Any]]) -> dict[str, dict[str, dict[str, dict[str, float]]]]:
    out: dict[str, dict[str, dict[str, dict[str, float]]]] = {}
    for r in runs:
        out.setdefault(r['task'], {}).setdefault(r['method'], {}).setdefault(r['mode'], {})
    for task, methods in out.items():
        for method, modes in methods.items():
            for mode in modes:
                rs = [r for r in runs if (r['task'], r['method'], r['mode']) == (task, method, mode)]
                pe = [per_expansion(r) for r in rs]
                keys = sorted({k for p in pe for k in p})
                row = {k: _med([p[k] for p in pe if k in p]) for k in keys}
                row.update(n=len(rs), found=sum(r['plan_found'] for r in rs),
                           plan_time_s=_med([r['plan_time_s'] for r in rs]),
                           expansions=_med([r['expansions'] for r in rs]),
                           evaluations=_med([sum(r['evaluations'].values()) for r in rs]))
                modes[mode] = row
    return out


def paired(runs: list[dict[str, Any]], task: str, method: str, a: str, b: str) -> tuple[float, int, int] | None:
    """Mode a against mode b on the same start states: the median of the plan-time ratios a/b, on how
    many states a was faster, of how many."""
    times = {(r['mode'], r['seed']): r['plan_time_s'] for r in runs if (r['task'], r['method']) == (task, method)}
    seeds = sorted({seed for (mode, seed) in times if mode == a and (b, seed) in times})
    ratios = [times[(a, s)] / times[(b, s)] for s in seeds if times[(b, s)] > 0]
    if not ratios:
        return None
    return statistics.median(ratios), sum(x < 1.0 for x in ratios), len(ratios)


def fmt(v: float, digits: int = 2) -> str:
    return '-' if v != v else f'{v:.{digits}f}'


def write(runs: list[dict[str, Any]], meta: dict[str, Any], out: pathlib.Path) -> str:
    table = summarise(runs)
    stem = meta['stem']
    (out / f'{stem}.json').write_text(json.dumps({'meta': meta, 'summary': table, 'runs': runs}, indent=1))
    la0, la1 = meta['load_start'], meta['load_end']
    lines = [
        '# Where an expansion\'s time goes: through the graph and in process', '',
        f'{meta["date"]}, {os.cpu_count()} cores shared with other work (whatever else runs beside, other agents\' builds, '
        'tests and nodes: noise that the interleaving shares alike between the modes, not removes; the graph\'s '
        'transport suffers most from it, three processes waiting for two cores); load average (1, 5, 15 min) '
        f'{la0[0]:.2f} {la0[1]:.2f} {la0[2]:.2f} at the start and {la1[0]:.2f} {la1[1]:.2f} {la1[2]:.2f} at the end. '
        f'{meta["seeds"]} held-out start states per task (seeds {meta["seed_base"]}-{meta["seed_base"] + meta["seeds"] - 1}, '
        '`Task.start_state`), each method through the graph and in process, interleaved state by state; '
        + ('the emulated bridge and perception running beside (as in ./mde eval); ' if meta['with_scene'] else
           'only the model services and the MDE service running (no bridge, no perception); ') +
        f'modes {", ".join(meta["modes"])}; time limit {meta["timeout_s"]:g} s, nothing executed. '
        f'The run took {meta["wall_s"]:.0f} s.',
        f'Reproduce: `{meta["command"]}`', '',
        'Medians over the start states. Phases in ms per expansion (each run\'s phase time divided by its '
        'expansions, then the median over runs: the columns need not add up exactly). *build*: request '
        'messages filled; *send*: `call_async` (conversion to C, DDS write); *wait*: last request sent to every '
        'answer in the planner\'s thread; *server*: the servers\' own work on each exchange\'s critical path (the '
        'slowest model service\'s compute_time_s; the MDE\'s reported times of all its requests, which it serves '
        'one after another); *transport* = wait - server (wire, queues, '
        'the executor\'s hand-off and response conversion); *read*: answers read back; MDE *features* and '
        '*networks*: the estimator\'s featurisation and torch forward passes; *planner*: plan time less the '
        'model and precondition calls.', '']
    for task, methods in table.items():
        lines += [f'## {task}', '',
                  '| method | mode | plans found | plan time (s) | expansions | evaluations | ms per expansion | '
                  'models | preconditions | planner | exchanges per expansion (MDE, models; of them combined) | '
                  'round trips per expansion |',
                  '|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---|---:|']
        for method, modes in methods.items():
            for mode, r in modes.items():
                lines.append(f"| {method} | {mode} | {r['found']}/{r['n']} | {r['plan_time_s']:.3f} | {r['expansions']:.0f} | "
                             f"{r['evaluations']:.0f} | {fmt(r['plan'])} | {fmt(r['models'])} | {fmt(r['preconditions'])} | "
                             f"{fmt(r['planner'])} | {fmt(r.get('mde.exchanges', 0.0), 1)}, {fmt(r.get('predict.exchanges', 0.0), 1)}; "
                             f"{fmt(r.get('combined.exchanges', 0.0), 1)} | {fmt(r.get('round_trips', 0.0), 1)} |")
        for gmode in (*GRAPH_MODES, HYBRID):
            ratio = [f"{method} {modes[gmode]['plan_time_s'] / modes['in process']['plan_time_s']:.2f}x"
                     for method, modes in methods.items()
                     if gmode in modes and 'in process' in modes and modes['in process']['plan_time_s'] > 0]
            if ratio:
                lines += ['', f'{gmode} / in process (median plan time): ' + ', '.join(ratio) + '.']
        pairs = []
        for method in methods:
            for other in [m for m in MODES if m != 'graph']:
                got = paired(runs, task, method, 'graph', other)
                if got is not None:
                    pairs.append(f'{method}: graph / {other} {got[0]:.2f}x (graph faster on {got[1]} of {got[2]})')
        if pairs:
            lines += ['', 'Paired per start state (median of the plan-time ratios): ' + '; '.join(pairs) + '.']
        for mode in MODES:
            mq = methods.get('multi_queue', {}).get(mode)
            oq = methods.get('one_queue', {}).get(mode)
            sim = methods.get('single_model (simulator)', {}).get(mode)
            if mq and mq['plan_time_s'] > 0:
                parts = []
                if oq:
                    parts.append(f"one_queue / multi_queue {oq['plan_time_s'] / mq['plan_time_s']:.2f}x")
                if sim:
                    parts.append(f"simulator only / multi_queue {sim['plan_time_s'] / mq['plan_time_s']:.1f}x")
                lines.append(f'{mode}: ' + ', '.join(parts) + '.')
        lines += ['', 'Through the graph, per expansion (ms):', '',
                  '| method, mode | MDE build | MDE send | MDE wait | MDE server | of it features | of it networks | '
                  'MDE transport | MDE read | '
                  'models build | models send | models wait | models server | models transport | models read | planner |',
                  '|---|' + '---:|' * 15]
        for method, modes in methods.items():
            for gmode in (*GRAPH_MODES, HYBRID):
                r = modes.get(gmode)
                if r is None:
                    continue
                cells = [r.get(k, float('nan')) for k in (
                    'mde.build', 'mde.send', 'mde.wait', 'mde.server', 'mde.features', 'mde.networks', 'mde.transport',
                    'mde.read', 'predict.build', 'predict.send', 'predict.wait', 'predict.server', 'predict.transport',
                    'predict.read', 'planner')]
                lines.append(f'| {method}, {gmode} | ' + ' | '.join(fmt(c, 3) for c in cells) + ' |')
        lines += ['', 'In process, per expansion (ms):', '',
                  '| method | models | preconditions | of it MDE features | of it MDE networks | of it other | planner |',
                  '|---|---:|---:|---:|---:|---:|---:|']
        for method, modes in methods.items():
            r = modes.get('in process')
            if r is None:
                continue
            cells = [r.get(k, float('nan')) for k in ('models', 'preconditions', 'mde.features', 'mde.networks',
                                                      'mde.other', 'planner')]
            lines.append(f'| {method} | ' + ' | '.join(fmt(c, 3) for c in cells) + ' |')
        lines.append('')
    text = '\n'.join(lines) + '\n'
    (out / f'{stem}.md').write_text(text)
    return text


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--seeds', type=int, default=8)
    ap.add_argument('--seed-base', type=int, default=20000)
    ap.add_argument('--tasks', nargs='*', default=['rod_in_box', 'rod_in_drawer'])
    ap.add_argument('--timeout', type=float, default=60.0, help='time limit per plan (s)')
    ap.add_argument('--methods', nargs='*', default=[label(m, ms) for m, ms in METHODS],
                    choices=[label(m, ms) for m, ms in METHODS])
    ap.add_argument('--modes', nargs='*', default=list(DEFAULT_MODES), choices=MODES,
                    help="'graph' (the stack's MDE service, the planner node's clients), variants of it, 'in process'")
    ap.add_argument('--with-scene', action='store_true', help='also run the emulated bridge and perception, as the eval does')
    ap.add_argument('--mde-param', action='append', default=[], metavar='NAME=VALUE',
                    help='a parameter of the MDE service over config/params/mde.yaml (e.g. executor_threads=2)')
    ap.add_argument('--out', default=str(ROOT / 'bench' / 'results'))
    ap.add_argument('--stem', help='file names in --out (default: expansion, with --with-scene expansion_with_scene)')
    args = ap.parse_args()
    stem = args.stem or ('expansion_with_scene' if args.with_scene else 'expansion')
    mde_params: dict[str, Any] = {}
    for item in args.mde_param:
        name, sep, value = item.partition('=')
        if not sep or not name:
            ap.error(f'--mde-param takes NAME=VALUE, got {item!r}')
        mde_params[name] = int(value) if value.lstrip('-').isdigit() else value
    from mdecli.domains import own_domain
    os.environ['ROS_DOMAIN_ID'] = str(own_domain())   # before rclpy starts in this process
    command = ('python bench/bench_expansion.py' + f' --seeds {args.seeds} --seed-base {args.seed_base}'
               + (f' --tasks {" ".join(args.tasks)}' if args.tasks != ['rod_in_box', 'rod_in_drawer'] else '')
               + (' --methods ' + ' '.join(f"'{m}'" for m in args.methods) if len(args.methods) < len(METHODS) else '')
               + (' --modes ' + ' '.join(f"'{m}'" for m in args.modes) if args.modes != list(DEFAULT_MODES) else '')
               + (' --with-scene' if args.with_scene else '') + f' --timeout {args.timeout:g}'
               + ''.join(f' --mde-param {p}' for p in args.mde_param)
               + (f' --stem {args.stem}' if args.stem else ''))

    methods = [(m, ms) for m, ms in METHODS if label(m, ms) in args.methods]
    import numpy as np
    import rclpy
    from mde_core.tasks import load_task
    from mde_estimators.inference import DeviationEstimator
    from mde_models.models import make_model
    from mde_planner.node import PlannerNode
    from mde_planner.problem import InProcessEvaluator, RodTaskProblem, plan_request
    from mde_planner.search import MultiModelSearch
    from mde_planner.service_evaluator import ServiceEvaluator
    from mde_planner.timing import PhaseStats
    from rclpy.executors import MultiThreadedExecutor

    from mdecli.launcher import Launcher, StackSpec

    estimator = DeviationEstimator.load(None)
    models = {m: make_model(m) for m in MODELS}
    models['simulator'].start_workers([load_task(t) for t in args.tasks])   # as the service does
    runs: list[dict[str, Any]] = []
    load_start = os.getloadavg()
    t_all = time.time()
    with tempfile.TemporaryDirectory() as records, \
            Launcher(StackSpec('expansion', graph_nodes(args.with_scene, mde_params, args.modes), 180.0), out=lambda _l: None):
        rclpy.init(args=['bench_expansion', '--ros-args', '-p', f'record_dir:={records}'])
        node = PlannerNode()
        executor = MultiThreadedExecutor(num_threads=6)   # as the planner's process (ros_runtime.run)
        executor.add_node(node)
        spinner = threading.Thread(target=executor.spin, daemon=True)
        spinner.start()
        from mde_interfaces.srv import EstimateDeviation, PredictTransitions
        from rclpy.callback_groups import ReentrantCallbackGroup
        clients: dict[str, Any] = {}
        pool = ReentrantCallbackGroup()
        pool_models = {m: node.create_client(PredictTransitions, f'/models/{m}/predict', callback_group=pool)
                       for m in MODELS}
        for mode, (where, threads, speculate) in GRAPH_MODES.items():
            if mode not in args.modes:
                continue
            if where == 'planner':
                mde = node.mde_client if threads is None else node.client_node.create_client(
                    EstimateDeviation, mde_service_name(threads))
                clients[mode] = Clients(node.model_clients, mde, node.model_timeout, speculate)
            else:
                mde = node.create_client(EstimateDeviation, mde_service_name(threads), callback_group=pool)
                clients[mode] = Clients(pool_models, mde, node.model_timeout, speculate)
        try:
            for c in clients.values():
                for client in [*c.model_clients.values(), c.mde_client]:
                    if not client.wait_for_service(timeout_sec=30.0):
                        raise RuntimeError(f'{client.srv_name} did not come up')

            def one(task_name: str, seed: int, method: str, ms: tuple[str, ...], mode: str) -> dict[str, Any]:
                task = load_task(task_name)
                start = task.start_state(np.random.default_rng(seed))
                rods = sorted(r.name for r in start.rods())
                req = plan_request(task=task_name, method=method, models=ms, seed=seed, timeout_s=args.timeout,
                                   target_rod=rods[seed % len(rods)], rods=rods)
                stats = PhaseStats()
                if mode in clients:
                    evaluator: Any = ServiceEvaluator(clients[mode], task_name, stats=stats)
                elif mode == HYBRID:
                    evaluator = HybridEvaluator(ServiceEvaluator(node, task_name, stats=stats),
                                                InProcessEvaluator(models, task_name, TimedMde(estimator, stats)))
                else:
                    evaluator = InProcessEvaluator(models, task_name, TimedMde(estimator, stats))
                problem = RodTaskProblem(req.task, start, req.target_rod)
                res = MultiModelSearch(problem, evaluator, req.config).run()
                return {'task': task_name, 'seed': seed, 'method': label(method, ms), 'mode': mode,
                        'status': res.status, 'plan_found': res.plan_found, 'plan_time_s': res.plan_time_s,
                        'expansions': res.expansions, 'evaluations': res.evaluations,
                        'model_time_s': res.model_time_s, 'precondition_time_s': res.precondition_time_s,
                        'overhead_s': res.overhead_s, 'phases': dict(stats.seconds), 'counts': dict(stats.counts),
                        'load': os.getloadavg()[0]}

            for task_name in args.tasks:   # warm-up: first calls, imports, workers' scenes (not recorded)
                for method, ms in methods:
                    for mode in args.modes:
                        one(task_name, args.seed_base - 1, method, ms, mode)
            for task_name in args.tasks:
                for k, seed in enumerate(range(args.seed_base, args.seed_base + args.seeds)):
                    for method, ms in methods:
                        # the modes in turn, each start state from the next one on: none always first;
                        # simulator-only (no MDE) through the graph as shipped and in process only
                        modes = [m for m in args.modes if ms == () or m in ('graph', 'in process')]
                        for mode in modes[k % len(modes):] + modes[:k % len(modes)]:
                            r = one(task_name, seed, method, ms, mode)
                            runs.append(r)
                            print(f"{task_name} {seed} {r['method']:26s} {mode:10s} {r['status']:10s} "
                                  f"{r['plan_time_s']:7.3f} s {r['expansions']:4d} exp", flush=True)
        finally:
            executor.shutdown(timeout_sec=2.0)
            node.destroy_node()
            rclpy.try_shutdown()
            models['simulator'].close()
    meta = {'date': time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime()), 'command': command, 'seeds': args.seeds,
            'seed_base': args.seed_base, 'timeout_s': args.timeout, 'with_scene': args.with_scene,
            'load_start': load_start, 'load_end': os.getloadavg(), 'wall_s': time.time() - t_all,
            'mde_params': mde_params, 'modes': args.modes, 'stem': stem}
    out = pathlib.Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    print(write(runs, meta, out))
    return 0


if __name__ == '__main__':
    sys.exit(main())
