"""Candidate third tasks (issue 40): does some step every successful plan needs want the simulator?

For each candidate scene (bench/task_candidates/*.yaml, beside rod_in_box as the reference) and
seeded start states of the `task_design` seed range, in process (no graph), with the emulated arm
as the real world:

- the ceiling: the simplest sound plan, executed. The candidate's designed grasp of the target rod
  (its centre; near its +x end where a bar covers the centre), then the first `drop_calls` pose
  generated from the true state after the pick (bench_ceiling's plan). Where that misses, each
  other generated drop is tried from the same start (so "some plan of the generators' works" is
  reported beside "the first drop works").
- single-model plans: the cheapest two-step plan (a pick of the target rod from `pick_calls`, a drop
  from `drop_calls` of the state the model predicts after it) that the model predicts reaches the
  goal, as a planner that trusts the model would choose it; executed open loop on the arm. For
  Analytical (Pick & Place) and for the simulator.
- the deviation d (mde_estimators.deviation, the MDE labels' distance) of each model's prediction
  on the ceiling's executed steps (the pick and the drop), from the step's true start state,
  against the skill's d_max (the task files' planner.d_max).

Every outcome is judged with Task.goal_problem on the true state 1 s after the last step
(bench_ceiling's strict test). Writes bench/results/task_candidates.md and .json.

    eval "$(./mde env)" && python bench/bench_task_candidates.py [--seeds 24] [--candidates ...]
"""
from __future__ import annotations

import argparse
import datetime
import json
import math
import os
import pathlib
import platform
import re
import sys
import time

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parent.parent
for p in (ROOT / 'src').iterdir():
    sys.path.insert(0, str(p))
os.environ.setdefault('MUJOCO_GL', 'egl')

from mde_core.geometry import pitch_of_axis  # noqa: E402
from mde_core.skills import SkillError, drop_calls, pick_calls, skill_cost  # noqa: E402
from mde_core.tasks import Task, load_task  # noqa: E402
from mde_core.world import SkillCall, WorldState  # noqa: E402
from mde_estimators.deviation import state_deviation  # noqa: E402
from mde_models.models import make_model  # noqa: E402
from panda_emulation.emulator import EmulatedWorld  # noqa: E402

from mde_core import seeds  # noqa: E402

