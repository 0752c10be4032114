"""`./mde collect`: record executed transitions into a rosbag2 (MCAP) directory.

    ./mde collect --task rod_in_box --episodes 10 --out bags/box_graph --seed 0 [--methods ...]
    ./mde collect --task rod_in_box --episodes 100 --out bags/box_train --seed 0 --direct
    ./mde collect --task rod_in_box --episodes 200 --out bags/box_arms --arms 2   # or --attach

Through the planner (the default): brings up the emulated graph (`--config`, default
config/stack/emulated.yaml, without its viz and foxglove nodes) with the transition recorder
writing into `--out`, and for every
episode resets the scene with seed S + episode and sends one PlanTask goal per method with
`execute` and `record`: by default `single_model` with each of the task's models and `random`
(`--methods random single_model:simulator multi_queue ...`; `single_model` alone means each
model). What the planner executes goes out on `/mde/transitions` with the perceived states, the
model's prediction and the emulator's true states, and the recorder writes it. The graph goes down
at the end, which closes the bag. With `--arms N` the graph has N arms (`./mde up --arms N`), with
`--attach` the arms already on the domain are used; either way each arm gets a recorder and a bag
of its own under `--out`, and the episodes go to whichever arm is free (mdecli.arms).

`--direct`: episodes on the emulated Panda in this process, no graph. From a
seeded start state each episode executes skill calls drawn from the skills' parameter generators
(`mde_core.skills`: centre and end grasps, drops around the container, pulls of the handle) and
from wider perturbations of them (grasps anywhere along the rod and a little off its axis, drops
over the rims and beside the container, pulls beside and above the handle that miss it), so the
collection holds, for every skill, transitions each model gets right and ones it gets wrong.
The states are the emulator's true states (there is no camera in this loop): perceived and true
states are the same in such a bag.

"""
from __future__ import annotations

import dataclasses
import math
import os
import pathlib
import sys
import threading
import time
from collections.abc import Iterable, Iterator
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from .arms import Spread
    from .launcher import NodeSpec, StackSpec



def steps_per_episode(task) -> int:
    """Skill calls a direct-collection episode makes at most: the task file's
    `collect.steps_per_episode` (common.yaml: 4, a pick and a drop twice; rod_in_drawer: 5)."""
    return int(task.raw['collect']['steps_per_episode'])


def _perturbed_pick(state, rng: np.random.Generator, rod_name: str):
    from mde_core.geometry import wrap_half_turn
    from mde_core.world import SkillCall
    rod = state.object(rod_name)
    half = rod.size[0] / 2.0
    along = rng.uniform(-(half - 0.005), half - 0.005)
    lateral = rng.normal(0.0, 0.006)
    axis = np.array([math.cos(rod.yaw), math.sin(rod.yaw)])
    normal = np.array([-axis[1], axis[0]])
    xy = rod.position[:2] + along * axis + lateral * normal
    yaw = wrap_half_turn(rod.yaw + rng.normal(0.0, 0.12))
    return SkillCall('pick', rod_name, [xy[0], xy[1], rod.position[2] + rng.normal(0.0, 0.003), yaw])


def _perturbed_drop(state, task, rng: np.random.Generator):
    from mde_core.world import SkillCall
    c = task.container_object(state)
    # around the container's centre (the drawer: its open region), from just above the rim
    lo_hi = task.drawer_exposed_y(c.joint_position) if c.kind == 'drawer' else None
    cx, cy = c.position[0], (sum(lo_hi) / 2.0 if lo_hi else c.position[1])
    top = task.drawer['chest_size'][2] if c.kind == 'drawer' else task.box['size'][2]
    return SkillCall('lift_and_drop', c.name, [cx + rng.uniform(-0.14, 0.14), cy + rng.uniform(-0.11, 0.11),
                                               top + rng.uniform(0.04, 0.11), rng.normal(0.0, 0.35)])


def _perturbed_pull(state, task, rng: np.random.Generator):
    from mde_core.world import SkillCall
    x, y0, z = task.drawer_handle_position(state.object('drawer').joint_position)
    yaw = 0.0
    y0 += rng.normal(0.0, 0.012)
    return SkillCall('open_drawer', 'drawer', [x + rng.uniform(-0.13, 0.13), y0, z + rng.uniform(-0.035, 0.03),
                                                  yaw + rng.normal(0.0, 0.15), y0 + rng.uniform(0.10, 0.18)])


