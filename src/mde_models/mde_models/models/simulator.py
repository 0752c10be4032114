"""Simulator model: a cheap MuJoCo simulation of the task's scene with a floating parallel gripper.

Same scene as the emulated world (scene_mjcf.build_scene_xml: table, rods, box or chest with
drawer), but cheaper and less faithful, the way a planning simulator is:
- no arm: a floating gripper whose grasp frame is driven by position servos on x, y, z and yaw
  joints (an end-effector attractor), two fingers coupled like the Panda's, squeezing with a
  force-limited servo; only the fingers collide (the palm is visual only);
- a coarse time step, the pyramidal friction cone, MuJoCo's default friction everywhere, rods with
  condim 3 (no torsional or rolling friction of their own), no noslip pass, few solver iterations;
  a task whose steps need more (a rod pivoting in an end grasp, carried hanging) sets a finer set
  in its task file's model_options.simulator (timestep, cone, impratio, noslip_iterations,
  pad_condim, ee_speed), for that task only;
- an empty gripper is placed directly above its target instead of flying there (nothing to hit
  at the transit height).

Each prediction sets the world to the given state (rod poses, drawer joint, gripper pose and
width; a held rod lies between closed fingers), runs the skill's phases as the emulated arm
does, from their one definition (mde_core.skills.PHASES: transit height from the task, descend,
close, lift / release / pull; the shortcuts are in _predict_valid) and reads the resulting world
state back. Its errors come from those simplifications (soft, creeping
pyramidal contacts, a grasp that starts already settled, a palm that passes through the scene),
never from noise added on purpose.

A batch is spread over worker processes (option `workers`: 0 = one per core, 1 = serial), each
with its own compiled scenes, fed chunks of the batch over pipes (_Workers); this process works
on chunks itself, so a batch of one never leaves it. Every prediction starts from mj_resetData, so where an entry runs does not change its
result (tests/mde_models/test_simulator.py compares with serial).
"""
from __future__ import annotations

import logging
import math
import multiprocessing
import os
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass

import mujoco
import numpy as np
from mde_core.batch import CallBatch, StateBatch
from mde_core.geometry import yaw_of
from mde_core.skills import GRIPPER_OPEN, STARTS_HOLDING, steps, width_of
from mde_core.tasks import Task
from mde_core.world import DRAWER, SkillCall, WorldState, held_object

from mde_core import scene_mjcf