SETTLE_S = 1.0          # simulated seconds after the last step before judging (bench_ceiling's)
GRASPS = {'centre': 0, 'end': 1}   # index into pick_calls: the centre, near the +x end
# name: (task, the designed grasp of the ceiling's plan, what the candidate is)
CANDIDATES = {
    'rod_in_box': ('rod_in_box', 'centre', 'the reference: the paper\'s RodInBox'),
    'rod_under_bar': ('bench/task_candidates/rod_under_bar.yaml', 'end',
                      '(a) rod centres under a bar, only end grasps reach them; a deep box'),
    'rod_under_bar_long': ('bench/task_candidates/rod_under_bar_long.yaml', 'end',
                           '(a) as rod_under_bar, a longer box (0.44) so that a pivoted rod can lie down'),
    'rod_under_bar_wide': ('bench/task_candidates/rod_under_bar_wide.yaml', 'end',
                           '(a) as rod_under_bar, a box wide enough (0.336 x 0.316 inside) for the 0.26 rod to lie flat either way'),
    'rod_under_bar_y': ('bench/task_candidates/rod_under_bar_y.yaml', 'end',
                        '(a) rod_under_bar turned a quarter turn: rods along y, the transit to the box along them'),
    'rod_under_bar_y2': ('bench/task_candidates/rod_under_bar_y2.yaml', 'end',
                         '(a) as rod_under_bar_y, the box 0.56 long so that a released pivoted rod can lie down'),
    'rod_under_bar_y3': ('bench/task_candidates/rod_under_bar_y3.yaml', 'end',
                         '(a) as rod_under_bar_y2, the simulator as fine as the carry over the rim needs (model_options)'),
    'rod_under_bar_y4': ('bench/task_candidates/rod_under_bar_y4.yaml', 'end',
                         '(a) as rod_under_bar_y3, the rods 0.12 apart so that a hand at one\'s end clears the other'),
    'narrow_bin': ('bench/task_candidates/narrow_bin.yaml', 'centre',
                   '(c) a narrow, tall bin: the drop\'s outcome depends on rod-bin contact'),
}
# How each candidate's numbers were chosen, said beside its figures
NOTES = {
    'rod_under_bar': 'Design: the bar\'s width (0.06 along the rods) from the hand\'s footprint (start.hand_footprint: '
                     '0.064 along a rod): it covers the centre and half-way grasps and leaves the end grasps clear; its '
                     'underside (0.13) above where a rod hanging from an end grasp passes. The box depth (0.18) was set '
                     'before this run from bench_ceiling (end grasps into rod_in_box\'s 0.10 box: 1/20, the rod leaning '
                     '0.02-0.06 m above the rim) and a pilot on seed 70000; nothing was tuned on this run.',
    'rod_under_bar_long': 'Design: rod_under_bar with the box 0.44 long (was 0.32), so that a rod toppling towards its '
                          'raised end could lie down before the +x wall; chosen from rod_under_bar\'s failures on seeds '
                          '70000-70023 (rod_1 at rest at 33-42 deg) before this run. Its failures showed the rods at rest '
                          'across the box (along y, on a wall\'s rim), not on the +x wall.',
    'rod_under_bar_y2': 'Design, iterated on seeds 70100-70123 only (pilots of single episodes on 70101-70105, then this '
                        'candidate\'s full run there) and reported unchanged on 70200-70223: the rods along y with the '
                        'designed end grasp at their -y end, so that the transit to the box runs along the rod, in the '
                        'plane it pivots in (a transit across it turned it round and lost it); the box 0.56 long so that '
                        'a released rod, which slides towards its grasped end, lies down before the far wall (0.36 and '
                        '0.46 long boxes: rod_1 at rest on the far wall\'s rim in the pilots; 0.04 deeper: lost in transit).',
    'rod_under_bar_y3': 'Design, iterated on seeds 70100-70107 only (probes of single steps; the task file says what '
                        'each probe showed): rod_under_bar_y2\'s scene unchanged, the simulator\'s view of the task '
                        '(model_options: the emulated world\'s contact set, a 2 ms step, torsion at the pads, the arm\'s '
                        'mean transit speed) as fine as the rod\'s drag over the near rim needs.',
    'rod_under_bar_y4': 'Design: rod_under_bar_y3 with start.min_rod_gap 0.12 (was 0.05), from the hand\'s footprint '
                        'across a rod (0.104 each side) and the other rod\'s half width, after y3\'s report on 70300-70323 '
                        'lost 2 of 24 end grasps to the open fingers landing on the other rod; nothing else changed.',
    'narrow_bin': 'Design: the narrowest bin drop_calls still serves (the closed fingers, 0.035 each side of the '
                  'rod, plus edge_margin), 0.20 tall; set before this run, nothing tuned on it.',
}
MODELS = ('analytical_pick_place', 'simulator')
LABEL = {'analytical_pick_place': 'Analytical (Pick & Place)', 'simulator': 'Simulator'}


def _task_arg(path: str) -> str:
    """A candidate's task as load_task and the emulator take it: a name, or a path from the repository root."""
    return str(ROOT / path) if path.endswith('.yaml') else path


