"""Simulator model: a cheap MuJoCo simulation of the task's scene with a floating parallel gripper.

Same scene as the emulated world (scene_mjcf.build_scene_xml: table, rods, box or chest with
drawer), but cheaper and less faithful, the way a planning simulator is:
- no arm: a floating gripper whose grasp frame is driven by position servos on x, y, z and yaw
  joints (an end-effector attractor), two fingers coupled like the Panda's, squeezing with a
  force-limited servo; only the fingers collide (the palm is visual only);
- a coarse time step, the pyramidal friction cone, MuJoCo's default friction everywhere, rods with
  condim 3 (no torsional or rolling friction of their own), no noslip pass, few solver iterations;
- an empty gripper is placed directly above its target instead of flying there (nothing to hit
  at the transit height).

Each prediction sets the world to the given state (rod poses, drawer joint, gripper pose and
width; a held rod lies between closed fingers), runs the skill's phases as the emulated arm
does, from their one definition (mde_models.skills.PHASES: transit height from the task, descend,
close, lift / release / pull; the shortcuts are in _predict_valid) and reads the resulting world
state back. Its errors come from those simplifications (soft, creeping
pyramidal contacts, a grasp that starts already settled, a palm that passes through the scene),
never from noise added on purpose.

A batch is spread over worker processes (option `workers`: 0 = one per core, 1 = serial), each
with its own compiled scenes; this process works on one share itself, so a batch of one never
leaves it. Every prediction starts from mj_resetData, so where an entry runs does not change its
result (tests/mde_models/test_simulator.py compares with serial).
"""
from __future__ import annotations

import logging
import math
import os
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass

import mujoco
import numpy as np

from .. import scene_mjcf
from ..skills import GRIPPER_OPEN, STARTS_HOLDING, steps, width_of
from ..tasks import Task
from ..world import DRAWER, SkillCall, WorldState, held_object, yaw_of
from .base import TransitionModel, released, turned_to
from .batch import CallBatch, StateBatch

_LOG = logging.getLogger(__name__)

# Gripper geometry (grasp frame: z up, fingers close along y). Pads like the Panda's fingertips,
# a little shorter so that a grasp at a rod's centre height keeps them off the table.
PAD_HALF = (0.009, 0.005, 0.008)
FINGER_HALF = (0.009, 0.005, 0.019)   # the finger's body above the pad
PALM_Z = 0.045                        # palm bottom above the grasp frame (visual only)
ROOT_JOINTS = ('sim_x', 'sim_y', 'sim_z', 'sim_yaw')
FINGER_JOINTS = ('sim_finger_l', 'sim_finger_r')


