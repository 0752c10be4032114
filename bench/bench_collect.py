"""Direct collection's rate: transitions an hour with 1 and 2 worker processes, true and perceived states.

    python bench/bench_collect.py [--episodes 12] [--task rod_in_box]

Runs `./mde collect --direct` (mdecli.collect.collect_direct) on the same episodes (training seeds
from 7000, thrown away afterwards) in each configuration, one after another, and reports
transitions an hour, the CPU time the run's processes used per transition, and the load average
around each run (these machines are shared: a figure without its load says little). A worker's
spawn and its first scene (MuJoCo model, GL renderers) are part of the figure, as they are of
every collection. Writes bench/results/collect.md and collect.json.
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

CONFIGS = (('true states', False, 1), ('true states', False, 2), ('perceived (d435)', True, 1), ('perceived (d435)', True, 2))


def cpu_s() -> float:
    me, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return me.ru_utime + me.ru_stime + kids.ru_utime + kids.ru_stime


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--episodes', type=int, default=12)
    ap.add_argument('--task', default='rod_in_box')
    ap.add_argument('--seed', type=int, default=7000)
    ap.add_argument('--out', default=str(ROOT / 'bench' / 'results'))
    args = ap.parse_args()
    from mde_estimators.bags import read_transitions

    from mdecli.collect import collect_direct
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for k, (states, perceive, workers) in enumerate(CONFIGS):
            out = pathlib.Path(tmp) / f'run{k}'
            load0, c0, t0 = os.getloadavg()[0], cpu_s(), time.perf_counter()
            rc = collect_direct(args.task, args.episodes, str(out), seed=args.seed, quiet=True, perceive=perceive,
                                workers=workers)
            wall, cpu = time.perf_counter() - t0, cpu_s() - c0
            if rc != 0:
                raise SystemExit(f'collection failed ({states}, {workers} workers)')
            n = len(read_transitions([out]))
            rows.append(dict(states=states, workers=workers, transitions=n, wall_s=wall, per_hour=n / wall * 3600,
                             cpu_s_per_transition=cpu / n, load_before=load0, load_after=os.getloadavg()[0]))
            print(f'{states:18s} {workers} worker(s): {n} transitions in {wall:.0f} s, {n / wall * 3600:.0f} an hour, '
                  f'{cpu / n:.2f} CPU s each', flush=True)
    lines = ['# Direct collection: transitions an hour', '',
             f'{time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())}, {os.cpu_count()} cores; {args.episodes} {args.task} '
             f'episodes (seeds {args.seed}-{args.seed + args.episodes - 1}) per configuration, one configuration after '
             'another.', f'Reproduce: `python bench/bench_collect.py --episodes {args.episodes} --task {args.task}`', '',
             '| states | workers | transitions | wall (s) | transitions an hour | CPU s per transition | load before, after |',
             '|---|---:|---:|---:|---:|---:|---|']
    for r in rows:
        lines.append(f"| {r['states']} | {r['workers']} | {r['transitions']} | {r['wall_s']:.0f} | {r['per_hour']:.0f} | "
                     f"{r['cpu_s_per_transition']:.2f} | {r['load_before']:.1f}, {r['load_after']:.1f} |")
    for states in dict.fromkeys(r['states'] for r in rows):
        one = [r for r in rows if r['states'] == states and r['workers'] == 1]
        two = [r for r in rows if r['states'] == states and r['workers'] == 2]
        if one and two:
            lines.append(f"\n{states}: 2 workers / 1 = {two[0]['per_hour'] / one[0]['per_hour']:.2f}x.")
    text = '\n'.join(lines) + '\n'
    out_dir = pathlib.Path(args.out)
    (out_dir / 'collect.md').write_text(text)
    (out_dir / 'collect.json').write_text(json.dumps(rows, indent=1) + '\n')
    print(text)
    return 0


if __name__ == '__main__':
    sys.exit(main())