def execute(world: EmulatedWorld, task_arg: str, seed: int, rod: str, plan: list[SkillCall]) -> dict:
    """Run the plan open loop from the seeded start; each step's start and end state, and the
    goal test after the world has come to rest."""
    state = world.reset(task_arg, seed)
    task = world.task
    steps, failure = [], ''
    for i, call in enumerate(plan):
        r = world.execute(call)
        steps.append({'call': call, 'start': state, 'end': r.final_state, 'success': r.success,
                      'outcome': r.outcome, 'message': r.message})
        state = r.final_state
        if not r.success:
            failure = f'step {i + 1} ({call.skill}) failed on the arm: {r.message}'
            break
    final = world.settle(SETTLE_S)
    problem = task.goal_problem(final, rod)
    end = final.object(rod)
    return {'steps': steps, 'goal': problem == '', 'failure': failure or (f'after the plan: {problem}' if problem else ''),
            'final_position': [round(float(v), 3) for v in end.position],
            'final_pitch_deg': round(math.degrees(pitch_of_axis(end.quaternion)), 1)}


def ceiling(world: EmulatedWorld, task_arg: str, seed: int, rod: str, grasp: str) -> tuple[dict, dict]:
    """The designed grasp, then the first drop from the true state after it; where that does not
    reach the goal, the other generated drops from the same start. (first-drop run, summary)."""
    s0 = world.reset(task_arg, seed)
    task = world.task
    pick = pick_calls(s0, rod, task=task, keep_blocked=True)[GRASPS[grasp]]
    r = world.execute(pick)
    if not r.success:
        run = execute(world, task_arg, seed, rod, [pick])
        return run, {'first_drop': False, 'any_drop': False, 'drops': 0, 'failure': run['failure']}
    drops = drop_calls(r.final_state, task)
    if not drops:
        run = execute(world, task_arg, seed, rod, [pick])
        run['failure'] = 'step 2: no drop pose fits the container in this state'
        return run, {'first_drop': False, 'any_drop': False, 'drops': 0, 'failure': run['failure']}
    first = execute(world, task_arg, seed, rod, [pick, drops[0]])
    summary = {'first_drop': first['goal'], 'any_drop': first['goal'], 'drops': len(drops), 'failure': first['failure']}
    for k, drop in enumerate(drops[1:], start=2):
        if summary['any_drop']:
            break
        if execute(world, task_arg, seed, rod, [pick, drop])['goal']:
            summary['any_drop'], summary['winning_drop'] = True, k
    return first, summary


def best_plan(model, s0: WorldState, rod: str, task: Task) -> tuple[list[SkillCall], str, int]:
    """The cheapest pick-then-drop plan the model predicts puts the rod in the container (the
    skills' path length, the planner's cost): (plan or [], grasp index, predictions made)."""
    picks = pick_calls(s0, rod, task=task, keep_blocked=True)
    after = model.predict([s0] * len(picks), picks, task)
    states, calls, firsts = [], [], []
    for i, (pick, pred) in enumerate(zip(picks, after)):
        if not pred.applicable:
            continue
        try:
            drops = drop_calls(pred.next_state, task)
        except SkillError:          # the model predicts the rod is not held
            continue
        states += [pred.next_state] * len(drops)
        calls += drops
        firsts += [(i, pick)] * len(drops)
    if not calls:
        return [], '', len(picks)
    ends = model.predict(states, calls, task)
    best, best_cost = None, math.inf
    for (i, pick), s1, drop, pred in zip(firsts, states, calls, ends):
        if not pred.applicable or task.goal_problem(pred.next_state, rod):
            continue
        cost = skill_cost(s0, pick, task) + skill_cost(s1, drop, task)
        if cost < best_cost:
            best, best_cost = (i, [pick, drop]), cost
    if best is None:
        return [], '', len(picks) + len(calls)
    return best[1], str(best[0]), len(picks) + len(calls)