def choose_call(state, task, rng: np.random.Generator, step: int):
    """One skill call for this state: half the time from the skill's generator, half perturbed."""
    from mde_core.world import held_object

    from mde_core import skills
    held = held_object(state)
    def one_of(calls):
        return calls[int(rng.integers(len(calls)))] if calls else None

    if held is not None:
        c = one_of(skills.drop_calls(state, task)) if rng.random() < 0.5 else None
        return c or _perturbed_drop(state, task, rng)
    if 'open_drawer' in task.skills and step in (0, 3):
        c = one_of(skills.drawer_calls(state, task, n=5)) if rng.random() < 0.5 else None
        return c or _perturbed_pull(state, task, rng)
    rods = [r.name for r in state.rods() if not task.in_container(state, r.name)] or [r.name for r in state.rods()]
    rod = rods[int(rng.integers(len(rods)))]
    c = one_of(skills.pick_calls(state, rod, task=task)) if rng.random() < 0.5 else None
    return c or _perturbed_pick(state, rng, rod)


def _valid(call, state, task) -> bool:
    """A call the planner could make: valid, its precondition holding, and, for a pick, a grasp the
    hand can come down to (tasks.grasp_blocked: no fixed obstacle in its way; the generators offer no
    other, so a blocked grasp would teach the MDEs a case the planner never meets)."""
    from mde_core.tasks import grasp_blocked

    from mde_core import skills
    try:
        skills.validate(call, state, task)
    except skills.SkillError:
        return False
    if call.skill == 'pick' and grasp_blocked(task, *(float(v) for v in call.params[:4])):
        return False
    return skills.precondition(call, state, task)[0]


class DirectEpisodes:
    """Seeded episodes of generated skill calls on one EmulatedWorld in this process.

    `disturbance`: the emulated world made to differ from any plan (emulator.DISTURBANCES). With
    `perceive`, a transition's states are those perception makes of the cameras' frames (the world
    file's sensor model, the calibrated camera poses: mdecli/perceived.py) and the skill calls are
    drawn from them, as on a real cell; otherwise they are the emulator's true states."""

    def __init__(self, task_name: str, *, disturbance: str = 'none', perceive: bool = False) -> None:
        from mde_core.tasks import load_task
        from panda_emulation.emulator import EmulatedWorld

        from .perceived import PerceivedWorld
        self.task_name = task_name
        self.task = load_task(task_name)
        self.world = EmulatedWorld(task_name, disturbance=disturbance)
        self.eyes = PerceivedWorld(self.world) if perceive else None

    def episode(self, ep_seed: int, progress=None) -> Iterator:
        """(Transition, skill result, true state, true next state) for each executed step."""
        from mde_core.world import Transition
        task, world, eyes = self.task, self.world, self.eyes
        rng = np.random.default_rng([ep_seed, 7])
        state = eyes.reset(self.task_name, ep_seed) if eyes is not None else world.reset(self.task_name, ep_seed)
        truth = world.true_state()
        episode_id = f'{self.task_name}-direct-{ep_seed}'
        for step in range(steps_per_episode(self.task)):
            call = None
            for _ in range(20):
                if not state.rods():
                    break    # perception reports no rod: nothing to act on
                c = choose_call(state, task, rng, step)
                if _valid(c, state, task):
                    call = c
                    break
            if call is None:
                break
            if eyes is not None:
                result, next_state = eyes.execute(call)
            else:
                result = world.execute(call)
                next_state = result.final_state
            true_next = world.true_state()
            yield (Transition(state, call, next_state, model='random', skill_succeeded=result.success,
                              task=self.task_name, episode_id=episode_id, step=step), result, truth, true_next)
            state, truth = next_state, true_next
            if progress:
                progress()


def direct_episodes(task_name: str, episodes: int, seed: int, *, progress=None, disturbance: str = 'none',
                    perceive: bool = False) -> Iterator:
    """(Transition, skill result, true state, true next state) for each step of episodes seed..seed+episodes-1."""
    runner = DirectEpisodes(task_name, disturbance=disturbance, perceive=perceive)
    for ep_seed in range(seed, seed + episodes):
        yield from runner.episode(ep_seed, progress)


def serialized(tr, truth, true_next) -> bytes:
    """A transition as the bag holds it, with the emulator's true states beside the recorded ones."""
    from mde_core.ros_convert import state_to_msg, transition_to_msg
    from rclpy.serialization import serialize_message
    msg = transition_to_msg(tr)
    if hasattr(msg, 'true_state'):
        msg.true_state = state_to_msg(truth)
        msg.true_next_state = state_to_msg(true_next)
    return serialize_message(msg)


