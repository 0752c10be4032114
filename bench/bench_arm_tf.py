"""What the arm's links on /tf cost the bridge.

1. In process, interleaved call by call (so the shared machine's load hits both sides alike): the
   per-update time of the arm's frames (arm_frames.ArmFrames.transforms: MuJoCo forward kinematics
   and the parent-relative transforms) and of building their TFMessage, beside what the bridge's
   20 Hz state update already does (the emulator's true state and joint state, and their messages).
2. The bridge node's own process (emulated arm, cameras off so that rendering does not drown the
   figure), CPU per wall second with `publish_arm_frames` true and false, alternated.

Writes bench/results/arm_tf.md.

    eval "$(./mde env)" && python bench/bench_arm_tf.py [--calls 3000] [--seconds 20] [--rounds 2]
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
sys.path.insert(0, str(ROOT / 'bench'))
os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
os.environ.setdefault('MUJOCO_GL', 'egl')

from bench_foxglove import cpu_seconds  # noqa: E402

from mdecli.domains import own_domain  # noqa: E402
from mdecli.launcher import Launcher, NodeSpec, StackSpec  # noqa: E402

OUT = ROOT / 'bench' / 'results' / 'arm_tf.md'


def in_process(calls: int) -> dict[str, list[float]]:
    from builtin_interfaces.msg import Time
    from mde_core.world import WorldState
    from panda_bridge.arm_frames import ArmFrames
    from panda_bridge.node import arm_tf_message
    from panda_emulation.emulator import EmulatedWorld
    from sensor_msgs.msg import JointState

    from mde_core import ros_convert
    world = EmulatedWorld('rod_in_box')
    frames = ArmFrames()
    stamp = Time(sec=1, nanosec=2)
    out: dict[str, list[float]] = {k: [] for k in ('state update (existing)', 'arm frames: kinematics',
                                                   'arm frames: TFMessage build', 'arm frames: total')}
    for _ in range(calls):
        t0 = time.perf_counter()
        state, (names, pos, vel) = world.state_and_joints()   # as the node reads them
        robot = WorldState(state.ee_position, state.ee_quaternion, state.gripper_width, [])
        ros_convert.state_to_msg(robot, stamp=stamp)
        ros_convert.state_to_msg(state, stamp=stamp)
        js = JointState(name=list(names), position=[float(v) for v in pos], velocity=[float(v) for v in vel])
        js.header.stamp = stamp
        t1 = time.perf_counter()
        t = frames.transforms(names, pos)
        t2 = time.perf_counter()
        arm_tf_message(t, stamp)
        t3 = time.perf_counter()
        out['state update (existing)'].append(1e6 * (t1 - t0))
        out['arm frames: kinematics'].append(1e6 * (t2 - t1))
        out['arm frames: TFMessage build'].append(1e6 * (t3 - t2))
        out['arm frames: total'].append(1e6 * (t3 - t1))
    return out


def node_cpu(seconds: float, rounds: int) -> dict[bool, list[float]]:
    got: dict[bool, list[float]] = {True: [], False: []}
    os.environ['ROS_DOMAIN_ID'] = str(own_domain())   # a domain no other graph on the machine uses
    for _ in range(rounds):
        for on in (True, False):
            spec = NodeSpec(name='panda_bridge', package='panda_bridge', executable='bridge',
                            params_file='config/params/panda_bridge.yaml',
                            parameters={'publish_cameras': False, 'publish_arm_frames': on},
                            topics=['/joint_states'] + (['/tf'] if on else []))
            with Launcher(StackSpec('bench_arm_tf', [spec], 120.0), out=lambda line: None) as launcher:
                launcher.wait_ready(120.0)
                pid = launcher.children[0].proc.pid
                time.sleep(3.0)   # past start-up
                c0, w0 = cpu_seconds(pid), time.monotonic()
                time.sleep(seconds)
                got[on].append(100.0 * (cpu_seconds(pid) - c0) / (time.monotonic() - w0))
    return got


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--calls', type=int, default=3000)
    ap.add_argument('--seconds', type=float, default=20.0)
    ap.add_argument('--rounds', type=int, default=2)
    args = ap.parse_args()
    times = in_process(args.calls)
    cpu = node_cpu(args.seconds, args.rounds)
    stamp = datetime.datetime.now(datetime.UTC).strftime('%Y-%m-%d %H:%M UTC')
    load = os.getloadavg()
    base = statistics.median(times['state update (existing)'])
    lines = [f'# The arm\'s links on /tf: cost ({stamp}, {os.cpu_count()} cores shared, load average '
             f'{load[0]:.1f} / {load[1]:.1f} / {load[2]:.1f})', '',
             f'`python bench/bench_arm_tf.py --calls {args.calls} --seconds {args.seconds:g} --rounds {args.rounds}`', '',
             f'Per state update, in process, {args.calls} updates interleaved (microseconds):', '',
             '| part | median | p90 | p99 | median / existing update |', '|---|---:|---:|---:|---:|']
    for k, v in times.items():
        q = statistics.quantiles(v, n=100)
        lines.append(f'| {k} | {statistics.median(v):.0f} | {q[89]:.0f} | {q[98]:.0f} | {statistics.median(v) / base:.2f} |')
    total = statistics.median(times['arm frames: total'])
    lines += ['', f'At the bridge\'s 20 Hz state rate the frames cost {20 * total / 1e4:.2f} % of one core '
              f'(median {total:.0f} us x 20 / s).', '',
             f'The bridge node\'s process (emulated arm at rest, cameras off), CPU per wall second, % of one core, '
             f'{args.seconds:g} s per run, runs alternated:', '',
             '| publish_arm_frames | runs | median | each |', '|---|---:|---:|---|']
    for on in (True, False):
        lines.append(f'| {str(on).lower()} | {len(cpu[on])} | {statistics.median(cpu[on]):.1f} | '
                     + ', '.join(f'{c:.1f}' for c in cpu[on]) + ' |')
    diff = statistics.median(cpu[True]) - statistics.median(cpu[False])
    lines += ['', f'Difference of the medians: {diff:+.1f} % of a core (the runs\' own spread on the shared machine is '
              f'{max(cpu[True] + cpu[False]) - min(cpu[True] + cpu[False]):.1f} points).', '']
    text = '\n'.join(lines)
    print(text)
    OUT.write_text(text)
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