def picks_and_trusted(world: EmulatedWorld, task_arg: str, seed: int, rod: str, models: dict,
                      d_max: dict) -> tuple[list[dict], dict]:
    """Every generated grasp of the target rod, executed: does the arm hold the rod, and how far is
    each model's prediction (d). Then whether a plan of steps that Analytical (Pick & Place)
    predicts within d_max exists (a perfect MDE's view: what `multi_queue` could do without the
    simulator): for each grasp the analytical model predicts within d_max, the cheapest drop it
    predicts puts the rod in the container (generated from its own predicted state), executed."""
    task = world.task
    s0 = world.reset(task_arg, seed)
    picks = pick_calls(s0, rod, task=task, keep_blocked=True)
    ana = models['analytical_pick_place']
    rows: list[dict] = []
    trusted: dict = {'exists': False, 'grasp': 'none', 'tried': []}
    for i, pick in enumerate(picks):
        run = execute(world, task_arg, seed, rod, [pick])
        st = run['steps'][0]
        d = deviations(models, task, run['steps'])['pick']
        end = st['end'].object(rod)
        rows.append({'grasp': grasp_name(str(i)), 'held': st['success'], 'outcome': st['outcome'], 'd': d,
                     'pitch_deg': round(math.degrees(pitch_of_axis(end.quaternion)), 1)})
        if trusted['exists'] or not st['success'] or d['analytical_pick_place'] is None \
                or d['analytical_pick_place'] >= d_max['pick']:
            continue
        pred = ana.predict([s0], [pick], task)[0].next_state
        drops = sorted(drop_calls(pred, task), key=lambda c: skill_cost(pred, c, task))
        ends = ana.predict([pred] * len(drops), drops, task)
        drop = next((c for c, e in zip(drops, ends) if e.applicable and not task.goal_problem(e.next_state, rod)), None)
        if drop is None:
            trusted['tried'].append({'grasp': grasp_name(str(i)), 'result': 'no drop predicted to reach the goal'})
            continue
        res = execute(world, task_arg, seed, rod, [pick, drop])
        dd = deviations(models, task, res['steps']).get('lift_and_drop', {}).get('analytical_pick_place')
        ok = res['goal'] and dd is not None and dd < d_max['lift_and_drop']
        trusted['tried'].append({'grasp': grasp_name(str(i)), 'goal': res['goal'], 'd_drop': dd, 'failure': res['failure']})
        if ok:
            trusted.update(exists=True, grasp=grasp_name(str(i)))
    return rows, trusted


def deviations(models: dict, task: Task, steps: list[dict]) -> dict:
    """Each model's d on each executed step of a run, predicted from the step's true start state."""
    out: dict[str, dict[str, float | None]] = {}
    for st in steps:
        call = st['call']
        for name, model in models.items():
            pred = model.predict([st['start']], [call], task)[0]
            d = state_deviation(pred.next_state, st['end']) if pred.applicable else None
            out.setdefault(call.skill, {})[name] = None if d is None else round(float(d), 4)
    return out


def grasp_name(index: str) -> str:
    return {'': 'none', '0': 'centre', '1': 'end (+x)', '2': 'end (-x)', '3': 'half way (+x)', '4': 'half way (-x)'}[index]


def run_candidate(name: str, n_seeds: int, first_seed: int, models: dict, log) -> list[dict]:
    path, grasp, _ = CANDIDATES[name]
    d_max = _d_max()
    task_arg = _task_arg(path)
    task = load_task(task_arg)
    world = EmulatedWorld(task_arg)
    out = []
    for seed in range(first_seed, first_seed + n_seeds):
        rod = f'rod_{seed % 2}'
        t0 = time.perf_counter()
        run, summary = ceiling(world, task_arg, seed, rod, grasp)
        ep: dict = {'candidate': name, 'seed': seed, 'rod': rod, 'ceiling': summary,
                    'ceiling_final': {'position': run['final_position'], 'pitch_deg': run['final_pitch_deg']},
                    'key_d': deviations(models, task, run['steps']), 'plans': {}}
        ep['grasps'], ep['analytical_trusted'] = picks_and_trusted(world, task_arg, seed, rod, models, d_max)
        s0 = world.reset(task_arg, seed)
        for m, model in models.items():
            plan, g, n_pred = best_plan(model, s0, rod, task)
            if not plan:
                ep['plans'][m] = {'found': False, 'goal': False, 'grasp': 'none', 'predictions': n_pred,
                                  'failure': 'no two-step plan predicted to reach the goal'}
                continue
            res = execute(world, task_arg, seed, rod, plan)
            ep['plans'][m] = {'found': True, 'goal': res['goal'], 'grasp': grasp_name(g), 'predictions': n_pred,
                              'failure': res['failure'], 'calls': [str(c) for c in plan],
                              'step_d': deviations(models, task, res['steps'])}
        ep['wall_s'] = round(time.perf_counter() - t0, 1)
        out.append(ep)
        log(f"{name} seed {seed} {rod}: ceiling {'IN' if summary['first_drop'] else 'any' if summary['any_drop'] else 'FAILED'}"
            f" | analytical-trusted plan {'yes, ' + ep['analytical_trusted']['grasp'] if ep['analytical_trusted']['exists'] else 'no'}"
            f" | " + ' | '.join(f"{m}: {p['grasp']} {'IN' if p['goal'] else 'FAILED ' + p['failure'][:70]}"
                                for m, p in ep['plans'].items()) + f" ({ep['wall_s']} s)")
    return out


