"""Perception benchmark: perceived vs true rod poses in the emulated world, on start layouts and
on the states the skills leave behind.

    MUJOCO_GL=egl .venv/bin/python bench/bench_perception.py [--box 100] [--drawer 30] [--picks 5]
                                                            [--box-episodes 30] [--drawer-episodes 22]
                                                            [--sensor-model none|d435]
    MUJOCO_GL=egl .venv/bin/python bench/bench_perception.py --compare-sensor-models [--box-episodes 30]
                                                            [--drawer-episodes 16]
    MUJOCO_GL=egl .venv/bin/python bench/bench_perception.py --pictures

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

`--sensor-model d435` renders every camera through the emulated D435-class sensor model (cell seed 0:
the cameras truly sit a few mm / tenths of a degree off their design poses) and tells perception the
camera poses of `config/calibration/emulated.yaml` (what `./mde calibrate` estimated), never the
emulator's true ones. `--compare-sensor-models` runs only the post-skill part, on held-out seeds
(200000 on: neither training nor evaluation seeds), once with exact images and once with `d435`, the
same episodes (the skills run on the true state, so both see the same scenes), and writes the figures
side by side to bench/results/perception_sensor_model.md and .json. `--pictures` draws a few of those
frames, exact and under d435, with the true and the perceived rods, to docs/img/perception_d435_*.png.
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
sys.path.insert(0, str(ROOT))

import matplotlib  # noqa: E402

matplotlib.use('Agg')
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from mde_core.geometry import pitch_of_axis, wrap_half_turn  # noqa: E402
from mde_core.tasks import load_task  # noqa: E402
from panda_emulation.emulator import EmulatedWorld  # noqa: E402

from mde_core import skills  # noqa: E402
from mde_perception import Frame, PerceptionConfig, PerceptionPipeline  # noqa: E402
from mdecli.perceived import told  # noqa: E402  (the camera poses perception is told: one definition)

OVERHEAD, HAND = 'overhead_camera', 'hand_camera'
RESULTS = ROOT / 'bench' / 'results'
CALIBRATION = ROOT / 'config' / 'calibration' / 'emulated.yaml'
HELD_OUT_SEED0 = 200000       # the sensor-model comparison's episodes: never a training or evaluation seed
CELL_SEED = 0                 # the cell config/calibration/emulated.yaml was estimated on


class Cameras:
    """The frames perception gets: the emulator's images, and the camera poses perception is told.
    Exact images (`none`): the emulator's camera models (its cameras sit at their design poses).
    `d435`: the poses of the calibration file (the hand camera's through the arm's reported grasp
    frame of the frame's instant); the emulator's true poses are never used."""

    def __init__(self, sensor_model: str = 'none'):
        self.sensor_model = sensor_model
        self.calibration = None
        if sensor_model != 'none':
            from mde_perception.calibration import Calibration
            self.calibration = Calibration.load(CALIBRATION)

    def world(self, task_name: str) -> EmulatedWorld:
        return EmulatedWorld(task_name, sensor_model=self.sensor_model, cell_seed=CELL_SEED)

    def capture(self, world) -> tuple:
        state, fr = world.capture([OVERHEAD, HAND])
        out = {}
        for c, (rgb, depth, model) in fr.items():
            if self.calibration is not None:
                model = told(model, self.calibration, c, state)
            out[c] = Frame(rgb, depth, model, state.stamp)
        return state, out


def frames(world, cams: Cameras):
    t0 = time.perf_counter()
    state, out = cams.capture(world)
    return out, time.perf_counter() - t0


def perceive(pipeline, world, cams: Cameras):
    fr, render_s = frames(world, cams)
    s = world.true_state()
    t0 = time.perf_counter()
    r = pipeline.update(fr[OVERHEAD], fr[HAND], s.ee_position, s.ee_quaternion, s.gripper_width)
    return r, time.perf_counter() - t0, render_s


def rod_errors(perceived, truth):
    for o in perceived.rods():
        t = truth.object(o.name)
        yield (o.name, float(np.linalg.norm(o.position - t.position)) * 1e3,
               abs(math.degrees(wrap_half_turn(o.yaw - t.yaw))), o, t)


def layouts(task_name: str, seeds: range, cams: Cameras) -> tuple[list[dict], list[float], list[float]]:
    world = cams.world(task_name)
    pipeline = PerceptionPipeline(task_name)
    rows, times, renders = [], [], []
    for seed in seeds:
        world.reset(task_name, seed)
        pipeline.reset()
        r, dt, rt = perceive(pipeline, world, cams)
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


def held_runs(seeds: range, cams: Cameras) -> list[dict]:
    """Pick the target rod and measure it while held (at each phase change) and after the drop."""
    task = load_task('rod_in_box')
    world = cams.world('rod_in_box')
    pipeline = PerceptionPipeline(task)
    out = []
    for seed in seeds:
        start = world.reset('rod_in_box', seed)
        pipeline.reset()
        perceive(pipeline, world, cams)
        rod = 'rod_0' if seed % 2 == 0 else 'rod_1'
        samples = []
        last = [None]

        def feedback(phase, progress):
            if phase != last[0]:
                last[0] = phase
                r, _, _ = perceive(pipeline, world, cams)
                samples.append((phase, r, world.true_state()))
        world.execute(skills.pick_calls(start, rod)[0], feedback=feedback)
        samples.append(('after pick', perceive(pipeline, world, cams)[0], world.true_state()))
        world.execute(skills.drop_calls(world.true_state(), task)[0], feedback=feedback)
        samples.append(('after drop', perceive(pipeline, world, cams)[0], world.true_state()))
        for phase, r, truth in samples:
            o, t = r.state.object(rod), truth.object(rod)
            out.append(dict(seed=seed, rod=rod, phase=phase, true_held=bool(t.held), held=bool(o.held),
                            source=r.sources[rod], pos_mm=float(np.linalg.norm(o.position - t.position)) * 1e3,
                            confidence=o.confidence))
    return out


CASES = ('held', 'flat_table', 'flat_box', 'flat_drawer', 'tilted', 'standing')
STANDING_DEG = 60.0           # tilted more than this: standing on (or leaning near) an end
BANDS = ((0.0, 0.5), (0.5, 0.8), (0.8, 0.9), (0.9, 1.01))


def rod_case(task, rod) -> str:
    """Where a rod really is: held, lying flat on the table / box floor / drawer floor, or tilted
    (leaning on a wall, across a rim, on another rod)."""
    if rod.held:
        return 'held'
    tilt = math.degrees(abs(pitch_of_axis(rod.quaternion)))
    if tilt > STANDING_DEG:
        return 'standing'
    if tilt > 3.0:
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


def post_skill_runs(task_name: str, seeds: range, methods: dict[str, PerceptionConfig],
                    cams: Cameras | None = None) -> list[dict]:
    cams = cams or Cameras()
    task = load_task(task_name)
    world = cams.world(task_name)
    rows = []
    for seed in seeds:
        world.reset(task_name, seed)
        pipes = {m: PerceptionPipeline(task, config=c) for m, c in methods.items()}

        def look():
            state, fs = cams.capture(world)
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
                           sensor_model=cams.sensor_model,
                           names_ok=set(r.state.names()) == set(truth.names()), update_ms=dt * 1e3, rods=[])
                for t in truth.rods():
                    o = r.state.get(t.name)
                    if o is None:
                        row['rods'].append(dict(rod=t.name, case=rod_case(task, t), reported=False))
                        continue
                    row['rods'].append(dict(
                        rod=t.name, case=rod_case(task, t), reported=True,
                        pos_mm=float(np.linalg.norm(o.position - t.position)) * 1e3,
                        tilt_true_deg=abs(math.degrees(pitch_of_axis(t.quaternion))),
                        tilt_err_deg=abs(math.degrees(abs(pitch_of_axis(o.quaternion)) - abs(pitch_of_axis(t.quaternion)))),
                        yaw_err_deg=abs(math.degrees(wrap_half_turn(o.yaw - t.yaw))),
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
                            yaw_err_deg=stats([x['yaw_err_deg'] for x in xs]),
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
    ap.add_argument('--sensor-model', choices=('none', 'd435'), default='none',
                    help='the cameras\' sensor model (d435: camera poses from config/calibration/emulated.yaml)')
    ap.add_argument('--compare-sensor-models', action='store_true',
                    help='post-skill states only, held-out seeds, exact images beside d435: '
                         'writes perception_sensor_model.md/.json')
    ap.add_argument('--pictures', action='store_true',
                    help='only the frames exact and under d435 with what perception saw: docs/img/perception_d435_*.png')
    args = ap.parse_args()
    RESULTS.mkdir(parents=True, exist_ok=True)
    if args.pictures:
        for path in pictures(ROOT / 'docs' / 'img'):
            print(path.relative_to(ROOT))
        return
    if args.compare_sensor_models:
        compare_sensor_models(args.box_episodes, args.drawer_episodes)
        return
    cams = Cameras(args.sensor_model)

    t_start = time.time()
    rows, times, renders = layouts('rod_in_box', range(args.box), cams)
    if args.drawer:
        r2, t2, rr2 = layouts('rod_in_drawer', range(args.drawer), cams)
        rows, times, renders = rows + r2, times + t2, renders + rr2
    held = held_runs(range(args.picks), cams) if args.picks else []
    methods = {'overhead+hand': PerceptionConfig(), 'overhead only': PerceptionConfig(fuse_hand_view=False)}
    post = []
    if args.box_episodes:
        post += post_skill_runs('rod_in_box', range(args.box_episodes), methods, cams)
    if args.drawer_episodes:
        post += post_skill_runs('rod_in_drawer', range(args.drawer_episodes), methods, cams)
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
    summary['sensor_model'] = args.sensor_model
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


MODELS = ('none', 'd435')
TARGETS = dict(flat_mm=2.0, flat_yaw_deg=1.0, tilted_mm=10.0, drawer_mm=3.0, high_conf=0.95)


def compare_sensor_models(box_episodes: int, drawer_episodes: int) -> dict:
    """The post-skill part on held-out seeds, once per sensor model (overhead+hand pipeline)."""
    t0 = time.time()
    methods = {'overhead+hand': PerceptionConfig()}
    post: dict[str, list[dict]] = {}
    for model in MODELS:
        cams = Cameras(model)
        rows = []
        if box_episodes:
            rows += post_skill_runs('rod_in_box', range(HELD_OUT_SEED0, HELD_OUT_SEED0 + box_episodes), methods, cams)
        if drawer_episodes:
            rows += post_skill_runs('rod_in_drawer', range(HELD_OUT_SEED0, HELD_OUT_SEED0 + drawer_episodes), methods, cams)
        post[model] = rows
    summary = {m: post_skill_summary(rows, 'overhead+hand') for m, rows in post.items()}
    meta = dict(box_episodes=box_episodes, drawer_episodes=drawer_episodes, seed0=HELD_OUT_SEED0, cell_seed=CELL_SEED,
                calibration=str(CALIBRATION.relative_to(ROOT)), wall_s=time.time() - t0,
                machine=f'{platform.processor() or platform.machine()}, {os.cpu_count()} cores, '
                        f'Python {platform.python_version()}')
    (RESULTS / 'perception_sensor_model.json').write_text(json.dumps(dict(meta=meta, summary=summary, post_skill=post),
                                                                     indent=1))
    text = sensor_model_report(summary, meta)
    (RESULTS / 'perception_sensor_model.md').write_text(text)
    print(text)
    return summary


def target_checks(m: dict) -> list[tuple[str, str, bool]]:
    """(target, figure, met) for one sensor model's post-skill summary."""
    out = []
    for c in ('flat_table', 'flat_box', 'flat_drawer'):
        if c in m['cases']:
            x = m['cases'][c]
            ok = x['position_mm']['mean'] <= TARGETS['flat_mm'] and x['yaw_err_deg']['mean'] <= TARGETS['flat_yaw_deg']
            out.append((f'{c}: mean position <= 2 mm, yaw <= 1 deg',
                        f'{x["position_mm"]["mean"]:.2f} mm, {x["yaw_err_deg"]["mean"]:.2f} deg', ok))
    for c in ('tilted', 'standing'):
        if c in m['cases']:
            x = m['cases'][c]['position_mm']
            out.append((f'{c}: mean position <= 10 mm', f'{x["mean"]:.2f} mm', x['mean'] <= TARGETS['tilted_mm']))
    out.append(('every rod reported', f'{m["rods_not_reported"]} missing', m['rods_not_reported'] == 0))
    if m['drawer_mm']:
        out.append(('drawer opening mean <= 3 mm', f'{m["drawer_mm"]["mean"]:.2f} mm (max {m["drawer_mm"]["max"]:.2f})',
                    m['drawer_mm']['mean'] <= TARGETS['drawer_mm']))
    hc = m['high_conf']
    if hc['n']:
        share = hc['within_5mm'] / hc['n']
        out.append(('confidence >= 0.8 within 5 mm in >= 95 %', f'{hc["within_5mm"]}/{hc["n"]} ({100 * share:.1f} %)',
                    share >= TARGETS['high_conf']))
    h = m['held']
    out.append(('`held` right for every rod', f'{h["agree"]}/{h["n"]} ({h["false_held"]} false, {h["missed_held"]} missed)',
                h['agree'] == h['n']))
    return out


def sensor_model_report(s: dict[str, dict], meta: dict) -> str:
    ep = f'{meta["box_episodes"]} `rod_in_box` and {meta["drawer_episodes"]} `rod_in_drawer` episodes'
    n = {m: s[m]['states'] for m in s}
    lines = ['# Perception on post-skill states: exact images beside the d435 sensor model', '',
             f'`bench/bench_perception.py --compare-sensor-models --box-episodes {meta["box_episodes"]} '
             f'--drawer-episodes {meta["drawer_episodes"]}`: {ep}, held-out seeds {meta["seed0"]} on (the box: pick '
             'with a centre or an end grasp, drop into the box; the drawer: pull it, pick, drop into it), run on the '
             'emulated arm in process, perceived at every phase change of every skill and scored after each skill '
             'against the emulator\'s true state. The skills are built from the true state, so both sensor models '
             'meet the same scenes. `none`: exact images, cameras at their design poses. `d435`: the emulated '
             f'D435-class sensor (`panda_emulation/sensor_model.py`; cell seed {meta["cell_seed"]}, whose cameras sit '
             '3 mm / 0.3 deg and 1.5 mm / 0.25 deg off their design poses); perception is told the camera poses of '
             f'`{meta["calibration"]}` (`./mde calibrate`), never the true ones.',
             'Post-skill states: ' + ', '.join(f'{m} {n[m]}' for m in n) + f'; machine {meta["machine"]}; '
             f'wall time {meta["wall_s"]:.0f} s.', '',
             '| case | sensor | rods | position mean (mm) | p95 | max | yaw error mean (deg) | tilt error mean (deg) | '
             'max | true tilt (deg) | confidence mean |', '|---|---|---:|---:|---:|---:|---:|---:|---:|---|---:|']
    for c in CASES:
        for m in MODELS:
            if c not in s[m]['cases']:
                continue
            x = s[m]['cases'][c]
            p, t = x['position_mm'], x['tilt_err_deg']
            yaw = f'{x["yaw_err_deg"]["mean"]:.2f}' if c.startswith('flat') else '-'
            lines.append(f'| {c} | {m} | {p["n"]} | {p["mean"]:.2f} | {p["p95"]:.2f} | {p["max"]:.2f} | {yaw} | '
                         f'{t["mean"]:.2f} | {t["max"]:.2f} | {x["tilt_true_deg"]["min"]:.1f}-{x["tilt_true_deg"]["max"]:.1f} | '
                         f'{x["confidence"]["mean"]:.2f} |')
    if not any('standing' in s[m]['cases'] for m in MODELS):
        lines += ['', f'No rod ended standing on end (tilt > {STANDING_DEG:.0f} deg) in these episodes: the drops place '
                  'the held rod with its lowest point just above the rim. Rods standing on end are checked on scenes '
                  'set up for it: `tests/mde_perception/test_perception_under_noise.py` and `bench_perception.py --pictures`.']
    lines += ['', '| quantity | none | d435 |', '|---|---|---|']

    def both(f):
        return ' | '.join(f(s[m]) for m in MODELS)
    def held(m):
        return f'{m["held"]["agree"]}/{m["held"]["n"]} ({m["held"]["false_held"]} false, {m["held"]["missed_held"]} missed)'

    def drawer(m):
        d = m['drawer_mm']
        return f'{d["mean"]:.2f} / {d["p95"]:.2f} / {d["max"]:.2f}' if d else '-'

    def high(m):
        hc = m['high_conf']
        return f'{hc["within_5mm"]}/{hc["n"]}' + (f' ({100 * hc["within_5mm"] / hc["n"]:.1f} %)' if hc['n'] else '')

    def update(m):
        return f'{m["update_ms"]["median"]:.0f} / {m["update_ms"]["p95"]:.0f}'
    lines += [f'| rods not reported | {both(lambda m: str(m["rods_not_reported"]))} |',
              f'| `held` agrees with the truth | {both(held)} |',
              f'| drawer opening error mean / p95 / max (mm) | {both(drawer)} |',
              f'| confidence >= 0.8: within 5 mm | {both(high)} |',
              f'| pipeline update per frame (both cameras), median / p95 (ms) | {both(update)} |']
    lines += ['', '## Targets (issue 23), d435', '', '| target | figure | |', '|---|---|---|']
    lines += [f'| {name} | {fig} | {"met" if ok else "missed"} |' for name, fig, ok in target_checks(s['d435'])]
    lines += ['', '## Error per confidence band', '', '| confidence | sensor | rods | within 5 mm | mean (mm) | max (mm) |',
              '|---|---|---:|---:|---:|---:|']
    for k in range(len(BANDS)):
        for m in MODELS:
            b = s[m]['bands'][k]
            if b['n']:
                lines.append(f'| {b["lo"]:.1f}-{b["hi"]:.1f} | {m} | {b["n"]} | {b["within_5mm"]} '
                             f'({100 * b["within_5mm"] / b["n"]:.0f} %) | {b["mean_mm"]:.2f} | {b["max_mm"]:.2f} |')
    for m in MODELS:
        lines += ['', f'## Worst 8 rods, {m}', '',
                  '| task | seed | after | rod | case | position (mm) | tilt true (deg) | tilt error (deg) | confidence | source |',
                  '|---|---|---|---|---|---:|---:|---:|---:|---|']
        lines += [f'| {x["task"]} | {x["seed"]} | {x["skill"]} | {x["rod"]} | {x["case"]} | {x["pos_mm"]:.2f} | '
                  f'{x["tilt_true_deg"]:.1f} | {x["tilt_err_deg"]:.1f} | {x["confidence"]:.2f} | {x["source"]} |'
                  for x in s[m]['worst']]
    return '\n'.join(lines) + '\n'


def pictures(out_dir: pathlib.Path) -> list[pathlib.Path]:
    """A few post-skill frames exact and under d435, with what perception made of them: the rod in
    the box after a drop (the arm above it), the overhead and in-hand views; and a rod standing on
    end in the box (set up by hand: the skills rarely leave one). Each rod's true axis is drawn
    white, the perceived one in the rod's colour's complement with its confidence."""
    import mujoco
    task = load_task('rod_in_box')
    seed = HELD_OUT_SEED0 + 2
    scenes = {}
    for model in MODELS:
        cams = Cameras(model)
        world = cams.world('rod_in_box')
        start = world.reset('rod_in_box', seed)
        pipe = PerceptionPipeline(task)
        state, fs = cams.capture(world)
        pipe.update(fs[OVERHEAD], fs[HAND], state.ee_position, state.ee_quaternion, state.gripper_width)
        for call in (skills.pick_calls(start, 'rod_0')[0], None):
            call = call or skills.drop_calls(world.true_state(), task)[0]
            last = [None]

            def feedback(phase, progress):
                if phase != last[0]:
                    last[0] = phase
                    st, f = cams.capture(world)
                    pipe.update(f[OVERHEAD], f[HAND], st.ee_position, st.ee_quaternion, st.gripper_width)
            world.execute(call, feedback=feedback)
        state, fs = cams.capture(world)
        r = pipe.update(fs[OVERHEAD], fs[HAND], state.ee_position, state.ee_quaternion, state.gripper_width)
        scenes['drop', model] = (fs, world.true_state(), r.state)
        # a rod standing on end in the box
        world.reset('rod_in_box', seed + 1)
        spec, box = task.rods[1], task.box_object()
        adr = world.model.joint(spec.name).qposadr[0]
        world.data.qpos[adr:adr + 3] = [box.position[0] + 0.02, box.position[1], task.box_floor_thickness() + spec.size[0] / 2]
        world.data.qpos[adr + 3:adr + 7] = [math.cos(-math.pi / 4), 0.0, math.sin(-math.pi / 4), 0.0]
        mujoco.mj_forward(world.model, world.data)
        state, fs = cams.capture(world)
        r = PerceptionPipeline(task).update(fs[OVERHEAD], fs[HAND], state.ee_position, state.ee_quaternion,
                                            state.gripper_width)
        scenes['standing', model] = (fs, world.true_state(), r.state)
        world.close_renderers()
    paths = []
    for name, views in (('drop', (OVERHEAD, HAND)), ('standing', (OVERHEAD,))):
        fig, axes = plt.subplots(2 * len(views), 2, figsize=(10, 7.4 * len(views)), squeeze=False)
        for col, model in enumerate(MODELS):
            fs, truth, seen = scenes[name, model]
            for k, cam in enumerate(views):
                f = fs[cam]
                ax_c, ax_d = axes[2 * k, col], axes[2 * k + 1, col]
                ax_c.imshow(f.rgb)
                depth = np.where(f.depth > 0, f.depth, np.nan)
                lo, hi = np.nanpercentile(depth, [2, 98])
                ax_d.imshow(depth, cmap='viridis', vmin=lo, vmax=hi)
                for ax in (ax_c, ax_d):
                    for t in truth.rods():
                        o = seen.object(t.name)
                        for obj, style in ((t, dict(color='white', lw=2.5)), (o, dict(color='yellow', lw=1.2, ls='--'))):
                            ends = np.array([obj.position + sgn * obj.axis * obj.size[0] / 2 for sgn in (-1, 1)])
                            u, v, z = f.camera.project(ends)
                            if np.all(z > 0):
                                ax.plot(u, v, **style)
                        if ax is ax_c:
                            u, v, _ = f.camera.project(o.position[None, :])
                            err = float(np.linalg.norm(o.position - t.position)) * 1e3
                            ax.annotate(f'{t.name}: {err:.1f} mm, conf {o.confidence:.2f}', (u[0], v[0]), color='yellow',
                                        fontsize=8, xytext=(5, -10), textcoords='offset points')
                    ax.set_xlim(0, f.rgb.shape[1])
                    ax.set_ylim(f.rgb.shape[0], 0)
                    ax.set_xticks([])
                    ax.set_yticks([])
                ax_c.set_title(f'{cam}, {model}: colour (true axis white, perceived dashed)', fontsize=9)
                ax_d.set_title(f'{cam}, {model}: depth, {100 * np.mean(f.depth == 0):.1f} % invalid', fontsize=9)
        fig.tight_layout()
        path = out_dir / f'perception_d435_{name}.png'
        fig.savefig(path, dpi=80)
        plt.close(fig)
        paths.append(path)
    return paths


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
        f'Machine: {s["machine"]}; wall time {s["wall_s"]:.0f} s.'
        + (f' Sensor model `{s["sensor_model"]}`, camera poses from `{CALIBRATION.relative_to(ROOT)}`.'
           if s.get('sensor_model', 'none') != 'none' else ''), '',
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
