"""What the Foxglove server costs: CPU of its process with no client, with a client connected and
subscribed to nothing, and with a client subscribed to the scene markers, the overhead image, its
camera info and /tf, beside the other nodes of the same graph in the same run.

Starts the emulated arm (cameras at their default 2 Hz), perception, viz and foxglove (each its own
process), then measures each phase for --seconds: CPU time (user + system, from /proc, the process
and its children) per wall second, as a percentage of one core, and what the client received.
Writes bench/results/foxglove.md.

    eval "$(./mde env)" && python bench/bench_foxglove.py [--seconds 20]
"""
from __future__ import annotations

import argparse
import datetime
import os
import pathlib
import socket
import sys
import time

ROOT = pathlib.Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / 'tests'))
os.environ.setdefault('ROS_DOMAIN_ID', str(60 + os.getpid() % 30))
os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')

from mdecli.launcher import Launcher, NodeSpec, StackSpec  # noqa: E402

TICK = os.sysconf('SC_CLK_TCK')
OUT = ROOT / 'bench' / 'results' / 'foxglove.md'


def free_port() -> int:
    with socket.socket() as s:
        s.bind(('127.0.0.1', 0))
        return s.getsockname()[1]


def cpu_seconds(pid: int) -> float:
    """User + system CPU time of a process and its descendants (live ones), seconds."""
    children: dict[int, list[int]] = {}
    times: dict[int, float] = {}
    for d in pathlib.Path('/proc').iterdir():
        if not d.name.isdigit():
            continue
        try:
            fields = (d / 'stat').read_text().rsplit(')', 1)[1].split()
        except OSError:
            continue
        children.setdefault(int(fields[1]), []).append(int(d.name))
        times[int(d.name)] = (int(fields[11]) + int(fields[12])) / TICK
    total, todo = 0.0, [pid]
    while todo:
        p = todo.pop()
        total += times.get(p, 0.0)
        todo += children.get(p, [])
    return total


def rss_mb(pid: int) -> float:
    for line in pathlib.Path(f'/proc/{pid}/status').read_text().splitlines():
        if line.startswith('VmRSS:'):
            return int(line.split()[1]) / 1024
    return 0.0


def measure(pids: dict[str, int], seconds: float, during=None) -> tuple[dict[str, float], float, object]:
    before = {n: cpu_seconds(p) for n, p in pids.items()}
    t0 = time.monotonic()
    extra = during(seconds) if during else time.sleep(seconds)
    wall = time.monotonic() - t0
    return {n: 100.0 * (cpu_seconds(p) - before[n]) / wall for n, p in pids.items()}, wall, extra


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--seconds', type=float, default=20.0)
    args = ap.parse_args()
    from viz.foxglove_client import FoxgloveClient
    port = free_port()
    nodes = [
        NodeSpec(name='panda_bridge', package='panda_bridge', executable='bridge',
                 params_file='config/params/panda_bridge.yaml', parameters={'task': 'rod_in_box'},
                 topics=['/overhead_camera/image_raw']),
        NodeSpec(name='perception', package='mde_perception', executable='perception',
                 params_file='config/params/perception.yaml', parameters={'task': 'rod_in_box'},
                 topics=['/perception/world_state']),
        NodeSpec(name='viz', package='mde_viz', executable='viz', params_file='config/params/viz.yaml',
                 topics=['/mde/scene']),
        NodeSpec(name='foxglove', package='mde_viz', executable='foxglove',
                 params_file='config/params/foxglove.yaml', parameters={'port': port}),
    ]
    rows = []
    with Launcher(StackSpec('bench_foxglove', nodes, 120.0), out=lambda line: None) as launcher:
        pids = {c.spec.name: c.proc.pid for c in launcher.children}
        time.sleep(5.0)   # past start-up
        idle, wall, _ = measure(pids, args.seconds)
        rows.append(('no client', idle, wall, '-'))
        with FoxgloveClient(f'ws://127.0.0.1:{port}') as fx:
            topics = ('/mde/scene', '/overhead_camera/image_raw', '/overhead_camera/camera_info', '/tf')
            channels = [fx.channel(t) for t in topics]
            fx.drain(2.0)
            connected, wall, _ = measure(pids, args.seconds, lambda s: fx.drain(s))
            rows.append((f'client connected, {len(fx.channels)} channels advertised, no subscription', connected, wall, '0'))
            subs = {fx.subscribe(c): c['topic'] for c in channels}
            fx.drain(3.0)

            def receive(s: float):
                got = fx.drain(s)
                counts = {t: 0 for t in topics}
                size = 0
                for sub, _, payload in got:
                    counts[subs[sub]] += 1
                    size += len(payload)
                return counts, size
            streaming, wall, (counts, size) = measure(pids, args.seconds, receive)
            rows.append(('client subscribed: ' + ', '.join(f'{t} {n / wall:.1f}/s' for t, n in counts.items()),
                         streaming, wall, f'{size / wall / 1e6:.2f} MB/s'))
        rss = rss_mb(pids['foxglove'])
    names = list(pids)
    stamp = datetime.datetime.now(datetime.UTC).strftime('%Y-%m-%d %H:%M UTC')
    lines = [f'# The Foxglove server\'s cost ({stamp}, {os.cpu_count()} cores, {args.seconds:g} s per phase)', '',
             'CPU per wall second, % of one core (user + system, /proc), of each process of one graph in one run:',
             'the emulated arm with both cameras at 2 Hz, perception, viz, foxglove. `python bench/bench_foxglove.py`.', '',
             '| phase | ' + ' | '.join(names) + ' | client received |', '|---|' + '---:|' * (len(names) + 1)]
    for label, cpu, _, recv in rows:
        lines.append(f'| {label} | ' + ' | '.join(f'{cpu[n]:.1f}' for n in names) + f' | {recv} |')
    fox_idle = rows[0][1]['foxglove']
    lines += ['', f'With no client the server costs {fox_idle:.2f} % of a core '
              f'({fox_idle / max(rows[0][1]["panda_bridge"], 1e-9) * 100:.1f} % of what the arm\'s process costs in the same '
              'phase): it holds no ROS subscription until a client subscribes, and looks for new topics every '
              f'2 s. Its resident memory at the end: {rss:.0f} MB.', '']
    text = '\n'.join(lines)
    print(text)
    OUT.write_text(text)
    return 0


if __name__ == '__main__':
    sys.exit(main())