# --- over worker processes: one EmulatedWorld per process, built once, one episode per request ---
_RUNNER: list = []


def _worker_init(task: str, disturbance: str, perceive: bool) -> None:
    _RUNNER.append(DirectEpisodes(task, disturbance=disturbance, perceive=perceive))


def _worker_episode(ep_seed: int) -> list[tuple[bytes, str]]:
    return [(serialized(tr, truth, true_next), tr.skill.skill)
            for tr, _result, truth, true_next in _RUNNER[0].episode(ep_seed)]


def collect_direct(task: str, episodes: int, out: str, seed: int = 0, *, quiet: bool = False,
                   disturbance: str = 'none', perceive: bool = False, workers: int = 1) -> int:
    """Episodes seed..seed+episodes-1 into one bag, in episode order whatever the number of workers
    (the same bag from 1 or N processes)."""
    import multiprocessing

    from mde_core.tasks import TASK_NAMES, load_task
    from mde_estimators.bags import BagError, TransitionBagWriter
    from tqdm import tqdm
    if task not in TASK_NAMES:
        print(f'mde collect: unknown task {task!r}: expected one of {", ".join(TASK_NAMES)}', file=sys.stderr)
        return 2
    if workers < 1:
        print(f'mde collect: --workers must be at least 1, got {workers}', file=sys.stderr)
        return 2
    t0 = time.time()
    counts: dict[str, int] = {}
    try:
        bag = TransitionBagWriter(out)
    except BagError as exc:
        print(f'mde collect: {exc}', file=sys.stderr)
        return 2
    what = 'direct, perceived' if perceive else 'direct'
    bar = tqdm(total=episodes * steps_per_episode(load_task(task)), desc=f'{task} ({what}, {workers} worker{"s" * (workers > 1)})',
               unit='skill', disable=quiet)
    seeds = range(seed, seed + episodes)
    per_episode: Iterable[list[tuple[bytes, str]]]
    with bag:
        if workers == 1:
            runner = DirectEpisodes(task, disturbance=disturbance, perceive=perceive)
            per_episode = ([(serialized(tr, a, b), tr.skill.skill) for tr, _r, a, b in runner.episode(s)]
                           for s in seeds)
            pool = None
        else:
            # spawned, not forked: each worker builds its own MuJoCo world and GL contexts
            pool = multiprocessing.get_context('spawn').Pool(workers, initializer=_worker_init,
                                                             initargs=(task, disturbance, perceive))
            per_episode = pool.imap(_worker_episode, seeds)   # in order: the bag does not depend on scheduling
        try:
            for rows in per_episode:
                for data, skill in rows:
                    bag.write(data, time.time_ns())
                    counts[skill] = counts.get(skill, 0) + 1
                bar.update(len(rows))
        finally:
            if pool is not None:
                pool.terminate()
    bar.close()
    dt = time.time() - t0
    print(f'mde collect: {bag.count} transitions into {out} in {dt:.0f} s ({bag.count / max(dt, 1e-9) * 3600:.0f} an hour; '
          f'{", ".join(f"{k} {v}" for k, v in sorted(counts.items()))})')
    return 0


def expand_methods(methods, task) -> list[tuple[str, list[str]]]:
    """(method, models) goals per episode from names like random, single_model, single_model:simulator."""
    out = []
    for m in methods:
        name, _, model = m.partition(':')
        if name == 'single_model':
            out += [('single_model', [x]) for x in ([model] if model else task.default_models)]
        else:
            out.append((name, []))
    return out


# the arms' periodic frames in a planner collection (the stack's default is 2 Hz): each rendering
# of both cameras costs the bridge about 0.1 CPU s and perception as much again
COLLECT_CAMERA_RATE_HZ = 0.2
# and their state (robot_state, true_state, joint_states; the stack's default is 20 Hz): the
# planner takes the true states after each skill's end, which the bridge publishes at once
COLLECT_STATE_RATE_HZ = 5.0


def _reset(arm, task: str, seed: int, wait_s: float = 120.0) -> None:
    """Reset the scene; a goal that ended (aborted) while its skill still runs leaves the arm busy
    for a while: retry until it is free."""
    deadline = time.monotonic() + wait_s
    while True:
        try:
            arm.reset(task, seed)
            return
        except ValueError as exc:
            if 'while a skill runs' not in str(exc) or time.monotonic() > deadline:
                raise
            time.sleep(1.0)


