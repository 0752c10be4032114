"""Planner collections over one and two arms on this machine: transitions an hour, the CPU of each
part of an arm, and where a transition's time goes.

    python bench/bench_arms.py [--episodes 6] [--task rod_in_box]

Runs `./mde collect --arms N` (mdecli.collect.collect_planned: N arms under /arm_K, shared model
and MDE services, one recorder and bag per arm) for N = 1 and 2 on the same episodes (training
seeds from 7500, thrown away afterwards), one after the other, with the methods a planner
collection uses by default (single_model with each model, random). Before each graph goes down,
the CPU time of every node process is read from /proc. Reports transitions an hour, the speed-up of
two arms over one, CPU seconds per transition by part (bridge = the emulated arm and its cameras'
rendering; perception; planner; models; MDE; recorder), the load around each run, and a
projection for 8 such machines with what it assumes. Writes bench/results/arms.md and arms.json.
"""
from __future__ import annotations

import argparse
import json
import os
import pathlib
import resource
import sys
import tempfile
import time

ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

TICK = os.sysconf('SC_CLK_TCK')


def proc_cpu_s(pid: int) -> float:
    """utime + stime of a process and its waited-for children (s)."""
    try:
        fields = pathlib.Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
    except OSError:
        return 0.0
    return sum(int(fields[i]) for i in (11, 12, 13, 14)) / TICK


# frames: (render_during_skills, camera_rate_hz, what it is), and BRIDGE: the other bridge
# parameters of each setting (beside ./mde collect's own); every setting renders after each skill
# and at each goal's start
FRAMES = {
    'always': (True, 2.0, "the stack's default: frames at 2 Hz, skills included, and after each reset; "
                          "the arm's state at 20 Hz with /tf"),
    'between_skills': (False, 2.0, "./mde collect's before 2026-12-22: as always but no frame while a skill runs"),
    'events': (False, None, "./mde collect's now: no frame while a skill runs nor for a reset, 0.2 Hz between "
                            "events, the arm's state at 5 Hz without /tf"),
}
_STACK = {'state_rate_hz': 20.0, 'publish_arm_frames': True, 'render_after_reset': True}
BRIDGE: dict[str, dict] = {'always': _STACK, 'between_skills': _STACK}


