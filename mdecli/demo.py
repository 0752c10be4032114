"""`./mde demo`: the graph up, one rod_in_box episode on the emulated arm, the graph down.

Until the planner arrives, the episode is scripted: a centre pick of the target rod, then a
lift_and_drop above the box centre, both sent through the bridge's execute_skill action. The
demo says so plainly, and reports from the true state whether the rod ended in the box.
"""
from __future__ import annotations

import signal
import sys
import time

from .launcher import LaunchError, Launcher, load_stack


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


def run_demo(config: str, *, seed: int = 0) -> int:
    from mde_models import skills
    from mde_models.tasks import load_task
    from panda_bridge.client import BridgeClient, BridgeUnavailable

    stack = load_stack(config)
    # The demo needs the bridge; the other nodes come up too, as a user's graph would.
    print(f'[demo] bringing up {len(stack.nodes)} nodes from {config}', flush=True)
    launcher = Launcher(stack, out=ErrorsOnly(print))
    signal.signal(signal.SIGTERM, lambda *_: (_ for _ in ()).throw(KeyboardInterrupt()))
    try:
        launcher.start()
        launcher.wait_ready()
        print('[demo] graph is up', flush=True)
        task = load_task('rod_in_box')
        with BridgeClient() as arm:
            t0 = time.monotonic()
            state = arm.reset('rod_in_box', seed)
            rod = state.rods()[seed % len(state.rods())]
            print(f'[demo] reset rod_in_box (seed {seed}); target {rod.name} at '
                  f'({rod.position[0]:.3f}, {rod.position[1]:.3f}), yaw {rod.yaw:.2f} rad', flush=True)
            print('[demo] the planner is not there yet: this episode is scripted '
                  '(a centre pick, then a lift_and_drop that puts the rod over the box centre).', flush=True)
            steps = [lambda s: skills.pick_calls(s, rod.name, n=1)[0],   # grasp across the rod's centre
                     lambda s: skills.drop_calls(s, task, n=1)[0]]       # the rod's centre over the box centre
            ok = True
            for i, make_call in enumerate(steps, 1):
                call = make_call(state)
                print(f'[demo] step {i}: {call}', flush=True)
                phases: list[str] = []

                def on_feedback(phase: str, _progress: float) -> None:
                    if not phases or phases[-1] != phase:
                        phases.append(phase)
                outcome = arm.execute(call, on_feedback=on_feedback)
                print(f'[demo]   {"done" if outcome.success else "FAILED"} ({outcome.duration_s:.2f} s of arm time) '
                      f'(phases: {" > ".join(phases)}): {outcome.message}', flush=True)
                if not outcome.success:
                    ok = False
                    break
                state = outcome.final_state
            final = arm.latest_state('/panda_bridge/true_state', timeout=5.0) or state
            problem = task.goal_problem(final, rod.name)     # the strict goal test: its whole body in the box
            inside = problem == ''
            p = final.object(rod.name).position
            print(f'[demo] {rod.name} ended at ({p[0]:.3f}, {p[1]:.3f}, {p[2]:.3f}): '
                  f'{"IN the box" if inside else "NOT in the box: " + problem} ({time.monotonic() - t0:.1f} s)', flush=True)
        return 0 if ok and inside else 1
    except (LaunchError, BridgeUnavailable, ValueError) as exc:
        print(f'[demo] {exc}', file=sys.stderr, flush=True)
        return 1
    except KeyboardInterrupt:
        print('[demo] interrupted', flush=True)
        return 130
    finally:
        launcher.stop()
        print('[demo] graph shut down', flush=True)