from .base import TransitionModel, released, turned_to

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
            'timestep': opt['timestep'], 'integrator': 'implicitfast', 'cone': opt['cone'], 'impratio': opt['impratio'],
            'noslip_iterations': opt['noslip_iterations'], 'rod_friction': [1.0, 0.005, 0.0001],
            'pad_friction': [1.0, 0.005, 0.0001], 'surface_friction': [1.0, 0.005, 0.0001],
        }
        xml = scene_mjcf.build_scene_xml(task, parts=[gripper_parts(opt)], options=physics)
        spec = mujoco.MjSpec.from_string(xml)
        for rod in task.rods:
            spec.geom(rod.name).condim = 3   # the emulated world's rods use 6 (torsional friction)
        for finger in ('sim_finger_l_pad', 'sim_finger_r_pad'):
            # the pads win every contact (priority): 4 gives a held rod torsional friction about
            # the closing axis, which slows its pivot; 3 (the default) lets it swing freely
            spec.geom(finger).condim = int(opt['pad_condim'])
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
            assert self.task.drawer is not None   # a drawer joint is built only for a task with a drawer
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
        self._pool: _Workers | None = None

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
        # small chunks (a few predictions, milliseconds each): the last ones a worker holds are all
        # this process can wait for at the end; a small batch is cut in single predictions
        size = max(1, min(int(self.options['chunk_size']), len(states) // (4 * shares)))
        bounds = np.arange(0, len(states) + size, size).clip(max=len(states))
        bounds = np.unique(bounds)
        spans = list(zip(bounds[:-1].tolist(), bounds[1:].tolist()))

        def here(a: int, b: int):
            return super(SimulatorModel, self)._predict_each(states.take(range(a, b)), calls.take(range(a, b)), task)
        parts, broken = pool.run(task, states, calls, spans, here)
        if broken:
            # a worker died (killed, out of memory, failed to start): its chunks ran here, and the
            # next batch gets fresh workers; said, since a pool that never works is otherwise only slow
            _LOG.warning('simulator: a worker process died; its share of the batch ran in this process')
            self.close()
        return np.concatenate([r for r, _ in parts]), [e for _, errs in parts for e in errs]

    def _workers(self, n: int) -> _Workers:
        if self._pool is None or len(self._pool) < n:
            self.close()
            self._pool = _Workers(n, {k: v for k, v in self.options.items() if k != 'workers'})
        return self._pool

    def start_workers(self, tasks: Sequence[Task] = ()) -> None:
        """Start the worker processes now and build their scenes of `tasks` (the first batch
        would otherwise wait for both)."""
        n = self.workers - 1
        if n >= 1:
            if self._workers(n).warm(list(tasks)):
                self.close()
        for task in tasks:
            self.scene(task)

    def close(self) -> None:
        if self._pool is not None:
            pool, self._pool = self._pool, None
            pool.close()

    def scene(self, task: Task) -> _Scene:
        """The task's compiled scene, built on first use and kept."""
        if task.name not in self._scenes:
            self._scenes[task.name] = _Scene(task, self.options_for(task))
        return self._scenes[task.name]

    def _predict_valid(self, state: WorldState, call: SkillCall, task: Task) -> WorldState:
        """Run the skill's phases (skills.PHASES) with the simulator's simplifications: an empty
        gripper starts at the first way-point at the transit height, fully open, instead of flying
        there; a release opens the fingers at once to the widest opening the skill still has to
        come (the drawer's pre-grasp width and final opening are one); after the release of a
        carried rod the rod falls while the hand stays (no rise: settle instead)."""
        sim = self.scene(task)
        o = sim.opt   # this task's options (TransitionModel.options_for)
        plan = steps(call, state.ee_position, task)
        carried = call.skill in STARTS_HOLDING
        if carried:
            held = held_object(state)
            assert held is not None   # their precondition, checked before _predict_valid: a rod is held
            width = float(min(held.size[1], held.size[2]))
            yaw_now = yaw_of(state.ee_quaternion)
            start = _centred_in_grasp(state, held.name, yaw_now)
            sim.set_state(start, ee_xyz=state.ee_position, ee_yaw=yaw_now, width=width, holding=held.name)
            sim.grip(0.0, o['hold_time'])
        else:
            # the first move that sets a heading (every move has its point)
            first, point, yaw_now = next((i, st.point, st.yaw) for i, st in enumerate(plan)
                                         if st.phase.action == 'move' and st.point is not None and st.yaw is not None)
            sim.set_state(state, ee_xyz=point, ee_yaw=yaw_now, width=GRIPPER_OPEN)
            plan = plan[first + 1:]
        for i, st in enumerate(plan):
            ph = st.phase
            if ph.action == 'move':
                if st.yaw is not None and st.yaw != yaw_now:
                    sim.move(st.point, st.yaw)
                    yaw_now = st.yaw
                else:
                    sim.move(st.point, None)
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


# --- the worker processes ----------------------------------------------------------------------
class _Workers:
    """Worker processes fed over one pipe each, from the calling thread only.

    Why not concurrent.futures: its pool sends and receives in helper threads of this process,
    and each hand-off waits for the GIL, which this thread holds while it steps its own share
    (Python's switch interval is 5 ms, about one prediction): the workers sat idle between chunks.
    Here the batch is cut into chunks; each worker is kept two chunks ahead from the front of the
    batch, this process takes chunks from the back between polls, so a process slowed by the
    machine's other users ends up with less of the batch instead of holding it up (run)."""

    AHEAD = 2   # chunks in flight per worker: the next is waiting when one is done

    def __init__(self, n: int, options: dict) -> None:
        ctx = multiprocessing.get_context('spawn')   # not fork: a node's DDS threads would be copied mid-flight
        self.conns, self.procs = [], []
        for _ in range(n):
            parent, child = ctx.Pipe()
            proc = ctx.Process(target=_serve, args=(child, options), daemon=True)
            proc.start()
            child.close()
            self.conns.append(parent)
            self.procs.append(proc)
        # per worker, the chunks sent and not answered yet, in order (None: no longer wanted)
        self.flight: list[deque] = [deque() for _ in self.conns]

    def __len__(self) -> int:
        return len(self.procs)

    @property
    def pids(self) -> list[int | None]:   # None only for a process not started: all start in __init__
        return [p.pid for p in self.procs]

    def warm(self, tasks: list[Task]) -> bool:
        """Each worker builds the tasks' scenes; True if one of them died."""
        try:
            for w, conn in enumerate(self.conns):
                conn.send(('warm', tasks))
                self.flight[w].append(None)
            for w, conn in enumerate(self.conns):
                while self.flight[w]:
                    conn.recv()
                    self.flight[w].popleft()
        except (EOFError, OSError):
            return True
        return False

    def run(self, task: Task, states: StateBatch, calls: CallBatch, spans: list[tuple[int, int]], here):
        """Every chunk's (rows, errors), in order, and whether a worker died on the way (its
        chunks then ran here). Once no chunk is left to hand out, this process does not sit idle
        behind a slow worker: it runs the chunks still queued at a worker itself, and the one a
        worker is running once that takes half again as long as this process needs for it. The
        worker's late answer is dropped when it comes (every entry starts from mj_resetData: both
        answers are equal)."""
        import time
        parts: list = [None] * len(spans)
        todo = deque(range(len(spans)))
        flight = self.flight
        started = [time.monotonic()] * len(self.conns)   # when each worker began its current chunk
        alive = [True] * len(self.conns)
        spent = [0.0, 0]   # this process's seconds and entries: its pace

        def run_here(i: int) -> None:
            t0 = time.monotonic()
            parts[i] = here(*spans[i])
            spent[0] += time.monotonic() - t0
            spent[1] += spans[i][1] - spans[i][0]

        def lost(w: int) -> None:
            alive[w] = False
            todo.extendleft(reversed([i for i in flight[w] if i is not None and parts[i] is None]))
            flight[w].clear()

        def feed(w: int) -> None:
            while alive[w] and todo and len(flight[w]) < self.AHEAD:
                i = todo.popleft()
                a, b = spans[i]
                try:
                    self.conns[w].send(('predict', task, states.take(range(a, b)), calls.take(range(a, b))))
                except OSError:
                    todo.appendleft(i)
                    lost(w)
                    return
                if not flight[w]:
                    started[w] = time.monotonic()
                flight[w].append(i)

        def collect(w: int) -> None:
            try:
                kind, *result = self.conns[w].recv()
            except (EOFError, OSError):
                lost(w)
                return
            started[w] = time.monotonic()
            i = flight[w].popleft()
            if i is None or parts[i] is not None:   # an earlier batch's, or one this process ran
                return
            if kind == 'ok':
                parts[i] = tuple(result)
            else:   # its model raised outside the per-entry guard: run the chunk here
                run_here(i)

        def wanted(i) -> bool:
            return i is not None and parts[i] is None

        while True:
            for w in range(len(self.conns)):
                while alive[w] and flight[w] and self.conns[w].poll():
                    collect(w)
                feed(w)
            if todo:
                run_here(todo.pop())
                continue
            queued = [i for w in range(len(self.conns)) if alive[w] for k, i in enumerate(flight[w]) if k > 0 and wanted(i)]
            if queued:
                run_here(queued[-1])
                continue
            running = [w for w in range(len(self.conns)) if alive[w] and flight[w] and wanted(flight[w][0])]
            if not running:
                break
            w = min(running, key=lambda w: started[w])
            i = flight[w][0]
            entries = spans[i][1] - spans[i][0]
            pace = spent[0] / spent[1] if spent[1] else math.inf
            budget = started[w] + 1.5 * pace * entries - time.monotonic()
            if not self.conns[w].poll(min(budget, 60.0) if budget > 0 else 0):
                run_here(i)
        for w in range(len(self.conns)):   # answers still to come belong to no chunk of this batch
            flight[w] = deque([None] * len(flight[w]))
        for i in range(len(spans)):
            if parts[i] is None:
                run_here(i)
        return parts, not all(alive)

    def close(self) -> None:
        for conn in self.conns:
            try:
                conn.send(None)
            except OSError:
                pass
        for proc in self.procs:
            proc.join(timeout=5)
            if proc.is_alive():
                proc.kill()
                proc.join(timeout=5)
        for conn in self.conns:
            conn.close()


def _serve(conn, options: dict) -> None:
    """A worker's loop: one simulator of its own (workers=1), chunks in, rows and errors out."""
    import signal
    # the launcher signals a node's whole process group: the node stops its workers itself (close)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    model = SimulatorModel(**options, workers=1)
    while True:
        try:
            msg = conn.recv()
        except EOFError:   # the parent went away
            return
        if msg is None:
            return
        if msg[0] == 'warm':
            for task in msg[1]:
                model.scene(task)
            conn.send(('ok',))
            continue
        _, task, states, calls = msg
        try:
            rows, errors = model._predict_each(states, calls, task)
        except Exception as exc:
            conn.send(('error', repr(exc)))
            continue
        conn.send(('ok', rows, errors))