def _shown(path: pathlib.Path) -> str:
    """A path as the reproduce line gives it: from the repository root where it lies inside."""
    try:
        return str(path.resolve().relative_to(ROOT))
    except ValueError:
        return str(path)


def _rate(k: int, n: int) -> str:
    return f'{k}/{n} ({100.0 * k / max(1, n):.0f}%)'


def _d_stats(values: list[float | None], d_max: float) -> str:
    v = [x for x in values if x is not None]
    if not v:
        return 'no prediction'
    return f'{np.median(v):.3f}, {sum(x < d_max for x in v)}/{len(values)} < {d_max:g}'


def _d_max() -> dict[str, float]:
    return {k: float(v) for k, v in load_task('rod_in_box').raw['planner']['d_max'].items()}


def summarise(name: str, eps: list[dict], d_max: dict) -> dict:
    """The candidate's figures (counts over its start states)."""
    n = len(eps)
    s: dict = {'candidate': name, 'n': n, 'designed_grasp': CANDIDATES[name][1],
               'ceiling_first_drop': sum(e['ceiling']['first_drop'] for e in eps),
               'ceiling_any_drop': sum(e['ceiling']['any_drop'] for e in eps),
               # the goal reached with every step reported done by the arm (not a rod lost in transit landing in the box)
               'ceiling_clean': sum(e['ceiling']['first_drop'] and not e['ceiling']['failure'] for e in eps),
               'analytical_trusted_plan': sum(e['analytical_trusted']['exists'] for e in eps)}
    for m in MODELS:
        s[f'{m}_plan_goal'] = sum(e['plans'][m]['goal'] for e in eps)
        s[f'{m}_plan_found'] = sum(e['plans'][m]['found'] for e in eps)
        for skill in ('pick', 'lift_and_drop'):
            v = [e['key_d'].get(skill, {}).get(m) for e in eps if skill in e['key_d']]
            w = [x for x in v if x is not None]
            s[f'{m}_{skill}_median_d'] = float(np.median(w)) if w else None
            s[f'{m}_{skill}_under_d_max'] = sum(x < d_max[skill] for x in w)
            s[f'{m}_{skill}_n'] = len(v)
    s['ceiling_within_simulator'] = sum(
        e['ceiling']['first_drop'] and all((e['key_d'].get(k, {}).get('simulator') or math.inf) < d_max[k]
                                           for k in ('pick', 'lift_and_drop')) for e in eps)
    return s


def _count(items) -> str:
    out: dict[str, int] = {}
    for it in items:
        out[it] = out.get(it, 0) + 1
    return '; '.join(f'{k} ({v})' for k, v in sorted(out.items(), key=lambda kv: -kv[1]))