def gripper_parts(opt: dict) -> scene_mjcf.MjcfParts:
    """The floating gripper as MJCF fragments for scene_mjcf.build_scene_xml."""
    rc, ra = scene_mjcf.ROBOT_CONTYPE, scene_mjcf.ROBOT_CONAFFINITY
    px, py, pz = PAD_HALF
    fx, fy, fz = FINGER_HALF
    finger_z = pz + fz

    def finger(name: str, joint: str, sign: int) -> str:
        return (f'<body name="{name}" gravcomp="1">'
                f'<joint name="{joint}" type="slide" axis="0 {sign} 0" range="0 {GRIPPER_OPEN / 2}" damping="20" armature="0.01"/>'
                f'<geom name="{name}_pad" type="box" pos="0 {sign * py} 0" size="{px} {py} {pz}" mass="0.05" '
                f'contype="{rc}" conaffinity="{ra}" priority="2" rgba=".15 .15 .15 1"/>'
                f'<geom name="{name}_body" type="box" pos="0 {sign * fy} {finger_z}" size="{fx} {fy} {fz}" mass="0.05" '
                f'contype="{rc}" conaffinity="{ra}" rgba=".85 .85 .85 1"/>'
                '</body>')

    arm = float(opt['ee_armature'])
    worldbody = (
        '<body name="sim_gripper" gravcomp="1">'
        '<inertial pos="0 0 0.07" mass="0.8" diaginertia="0.003 0.001 0.003"/>'
        f'<joint name="sim_x" type="slide" axis="1 0 0" armature="{arm}"/>'
        f'<joint name="sim_y" type="slide" axis="0 1 0" armature="{arm}"/>'
        f'<joint name="sim_z" type="slide" axis="0 0 1" armature="{arm}"/>'
        f'<joint name="sim_yaw" type="hinge" axis="0 0 1" armature="{opt["yaw_armature"]}"/>'
        f'<geom name="sim_palm" type="box" pos="0 0 {PALM_Z + 0.03}" size="0.03 0.1 0.03" contype="0" conaffinity="0" '
        'mass="0" rgba=".9 .9 .9 0.6"/>'
        '<site name="sim_grasp" size="0.004" rgba="1 0 0 0"/>'
        + finger('sim_finger_l', FINGER_JOINTS[0], 1) + finger('sim_finger_r', FINGER_JOINTS[1], -1)
        + '</body>')
    kp, kyaw, f = opt['ee_kp'], opt['yaw_kp'], opt['grip_force']
    actuator = ''.join(f'<position name="{j}" joint="{j}" kp="{kp}" dampratio="1"/>' for j in ROOT_JOINTS[:3])
    actuator += f'<position name="sim_yaw" joint="sim_yaw" kp="{kyaw}" dampratio="1"/>'
    # One servo on the fingers' summed opening (the width); each finger pushes with its force.
    actuator += (f'<position name="sim_width" tendon="sim_width" kp="{opt["finger_kp"]}" '
                 f'forcerange="{-f} {f}" ctrlrange="0 {GRIPPER_OPEN}"/>')
    tendon = (f'<fixed name="sim_width"><joint joint="{FINGER_JOINTS[0]}" coef="1"/>'
              f'<joint joint="{FINGER_JOINTS[1]}" coef="1"/></fixed>')
    equality = f'<joint joint1="{FINGER_JOINTS[0]}" joint2="{FINGER_JOINTS[1]}"/>'
    return scene_mjcf.MjcfParts(worldbody=worldbody, actuator=actuator, tendon=tendon, equality=equality)


@dataclass
class _Ids:
    root_qpos: np.ndarray      # qpos addresses of x, y, z, yaw
    root_dof: np.ndarray
    finger_qpos: np.ndarray
    finger_dof: np.ndarray
    rod_qpos: dict             # rod name -> qpos address of its free joint
    rod_dof: dict
    drawer_qpos: int | None
    drawer_dof: int | None
    act_root: np.ndarray       # actuator ids of x, y, z, yaw
    act_width: int
    site: int
    drawer_body: int | None


