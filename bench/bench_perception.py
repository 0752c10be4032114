"""Perception benchmark: perceived vs true rod poses in the emulated world, on start layouts and
on the states the skills leave behind.

    MUJOCO_GL=egl .venv/bin/python bench/bench_perception.py [--box 100] [--drawer 30] [--picks 5]
                                                            [--box-episodes 30] [--drawer-episodes 22]

Part 1, start layouts: for every seed, EmulatedWorld.reset(task, seed) lays the rods out, the overhead
and hand cameras are rendered, and a fresh PerceptionPipeline turns them into a WorldState.
Part 2, post-skill states: seeded episodes run on the emulated arm in process (box: pick with a centre
or an end grasp, drop into the box; drawer: pull the drawer, pick, drop into the drawer). The
pipeline perceives at every phase change of every skill (as the node does at its camera rate) and
after each skill; the state after each skill is scored against the emulator's true state: per rod
case (held, flat on the table / box floor / drawer floor, tilted: leaning on a wall or across a
rim), position and tilt error, the held flag, every rod reported, the drawer opening, and the error
per confidence band. The same frames also go through an overhead-only pipeline
(`fuse_hand_view=False`), side by side. Part 3: a few pick-and-drop episodes sampled at every phase. Part 4: task switches on a
running graph (the bridge and perception nodes in their own processes).
Writes bench/results/perception.md, perception.json, perception_errors.png and
perception_confidence.png.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import pathlib
import platform
import sys
import time

os.environ.setdefault('MUJOCO_GL', 'egl')
ROOT = pathlib.Path(__file__).resolve().parent.parent
for p in (ROOT / 'src').iterdir():
    if p.is_dir() and str(p) not in sys.path:
        sys.path.insert(0, str(p))

import matplotlib  # noqa: E402

matplotlib.use('Agg')
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from mde_core.tasks import load_task  # noqa: E402
from mde_core.world import pitch_of_axis, wrap_half_turn  # noqa: E402
from panda_bridge.emulator import EmulatedWorld  # noqa: E402

from mde_core import skills  # noqa: E402
from mde_perception import Frame, PerceptionConfig, PerceptionPipeline  # noqa: E402

OVERHEAD, HAND = 'overhead_camera', 'hand_camera'
RESULTS = ROOT / 'bench' / 'results'


def frames(world):
    t0 = time.perf_counter()
    out = {c: Frame(*world.render(c), world.camera_model(c), world.sim_time) for c in (OVERHEAD, HAND)}
    return out, time.perf_counter() - t0


def perceive(pipeline, world):
    fr, render_s = frames(world)
    s = world.true_state()
    t0 = time.perf_counter()
    r = pipeline.update(fr[OVERHEAD], fr[HAND], s.ee_position, s.ee_quaternion, s.gripper_width)
    return r, time.perf_counter() - t0, render_s


def rod_errors(perceived, truth):
    for o in perceived.rods():
        t = truth.object(o.name)
        yield (o.name, float(np.linalg.norm(o.position - t.position)) * 1e3,
               abs(math.degrees(wrap_half_turn(o.yaw - t.yaw))), o, t)


def layouts(task_name: str, seeds: range) -> tuple[list[dict], list[float], list[float]]:
    world = EmulatedWorld(task_name)
    pipeline = PerceptionPipeline(task_name)
    rows, times, renders = [], [], []
    for seed in seeds:
        world.reset(task_name, seed)
        pipeline.reset()
        r, dt, rt = perceive(pipeline, world)
        times.append(dt)
        renders.append(rt)
        truth = world.true_state()
        for name, pos, yaw, o, t in rod_errors(r.state, truth):
            rows.append(dict(task=task_name, seed=seed, rod=name, pos_mm=pos, yaw_deg=yaw,
                             xy_mm=float(np.linalg.norm(o.position[:2] - t.position[:2])) * 1e3,
                             z_mm=float(o.position[2] - t.position[2]) * 1e3, confidence=o.confidence,
                             source=r.sources[name], problems=[p for p in r.problems if name in p]))
        if task_name == 'rod_in_drawer':
            d, td = r.state.object('drawer'), truth.object('drawer')
            rows.append(dict(task=task_name, seed=seed, rod='drawer', opening_err_mm=abs(d.joint_position - td.joint_position) * 1e3,
                             source=r.sources['drawer']))
    return rows, times, renders


def held_runs(seeds: range) -> list[dict]:
    """Pick the target rod and measure it while held (at each phase change) and after the drop."""
    task = load_task('rod_in_box')
    world = EmulatedWorld('rod_in_box')
    pipeline = PerceptionPipeline(task)
    out = []
    for seed in seeds:
        start = world.reset('rod_in_box', seed)
        pipeline.reset()
        perceive(pipeline, world)
        rod = 'rod_0' if seed % 2 == 0 else 'rod_1'
        samples = []
        last = [None]

        def feedback(phase, progress):
            if phase != last[0]:
                last[0] = phase
                r, _, _ = perceive(pipeline, world)
                samples.append((phase, r, world.true_state()))
        world.execute(skills.pick_calls(start, rod)[0], feedback=feedback)
        samples.append(('after pick', perceive(pipeline, world)[0], world.true_state()))
        world.execute(skills.drop_calls(world.true_state(), task)[0], feedback=feedback)
        samples.append(('after drop', perceive(pipeline, world)[0], world.true_state()))
        for phase, r, truth in samples:
            o, t = r.state.object(rod), truth.object(rod)
            out.append(dict(seed=seed, rod=rod, phase=phase, true_held=bool(t.held), held=bool(o.held),
                            source=r.sources[rod], pos_mm=float(np.linalg.norm(o.position - t.position)) * 1e3,
                            confidence=o.confidence))
    return out


CASES = ('held', 'flat_table', 'flat_box', 'flat_drawer', 'tilted')
BANDS = ((0.0, 0.5), (0.5, 0.8), (0.8, 0.9), (0.9, 1.01))


def rod_case(task, rod) -> str:
    """Where a rod really is: held, lying flat on the table / box floor / drawer floor, or tilted
    (leaning on a wall, across a rim, on another rod)."""
    if rod.held:
        return 'held'
    if math.degrees(pitch_of_axis(rod.quaternion)) > 3.0:
        return 'tilted'
    bottom = rod.position[2] - rod.size[2] / 2.0
    if task.box is not None and abs(bottom - task.box_floor_thickness()) < 0.004:
        return 'flat_box'
    if task.drawer is not None and abs(bottom - task.drawer['bottom_z']) < 0.004:
        return 'flat_drawer'
    if abs(bottom) < 0.004:
        return 'flat_table'
    return 'tilted'    # level but raised: resting on something other than a floor


def episode_calls(task, seed: int):
    """The skills of one seeded episode, each built from the true state when it starts."""
    rod = f'rod_{seed % 2}'
    grasp = (0, 1, 0, 2)[seed % 4]           # centre, near one end, centre, near the other end
    label = 'centre' if grasp == 0 else 'end'
    calls = []
    if task.drawer is not None:
        calls.append(('drawer_pull', lambda s: skills.drawer_calls(s, task)[seed % 3]))
    calls.append((f'pick_{label}', lambda s: skills.pick_calls(s, rod)[grasp]))
    calls.append((f'drop_{task.container}', lambda s: _drop(s, task, seed)))
    return calls


def _drop(state, task, seed: int):
    """One of the drops that place the held rod; None where there is none (nothing in the hand,
    or the drawer not open far enough for the rod)."""
    try:
        drops = skills.drop_calls(state, task)
    except skills.SkillError:
        return None
    return drops[seed % len(drops)] if drops else None


def post_skill_runs(task_name: str, seeds: range, methods: dict[str, PerceptionConfig]) -> list[dict]:
    task = load_task(task_name)
    world = EmulatedWorld(task_name)
    rows = []
    for seed in seeds:
        world.reset(task_name, seed)
        pipes = {m: PerceptionPipeline(task, config=c) for m, c in methods.items()}

        def look():
            state, fr = world.capture([OVERHEAD, HAND])
            fs = {c: Frame(rgb, depth, model, state.stamp) for c, (rgb, depth, model) in fr.items()}
            out = {}
            for m, p in pipes.items():
                t0 = time.perf_counter()
                out[m] = (p.update(fs[OVERHEAD], fs[HAND], state.ee_position, state.ee_quaternion, state.gripper_width),
                          time.perf_counter() - t0)
            return state, out
        look()
        for step, (label, make) in enumerate(episode_calls(task, seed)):
            call = make(world.true_state())
            if call is None:
                break
            last = [None]

            def feedback(phase, progress):
                if phase != last[0]:
                    last[0] = phase
                    look()
            out = world.execute(call, feedback=feedback)
            if out.duration_s == 0.0:
                break          # refused (its precondition failed): nothing moved, the episode ends
            truth, seen = look()
            for m, (r, dt) in seen.items():
                row = dict(task=task_name, seed=seed, step=step, skill=label, method=m, skill_ok=bool(out.success),
                           names_ok=set(r.state.names()) == set(truth.names()), update_ms=dt * 1e3, rods=[])
                for t in truth.rods():
                    o = r.state.get(t.name)
                    if o is None:
                        row['rods'].append(dict(rod=t.name, case=rod_case(task, t), reported=False))
                        continue
                    row['rods'].append(dict(
                        rod=t.name, case=rod_case(task, t), reported=True,
                        pos_mm=float(np.linalg.norm(o.position - t.position)) * 1e3,
                        tilt_true_deg=math.degrees(pitch_of_axis(t.quaternion)),
                        tilt_err_deg=abs(math.degrees(pitch_of_axis(o.quaternion) - pitch_of_axis(t.quaternion))),
                        axis_err_deg=math.degrees(math.acos(min(1.0, abs(float(o.axis @ t.axis))))),
                        confidence=float(o.confidence), held=bool(o.held), true_held=bool(t.held),
                        source=r.sources.get(t.name, '')))
                if task.drawer is not None:
                    d, td = r.state.object('drawer'), truth.object('drawer')
                    row['drawer_err_mm'] = abs(d.joint_position - td.joint_position) * 1e3
                    row['drawer_opening_mm'] = td.joint_position * 1e3
                    row['drawer_source'] = r.sources.get('drawer', '')
                rows.append(row)
        print(f'  {task_name} episode {seed}: {sum(1 for r in rows if r["seed"] == seed) // len(methods)} post-skill states',
              flush=True)
    return rows


def post_skill_summary(rows: list[dict], method: str) -> dict:
    rows = [r for r in rows if r['method'] == method]
    rods = [x for r in rows for x in r['rods'] if x['reported']]
    cases = {}
    for c in CASES:
        xs = [x for x in rods if x['case'] == c]
        if xs:
            cases[c] = dict(position_mm=stats([x['pos_mm'] for x in xs]), tilt_err_deg=stats([x['tilt_err_deg'] for x in xs]),
                            tilt_true_deg=stats([x['tilt_true_deg'] for x in xs]),
                            confidence=stats([x['confidence'] for x in xs]))
    bands = []
    for lo, hi in BANDS:
        xs = [x for x in rods if lo <= x['confidence'] < hi]
        bands.append(dict(lo=lo, hi=min(hi, 1.0), n=len(xs), within_5mm=sum(x['pos_mm'] <= 5.0 for x in xs),
                          mean_mm=float(np.mean([x['pos_mm'] for x in xs])) if xs else None,
                          max_mm=float(np.max([x['pos_mm'] for x in xs])) if xs else None))
    high = [x for x in rods if x['confidence'] >= 0.8]
    drawer = [r for r in rows if 'drawer_err_mm' in r]
    by_skill = {}
    for r in rows:
        by_skill[r['skill']] = by_skill.get(r['skill'], 0) + 1
    return dict(
        states=len(rows), states_by_task={t: sum(r['task'] == t for r in rows) for t in ('rod_in_box', 'rod_in_drawer')},
        states_by_skill=by_skill, rods=len(rods),
        rods_not_reported=sum(1 for r in rows for x in r['rods'] if not x['reported']),
        states_with_wrong_names=sum(not r['names_ok'] for r in rows), cases=cases, bands=bands,
        high_conf=dict(n=len(high), within_5mm=sum(x['pos_mm'] <= 5.0 for x in high)),
        held=dict(n=len(rods), agree=sum(x['held'] == x['true_held'] for x in rods),
                  false_held=sum(x['held'] and not x['true_held'] for x in rods),
                  missed_held=sum(x['true_held'] and not x['held'] for x in rods)),
        drawer_mm=stats([r['drawer_err_mm'] for r in drawer]) if drawer else None,
        drawer_sources={src: sum(r['drawer_source'] == src for r in drawer) for src in sorted({r['drawer_source'] for r in drawer})},
        update_ms=stats([r['update_ms'] for r in rows]),
        worst=sorted(({**x, 'task': r['task'], 'seed': r['seed'], 'skill': r['skill']} for r in rows for x in r['rods']
                      if x['reported']), key=lambda x: -x['pos_mm'])[:8],
    )


def task_switches(n: int) -> list[dict]:
    """The bridge and perception as real nodes (own processes, a ROS domain of their own): reset
    to alternating tasks and seeds; per switch, the wall time from the reset's answer to the first
    perceived state from a frame taken after it, whether that state names the new scene's objects,
    and its rod and drawer errors. The first switch into each scene is a warm-up (the bridge builds
    that scene's model and renderers once) and is not counted."""
    sys.path.insert(0, str(ROOT))
    from mdecli.domains import own_domain
    os.environ['ROS_DOMAIN_ID'] = str(own_domain())
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    from panda_bridge.client import BridgeClient

    from mdecli.launcher import Launcher, NodeSpec, StackSpec
    nodes = [NodeSpec(name='panda_bridge', package='panda_bridge', executable='bridge',
                      params_file='config/params/panda_bridge.yaml', services=['/panda_bridge/reset_scene']),
             NodeSpec(name='perception', package='mde_perception', executable='perception',
                      params_file='config/params/perception.yaml', topics=['/perception/world_state'])]
    rows = []
    with Launcher(StackSpec('bench_perception', nodes, 120.0), out=lambda line: None):
        with BridgeClient(node_name='bench_perception_client') as arm:
            plan = [('rod_in_drawer', 100), ('rod_in_box', 100)] + [
                (('rod_in_drawer', 'rod_in_box')[k % 2], k) for k in range(n)]
            for k, (task, seed) in enumerate(plan):
                truth = arm.reset(task, seed)
                t0 = time.monotonic()
                seen = arm.latest_state('/perception/world_state', timeout=10.0, newer_than=truth.stamp)
                waited = time.monotonic() - t0
                if k < 2:
                    continue
                row = dict(task=task, seed=seed, waited_s=waited, fresh=seen is not None)
                if seen is not None:
                    row['names_ok'] = set(seen.names()) == set(truth.names())
                    row['rod_mm'] = max(float(np.linalg.norm(seen.object(r.name).position - r.position)) * 1e3
                                        for r in truth.rods() if seen.get(r.name) is not None) if row['names_ok'] else None
                    if task == 'rod_in_drawer' and seen.get('drawer') is not None:
                        row['drawer_mm'] = abs(seen.object('drawer').joint_position
                                               - truth.object('drawer').joint_position) * 1e3
                rows.append(row)
    return rows


def stats(values) -> dict:
    v = np.asarray(values, float)
    return dict(n=int(v.size), mean=float(v.mean()), median=float(np.median(v)), p95=float(np.percentile(v, 95)),
                min=float(v.min()), max=float(v.max()))



def _num(v: float) -> str:
    """Three decimals, or three significant digits for values that would print as 0.000."""
    return f'{v:.3f}' if v == 0 or abs(v) >= 0.0005 else f'{v:.2e}'


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--box', type=int, default=100, help='rod_in_box seeds')
    ap.add_argument('--drawer', type=int, default=30, help='rod_in_drawer seeds')
    ap.add_argument('--picks', type=int, default=5, help='pick-and-drop episodes for the held-rod part')
    ap.add_argument('--box-episodes', type=int, default=30, help='rod_in_box post-skill episodes (2 skills each)')
    ap.add_argument('--drawer-episodes', type=int, default=22, help='rod_in_drawer post-skill episodes (up to 3 skills)')
    ap.add_argument('--switches', type=int, default=12, help='task switches across the bridge and perception nodes')
    args = ap.parse_args()
    RESULTS.mkdir(parents=True, exist_ok=True)

    t_start = time.time()
    rows, times, renders = layouts('rod_in_box', range(args.box))
    if args.drawer:
        r2, t2, rr2 = layouts('rod_in_drawer', range(args.drawer))
        rows, times, renders = rows + r2, times + t2, renders + rr2
    held = held_runs(range(args.picks)) if args.picks else []
    methods = {'overhead+hand': PerceptionConfig(), 'overhead only': PerceptionConfig(fuse_hand_view=False)}
    post = []
    if args.box_episodes:
        post += post_skill_runs('rod_in_box', range(args.box_episodes), methods)
    if args.drawer_episodes:
        post += post_skill_runs('rod_in_drawer', range(args.drawer_episodes), methods)
    post_summary = {m: post_skill_summary(post, m) for m in methods} if post else {}
    switches = task_switches(args.switches) if args.switches else []

    rod_rows = [r for r in rows if r['rod'] != 'drawer']
    drawer_rows = [r for r in rows if r['rod'] == 'drawer']
    pos, yaw = [r['pos_mm'] for r in rod_rows], [r['yaw_deg'] for r in rod_rows]
    held_in = [h for h in held if h['true_held'] and h['held']]
    summary = dict(
        position_mm=stats(pos), yaw_deg=stats(yaw), xy_mm=stats([r['xy_mm'] for r in rod_rows]),
        z_mm=stats([abs(r['z_mm']) for r in rod_rows]),
        update_ms=stats(np.array(times) * 1e3), render_ms=stats(np.array(renders) * 1e3),
        drawer_opening_mm=stats([r['opening_err_mm'] for r in drawer_rows]) if drawer_rows else None,
        frames_with_problems=sum(1 for r in rod_rows if r['problems']),
        held=dict(samples=len(held), held_agreement=sum(h['held'] == h['true_held'] for h in held),
                  held_position_mm=stats([h['pos_mm'] for h in held_in]) if held_in else None,
                  after_drop_mm=stats([h['pos_mm'] for h in held if h['phase'] == 'after drop']) if held else None),
        worst=sorted(rod_rows, key=lambda r: -r['pos_mm'])[:5],
        worst_yaw=sorted(rod_rows, key=lambda r: -r['yaw_deg'])[:5],
        layouts=dict(rod_in_box=args.box, rod_in_drawer=args.drawer), wall_s=time.time() - t_start,
        machine=f'{platform.processor() or platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}',
    )
    summary['post_skill'] = post_summary
    summary['post_skill_episodes'] = dict(rod_in_box=args.box_episodes, rod_in_drawer=args.drawer_episodes)
    if switches:
        summary['task_switches'] = dict(
            n=len(switches), fresh=sum(r['fresh'] for r in switches), names_ok=sum(bool(r.get('names_ok')) for r in switches),
            waited_s=stats([r['waited_s'] for r in switches]),
            rod_mm=stats([r['rod_mm'] for r in switches if r.get('rod_mm') is not None]),
            drawer_mm=stats([r['drawer_mm'] for r in switches if 'drawer_mm' in r]) if any('drawer_mm' in r for r in switches) else None)
    summary['wall_s'] = time.time() - t_start
    (RESULTS / 'perception.json').write_text(json.dumps(dict(summary=summary, rows=rows, held=held, post_skill=post,
                                                             task_switches=switches), indent=1))
    plot(pos, yaw, RESULTS / 'perception_errors.png')
    if post:
        plot_confidence(post, RESULTS / 'perception_confidence.png')
    (RESULTS / 'perception.md').write_text(report(summary, held))
    print((RESULTS / 'perception.md').read_text())


def plot(pos, yaw, path: pathlib.Path) -> None:
    fig, ax = plt.subplots(1, 2, figsize=(10, 3.8))
    ax[0].hist(pos, bins=30, color='tab:blue')
    ax[0].axvline(np.mean(pos), color='k', ls='--', label=f'mean {np.mean(pos):.2f} mm')
    ax[0].axvline(2.0, color='tab:red', ls=':', label='target 2 mm')
    ax[0].set_xlabel('rod position error (mm, 3D)')
    ax[0].set_ylabel('rods')
    ax[0].legend()
    ax[1].hist(yaw, bins=30, color='tab:orange')
    ax[1].axvline(np.mean(yaw), color='k', ls='--', label=f'mean {np.mean(yaw):.3f} deg')
    ax[1].set_xlabel('rod yaw error (deg)')
    ax[1].legend()
    fig.suptitle(f'Overhead rod pose errors, {len(pos)} rods (EmulatedWorld.reset layouts)')
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_confidence(post: list[dict], path: pathlib.Path) -> None:
    fig, ax = plt.subplots(1, 2, figsize=(11, 4))
    for k, method in enumerate(('overhead+hand', 'overhead only')):
        rods = [x for r in post if r['method'] == method for x in r['rods'] if x['reported']]
        for c, colour in zip(CASES, ('tab:purple', 'tab:blue', 'tab:orange', 'tab:green', 'tab:red')):
            xs = [x for x in rods if x['case'] == c]
            if xs:
                ax[k].scatter([x['confidence'] for x in xs], [max(x['pos_mm'], 0.01) for x in xs], s=12, color=colour,
                              label=f'{c} ({len(xs)})', alpha=0.7)
        ax[k].set_yscale('log')
        ax[k].axhline(5.0, color='k', ls=':', lw=1)
        ax[k].axvline(0.8, color='k', ls=':', lw=1)
        ax[k].set_xlabel('reported confidence')
        ax[k].set_ylabel('position error (mm)')
        ax[k].set_title(f'post-skill states, {method}')
        ax[k].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def post_skill_report(s: dict) -> list[str]:
    ps = s.get('post_skill') or {}
    if not ps:
        return []
    main, other = ps['overhead+hand'], ps.get('overhead only')
    ep = s['post_skill_episodes']
    lines = ['', '## Post-skill states', '',
             f'{ep["rod_in_box"]} `rod_in_box` episodes (pick with a centre or an end grasp, drop into the box) and '
             f'{ep["rod_in_drawer"]} `rod_in_drawer` episodes (pull the drawer, pick, drop into the drawer), seeds 0..N-1, '
             'run on the emulated arm in process; perceived at every phase change and scored after each skill. '
             f'{main["states"]} post-skill states ({", ".join(f"{k} {v}" for k, v in main["states_by_task"].items())}; '
             f'{", ".join(f"{k} {v}" for k, v in sorted(main["states_by_skill"].items()))}), {main["rods"]} rods. '
             'Tilt is the rod axis\'s angle to the table plane.', '',
             '| case | method | rods | position mean (mm) | p95 | max | tilt error mean (deg) | max | true tilt (deg) | confidence mean |',
             '|---|---|---|---|---|---|---|---|---|---|']
    for c in CASES:
        for name, m in (('overhead+hand', main), ('overhead only', other)):
            if m is None or c not in m['cases']:
                continue
            x = m['cases'][c]
            lines.append(f'| {c} | {name} | {x["position_mm"]["n"]} | {x["position_mm"]["mean"]:.2f} | {x["position_mm"]["p95"]:.2f} | '
                         f'{x["position_mm"]["max"]:.2f} | {x["tilt_err_deg"]["mean"]:.2f} | {x["tilt_err_deg"]["max"]:.2f} | '
                         f'{x["tilt_true_deg"]["min"] if "min" in x["tilt_true_deg"] else x["tilt_true_deg"]["median"]:.1f}-'
                         f'{x["tilt_true_deg"]["max"]:.1f} | {x["confidence"]["mean"]:.2f} |')
    h = main['held']
    lines += ['', f'Every rod reported: {main["rods_not_reported"]} missing of {main["rods"] + main["rods_not_reported"]}; '
              f'states naming other objects than the scene: {main["states_with_wrong_names"]}. '
              f'Held flag agrees with the emulator for {h["agree"]} of {h["n"]} rods '
              f'({h["false_held"]} held wrongly, {h["missed_held"]} missed).']
    if main['drawer_mm']:
        d = main['drawer_mm']
        lines.append(f'Drawer opening after each skill of the drawer episodes: mean error {d["mean"]:.2f} mm, '
                     f'max {d["max"]:.2f} mm over {d["n"]} states (measured from: '
                     + ', '.join(f'{k} {v}' for k, v in main['drawer_sources'].items()) + ').')
    lines += [f'Pipeline update on these states: median {main["update_ms"]["median"]:.1f} ms, p95 {main["update_ms"]["p95"]:.1f} ms.',
              '', '### Error per confidence band (post-skill rods)', '',
              '| confidence | method | rods | within 5 mm | mean (mm) | max (mm) |', '|---|---|---|---|---|---|']
    for k in range(len(BANDS)):
        for name, m in (('overhead+hand', main), ('overhead only', other)):
            if m is None:
                continue
            b = m['bands'][k]
            if b['n']:
                lines.append(f'| {b["lo"]:.1f}-{b["hi"]:.1f} | {name} | {b["n"]} | '
                             f'{b["within_5mm"]} ({100 * b["within_5mm"] / b["n"]:.0f} %) | '
                             f'{b["mean_mm"]:.2f} | {b["max_mm"]:.2f} |')
    hc = main['high_conf']
    if hc['n']:
        lines.append(f'\nConfidence >= 0.8: {hc["within_5mm"]} of {hc["n"]} rods within 5 mm '
                     f'({100 * hc["within_5mm"] / hc["n"]:.1f} %; target >= 95 %).')
    lines += ['', '![confidence](perception_confidence.png)', '', '### Worst 8 post-skill rods (overhead+hand)', '',
              '| task | seed | after | rod | case | position (mm) | tilt true (deg) | tilt error (deg) | confidence | source |',
              '|---|---|---|---|---|---|---|---|---|---|']
    lines += [f'| {x["task"]} | {x["seed"]} | {x["skill"]} | {x["rod"]} | {x["case"]} | {x["pos_mm"]:.2f} | '
              f'{x["tilt_true_deg"]:.1f} | {x["tilt_err_deg"]:.1f} | {x["confidence"]:.2f} | {x["source"]} |' for x in main['worst']]
    return lines


def report(s: dict, held: list[dict]) -> str:
    def row(name, st, unit):
        return (f"| {name} | {st['n']} | " + " | ".join(_num(st[k]) for k in ("mean", "median", "p95", "max")) + f" | {unit} |")
    lines = [
        '# Perception benchmark', '',
        f'`bench/bench_perception.py`: {s["layouts"]["rod_in_box"]} `rod_in_box` and {s["layouts"]["rod_in_drawer"]} '
        '`rod_in_drawer` layouts from `EmulatedWorld.reset(task, seed)` (seeds 0..N-1), overhead camera straight down '
        'from 1 m, 640x480, plus the hand camera. A fresh `PerceptionPipeline` per layout.',
        f'Machine: {s["machine"]}; wall time {s["wall_s"]:.0f} s.', '',
        '| quantity | n | mean | median | p95 | max | unit |', '|---|---|---|---|---|---|---|',
        row('rod position error (3D)', s['position_mm'], 'mm'),
        row('rod position error (xy)', s['xy_mm'], 'mm'),
        row('rod height error', s['z_mm'], 'mm'),
        row('rod yaw error', s['yaw_deg'], 'deg'),
    ]
    if s['drawer_opening_mm']:
        lines.append(row('drawer opening error (front panel)', s['drawer_opening_mm'], 'mm'))
    lines += [
        row('pipeline update (both cameras)', s['update_ms'], 'ms'),
        row('rendering both cameras (emulator, not perception)', s['render_ms'], 'ms'), '',
        f'Target: mean position error <= 2 mm, mean yaw error <= 1 deg. Rods with a reported problem: '
        f'{s["frames_with_problems"]}.', '',
        '![errors](perception_errors.png)', '',
        '## Worst 5 rods by position error (start layouts)', '',
        '| task | seed | rod | position (mm) | yaw (deg) | confidence | source |', '|---|---|---|---|---|---|---|',
    ]
    lines += [f'| {r["task"]} | {r["seed"]} | {r["rod"]} | {r["pos_mm"]:.3f} | {r["yaw_deg"]:.3f} | '
              f'{r["confidence"]:.2f} | {r["source"]} |' for r in s['worst']]
    lines += post_skill_report(s)
    ts = s.get('task_switches')
    if ts:
        w = ts['waited_s']
        lines += ['', '## Task switches (bridge and perception nodes)', '',
                  f'{ts["n"]} resets alternating between `rod_in_drawer` and `rod_in_box` on a running graph (the bridge '
                  'and perception in their own processes, camera rate 2 Hz; the first switch into each scene, where the '
                  'bridge builds its model and renderers, not counted): a fresh state (from a frame taken after the '
                  f'reset) came after {ts["fresh"]} of them, naming the new scene\'s objects in {ts["names_ok"]}; '
                  f'wait from the reset\'s answer to it: median {w["median"]:.2f} s, max {w["max"]:.2f} s; '
                  f'rods in it off by at most {ts["rod_mm"]["max"]:.2f} mm'
                  + (f', the drawer opening by at most {ts["drawer_mm"]["max"]:.2f} mm.' if ts['drawer_mm'] else '.')]
    lines += ['', '## Worst 5 rods by yaw error (start layouts)', '',
              '| task | seed | rod | position (mm) | yaw (deg) |', '|---|---|---|---|---|']
    lines += [f'| {r["task"]} | {r["seed"]} | {r["rod"]} | {r["pos_mm"]:.3f} | {r["yaw_deg"]:.3f} |' for r in s['worst_yaw']]
    if held:
        h = s['held']
        lines += ['', '## Held rod (pick, carry, drop into the box)', '',
                  f'{len(set(x["seed"] for x in held))} episodes, perceived at every skill phase change: '
                  f'{h["samples"]} samples, `held` agrees with the emulator in {h["held_agreement"]}.']
        if h['held_position_mm']:
            st = h['held_position_mm']
            lines.append(f'While held (pose relative to the gripper, arm over the rod): position error mean '
                         f'{st["mean"]:.2f} mm, max {st["max"]:.2f} mm over {st["n"]} samples.')
        if h['after_drop_mm']:
            st = h['after_drop_mm']
            lines.append(f'After the drop (rod in the box, arm still above): mean {st["mean"]:.2f} mm, max {st["max"]:.2f} mm.')
        lines += ['', '| seed | rod | phase | held (true) | source | position error (mm) | confidence |',
                  '|---|---|---|---|---|---|---|']
        lines += [f'| {x["seed"]} | {x["rod"]} | {x["phase"]} | {x["held"]} ({x["true_held"]}) | {x["source"]} | '
                  f'{x["pos_mm"]:.2f} | {x["confidence"]:.2f} |' for x in held]
    return '\n'.join(lines) + '\n'


if __name__ == '__main__':
    main()