def report(episodes: list[dict], names: list[str], first_seed: int, n_seeds: int, walls: dict,
           out: pathlib.Path | None = None) -> tuple[str, list[dict]]:
    d_max = _d_max()
    default_out = ROOT / 'bench/results/task_candidates.md'
    opts = ((f' --first-seed {first_seed}' if first_seed != seeds.ranges()['task_design'][0] else '')
            + (f' --out {_shown(out)}' if out is not None and out.resolve() != default_out else ''))
    cmds = [f'python bench/bench_task_candidates.py --candidates {n}' + (f' --seeds {n_seeds}' if n_seeds != 24 else '')
            + opts for n in names]
    lines = ['# Candidate third tasks (issue 40): where the fast model is not enough', '',
             'Reproduce (one candidate a run; each run rewrites this report from every candidate measured so far): '
             f'`eval "$(./mde env)" && {" && ".join(cmds)}`', '',
             f'{datetime.date.today().isoformat()}, {platform.node() or "this machine"} ({os.cpu_count()} cores, shared '
             f'with other work, no GPU); wall time per candidate: '
             + ', '.join(f'{n} {walls[n]:.0f} s' for n in names)
             + f'. Seeds {first_seed}-{first_seed + n_seeds - 1} (`task_design` range, config/seeds.yaml) per '
             'candidate, target rod_(seed mod 2); in process, the emulated arm as the real world, the models built '
             'by make_model (the simulator serial).', '',
             'Columns: **ceiling**: the designed grasp, then the first `drop_calls` pose from the true state after it '
             '(in brackets: from that grasp, some generated drop reaches the goal; and the goals reached with both steps '
             'reported done by the arm, none a rod lost from the fingers on the way that landed in the container). '
             '**analytical-only plan**, '
             '**simulator-only plan**: the cheapest pick-then-drop plan (picks of the target rod by `pick_calls`, '
             'drops by `drop_calls` from the model\'s own predicted state; cost the skills\' path length, as the '
             'planner\'s) that the model predicts puts the rod in the container, executed open loop. '
             '**analytical-trusted plan**: a plan of steps that Analytical (Pick & Place) predicts within d_max '
             'on the arm reaches the goal (a perfect MDE\'s view: the goal without the simulator; per grasp the '
             'analytical model predicts within d_max, its cheapest drop predicted to reach the goal is executed). '
             '**d pick / d drop**: each model\'s deviation on the ceiling\'s executed pick and drop, predicted from '
             'the true start state of the step, median (m) and how many under d_max '
             f'(pick {d_max["pick"]:g}, lift_and_drop {d_max["lift_and_drop"]:g} m). **ceiling within the simulator\'s '
             'd_max**: the ceiling reached the goal and the simulator predicted both its steps within d_max. '
             f'Goals: Task.goal_problem on the true state {SETTLE_S:.0f} s after the last step.', '',
             '| candidate | designed grasp | ceiling | analytical-only plan reaches the goal | simulator-only plan '
             'reaches the goal | analytical-trusted plan | d pick, analytical | d pick, simulator | d drop, analytical '
             '| d drop, simulator | ceiling within the simulator\'s d_max |',
             '|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|']
    summaries = []
    for name in names:
        eps = [e for e in episodes if e['candidate'] == name]
        s = summarise(name, eps, d_max)
        summaries.append(s)
        n = s['n']
        cells = [_d_stats([e['key_d'].get(skill, {}).get(m) for e in eps if skill in e['key_d']], d_max[skill])
                 for skill in ('pick', 'lift_and_drop') for m in MODELS]
        lines.append(f"| {name} | {s['designed_grasp']} | {_rate(s['ceiling_first_drop'], n)} "
                     f"[{s['ceiling_any_drop']}; {s['ceiling_clean']}] | "
                     f"{_rate(s['analytical_pick_place_plan_goal'], n)} | {_rate(s['simulator_plan_goal'], n)} | "
                     f"{_rate(s['analytical_trusted_plan'], n)} | " + ' | '.join(cells)
                     + f" | {_rate(s['ceiling_within_simulator'], n)} |")
    lines += ['', 'The issue\'s criteria: ceiling >= 95 %; Analytical (Pick & Place)-only plans fail on the arm in '
              '>= 70 % of start states; the simulator predicts the needed step within d_max in most of them '
              '(and the analytical model does not).', '',
              'Every grasp of the target rod, executed (all candidates\' start states): held by the arm; each '
              'model\'s d on the pick, median (m) and how many under d_max; the rod\'s pitch after the lift.', '',
              '| candidate | grasp | held | d, analytical | d, simulator | pitch (deg, median) |',
              '|---|---|---:|---:|---:|---:|']
    for name in names:
        eps = [e for e in episodes if e['candidate'] == name]
        for g in ('centre', 'half way (+x)', 'half way (-x)', 'end (+x)', 'end (-x)'):
            rows = [r for e in eps for r in e['grasps'] if r['grasp'] == g]
            lines.append(f"| {name} | {g} | {_rate(sum(r['held'] for r in rows), len(rows))} | "
                         + ' | '.join(_d_stats([r['d'].get(m) for r in rows], d_max['pick']) for m in MODELS)
                         + f" | {np.median([r['pitch_deg'] for r in rows]):.1f} |")
    lines.append('')
    for name, s in zip(names, summaries):
        eps = [e for e in episodes if e['candidate'] == name]
        n = s['n']
        ana_fail = n - s['analytical_pick_place_plan_goal']
        lines += [f'## {name}: {CANDIDATES[name][2]}', ''] + ([NOTES[name], ''] if name in NOTES else []) + [
                  f"- ceiling {s['ceiling_first_drop']}/{n} (some generated drop: {s['ceiling_any_drop']}/{n}): "
                  f"{'meets' if s['ceiling_first_drop'] >= 0.95 * n else 'misses'} >= 95 %; with every step reported "
                  f"done by the arm (no rod lost from the fingers on the way that landed in the container anyway): "
                  f"{s['ceiling_clean']}/{n}",
                  f"- Analytical-only plans fail on the arm in {ana_fail}/{n}: "
                  f"{'meets' if ana_fail >= 0.7 * n else 'misses'} >= 70 %",
                  f"- a plan of analytical-trusted steps reaches the goal in {s['analytical_trusted_plan']}/{n} "
                  f"(grasps: {_count(e['analytical_trusted']['grasp'] for e in eps)})",
                  f"- the simulator predicts the ceiling's pick within d_max in {s['simulator_pick_under_d_max']}/"
                  f"{s['simulator_pick_n']}, its drop in {s['simulator_lift_and_drop_under_d_max']}/"
                  f"{s['simulator_lift_and_drop_n']}; the analytical model in {s['analytical_pick_place_pick_under_d_max']}/"
                  f"{s['analytical_pick_place_pick_n']} and {s['analytical_pick_place_lift_and_drop_under_d_max']}/"
                  f"{s['analytical_pick_place_lift_and_drop_n']}"]
        for m in MODELS:
            lines.append(f"- {LABEL[m]}-only plans' grasps: {_count(e['plans'][m]['grasp'] for e in eps)}")
            fails = [_reason(e['plans'][m]['failure']) for e in eps if not e['plans'][m]['goal']]
            if fails:
                lines.append(f'- {LABEL[m]}-only failures: {_count(fails)}')
        fails = [_reason(e['ceiling']['failure']) for e in eps if not e['ceiling']['first_drop']]
        if fails:
            lines.append(f'- ceiling failures: {_count(fails)}')
        lucky = [_reason(e['ceiling']['failure']) for e in eps if e['ceiling']['first_drop'] and e['ceiling']['failure']]
        if lucky:
            lines.append(f'- ceiling goals with a step the arm reported failed: {_count(lucky)}')
        lines.append('')
    lines += ['Candidate (b) of the issue, a rod leaning on a wall and picked as it lies, is not measured: '
              'Task.start_state draws rods lying level, and pick_calls puts every grasp at the rod centre\'s height '
              'along its axis in the table plane, so a leaning rod needs a start distribution and grasps of its own '
              'before it can be measured with the project\'s generators.', '',
              'Per start state: `bench/results/task_candidates.json` (each plan\'s calls and failure, every grasp, '
              'the models\' d on every executed step).', '']
    return '\n'.join(lines), summaries


