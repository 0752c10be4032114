"""The real-robot path against the emulated one, goal for goal: the hardware stack on the simulated
lab (config/stack/lab.yaml: franka backend -> the lab's control PC, RealSense-style camera topics,
camera poses from /tf_static, the task from the planning goal) beside the emulated stack
(config/stack/emulated.yaml), both with `multi_queue` closed loop on the same start states, judged
by each world's true state. Also the franka backend's wall time per skill (from the bridge's
action status: accepted to finished).

    eval "$(./mde env)" && python bench/bench_lab.py [--seeds 10] [--first-seed 10000] [--paths ...] [--name lab]

Writes bench/results/lab.md and lab.json (--name). The franky lab's path runs the hardware stack
against franky-sim's FR3 (config/stack/franky_lab.yaml, one lab per task). The seeds are the evaluation's (`./mde eval`): nothing
is chosen from these figures.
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

ROOT = pathlib.Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from mdecli.domains import own_domain  # noqa: E402

TASKS = ('rod_in_box', 'rod_in_drawer')
PATHS = {
    'emulated': ('config/stack/emulated.yaml', '/panda_bridge'),
    'hardware on the lab, exact cameras': ('config/stack/lab_exact.yaml', '/lab'),
    'hardware on the lab, d435': ('config/stack/lab.yaml', '/lab'),
    # one scene per franky lab process: a stack per task
    'hardware on the franky lab (FR3), d435': ({'rod_in_box': 'config/stack/franky_lab.yaml',
                                                 'rod_in_drawer': 'config/stack/franky_lab_drawer.yaml'}, '/lab'),
}


class SkillClock:
    """Wall time of each skill on the bridge: from its goal's first status (accepted) to a final one."""

    def __init__(self, node) -> None:
        from action_msgs.msg import GoalStatusArray
        self.started: dict[bytes, float] = {}
        self.durations: list[float] = []
        self._lock = threading.Lock()
        node.create_subscription(GoalStatusArray, '/panda_bridge/execute_skill/_action/status', self.on_status, 10)

    def on_status(self, msg) -> None:
        now = time.monotonic()
        with self._lock:
            for s in msg.status_list:
                key = bytes(s.goal_info.goal_id.uuid)
                if key not in self.started:
                    self.started[key] = now
                elif s.status >= 4 and self.started[key] is not None:
                    self.durations.append(now - self.started[key])
                    self.started[key] = None

    def take(self) -> list[float]:
        with self._lock:
            out, self.durations = self.durations, []
            return out


def run_path(name: str, stack_files: str | dict, table_ns: str, seeds: list[int], timeout_s: float) -> list[dict]:
    """Every task's goals on a path: one stack for both tasks, or one per task (the franky lab)."""
    by_task = stack_files if isinstance(stack_files, dict) else {t: stack_files for t in TASKS}
    rows = []
    for stack_file in dict.fromkeys(by_task.values()):
        tasks = [t for t in TASKS if by_task[t] == stack_file]
        rows += _run_stack(name, stack_file, tasks, table_ns, seeds, timeout_s)
    return rows