class _Scene:
    """One compiled MuJoCo model of a task, with its data and the skill phases."""

    def __init__(self, task: Task, opt: dict) -> None:
        self.task, self.opt = task, opt
        physics = {
            'timestep': opt['timestep'], 'integrator': 'implicitfast', 'cone': 'pyramidal', 'impratio': 1,
            'noslip_iterations': 0, 'rod_friction': [1.0, 0.005, 0.0001], 'pad_friction': [1.0, 0.005, 0.0001],
            'surface_friction': [1.0, 0.005, 0.0001],
        }
        xml = scene_mjcf.build_scene_xml(task, parts=[gripper_parts(opt)], options=physics)
        spec = mujoco.MjSpec.from_string(xml)
        for rod in task.rods:
            spec.geom(rod.name).condim = 3   # the emulated world's rods use 6 (torsional friction)
        spec.option.iterations = int(opt['solver_iterations'])
        spec.option.ls_iterations = max(4, int(opt['solver_iterations']) // 2)
        self.model = spec.compile()
        self.data = mujoco.MjData(self.model)
        m = self.model
        jq = lambda name: int(m.joint(name).qposadr[0])  # noqa: E731
        jd = lambda name: int(m.joint(name).dofadr[0])   # noqa: E731
        has_drawer = task.drawer is not None
        self.ids = _Ids(
            root_qpos=np.array([jq(j) for j in ROOT_JOINTS]), root_dof=np.array([jd(j) for j in ROOT_JOINTS]),
            finger_qpos=np.array([jq(j) for j in FINGER_JOINTS]), finger_dof=np.array([jd(j) for j in FINGER_JOINTS]),
            rod_qpos={r.name: jq(r.name) for r in task.rods}, rod_dof={r.name: jd(r.name) for r in task.rods},
            drawer_qpos=jq('drawer_slide') if has_drawer else None, drawer_dof=jd('drawer_slide') if has_drawer else None,
            act_root=np.array([m.actuator(j).id for j in ROOT_JOINTS]), act_width=m.actuator('sim_width').id,
            site=m.site('sim_grasp').id, drawer_body=m.body('drawer').id if has_drawer else None)
        self.dt = float(m.opt.timestep)
        self.cmd = np.zeros(4)      # the attractor: grasp frame x, y, z, yaw
        self.width_cmd = GRIPPER_OPEN

    # --- state in and out ------------------------------------------------------------------------
    def set_state(self, state: WorldState, *, ee_xyz: np.ndarray, ee_yaw: float, width: float, holding: str = '') -> None:
        m, d, ids = self.model, self.data, self.ids
        mujoco.mj_resetData(m, d)
        for name, adr in ids.rod_qpos.items():
            o = state.get(name)
            if o is None:
                continue
            d.qpos[adr:adr + 3] = o.position
            d.qpos[adr + 3:adr + 7] = o.quaternion / np.linalg.norm(o.quaternion)
        if ids.drawer_qpos is not None:
            drawer = state.get(DRAWER)
            lo, hi = self.task.drawer['slide']
            d.qpos[ids.drawer_qpos] = min(hi, max(lo, drawer.joint_position if drawer is not None else 0.0))
        d.qpos[ids.root_qpos] = [*ee_xyz, ee_yaw]
        d.qpos[ids.finger_qpos] = width / 2.0
        self.cmd = np.array([*ee_xyz, ee_yaw], dtype=float)
        # holding: the fingers squeeze from the start, the rod lies between them as the state says
        self.width_cmd = 0.0 if holding else width
        self._apply_ctrl()
        mujoco.mj_forward(m, d)

    def read_state(self, state: WorldState) -> WorldState:
        d, ids = self.data, self.ids
        nxt = state.copy()
        q = d.qpos
        nxt.ee_position = d.site_xpos[ids.site].copy()
        nxt.ee_quaternion = turned_to(state.ee_quaternion, float(q[ids.root_qpos[3]]))
        nxt.gripper_width = float(np.sum(q[ids.finger_qpos]))
        for name, adr in ids.rod_qpos.items():
            o = nxt.get(name)
            if o is not None:
                o.position = q[adr:adr + 3].copy()
                o.quaternion = q[adr + 3:adr + 7] / np.linalg.norm(q[adr + 3:adr + 7])
        if ids.drawer_qpos is not None and nxt.get(DRAWER) is not None:
            drawer = nxt.object(DRAWER)
            drawer.joint_position = float(q[ids.drawer_qpos])
            drawer.position = d.xpos[ids.drawer_body].copy()
        if not np.all(np.isfinite(q)):
            raise FloatingPointError('the simulation diverged (non-finite state)')
        return nxt

    # --- phases ------------------------------------------------------------------------------------
    def _apply_ctrl(self) -> None:
        self.data.ctrl[self.ids.act_root] = self.cmd
        self.data.ctrl[self.ids.act_width] = self.width_cmd

    def _step(self, n: int) -> None:
        for _ in range(n):
            mujoco.mj_step(self.model, self.data)

    def move(self, xyz, yaw: float | None = None) -> None:
        """Drive the attractor along a straight line to (xyz, yaw), minimum-jerk in time."""
        start = self.cmd.copy()
        goal = start.copy()
        goal[:3] = xyz
        if yaw is not None:  # the shortest turn to exactly this yaw (an off-centre rod lands on its side)
            goal[3] = start[3] + math.remainder(yaw - start[3], 2 * math.pi)
        dist = float(np.linalg.norm(goal[:3] - start[:3]))
        turn = abs(goal[3] - start[3])
        duration = max(dist / self.opt['ee_speed'], turn / self.opt['yaw_speed'], 2 * self.dt)
        n = int(math.ceil(duration / self.dt))
        for i in range(1, n + 1):
            s = i / n
            s = s * s * s * (10 - 15 * s + 6 * s * s)
            self.cmd = start + s * (goal - start)
            self._apply_ctrl()
            mujoco.mj_step(self.model, self.data)
        self._step(int(math.ceil(self.opt['track_time'] / self.dt)))  # let the servos catch up

    def grip(self, width: float, duration: float) -> None:
        self.width_cmd = width
        self._apply_ctrl()
        self._step(int(math.ceil(duration / self.dt)))

    def settle(self, max_time: float) -> None:
        """Step until the rods are at rest (or max_time)."""
        d, ids = self.data, self.ids
        chunk = max(1, int(round(0.02 / self.dt)))
        t = 0.0
        while t < max_time:
            self._step(chunk)
            t += chunk * self.dt
            v = max(float(np.max(np.abs(d.qvel[a:a + 6]))) for a in ids.rod_dof.values())
            if v < self.opt['rest_speed']:
                break


class SimulatorModel(TransitionModel):
    name = 'simulator'

    def __init__(self, **options) -> None:
        super().__init__(**options)
        self._scenes: dict[str, _Scene] = {}
        self._pool: ProcessPoolExecutor | None = None

    @property
    def workers(self) -> int:
        """Processes a batch is spread over, this one included."""
        n = int(self.options['workers'])
        if n < 0:
            raise ValueError(f'simulator: workers must be 0 (one per core) or more, got {n}')
        return n if n > 0 else _cores()

    def _predict_each(self, states: StateBatch, calls: CallBatch, task: Task) -> tuple[np.ndarray, list[str]]:
        shares = min(self.workers, len(states))
        if shares <= 1:
            return super()._predict_each(states, calls, task)
        pool = self._workers(shares - 1)
        # contiguous shares in the input's order; this process takes the first
        bounds = np.linspace(0, len(states), shares + 1).round().astype(int)
        options = {k: v for k, v in self.options.items() if k != 'workers'}
        def submit(pool):
            return [pool.submit(_predict_share, options, task, states.take(range(a, b)), calls.take(range(a, b)))
                    for a, b in zip(bounds[1:-1], bounds[2:])]
        try:
            futures = submit(pool)
        except BrokenProcessPool:   # it broke while idle: start it again
            self.close()
            futures = submit(self._workers(shares - 1))
        rows, errors = super()._predict_each(states.take(range(bounds[0], bounds[1])), calls.take(range(bounds[0], bounds[1])), task)
        parts, errs = [rows], [errors]
        broken = False
        for f, a, b in zip(futures, bounds[1:-1], bounds[2:]):
            try:
                r, e = f.result()
            except BrokenProcessPool:
                # a worker died (killed, out of memory, failed to start): this share here, a fresh
                # pool next time; said, since a pool that never works is otherwise only slow
                if not broken:
                    _LOG.warning('simulator: a worker process died; its share of the batch ran in this process')
                broken = True
                r, e = super()._predict_each(states.take(range(a, b)), calls.take(range(a, b)), task)
            parts.append(r)
            errs.append(e)
        if broken:
            self.close()
        return np.concatenate(parts), [e for part in errs for e in part]

    def _workers(self, n: int) -> ProcessPoolExecutor:
        if self._pool is None or self._pool_size < n:
            self.close()
            import multiprocessing
            # spawn, not fork: the service node's process runs DDS threads that a fork would copy mid-flight
            self._pool = ProcessPoolExecutor(max_workers=n, mp_context=multiprocessing.get_context('spawn'),
                                             initializer=_ignore_stop_signals)
            self._pool_size = n
        return self._pool

    def start_workers(self, tasks: list[Task] = ()) -> None:
        """Start the worker processes now and build their scenes of `tasks` (the first batch
        would otherwise wait for both)."""
        n = self.workers - 1
        if n < 1:
            for task in tasks:
                self.scene(task)
            return
        pool = self._workers(n)
        options = {k: v for k, v in self.options.items() if k != 'workers'}
        for f in [pool.submit(_warm, options, list(tasks)) for _ in range(n)]:
            f.result()
        for task in tasks:
            self.scene(task)

    def close(self) -> None:
        if self._pool is not None:
            pool, self._pool = self._pool, None
            try:
                pool.shutdown(wait=True, cancel_futures=True)
            except BrokenProcessPool:
                pass

    def scene(self, task: Task) -> _Scene:
        """The task's compiled scene, built on first use and kept."""
        if task.name not in self._scenes:
            self._scenes[task.name] = _Scene(task, self.options)
        return self._scenes[task.name]

    def _predict_valid(self, state: WorldState, call: SkillCall, task: Task) -> WorldState:
        """Run the skill's phases (skills.PHASES) with the simulator's simplifications: an empty
        gripper starts at the first way-point at the transit height, fully open, instead of flying
        there; a release opens the fingers at once to the widest opening the skill still has to
        come (the drawer's pre-grasp width and final opening are one); after the release of a
        carried rod the rod falls while the hand stays (no rise: settle instead)."""
        sim = self.scene(task)
        o = self.options
        plan = steps(call, state.ee_position, task)
        carried = call.skill in STARTS_HOLDING
        if carried:
            held = held_object(state)
            width = float(min(held.size[1], held.size[2]))
            yaw_now = yaw_of(state.ee_quaternion)
            start = _centred_in_grasp(state, held.name, yaw_now)
            sim.set_state(start, ee_xyz=state.ee_position, ee_yaw=yaw_now, width=width, holding=held.name)
            sim.grip(0.0, o['hold_time'])
        else:
            first = next(i for i, st in enumerate(plan) if st.phase.action == 'move' and st.yaw is not None)
            yaw_now = plan[first].yaw
            sim.set_state(state, ee_xyz=plan[first].point, ee_yaw=yaw_now, width=GRIPPER_OPEN)
            plan = plan[first + 1:]
        for i, st in enumerate(plan):
            ph = st.phase
            if ph.action == 'move':
                turn = st.yaw is not None and st.yaw != yaw_now
                sim.move(st.point, st.yaw if turn else None)
                yaw_now = st.yaw if turn else yaw_now
            elif ph.grasp:
                sim.grip(0.0, o['close_time'])
            elif ph.release:
                sim.grip(max(width_of(q.phase, GRIPPER_OPEN) for q in plan[i:] if q.phase.action == 'grip'),
                         o['release_time'])
                if not carried:
                    for q in plan[i + 1:]:
                        if q.phase.action == 'move':
                            sim.move(q.point, None)
                break
        sim.settle(o['max_fall_time'] if carried else o['settle_time'])
        nxt = sim.read_state(state)
        if carried:
            nxt.objects = released(nxt.objects)
        return nxt


def _centred_in_grasp(state: WorldState, rod_name: str, ee_yaw: float) -> WorldState:
    """The state with the held rod moved along the closing axis until it sits midway between the
    fingers: a perceived held rod may be off by up to held_object's tolerance, and fingers placed
    inside it would blow the contact up."""
    out = state.copy()
    rod = out.object(rod_name)
    closing = np.array([-math.sin(ee_yaw), math.cos(ee_yaw), 0.0])
    rod.position = rod.position - float(np.dot(rod.position - state.ee_position, closing)) * closing
    return out


def _cores() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


# --- in the worker processes ------------------------------------------------------------------
_WORKER_MODELS: dict = {}


def _ignore_stop_signals() -> None:
    # the launcher signals a node's whole process group: the node stops its workers itself (close)
    import signal
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)


def _worker_model(options: dict) -> SimulatorModel:
    key = tuple(sorted(options.items()))
    model = _WORKER_MODELS.get(key)
    if model is None:
        model = _WORKER_MODELS[key] = SimulatorModel(**options, workers=1)
    return model


def _predict_share(options: dict, task: Task, states: StateBatch, calls: CallBatch) -> tuple[np.ndarray, list[str]]:
    return _worker_model(options)._predict_each(states, calls, task)


def _warm(options: dict, tasks: list[Task]) -> None:
    import time
    model = _worker_model(options)
    for task in tasks:
        model.scene(task)
    time.sleep(0.05)   # keep this worker busy so that the next warm-up goes to another one