def _reason(failure: str) -> str:
    """A failure message with its numbers cut, so that alike failures count together."""
    text = re.sub(r'-?\d+(\.\d+)?', '#', failure)
    return re.sub(r'rod_#', 'the rod', text)[:150]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--seeds', type=int, default=24)
    ap.add_argument('--first-seed', type=int, default=seeds.ranges()['task_design'][0])
    ap.add_argument('--candidates', nargs='+', default=list(CANDIDATES),
                    help=f'names ({", ".join(CANDIDATES)}) or task files (.yaml): a file is measured under its '
                         'task name, with the designed grasp of --grasp')
    ap.add_argument('--grasp', choices=list(GRASPS), default='end', help='the ceiling\'s grasp for a candidate given as a file')
    ap.add_argument('--out', default=str(ROOT / 'bench/results/task_candidates.md'))
    ap.add_argument('--report-only', action='store_true', help='measure nothing: the report from the kept episodes')
    args = ap.parse_args()
    for i, c in enumerate(args.candidates):
        if c.endswith('.yaml'):   # a file of one's own: registered for this run under its task's name
            path = pathlib.Path(c).resolve()
            name = load_task(str(path)).name
            shown = _shown(path)
            CANDIDATES[name] = (shown, args.grasp, f'a candidate from {shown}')
            args.candidates[i] = name
        elif c not in CANDIDATES:
            print(f'unknown candidate {c!r}: one of {", ".join(CANDIDATES)}, or a task file (.yaml)', file=sys.stderr)
            return 2
    lo, hi = seeds.ranges()['task_design']
    if not (lo <= args.first_seed and args.first_seed + args.seeds - 1 <= hi):
        print(f'seeds must lie in the task_design range {lo}-{hi} (config/seeds.yaml)', file=sys.stderr)
        return 2
    out = pathlib.Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    models = {} if args.report_only else {m: make_model(m, **({'workers': 1} if m == 'simulator' else {})) for m in MODELS}
    for name in [] if args.report_only else args.candidates:
        t0 = time.perf_counter()
        eps = run_candidate(name, args.seeds, args.first_seed, models, lambda s: print(s, flush=True))
        # each candidate's episodes are kept on their own, so that candidates can be measured one run each
        out.with_suffix(f'.{name}.json').write_text(json.dumps(
            {'candidate': name, 'seeds': [args.first_seed, args.first_seed + args.seeds - 1],
             'wall_s': round(time.perf_counter() - t0, 1), 'episodes': eps}, indent=1, default=str) + '\n')
    parts = {n: json.loads(out.with_suffix(f'.{n}.json').read_text()) for n in CANDIDATES
             if out.with_suffix(f'.{n}.json').is_file()}
    ranges = {tuple(p['seeds']) for p in parts.values()}
    if len(ranges) > 1:
        print(f'the candidates measured so far used different seeds ({sorted(ranges)}): rerun them alike', file=sys.stderr)
        return 1
    first, last = ranges.pop()
    episodes = [e for p in parts.values() for e in p['episodes']]
    text, summaries = report(episodes, list(parts), first, last - first + 1, {n: p['wall_s'] for n, p in parts.items()},
                             out)
    print(text)
    out.write_text(text)
    out.with_suffix('.json').write_text(json.dumps({'summary': summaries, 'seeds': [first, last],
                                                    'wall_s': {n: p['wall_s'] for n, p in parts.items()},
                                                    'episodes': episodes}, indent=1, default=str) + '\n')
    return 0


if __name__ == '__main__':
    sys.exit(main())