def collect_planned(task_name: str, episodes: int, out: str, seed: int = 0, *, methods=('single_model', 'random'),
                    config: str = 'config/stack/emulated.yaml', timeout_s: float = 60.0, quiet: bool = False,
                    record_visuals: bool = False, arms: int = 0, attach: bool = False,
                    gone_after_s: float = 30.0, before_stop=None, render_during_skills: bool = False,
                    camera_rate_hz: float | None = None, timings: dict | None = None, after_ready=None,
                    bridge_parameters: dict | None = None) -> int:
    """Planner collections. `arms` 0 (default): one arm, the root namespace's, one bag at `out`.
    `arms` N: N arms started here (`./mde up --arms N`), one bag per arm under `out`
    (out/arm_0, ...). `attach`: the arms already on the domain (this host or others), one recorder
    per arm started here. Episodes are handed to whichever arm is free (mdecli.arms); an arm that
    goes away gives its episode to the others, and its bag so far is kept. The arms started here
    render no camera frame while a skill runs (the bridge's `render_during_skills`) nor for a reset
    (`render_after_reset`), and between events only at COLLECT_CAMERA_RATE_HZ (a frame still comes
    at each goal's start and after each skill): nothing of a collection looks at the scene in
    between, and rendering is most of an emulated arm's CPU. Their state comes at
    COLLECT_STATE_RATE_HZ, without /tf (with `record_visuals`, the stack's frames and rates).
    `camera_rate_hz`: the arms' periodic frames instead (a benchmark's comparison). `timings`, a
    dict, gets `up_s` (the graph's start until every node is ready) and `collect_s` (from then until
    the last goal's end): a benchmark's rate without the start; `after_ready(launcher)` is called
    once the graph is up (a benchmark reads the nodes' CPU times there and in `before_stop`)."""
    from tqdm import tqdm

    from . import arms as armlib
    from .launcher import Launcher, LaunchError
    path = pathlib.Path(out).resolve()
    try:
        goals = _goals_to_collect(task_name, methods, path, arms)
        if attach:
            stack, arm_list = _attached_stack(path, arms, record_visuals=record_visuals)
        else:
            stack, arm_list = _collection_stack(config, path, arms, record_visuals=record_visuals,
                                                render_during_skills=render_during_skills,
                                                camera_rate_hz=camera_rate_hz, bridge_parameters=bridge_parameters)
    except (LaunchError, _NotStarted) as exc:
        print(f'mde collect: {exc}', file=sys.stderr)
        return 2
    lines = _GraphLines(arm_list)
    t0, t_up = time.time(), time.monotonic()
    launcher = Launcher(stack, out=lines)
    if arm_list != ['']:
        path.mkdir(parents=True)
    try:
        launcher.start()
        launcher.wait_ready()
        t_ready = time.monotonic()
        if timings is not None:
            timings['up_s'] = t_ready - t_up
        if after_ready is not None:
            after_ready(launcher)
        where = f' over {len(arm_list)} arms' if len(arm_list) > 1 else ''
        bar = tqdm(total=episodes * len(goals), desc=f'{task_name} (planner{where})', unit='goal', disable=quiet)
        run_episode = _EpisodeRunner(task_name, goals, seed, timeout_s=timeout_s, gone_after_s=gone_after_s, bar=bar,
                                     recorded=lines.recorded)
        try:
            spread = armlib.spread_episodes(arm_list, range(episodes), run_episode)
        finally:
            run_episode.close()
        bar.close()
        if timings is not None:
            timings['collect_s'] = time.monotonic() - t_ready
        time.sleep(1.0)   # the last transitions reach the recorders
        if before_stop is not None:   # a benchmark reads the nodes' CPU times here
            before_stop(launcher)
    except (LaunchError, KeyboardInterrupt) as exc:
        print(f'mde collect: stopped: {exc}', file=sys.stderr)
        return 1
    finally:
        launcher.stop()   # the recorders close their bags on their way down
    return _report(path, spread, lines.recorded, run_episode.outcomes, arm_list, t0)


class _NotStarted(Exception):
    """A collection that cannot start; the message says why."""