def part_of(name: str) -> str:
    base = name.rpartition('/')[2]
    if base in ('analytical_pick_place', 'analytical_drawer', 'simulator'):
        return 'models'
    return {'panda_bridge': 'bridge', 'mde_planner': 'planner', 'transition_recorder': 'recorder'}.get(base, base)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--episodes', type=int, default=6)
    ap.add_argument('--task', default='rod_in_box')
    ap.add_argument('--seed', type=int, default=7500)
    ap.add_argument('--arms', type=int, nargs='+', default=[1, 2])
    ap.add_argument('--frames', nargs='+', choices=list(FRAMES), default=list(FRAMES),
                    help="the bridge's camera frames: " + '; '.join(f'{k}, {v[2]}' for k, v in FRAMES.items()))
    ap.add_argument('--out', default=str(ROOT / 'bench' / 'results'))
    args = ap.parse_args()
    from mde_estimators.bags import read_transitions

    from mdecli import domains
    from mdecli.collect import collect_planned
    claim = domains.claim_free_domain(domains.CANDIDATES)
    if claim is not None:
        os.environ['ROS_DOMAIN_ID'] = str(claim.domain)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for frames, n in [(f, n) for f in args.frames for n in args.arms]:
            out = pathlib.Path(tmp) / f'arms{n}_{frames}'
            cpu: dict[str, float] = {}
            timings: dict[str, float] = {}

            def read_cpu(launcher, cpu=cpu, sign=1.0):
                for c in launcher.children:
                    if c.proc is not None:
                        cpu[part_of(c.spec.name)] = cpu.get(part_of(c.spec.name), 0.0) + sign * proc_cpu_s(c.proc.pid)
                # this process: ./mde collect's own (its clients of every arm, the progress bar)
                me = resource.getrusage(resource.RUSAGE_SELF)
                cpu['collector'] = cpu.get('collector', 0.0) + sign * (me.ru_utime + me.ru_stime)
            load0, t0 = os.getloadavg()[0], time.perf_counter()
            # the CPU from the graph's readiness to the last goal: the nodes' start (imports, models,
            # renderers) is paid once a collection, not per transition
            rc = collect_planned(args.task, args.episodes, str(out), seed=args.seed, quiet=True, arms=n,
                                 after_ready=lambda launcher: read_cpu(launcher, sign=-1.0), before_stop=read_cpu,
                                 render_during_skills=FRAMES[frames][0], camera_rate_hz=FRAMES[frames][1],
                                 timings=timings, bridge_parameters=BRIDGE.get(frames))
            wall = time.perf_counter() - t0
            if rc != 0:
                raise SystemExit(f'collection over {n} arms failed')
            k = len(read_transitions([out]))
            rows.append(dict(arms=n, frames=frames, transitions=k, wall_s=wall, up_s=timings['up_s'],
                             collect_s=timings['collect_s'], per_hour=k / timings['collect_s'] * 3600,
                             per_hour_with_start=k / wall * 3600, load_before=load0, load_after=os.getloadavg()[0],
                             cpu_s_per_transition={p: v / k for p, v in sorted(cpu.items())}))
            print(f'{n} arm(s), frames {frames}: {k} transitions in {timings["collect_s"]:.0f} s once up '
                  f'({timings["up_s"]:.0f} s to start), {k / timings["collect_s"] * 3600:.0f} an hour; CPU s per transition: '
                  + ', '.join(f'{p} {v / k:.2f}' for p, v in sorted(cpu.items())), flush=True)
    parts = sorted({p for r in rows for p in r['cpu_s_per_transition']})
    lines = ['# Planner collections over one and two arms', '',
             f'{time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())}, {os.cpu_count()} cores; {args.episodes} {args.task} '
             f'episodes (seeds {args.seed}-{args.seed + args.episodes - 1}) per run, each episode one goal per method '
             '(single_model with each model, random), open loop; one run after the other. Settings (every one '
             'renders after each skill and at each goal\'s start): '
             + '; '.join(f'`{k}`, {FRAMES[k][2]}' for k in args.frames) + '.',
             f'Reproduce: `python bench/bench_arms.py --episodes {args.episodes} --task {args.task}`', '',
             'Rates and CPU from the moment every node is ready to the last goal\'s end (the graph\'s start, '
             'paid once a collection, in its own column).', '',
             '| frames | arms | transitions | start (s) | collecting (s) | transitions an hour | load before, after | '
             + ' | '.join(f'CPU s / transition: {p}' for p in parts) + ' |',
             '|---|---:|---:|---:|---:|---:|---|' + '---:|' * len(parts)]
    for r in rows:
        lines.append(f"| {r['frames']} | {r['arms']} | {r['transitions']} | {r['up_s']:.0f} | {r['collect_s']:.0f} | "
                     f"{r['per_hour']:.0f} | "
                     f"{r['load_before']:.1f}, {r['load_after']:.1f} | "
                     + ' | '.join(f"{r['cpu_s_per_transition'].get(p, 0.0):.2f}" for p in parts) + ' |')
    cores = os.cpu_count() or 1
    for frames in args.frames:
        one = next((r for r in rows if r['arms'] == 1 and r['frames'] == frames), None)
        if one is None:
            continue
        total = sum(one['cpu_s_per_transition'].values())
        lines.append(f"\nFrames {frames}: one arm's transition costs {total:.2f} CPU s in all, so {cores} cores cannot give "
                     f"more than {cores / total * 3600:.0f} an hour ({cores / total * 3600 / one['per_hour']:.2f}x one arm's "
                     f"{one['per_hour']:.0f}) with nothing else on them.")
        for r in rows:
            if r['arms'] > 1 and r['frames'] == frames:
                lines.append(f"{r['arms']} arms / 1 arm: **{r['per_hour'] / one['per_hour']:.2f}x** the transitions an hour.")
    base = 'events' if 'events' in args.frames else args.frames[-1]
    one = next((r for r in rows if r['arms'] == 1 and r['frames'] == base), None)
    if one:
        arm_cpu = sum(v for p, v in one['cpu_s_per_transition'].items()
                      if p in ('bridge', 'perception', 'planner', 'recorder', 'collector'))
        shared = sum(v for p, v in one['cpu_s_per_transition'].items() if p in ('models', 'mde'))
        per_machine = cores / max(arm_cpu + shared, 1e-9) * 3600
        lines += ['', f'## Projection: 8 machines like this one (frames {base})', '',
                  f'One transition costs {arm_cpu:.2f} CPU s in its arm (bridge, perception, planner, recorder, and the '
                  f'collecting process\'s client of it) and '
                  f'{shared:.2f} CPU s in the shared services (one arm\'s run). A machine whose {cores} cores are kept '
                  f'busy by enough arms makes at most {per_machine:.0f} transitions an hour; 8 machines on one domain '
                  f'at most {8 * per_machine:.0f}, assuming: the arms keep every core busy (this run\'s own '
                  'figure says how near one machine comes to it); the one set of shared services keeps up, '
                  f'{shared:.2f} CPU s per transition, {8 * shared * per_machine / 3600:.1f} cores for 8 machines '
                  '(where that is more than their host has, each machine runs its own graph on a domain of its own '
                  'and the bags are trained on together: nothing is shared but the files); DDS traffic between '
                  'hosts costs little beside the skills; the episodes are spread as here, each to the first free arm.']
    text = '\n'.join(lines) + '\n'
    out_dir = pathlib.Path(args.out)
    (out_dir / 'arms.md').write_text(text)
    (out_dir / 'arms.json').write_text(json.dumps(rows, indent=1) + '\n')
    print(text)
    if claim is not None:
        claim.release()
    return 0


if __name__ == '__main__':
    sys.exit(main())