def _run_stack(name: str, stack_file: str, tasks: list[str], table_ns: str, seeds: list[int],
               timeout_s: float) -> list[dict]:
    from mde_core.tasks import load_task
    from mde_planner.client import PlannerClient
    from panda_bridge.client import BridgeClient
    from std_msgs.msg import String

    from mdecli.launcher import Launcher, StackSpec, load_stack
    stack = load_stack(ROOT / stack_file, without=['viz', 'foxglove'])
    rows = []
    with Launcher(StackSpec(name, stack.nodes, 180.0), out=lambda line: None) as launcher:
        launcher.wait_ready(180.0)
        with BridgeClient(namespace=table_ns, node_name='bench_lab_table') as table, \
                PlannerClient(node_name='bench_lab_planner') as planner:
            clock = SkillClock(table.node)
            real_time: list[str] = []     # the franky lab's /lab/real_time reports
            table.node.create_subscription(String, '/lab/real_time', lambda m: real_time.append(m.data), 10)
            truth_topic = f'{table_ns}/true_state'
            for task in tasks:
                for seed in seeds:
                    table.reset(task, seed)
                    clock.take()
                    t0 = time.monotonic()
                    out = planner.plan(task, method='multi_queue', seed=seed, execute=True, timeout_s=timeout_s)
                    total = time.monotonic() - t0
                    rod = next((c.target for c in reversed(out.executed) if c.skill == 'pick'), '')
                    truth = table.state_at_rest(truth_topic)
                    reached = bool(rod) and truth is not None and load_task(task).in_container(truth, rod)
                    skills = clock.take()
                    # an operator's call after a fault (a reflex): the real arms take no skill
                    # before it; noted in the row, never done silently
                    recovered = _recover_if_faulted(table, out.message)
                    rows.append({'path': name, 'task': task, 'seed': seed, 'reached': reached,
                                 'perceived_reached': bool(out.goal_reached), 'replans': int(out.replans),
                                 'steps': len(out.executed), 'plan_time_s': float(out.plan_time_s), 'total_s': total,
                                 'skill_s': list(zip([c.skill for c in out.executed], skills)),
                                 'executed': [str(c) for c in out.executed], 'executed_models': list(out.executed_models),
                                 'step_deviations': [float(d) for d in out.step_deviations],
                                 'replan_reasons': list(out.replan_reasons), 'message': out.message,
                                 'real_time': real_time[-1] if real_time else '', 'recovered': recovered})
                    print(f'{name:22s} {task:14s} seed {seed}: {"reached" if reached else "NOT reached"} '
                          f'({len(out.executed)} steps, {out.replans} replans, {total:.1f} s) {out.message[-90:]}',
                          flush=True)
    return rows


def _recover_if_faulted(table, message: str) -> str:
    """'' or what the bridge's ~/recover said, called after a goal that ended in an arm fault."""
    if 'arm fault' not in message and 'until it is recovered' not in message:
        return ''
    from panda_bridge.client import wait_future
    from std_srvs.srv import Trigger
    client = table.node.create_client(Trigger, '/panda_bridge/recover')
    if not client.wait_for_service(timeout_sec=5.0):
        return 'no /panda_bridge/recover'
    res = wait_future(client.call_async(Trigger.Request()), 30.0)
    return 'no answer' if res is None else res.message