def _goals_to_collect(task_name: str, methods, path: pathlib.Path, arms: int) -> list[tuple[str, list[str]]]:
    """Each episode's goals (expand_methods), once the task is known, the bag's directory new and
    `arms` not negative."""
    from mde_core.tasks import TaskError, load_task
    try:
        task = load_task(task_name)
    except TaskError as exc:
        raise _NotStarted(str(exc)) from None
    goals = expand_methods(methods, task)
    if path.exists():
        raise _NotStarted(f'{path}: already exists (a bag is written into a new directory)')
    if arms < 0:
        raise _NotStarted(f'--arms must not be negative, got {arms}')
    return goals


def _recorder(bag_dir: pathlib.Path, bag_name: str, *, record_visuals: bool, per_arm: bool = False) -> NodeSpec:
    from .launcher import NodeSpec
    return NodeSpec(name='transition_recorder', package='mde_estimators', executable='transition_recorder',
                    per_arm=per_arm, parameters={'bag_dir': str(bag_dir), 'bag_name': bag_name,
                                                 'record_visuals': bool(record_visuals)})


def _arms_on_the_domain(arms: int) -> list[str]:
    """The arms' namespaces found on the domain ('' : the root namespace's)."""
    from . import arms as armlib
    from .launcher import _GraphProbe
    with _GraphProbe() as probe:
        # discovery lists participants one by one, slowly on a loaded machine: with --arms N
        # wait for N arms (60 s at most), without it until what is found has stayed the
        # same for 5 s (20 s at most)
        t0 = time.monotonic()
        found: list[str] = []
        since = t0
        while True:
            now = armlib.arms_in(probe.names()[0])
            if now != found:
                found, since = now, time.monotonic()
            waited = time.monotonic() - t0
            if arms and (len(found) >= arms or waited > 60.0):
                break
            if not arms and ((found and time.monotonic() - since >= 5.0) or waited > 20.0):
                break
            time.sleep(0.25)
    return found


def _attached_stack(path: pathlib.Path, arms: int, *, record_visuals: bool) -> tuple[StackSpec, list[str]]:
    """One recorder for each arm already on the domain (`arms`: wait for that many), and the arms."""
    from .launcher import StackSpec
    found = _arms_on_the_domain(arms)
    if arms and len(found) < arms:
        raise _NotStarted(f'--attach --arms {arms}: {len(found)} arms found on the domain in 60 s '
                          f'({", ".join(a or "/" for a in found) or "none"})')
    if not found:
        raise _NotStarted('--attach: no arm on this domain (no /mde_planner/plan_task nor /arm_K/mde_planner/'
                          f'plan_task; ROS_DOMAIN_ID={os.environ.get("ROS_DOMAIN_ID", "0")})')
    nodes = []
    for arm in found:
        if found == ['']:
            spec = _recorder(path.parent, path.name, record_visuals=record_visuals)   # the default graph: one bag at --out
        else:
            spec = _recorder(path, arm or 'root', record_visuals=record_visuals)      # one bag per arm under --out
        if arm:
            spec = dataclasses.replace(spec, name=f'{arm}/transition_recorder', node='transition_recorder',
                                       namespace='/' + arm)
        nodes.append(spec)
    return StackSpec('recorders', nodes, 30.0), found


def _collection_stack(config: str, path: pathlib.Path, arms: int, *, record_visuals: bool, render_during_skills: bool,
                      camera_rate_hz: float | None, bridge_parameters: dict | None) -> tuple[StackSpec, list[str]]:
    """The stack of `config` with the recorder writing into `path` (`arms` N: N arms, a recorder and
    a bag each), the bridge set for a collection (_collection_bridge), and the arms."""
    from .launcher import arm_names, expand_arms, load_stack
    stack = load_stack(config)
    # the recorder goes in with this bag's path; what only draws for a viewer stays out
    # (with record_visuals the viz node stays: its markers and frames go into the bag too)
    leave_out = ('transition_recorder', 'foxglove') if record_visuals else ('transition_recorder', 'viz', 'foxglove')
    stack.nodes = [n for n in stack.nodes if n.name not in leave_out]
    stack.nodes.append(_recorder(path if arms else path.parent, path.name, record_visuals=record_visuals,
                                 per_arm=bool(arms)))
    for n in stack.nodes:
        if n.name == 'panda_bridge':
            _collection_bridge(n.parameters, record_visuals=record_visuals, render_during_skills=render_during_skills,
                               camera_rate_hz=camera_rate_hz, bridge_parameters=bridge_parameters)
    stack = expand_arms(stack, arms)
    arm_list = arm_names(arms) if arms else ['']
    for n in stack.nodes:
        if n.name.endswith('/transition_recorder'):
            n.parameters['bag_name'] = n.name.split('/')[0]
    return stack, arm_list


