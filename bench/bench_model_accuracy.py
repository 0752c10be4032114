"""Accuracy of each transition model against the emulated world (the paper's Table 1, d column).

Runs seeded episodes on the emulated Panda (plain Python, no graph): in rod_in_box, picks of each
rod at its centre, near each end and half way out, each followed by a drop above the box; in
rod_in_drawer, a pull of the drawer handle, then a pick (centre or end) and a drop into the
drawer. Every executed (state, skill call, next state) is a transition; each model predicts the
same transitions from the same states, and the deviation d between prediction and the emulated
outcome is reported per skill and model (mean, std, count, and how often the model had no
prediction). Writes bench/results/model_accuracy.md and .json.

    eval "$(./mde env)" && python bench/bench_model_accuracy.py [--seeds 5]
"""
from __future__ import annotations

import argparse
import datetime
import json
import pathlib
import sys
import time

ROOT = pathlib.Path(__file__).resolve().parent.parent
for p in [ROOT / 'bench', *(ROOT / 'src').iterdir()]:
    sys.path.insert(0, str(p))

from bench_models import accuracy_table  # noqa: E402
from mde_core.tasks import load_task  # noqa: E402
from mde_core.world import Transition  # noqa: E402
from mde_models.models import MODEL_NAMES  # noqa: E402

from mde_core import skills  # noqa: E402


def box_episodes(world, seeds: int, progress) -> list[Transition]:
    task = load_task('rod_in_box')
    out = []
    for seed in range(seeds):
        for rod in ('rod_0', 'rod_1'):
            for grasp in range(4):      # centre, near one end, near the other, half way out
                s0 = world.reset('rod_in_box', seed)
                pick = skills.pick_calls(s0, rod)[grasp]
                out += run(world, 'rod_in_box', s0, pick, f'box-{seed}-{rod}-{grasp}', 0, progress)
                if not out[-1].skill_succeeded:
                    continue
                drops = skills.drop_calls(out[-1].next_state, task)
                if not drops:
                    continue
                drop = drops[(seed + grasp) % len(drops)]
                out += run(world, 'rod_in_box', out[-1].next_state, drop, f'box-{seed}-{rod}-{grasp}', 1, progress)
    return out


def drawer_episodes(world, seeds: int, progress) -> list[Transition]:
    task = load_task('rod_in_drawer')
    out = []
    for seed in range(seeds):
        for rod in ('rod_0', 'rod_1'):
            for grasp in (0, 1):
                ep = f'drawer-{seed}-{rod}-{grasp}'
                s0 = world.reset('rod_in_drawer', seed)
                pull = skills.drawer_calls(s0, task)[seed % 3]
                out += run(world, 'rod_in_drawer', s0, pull, ep, 0, progress)
                s1 = out[-1].next_state
                pick = skills.pick_calls(s1, rod)[grasp]
                out += run(world, 'rod_in_drawer', s1, pick, ep, 1, progress)
                if not out[-1].skill_succeeded:
                    continue
                drops = skills.drop_calls(out[-1].next_state, task)
                if not drops:       # the pull did not open the drawer far enough for any drop
                    continue
                drop = drops[seed % len(drops)]
                out += run(world, 'rod_in_drawer', out[-1].next_state, drop, ep, 2, progress)
    return out


def run(world, task: str, state, call, episode: str, step: int, progress) -> list[Transition]:
    result = world.execute(call)
    progress()
    return [Transition(state, call, result.final_state, skill_succeeded=result.success, task=task,
                       episode_id=episode, step=step)]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--seeds', type=int, default=5)
    ap.add_argument('--out', default=str(ROOT / 'bench' / 'results' / 'model_accuracy'))
    args = ap.parse_args()
    from panda_emulation.emulator import EmulatedWorld
    from tqdm import tqdm
    world = EmulatedWorld('rod_in_box')
    total = args.seeds * 2 * 4 * 2 + args.seeds * 2 * 2 * 3
    bar = tqdm(total=total, desc='emulated skills', unit='skill')
    t0 = time.time()
    transitions = box_episodes(world, args.seeds, bar.update) + drawer_episodes(world, args.seeds, bar.update)
    bar.close()
    wall = time.time() - t0
    executed = [t for t in transitions if t.skill_succeeded]
    t1 = time.time()
    rows = accuracy_table(executed, MODEL_NAMES)
    t_models = time.time() - t1

    lines = ['# Transition models against the emulated world: deviation d per skill and model', '',
             f'{datetime.date.today().isoformat()}, 2 cores. {len(executed)} executed transitions '
             f'({len(transitions) - len(executed)} skills refused by the arm) from {args.seeds} seeds per task; '
             f'emulation {wall:.0f} s, all model predictions {t_models:.1f} s.',
             'd = |ee error| + 0.5 (|rod_0 error| + |rod_1 error|) + |drawer opening error| (m), the paper\'s '
             'distance. Every model predicts from the same observed state; "no prediction": the skill\'s '
             'precondition did not hold in that state for the model (e.g. lift_and_drop after an end grasp '
             'from which the rod had slipped out of the fingers).',
             f'Reproduce: `eval "$(./mde env)" && python bench/bench_model_accuracy.py --seeds {args.seeds}`', '',
             '| skill | model | n | no prediction | mean d (m) | std d (m) | median d (m) | max d (m) |',
             '|---|---|---:|---:|---:|---:|---:|---:|']
    for r in rows:
        lines.append(f"| {r['skill']} | {r['model']} | {r['n']} | {r['not_applicable']} | {r['mean_d']:.4f} | "
                     f"{r['std_d']:.4f} | {r.get('median_d', float('nan')):.4f} | {r.get('max_d', float('nan')):.4f} |")
    # The same picks split by where along the rod they grasp: the models' errors depend on it.
    grasp_names = {0: 'centre', 1: 'near an end', 2: 'near an end', 3: 'half way out'}
    lines += ['', 'Picks by grasp (rod_in_box and rod_in_drawer together):', '',
              '| grasp | model | n | mean d (m) | median d (m) | max d (m) |', '|---|---|---:|---:|---:|---:|']
    by_grasp = {}
    for t in executed:
        if t.skill.skill == 'pick':
            by_grasp.setdefault(grasp_names[int(t.episode_id.rsplit('-', 1)[1])], []).append(t)
    split_rows = []
    for grasp in ('centre', 'half way out', 'near an end'):
        for r in accuracy_table(by_grasp.get(grasp, []), MODEL_NAMES):
            split_rows.append(dict(r, grasp=grasp))
            lines.append(f"| {grasp} | {r['model']} | {r['n']} | {r['mean_d']:.4f} | {r['median_d']:.4f} | {r['max_d']:.4f} |")
    out = pathlib.Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.with_suffix('.md').write_text('\n'.join(lines) + '\n')
    out.with_suffix('.json').write_text(json.dumps({'rows': rows, 'picks_by_grasp': split_rows, 'seeds': args.seeds,
                                                    'transitions': len(executed)},
                                                   indent=1))
    print('\n'.join(lines))
    return 0


if __name__ == '__main__':
    sys.exit(main())