def report(rows: list[dict], args, wall: float, load: tuple[float, float]) -> str:
    lines = ['# The real-robot path on the simulated labs, beside the emulated stack', '',
             f'`python bench/bench_lab.py --seeds {args.seeds} --first-seed {args.first_seed} --paths '
             + ' '.join(repr(p) for p in args.paths) + f' --name {args.name}` '
             f'({time.strftime("%Y-%m-%d")}; {wall / 60:.0f} min; load average {load[0]:.1f} at the start, '
             f'{load[1]:.1f} at the end). `multi_queue`, closed loop, MDE preconditions (the shipped '
             f'artifacts), one goal per start state (seeds {args.first_seed}-{args.first_seed + args.seeds - 1}, the '
             'evaluation\'s), judged by the world\'s true state (the emulator\'s; the lab\'s `/lab/true_state`).', '',
             '| path | task | goals reached (true state) | perceived reached | replans | steps '
             '| plan time median (s) | goal time median (s) |',
             '|---|---|---:|---:|---:|---:|---:|---:|']
    for path in PATHS:
        for task in TASKS:
            rs = [r for r in rows if r['path'] == path and r['task'] == task]
            if not rs:
                continue
            lines.append(f'| {path} | {task} | {sum(r["reached"] for r in rs)}/{len(rs)} | '
                         f'{sum(r["perceived_reached"] for r in rs)}/{len(rs)} | {sum(r["replans"] for r in rs)} | '
                         f'{sum(r["steps"] for r in rs)} | {statistics.median(r["plan_time_s"] for r in rs):.3f} | '
                         f'{statistics.median(r["total_s"] for r in rs):.1f} |')
    lines += ['', '## Wall time per skill on the arm (accepted to finished, as the bridge\'s action reports)', '',
              '| path | skill | n | median (s) | min | max |', '|---|---|---:|---:|---:|---:|']
    for path in PATHS:
        by: dict[str, list[float]] = {}
        for r in rows:
            if r['path'] == path:
                for skill, s in r['skill_s']:
                    by.setdefault(skill, []).append(s)
        for skill, ts in sorted(by.items()):
            lines.append(f'| {path} | {skill} | {len(ts)} | {statistics.median(ts):.2f} | {min(ts):.2f} | {max(ts):.2f} |')
    franky = [r for r in rows if r.get('real_time')]
    if franky:
        lines += ['', '## Real time on the franky lab', '',
                  'franky-sim runs the 1 kHz loop in Python beside the whole stack on the same cores. Its '
                  '`/lab/real_time` report after each goal (factor: simulated s per wall s over the last second; '
                  'late cycles: started more than 2 ms behind their slot; cycles without command: cycles of a '
                  'motion in which no command of libfranka arrived; counts since the lab started):', '',
                  '| task | seed | after the goal |', '|---|---:|---|']
        lines += [f'| {r["task"]} | {r["seed"]} | {r["real_time"]} |' for r in franky]
    lines += ['', '## What differs between the paths', '',
              '- The arm. Emulated: the bridge runs each skill with the emulator\'s own controllers, as fast as the '
              'physics runs (real_time_factor 0). Lab: the bridge\'s franka backend turns each skill into frankapy '
              'calls (goto_pose at franka.yaml\'s speeds, 0.15 m/s average in transit; goto_gripper with the grip '
              'force), which the lab\'s control PC runs in real time: a skill takes seconds of wall time, as on the '
              'real arm.',
              '- Perception. Emulated: both cameras and the robot state share one stamp, camera poses come with each '
              'frame. Lab: RealSense-style topics, each camera at 3 Hz on its own clock, 16UC1 depth, poses from '
              '/tf_static (the calibration file), the robot state interpolated to each frame\'s stamp. The perceived '
              'start states differ by a little, so the planner may choose another grasp from the same scene.',
              '- The franky lab. The bridge\'s franky backend sends each skill as franky motions over libfranka\'s '
              'protocol to franky-sim\'s FR3: another arm, another hand (a position target clipped at the force, '
              'plain sliding friction), libfranka\'s impedance control at 1 kHz: a world the MDEs were not '
              'trained in.',
              '- The judge. Emulated: /panda_bridge/true_state; lab: /lab/true_state (the stack never reads it).']
    lines += ['', '## Goals not reached', '']
    missed = [r for r in rows if not r['reached']]
    lines += [f'- {r["path"]}, {r["task"]} seed {r["seed"]}: {r["message"]}'
              + (f' (then recovered: {r["recovered"]})' if r.get('recovered') else '') for r in missed] or ['- none']
    return '\n'.join(lines) + '\n'


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--seeds', type=int, default=10)
    ap.add_argument('--first-seed', type=int, default=10000)
    ap.add_argument('--timeout', type=float, default=60.0, help='planning time per goal (s)')
    ap.add_argument('--paths', nargs='*', default=list(PATHS), choices=list(PATHS))
    ap.add_argument('--out', default=str(ROOT / 'bench' / 'results'))
    ap.add_argument('--name', default='lab', help='the result files: bench/results/NAME.md and NAME.json')
    args = ap.parse_args()
    os.environ['ROS_DOMAIN_ID'] = str(own_domain())
    seeds = list(range(args.first_seed, args.first_seed + args.seeds))
    load0, t0 = os.getloadavg()[0], time.time()
    rows = []
    for path in args.paths:
        stack_file, ns = PATHS[path]
        rows += run_path(path, stack_file, ns, seeds, args.timeout)
    text = report(rows, args, time.time() - t0, (load0, os.getloadavg()[0]))
    out = pathlib.Path(args.out)
    (out / f'{args.name}.md').write_text(text)
    (out / f'{args.name}.json').write_text(json.dumps(rows, indent=1))
    print(text)
    return 0


if __name__ == '__main__':
    sys.exit(main())