def _collection_bridge(parameters: dict, *, record_visuals: bool, render_during_skills: bool,
                       camera_rate_hz: float | None, bridge_parameters: dict | None) -> None:
    """A bridge's parameters for a collection: it renders and publishes its state only as often as
    the collection needs (the stack's own with `record_visuals`), and `bridge_parameters` on top."""
    parameters.setdefault('render_during_skills', bool(render_during_skills or record_visuals))
    parameters.update(bridge_parameters or {})
    if camera_rate_hz is not None:
        parameters['camera_rate_hz'] = float(camera_rate_hz)
    elif not (render_during_skills or record_visuals):
        # frames come at each goal's start and after each skill: the periodic
        # ones only keep perception's stream alive
        parameters.setdefault('camera_rate_hz', COLLECT_CAMERA_RATE_HZ)
        # each reset is followed by a goal, whose start brings the frame
        parameters.setdefault('render_after_reset', False)
    if not record_visuals:
        # nothing draws the arm, and every state message wakes perception and the
        # planner (an idle arm's graph took 0.39 of a core at 20 Hz, 0.23 at 5)
        parameters.setdefault('state_rate_hz', COLLECT_STATE_RATE_HZ)
        parameters.setdefault('publish_arm_frames', False)


class _GraphLines:
    """The graph's output as a collection reads it: each recorder's count of transitions recorded
    (per arm, '' : the root arm's), and the errors and the launcher's own lines on stderr."""

    def __init__(self, arm_list: list[str]) -> None:
        self.recorded: dict[str, int] = {a: 0 for a in arm_list}

    def __call__(self, line: str) -> None:
        head, _, rest = line.partition('] ')
        who = head.lstrip('[')
        if who.endswith('transition_recorder') and 'recorded ' in rest:
            try:
                self.recorded[who.rpartition('/')[0]] = int(rest.split('recorded ')[1].split()[0])   # '' : the root arm
            except (IndexError, ValueError):
                pass
        elif '[ERROR]' in line or '[FATAL]' in line or line.startswith('[mde up]'):
            print(line, file=sys.stderr, flush=True)


class _EpisodeRunner:
    """One episode on one arm, as mdecli.arms.spread_episodes calls it: for each goal the scene reset
    with the episode's seed, the goal planned, executed and recorded; `outcomes` per goal: goals
    sent, plans found, goals reached. A client pair per arm, kept until `close`."""

    def __init__(self, task_name: str, goals: list[tuple[str, list[str]]], seed: int, *, timeout_s: float,
                 gone_after_s: float, bar, recorded: dict[str, int]) -> None:
        self.task_name, self.goals, self.seed = task_name, goals, seed
        self.timeout_s, self.gone_after_s, self.bar, self.recorded = timeout_s, gone_after_s, bar, recorded
        self.outcomes: dict[str, list[int]] = {}
        self.clients: dict[str, tuple] = {}
        self.lock = threading.Lock()

    def __call__(self, arm: str, ep: int) -> None:
        from mde_planner.client import PlannerClient, PlannerUnavailable
        from panda_bridge.client import BridgeClient, BridgeUnavailable

        from . import arms as armlib
        ns = armlib.namespace(arm)
        try:
            if arm not in self.clients:
                tag = arm or 'root'   # one client pair per arm, each node named for it
                self.clients[arm] = (BridgeClient(namespace=f'{ns}/panda_bridge', node_name=f'collect_bridge_{tag}'),
                                     PlannerClient(action=f'{ns}/mde_planner/plan_task', node_name=f'collect_planner_{tag}'))
            bridge, planner = self.clients[arm]
            for method, models in self.goals:
                _reset(bridge, self.task_name, self.seed + ep)
                # open loop, as the paper collects: each goal's plan as found, one attempt
                o = planner.plan(self.task_name, method=method, models=models, execute=True, record=True,
                                 seed=self.seed + ep, timeout_s=self.timeout_s, open_loop=True,
                                 gone_after_s=self.gone_after_s)
                if o.status == 'no_result':
                    raise armlib.ArmLost(o.message)
                self._count(method + (f':{models[0]}' if models else ''), o)
        except (PlannerUnavailable, BridgeUnavailable, TimeoutError) as exc:
            raise armlib.ArmLost(str(exc)) from None

    def _count(self, key: str, o) -> None:
        with self.lock:
            stats = self.outcomes.setdefault(key, [0, 0, 0])
            stats[0] += 1
            stats[1] += int(o.plan_found)
            stats[2] += int(o.goal_reached)
            self.bar.set_postfix(recorded=sum(self.recorded.values()))
            self.bar.update()

    def close(self) -> None:
        for bridge, planner in self.clients.values():
            planner.close()
            bridge.close()


