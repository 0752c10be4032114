"""`./mde demo`: the graph up, one rod_in_box episode on the emulated arm, the graph down.

The episode goes through the planner action with `execute`: multi_queue where the stack serves
the MDEs, the simulator alone otherwise (the demo says which and why). It prints the plan, the
model per step and the figures, and whether the rod ended in the box, perceived and true.
"""
from __future__ import annotations

import signal
import sys
import time

from .launcher import Launcher, LaunchError, load_stack


class ErrorsOnly:
    """Passes on the launcher's own lines and the nodes' errors, each traceback whole (it comes
    line by line, its frames indented, and ends with the exception's line); the nodes' info and
    warnings stay out of the way."""

    def __init__(self, out):
        self.out = out
        self.in_traceback: set[str] = set()   # nodes whose traceback is being passed on

    def __call__(self, line: str) -> None:
        node, _, text = line.partition('] ')
        if line.startswith('[mde up]') or '[ERROR]' in line or '[FATAL]' in line:
            self.out(line, flush=True)
        elif text.startswith('Traceback'):
            self.in_traceback.add(node)
            self.out(line, flush=True)
        elif node in self.in_traceback:
            self.out(line, flush=True)
            if not text.startswith((' ', '\t')) and text.strip():   # the exception's line: the end
                self.in_traceback.discard(node)


def demo_method(stack) -> tuple[str, list[str]]:
    """multi_queue where the stack serves the MDEs (the models' learned preconditions); otherwise
    the simulator alone, which needs none."""
    serves_mde = any('/mde/estimate_deviation' in n.services for n in stack.nodes)
    return ('multi_queue', []) if serves_mde else ('single_model', ['simulator'])


def run_demo(config: str, *, seed: int = 0, without: list[str] | tuple[str, ...] = (), task_name: str = 'rod_in_box') -> int:
    from mde_core.tasks import TASK_NAMES, load_task
    from mde_planner.client import PlannerClient, PlannerUnavailable
    from panda_bridge.client import BridgeClient, BridgeUnavailable

    from .plan import _feedback_printer

    if task_name not in TASK_NAMES:
        print(f'mde demo: unknown task {task_name!r}: expected one of {", ".join(TASK_NAMES)}', file=sys.stderr, flush=True)
        return 2
    stack = load_stack(config, without=without)
    print(f'[demo] bringing up {len(stack.nodes)} nodes from {config}', flush=True)
    launcher = Launcher(stack, out=ErrorsOnly(print))
    signal.signal(signal.SIGTERM, lambda *_: (_ for _ in ()).throw(KeyboardInterrupt()))
    try:
        launcher.start()
        launcher.wait_ready()
        print('[demo] graph is up', flush=True)
        task = load_task(task_name)
        where = task.container
        method, models = demo_method(stack)
        why = ('the stack serves the MDEs' if method == 'multi_queue'
               else 'no MDE service in this stack, so no learned preconditions: the simulator alone')
        with BridgeClient() as arm, PlannerClient() as planner:
            t0 = time.monotonic()
            state = arm.reset(task_name, seed)
            rod = sorted(r.name for r in state.rods())[seed % len(state.rods())]
            p = state.object(rod).position
            print(f'[demo] reset {task_name} (seed {seed}); target {rod} at ({p[0]:.3f}, {p[1]:.3f})', flush=True)
            print(f'[demo] planning with {method}{" (" + ", ".join(models) + ")" if models else ""}: {why}', flush=True)
            outcome = planner.plan(task_name, method=method, models=models, execute=True, seed=seed,
                                   target_rod=rod, on_feedback=_feedback_printer(sys.stdout))
            print('', flush=True)
            if not outcome.plan_found:
                print(f'[demo] no plan: {outcome.status}: {outcome.message}', flush=True)
                return 1
            print(f'[demo] plan ({outcome.plan_time_s:.2f} s of planning, {outcome.expansions} expansions, '
                  f'evaluations: {", ".join(f"{m} {n}" for m, n in outcome.evaluations.items())}):', flush=True)
            for i, (call, model) in enumerate(zip(outcome.plan, outcome.plan_models), 1):
                print(f'[demo]   {i}. {call}  <- {model}', flush=True)
            print(f'[demo] {outcome.message}', flush=True)
            final = arm.settle()   # judged on the world at rest, the dropped rod's impact over
            inside = task.in_container(final, rod)
            q = final.object(rod).position
            print(f'[demo] true state at rest: {rod} at ({q[0]:.3f}, {q[1]:.3f}, {q[2]:.3f}): '
                  f'{f"IN the {where}" if inside else f"NOT in the {where}: " + task.goal_problem(final, rod)}; perceived: '
                  f'{f"in the {where}" if outcome.goal_reached else f"not in the {where}"} '
                  f'({time.monotonic() - t0:.1f} s)', flush=True)
        return 0 if outcome.goal_reached and inside else 1
    except (LaunchError, BridgeUnavailable, PlannerUnavailable, ValueError) as exc:
        print(f'[demo] {exc}', file=sys.stderr, flush=True)
        return 1
    except KeyboardInterrupt:
        print('[demo] interrupted', flush=True)
        return 130
    finally:
        launcher.stop()
        print('[demo] graph shut down', flush=True)