def _report(path: pathlib.Path, spread: Spread, recorded: dict[str, int], outcomes: dict[str, list[int]], arm_list: list[str],
            t0: float) -> int:
    """What the collection recorded and how its goals went; 1 where episodes were left unrun."""
    for arm, why in spread.lost.items():
        print(f'mde collect: {arm or "the arm"} was given up: {why}; its episodes went to the others and its bag '
              'so far is kept', file=sys.stderr)
    per_arm = (' (' + ', '.join(f'{a}: {len(spread.done[a])} episodes, {recorded[a]} transitions' for a in arm_list)
               + ')') if len(arm_list) > 1 else ''
    print(f'mde collect: {sum(recorded.values())} transitions into {path} in {time.time() - t0:.0f} s{per_arm}; goals '
          + ', '.join(f'{k}: {v[1]}/{v[0]} plans found, {v[2]} reached the goal' for k, v in outcomes.items()))
    if spread.left:
        print(f'mde collect: {len(spread.left)} episodes were not run (no arm left): {spread.left[:10]}'
              + (' ...' if len(spread.left) > 10 else ''), file=sys.stderr)
        return 1
    return 0


def main(args) -> int:
    from mde_core import seeds
    if seeds.overlaps_evaluation(args.seed, args.episodes) and not getattr(args, 'allow_evaluation_seeds', False):
        lo, hi = seeds.ranges()['evaluation']
        print(f'mde collect: seeds {args.seed}-{args.seed + args.episodes - 1} reach into the evaluation\'s range '
              f'{lo}-{hi}, which is for ./mde eval\'s final figures only (src/mde_core/mde_core/config/seeds.yaml); '
              f'training data starts at --seed 0, validation at {seeds.ranges()["validation"][0]}. '
              '--allow-evaluation-seeds if this is meant', file=sys.stderr)
        return 2
    disturbance = getattr(args, 'disturbance', 'none')
    if getattr(args, 'direct', False) and (getattr(args, 'arms', 0) or getattr(args, 'attach', False)):
        print('mde collect: --arms and --attach are for collections through the planner; --direct spreads its '
              'episodes over processes with --workers N', file=sys.stderr)
        return 2
    if getattr(args, 'direct', False):
        return collect_direct(args.task, args.episodes, args.out, args.seed, disturbance=disturbance,
                              perceive=bool(getattr(args, 'perceive', False)), workers=int(getattr(args, 'workers', 1)))
    if disturbance != 'none':
        print('mde collect: --disturbance works with --direct only (a graph\'s bridge takes it as its parameter: '
              'ros2 param set /panda_bridge disturbance first_drop_slips)', file=sys.stderr)
        return 2
    kw = {}
    if getattr(args, 'methods', None):
        kw['methods'] = args.methods
    return collect_planned(args.task, args.episodes, args.out, args.seed, config=args.config,
                           timeout_s=args.timeout, record_visuals=bool(getattr(args, 'record_visuals', False)),
                           arms=int(getattr(args, 'arms', 0) or 0), attach=bool(getattr(args, 'attach', False)),
                           render_during_skills=bool(getattr(args, 'render_during_skills', False)
                                                     or getattr(args, 'record_visuals', False)), **kw)


if __name__ == '__main__':
    import argparse
    ap = argparse.ArgumentParser()
    ap.add_argument('--task', required=True)
    ap.add_argument('--episodes', type=int, required=True)
    ap.add_argument('--out', required=True)
    ap.add_argument('--seed', type=int, default=0)
    ap.add_argument('--direct', action='store_true')
    ap.add_argument('--methods', nargs='*')
    ap.add_argument('--config', default='config/stack/emulated.yaml')
    ap.add_argument('--timeout', type=float, default=60.0)
    sys.exit(main(ap.parse_args()))
