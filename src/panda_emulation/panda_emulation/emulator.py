"""The emulated real world: a MuJoCo Panda on a table that executes the project's skills.

Plain Python, no ROS. The bridge's emulated backend (panda_bridge.backends.MujocoBackend) and the
simulated lab's control PC (panda_lab) are thin adapters over EmulatedWorld.
Nothing is teleported or welded while a skill runs: the arm is driven through its joint position
servos by damped-least-squares IK at the physics rate, the fingers squeeze with a force limit, and
rods stay in the hand only through contact friction.

Threading: execute() may run in one thread while true_state(), joint_state(), render() and
camera_model() are called from others. The physics state is guarded by a lock the control loop
takes for one control step at a time.
"""
from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager

import mujoco
import numpy as np
from mde_core.camera import CameraModel
from mde_core.geometry import gripper_down_quat as down_quat
from mde_core.geometry import yaw_of
from mde_core.scene_mjcf import MjcfParts, build_scene_xml, physics_options
from mde_core.skills import SkillResult
from mde_core.tasks import TASK_NAMES, Task, TaskError, load_task, world_config
from mde_core.world import DRAWER, ROD, ObjectState, SkillCall, WorldState, held_object

from mde_core import skills as skill_defs

from .arm import (
    ARM_ACTUATORS,
    ARM_JOINTS,
    FINGER_ACTUATORS,
    FINGER_JOINTS,
    GRASP_SITE,
    JOINT_OFFSETS,
    ArmConfig,
    load_arm_config,
    panda_parts,
)
from .controllers import CartesianTrajectory, PandaKinematics, quat_error
from .emulated_cameras import CAMERAS, EmulatedCameras

Feedback = Callable[[str, float], None]
ShouldCancel = Callable[[], bool]

# settle(still_speed=...): the rods' speed is measured over windows this long (simulated s)
STILL_WINDOW_S = 0.05


class SkillCanceled(Exception):
    pass


class _Scene:
    """One compiled task scene with its named indices, built once per task."""

    def __init__(self, task: Task, arm_cfg: dict, width: int, height: int, extra: Sequence[MjcfParts] = ()):
        self.task = task
        phys = physics_options(task, {'offscreen_width': max(640, width), 'offscreen_height': max(480, height)})
        self.physics = phys
        parts = panda_parts(phys['grip_force'], phys['pad_friction'], ArmConfig(**arm_cfg['model']))
        self.xml = build_scene_xml(task, parts=[parts, *extra], options=phys)   # extra: e.g. a calibration target
        m = mujoco.MjModel.from_xml_string(self.xml)
        self.model = m
        self.data = mujoco.MjData(m)
        self.kin = PandaKinematics(m, GRASP_SITE, ARM_JOINTS)
        self.arm_qadr = self.kin.qadr
        self.arm_dadr = self.kin.dadr
        self.arm_act = np.array([m.actuator(a).id for a in ARM_ACTUATORS])
        self.finger_act = np.array([m.actuator(a).id for a in FINGER_ACTUATORS])
        self.finger_qadr = np.array([m.joint(j).qposadr[0] for j in FINGER_JOINTS])
        self.finger_dadr = np.array([m.joint(j).dofadr[0] for j in FINGER_JOINTS])
        self.site = m.site(GRASP_SITE).id
        self.rods = [r.name for r in task.rods]
        self.rod_geom = {r: m.geom(r).id for r in self.rods}
        self.pad_geoms = (m.geom('panda_leftfinger_pad').id, m.geom('panda_rightfinger_pad').id)
        self.finger_bodies = (m.body('panda_leftfinger').id, m.body('panda_rightfinger').id)
        self.drawer_qadr = m.joint('drawer_slide').qposadr[0] if task.drawer is not None else None
        # Feed-forward gain per arm joint: damping / kp (see controllers.py).
        kp = m.actuator_gainprm[self.arm_act, 0]
        self.ff_gain = m.dof_damping[self.arm_dadr] / kp
        self.cameras = {c: m.camera(c).id for c in CAMERAS}
        ctl = arm_cfg['control']
        seed = np.array(ctl['rest_posture'], dtype=float)
        home_pos = np.array(task.start.get('ee_position', [0.30, 0.0, 0.40]), dtype=float)
        self.q_home, ok = self.kin.solve(seed, home_pos, down_quat(0.0), q_rest=seed)
        if not ok:
            raise RuntimeError(f'no IK solution for the home pose {home_pos.tolist()} of task {task.name}')
        self.generation = 0


class EmulatedWorld:
    """A MuJoCo Panda that executes pick, lift_and_drop and open_drawer.

    real_time_factor: 0 runs as fast as possible; r > 0 paces the simulation at r x real time.
    cell_seed: which cell (its cameras' mounting error under the sensor model); None: the world file's.
    """

    def __init__(self, task: str = 'rod_in_box', *, real_time_factor: float = 0.0,
                 camera_width: int = 640, camera_height: int = 480, disturbance: str = 'none',
                 sensor_model: str = '', cell_seed: int | None = None):
        self.real_time_factor = float(real_time_factor)
        self.disturbance = check_disturbance(disturbance)   # emulation only, for evaluating closed loop
        self._slip_pending = False
        self.camera_width, self.camera_height = int(camera_width), int(camera_height)
        self._cfg = load_arm_config()
        self._ctl = self._cfg['control']
        self._lock = threading.Lock()          # guards the MjData
        self._exec_lock = threading.Lock()     # one skill (or reset) at a time
        self._readers_waiting = 0
        self._readers_in = threading.Condition()  # guards the count; signals a reader got the lock
        self._scenes: dict[str, _Scene] = {}
        self._generation = 0
        self._scene: _Scene            # set by the reset() below, before anything reads it
        self._q_ref = np.zeros(7)
        self._qdot_ref = np.zeros(7)
        self._ee_bias = np.zeros(3)
        self._finger_ref = 0.04
        self.cameras = EmulatedCameras(self, self.camera_width, self.camera_height,
                                       sensor_model or str(world_config().get('sensor_model', 'none')), cell_seed)
        self.reset(task, 0)

    # --- scene and state -------------------------------------------------------------------
    @property
    def task(self) -> Task:
        return self._scene.task

    @property
    def model(self) -> mujoco.MjModel:
        return self._scene.model

    @property
    def data(self) -> mujoco.MjData:
        return self._scene.data

    @property
    def sim_time(self) -> float:
        return float(self._scene.data.time)

    def _scene_for(self, task_name: str) -> _Scene:
        if task_name not in self._scenes:
            try:
                task = load_task(task_name)
            except TaskError as exc:
                raise ValueError(str(exc)) from None
            except Exception as exc:
                raise ValueError(f'task {task_name!r} could not be loaded: {exc}') from None
            scene = _Scene(task, self._cfg, self.camera_width, self.camera_height)
            self.cameras.mount(scene.model)    # the cell's cameras as they truly sit (cell_seed)
            self._generation += 1
            scene.generation = self._generation
            self._scenes[task_name] = scene
        return self._scenes[task_name]

    def reset(self, task: str, seed: int) -> WorldState:
        """Switch to `task` (built once, then reused), draw a start state from its seeded
        distribution, put the arm at its home pose with the gripper open, let everything settle."""
        if not isinstance(task, str) or not task:
            raise ValueError(f'unknown task {task!r}: expected one of {", ".join(TASK_NAMES)}')
        if not self._exec_lock.acquire(blocking=False):
            raise RuntimeError('cannot reset while a skill is executing: cancel it first')
        try:
            scene = self._scene_for(task)
            rng = np.random.default_rng(int(seed))
            start = scene.task.start_state(rng)
            with self._lock:
                self._scene = scene
                m, d = scene.model, scene.data
                mujoco.mj_resetData(m, d)
                d.qpos[scene.arm_qadr] = scene.q_home
                d.qpos[scene.finger_qadr] = 0.04
                for obj in start.objects:
                    if obj.kind == ROD:
                        adr = m.joint(obj.name).qposadr[0]
                        # 0.5 mm above the table: no initial penetration, settles in a few steps
                        d.qpos[adr:adr + 3] = obj.position + np.array([0.0, 0.0, 0.0005])
                        d.qpos[adr + 3:adr + 7] = obj.quaternion
                    elif obj.kind == DRAWER:
                        d.qpos[scene.drawer_qadr] = obj.joint_position
                self._q_ref = scene.q_home.copy()
                self._qdot_ref = np.zeros(7)
                self._ee_bias = np.zeros(3)
                self._finger_ref = 0.04
                self._slip_pending = self.disturbance == 'first_drop_slips'
                self.cameras.reseed(f'{task}/{int(seed)}')
                self._apply_ctrl()
                mujoco.mj_forward(m, d)
                mujoco.mj_step(m, d, nstep=max(1, int(round(self._ctl['settle_after_reset'] / m.opt.timestep))))
                return self.true_state_locked()
        finally:
            self._exec_lock.release()

    @contextmanager
    def reading(self) -> Iterator[_Scene]:
        """Hold the physics lock as a reader (state, joints, cameras); the scene of that moment.
        Python locks are not fair: the control loop releases and retakes the lock every step and
        could keep taking it before a waiting reader wakes up. The count makes the loop hand the
        lock over."""
        with self._readers_in:
            self._readers_waiting += 1
        try:
            self._lock.acquire()
        finally:
            with self._readers_in:
                self._readers_waiting -= 1
                self._readers_in.notify_all()
        try:
            yield self._scene
        finally:
            self._lock.release()

    def true_state(self) -> WorldState:
        with self.reading():
            return self.true_state_locked()

    def true_state_locked(self) -> WorldState:
        """The true state, for a caller inside reading() (or holding the lock otherwise)."""
        s = self._scene
        return scene_state(s.task, s.data, s.site, s.finger_qadr, self._held_rods(), s.drawer_qadr)

    def _gripper_width(self) -> float:
        return float(np.sum(self._scene.data.qpos[self._scene.finger_qadr]))

    def _held_rods(self) -> set[str]:
        """Rods touched by both finger pads: held by friction between the fingers."""
        s, d = self._scene, self._scene.data
        touching: dict[int, set[int]] = {}
        pads = s.pad_geoms
        for g1, g2 in d.contact.geom[:d.ncon].tolist():
            if g1 in pads:
                touching.setdefault(g2, set()).add(g1)
            elif g2 in pads:
                touching.setdefault(g1, set()).add(g2)
        return {r for r, g in s.rod_geom.items() if len(touching.get(g, ())) == 2}

    def joint_state(self) -> tuple[list[str], np.ndarray, np.ndarray]:
        """Names, positions, velocities of the 7 arm joints (real Panda convention) and the 2 fingers."""
        with self.reading():
            return self._joint_state_locked()

    def state_and_joints(self) -> tuple[WorldState, tuple[list[str], np.ndarray, np.ndarray]]:
        """true_state() and joint_state() of one instant (one hold of the physics lock): read one
        after the other, a moving arm can be centimetres on between them on a loaded machine, and
        the link frames made from the joints would then miss the grasp frame of the same stamp."""
        with self.reading():
            return self.true_state_locked(), self._joint_state_locked()

    def _joint_state_locked(self) -> tuple[list[str], np.ndarray, np.ndarray]:
        s, d = self._scene, self._scene.data
        pos = np.concatenate([d.qpos[s.arm_qadr] + JOINT_OFFSETS, d.qpos[s.finger_qadr]])
        vel = np.concatenate([d.qvel[s.arm_dadr], d.qvel[s.finger_dadr]])
        return ARM_JOINTS + FINGER_JOINTS, pos, vel

    def ee_velocity(self) -> np.ndarray:
        """Linear velocity of the grasp frame (m/s, world)."""
        with self.reading() as s:
            v = np.zeros(6)
            mujoco.mj_objectVelocity(s.model, s.data, mujoco.mjtObj.mjOBJ_SITE, s.site, v, 0)
            return v[3:].copy()

    # --- cameras (emulated_cameras.py) ------------------------------------------------------
    def camera_model(self, camera: str) -> CameraModel:
        return self.cameras.camera_model(camera)

    def render(self, camera: str) -> tuple[np.ndarray, np.ndarray]:
        """(rgb uint8 HxWx3, depth float32 HxW in metres, planar) from a camera at the current state."""
        return self.cameras.render(camera)

    def capture(self, cameras: Sequence[str] = CAMERAS) -> tuple[WorldState, dict[str, tuple[np.ndarray, np.ndarray, CameraModel]]]:
        """The true state and each camera's images and model, all of one instant."""
        return self.cameras.capture(cameras)

    def close_renderers(self) -> None:
        """Release this thread's renderers (their GL contexts)."""
        self.cameras.close_renderers()

    # --- skills ----------------------------------------------------------------------------
    def execute(self, call: SkillCall, *, feedback: Feedback | None = None,
                should_cancel: ShouldCancel | None = None) -> SkillResult:
        """Run a skill to completion (or cancellation). Success means the controller ran all its
        phases, not that the world ended as a model predicted."""
        if not self._exec_lock.acquire(blocking=False):
            return SkillResult(False, 'another skill is executing', self.true_state(), 0.0)
        try:
            state = self.true_state()
            try:
                call = SkillCall(call.skill, call.target, call.params)
                skill_defs.validate(call, state, self.task)
            except (skill_defs.SkillError, ValueError, TypeError) as exc:
                return SkillResult(False, str(exc), state, 0.0)
            # skills.precondition decides, on the true state: the last guard before the arm moves
            ok, why = skill_defs.precondition(call, state, self.task)
            if not ok:
                return SkillResult(False, f'precondition of {call.skill} does not hold: {why}', state, 0.0)
            run = _Run(self, feedback, should_cancel, target=call.target)
            t0 = self.sim_time
            try:
                run.drive(call)
            except SkillCanceled:
                self._hold_after_cancel()
                return SkillResult(False, f'{call.skill} canceled during {run.phase}', self.true_state(),
                                   self.sim_time - t0, canceled=True)
            run.report(run.phase, 1.0)
            final = self.true_state()
            if run.problem:
                # the controller ran every phase, but the rod it should hold is not held: say so
                return SkillResult(False, run.problem, final, self.sim_time - t0, outcome=run.outcome)
            return SkillResult(True, f'{call.skill} completed', final, self.sim_time - t0)
        finally:
            self._exec_lock.release()

    def settle(self, duration_s: float, *, still_speed: float | None = None) -> WorldState:
        """Run the world duration_s (simulated) with the arm still, for judging an outcome: a skill
        ends when the arm is done, not when the world is. Returns the true state then; with
        `still_speed` (m/s), as soon as every rod is that slow (_Stillness)."""
        if not self._exec_lock.acquire(blocking=False):
            raise RuntimeError('cannot settle while a skill runs')
        try:
            self._qdot_ref = np.zeros(7)
            watch = _Stillness(self._scene, still_speed) if still_speed is not None else None
            for _ in range(max(0, int(round(duration_s / self.model.opt.timestep)))):
                self._control_step(None)
                if watch is not None and watch.still():
                    break
            return self.true_state()
        finally:
            self._exec_lock.release()

    # --- low level: one control step --------------------------------------------------------
    def _apply_ctrl(self) -> None:
        s, d = self._scene, self._scene.data
        d.ctrl[s.arm_act] = self._q_ref + s.ff_gain * self._qdot_ref
        d.ctrl[s.finger_act] = self._finger_ref

    def _control_step(self, pose: tuple[np.ndarray, np.ndarray] | None) -> tuple[float, float]:
        """IK towards pose = (pos, quat) from the joint reference (None: hold the reference), send
        it to the servos, step physics. Returns the reference's pose error before the step."""
        s = self._scene
        ep = er = 0.0
        if pose is not None:
            pos, quat = pose
            # Slow integral on the measured position error: cancels the sag of the servos under a
            # held rod's weight (the arm's own weight is gravity-compensated). Clamped, so pressing
            # on a surface cannot wind it up far.
            err = pos - s.data.site_xpos[s.site]
            limit = self._ctl['sag_limit']
            # np.clip's bounds for finite numbers, without its wrapper (500 calls a simulated second)
            self._ee_bias = np.minimum(np.maximum(self._ee_bias + self._ctl['sag_gain'] * s.model.opt.timestep * err,
                                                  -limit), limit)
            q_new, ep, er = s.kin.ik_step(self._q_ref, pos + self._ee_bias, quat, q_rest=s.q_home,
                                          damping=self._ctl['ik_damping'], null_gain=self._ctl['null_gain'])
            dt = s.model.opt.timestep
            # smoothed reference velocity for the feed-forward term
            self._qdot_ref = 0.7 * self._qdot_ref + 0.3 * (q_new - self._q_ref) / dt
            self._q_ref = q_new
        else:
            self._qdot_ref = np.zeros(7)
        if self._readers_waiting:
            # hand the lock over: wait (briefly, never forever) until each waiting reader has it
            with self._readers_in:
                self._readers_in.wait_for(lambda: self._readers_waiting == 0, timeout=0.05)
        with self._lock:
            self._apply_ctrl()
            mujoco.mj_step(s.model, s.data)
        return ep, er

    def _measured(self) -> tuple[np.ndarray, np.ndarray, float]:
        """Grasp frame position, quaternion and linear speed (physics state, under the lock)."""
        s, d = self._scene, self._scene.data
        with self._lock:
            quat = np.zeros(4)
            mujoco.mju_mat2Quat(quat, d.site_xmat[s.site])
            v = np.zeros(6)
            mujoco.mj_objectVelocity(s.model, d, mujoco.mjtObj.mjOBJ_SITE, s.site, v, 0)
            return d.site_xpos[s.site].copy(), quat, float(np.linalg.norm(v[3:]))

    def _hold_after_cancel(self) -> None:
        """Stop: the reference jumps to where the arm is, velocity feed-forward off, so the
        damped servos bring it to rest where it stands."""
        s, d = self._scene, self._scene.data
        with self._lock:
            # Keep the servos' static offset (load / kp = u - q - ff * qdot) so the arm neither
            # sags under a held rod nor runs on: u_new = u_old - ff * qdot.
            u_old = d.ctrl[s.arm_act].copy()
            self._q_ref = np.clip(u_old - s.ff_gain * d.qvel[s.arm_dadr], s.kin.lo, s.kin.hi)
            self._qdot_ref = np.zeros(7)
            self._finger_ref = float(np.mean(d.ctrl[s.finger_act]))
        n = int(round(self._ctl['cancel_hold_time'] / s.model.opt.timestep))
        for _ in range(n):
            self._control_step(None)


def scene_state(task: Task, d: mujoco.MjData, grasp_site: int, finger_qadr, held: set[str],
                drawer_qadr: int | None) -> WorldState:
    """The true world state of a task's scene in a MuJoCo data: the grasp frame, the gripper width
    (the fingers' joints summed), each rod's pose (held: in `held`), the box, the drawer's opening.
    Shared by every world that carries the task's scene (the emulator, the franky lab's)."""
    ee_quat = np.zeros(4)
    mujoco.mju_mat2Quat(ee_quat, d.site_xmat[grasp_site])
    objects = []
    for spec in task.rods:
        body = d.body(spec.name)
        q = body.xquat.copy()
        objects.append(ObjectState(spec.name, ROD, body.xpos.copy(), q if q[0] >= 0 else -q, spec.size,
                                   held=spec.name in held))
    if task.box is not None:
        objects.append(task.box_object())
    if task.drawer is not None:
        assert drawer_qadr is not None   # a scene with a drawer has its slide
        obj = task.drawer_object(float(d.qpos[drawer_qadr]))
        obj.position = d.body(DRAWER).xpos.copy()
        objects.append(obj)
    return WorldState(d.site_xpos[grasp_site].copy(), ee_quat if ee_quat[0] >= 0 else -ee_quat,
                      float(np.sum(d.qpos[finger_qadr])), objects, stamp=time.time(), sim_time=float(d.time))


class _Stillness:
    """Whether every rod of a scene has moved slower than `speed` (m/s) over two windows of
    STILL_WINDOW_S in a row, asked once a physics step: a rod at the top of a bounce is still for
    an instant, not for two windows. A rod leaning on a rim that creeps down it on MuJoCo's soft
    contact at a few mm/s counts as at rest, as static friction would hold it."""

    def __init__(self, scene, speed: float) -> None:
        self.data, self.speed = scene.data, speed
        self.names = [r.name for r in scene.task.rods]
        self.window = max(1, int(round(STILL_WINDOW_S / scene.model.opt.timestep)))
        self.dt = self.window * scene.model.opt.timestep
        self.steps, self.quiet, self.last = 0, 0, self._positions()

    def _positions(self) -> np.ndarray:
        return np.array([self.data.body(n).xpos for n in self.names]).reshape(len(self.names), 3)

    def still(self) -> bool:
        self.steps += 1
        if self.steps % self.window:
            return False
        now = self._positions()
        fastest = float(np.max(np.linalg.norm(now - self.last, axis=1), initial=0.0)) / self.dt
        self.quiet, self.last = (self.quiet + 1 if fastest < self.speed else 0), now
        return self.quiet >= 2


# Ways to make the emulated world differ from any plan (emulation only: to evaluate closed-loop
# execution). first_drop_slips: the first lift_and_drop after each scene reset loses its rod a quarter
# of the way through the transit (the fingers open), as a grasp that slips does.
DISTURBANCES = ('none', 'first_drop_slips')


def check_disturbance(name: str) -> str:
    if name not in DISTURBANCES:
        raise ValueError(f'unknown disturbance {name!r}: expected one of {", ".join(DISTURBANCES)}')
    return name


def _wrap_pi(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


class _Run:
    """One execution: phases, feedback, cancellation, pacing."""

    # A held rod counts as lost once both pads have been off it this long (a bounce of one pad
    # must not count).
    LOST_AFTER_S = 0.04

    def __init__(self, world: EmulatedWorld, feedback: Feedback | None, should_cancel: ShouldCancel | None,
                 *, target: str = ''):
        self.w = world
        self.feedback = feedback
        self.should_cancel = should_cancel
        self.target = target
        self.phase = 'start'
        self.wall0 = time.perf_counter()
        self.sim0 = world.sim_time
        self.paced_at = world.real_time_factor   # the factor the pacing's origin (wall0, sim0) is for
        self.steps = 0
        self.watch: str | None = None    # the rod that must stay between the fingers
        self.missing_s = 0.0
        self.problem = ''                # what went wrong although every phase ran
        self.outcome = ''

    def expect_held(self, rod: str, *, after: str) -> None:
        """From now on `rod` must stay between the fingers; if it is not there now, the grasp
        closed on nothing."""
        if rod in self.w._held_rods():
            self.watch, self.missing_s = rod, 0.0
        elif not self.problem:
            self.problem = (f'{self.target} is not between the fingers after the {after}: the fingers closed on nothing'
                            if after == 'grasp' else f'{rod} is not between the fingers at the {after}')
            self.outcome = 'missed' if after == 'grasp' else 'lost'

    def _check_held(self, dt: float) -> None:
        if self.watch is None:
            return
        if self.watch in self.w._held_rods():
            self.missing_s = 0.0
            return
        self.missing_s += dt
        if self.missing_s >= self.LOST_AFTER_S:
            if not self.problem:
                self.problem = f'{self.watch} was lost from the fingers during {self.phase}'
                self.outcome = 'lost'
            self.watch = None

    def report(self, phase: str, progress: float) -> None:
        self.phase = phase
        if self.feedback is not None:
            try:
                self.feedback(phase, float(min(1.0, max(0.0, progress))))
            except Exception:  # a broken feedback sink must not stop the arm mid-motion
                pass

    def tick(self, phase: str, progress: float) -> None:
        """Bookkeeping after each control step: cancel polling, feedback, real-time pacing."""
        self.steps += 1
        if self.watch is not None and self.steps % 10 == 0:
            self._check_held(10 * self.w.model.opt.timestep)
        if self.steps % 5 == 0 and self.should_cancel is not None and self.should_cancel():
            raise SkillCanceled()
        if self.steps % 25 == 0:
            self.report(phase, progress)
        rtf = self.w.real_time_factor
        if rtf != self.paced_at:
            # the factor changed during the skill (settable at run time): paced from here on, not
            # as if the whole skill had run at the new one
            self.wall0, self.sim0, self.paced_at = time.perf_counter(), self.w.sim_time, rtf
        if rtf > 0 and self.steps % 5 == 0:
            ahead = (self.w.sim_time - self.sim0) / rtf - (time.perf_counter() - self.wall0)
            if ahead > 0:
                time.sleep(ahead)

    def move(self, phase: str, pos, yaw: float, speed: float, *, slip_at: float | None = None,
             quat=None, duration: float | None = None) -> None:
        """Straight-line move of the grasp frame; ends when converged and still, or at the time limit.
        `slip_at`: the fraction of the way at which the fingers open (the disturbance). `quat`
        instead of pointing down at `yaw`, and `duration` instead of sizing it from `speed`: a
        control PC's goto_pose (arm_motions.py)."""
        w, ctl = self.w, self.w._ctl
        self.report(phase, 0.0)
        p0, q0 = w._scene.kin.fk(w._q_ref)
        p0 = p0 - w._ee_bias          # the reference leads the arm by the sag compensation
        q1 = down_quat(yaw) if quat is None else np.asarray(quat, float)
        if duration is None:
            traj = CartesianTrajectory.plan(p0, q0, np.asarray(pos, float), q1, speed=speed,
                                            angular_speed=ctl['angular_speed'])
        else:
            traj = CartesianTrajectory(p0, q0, np.asarray(pos, float), q1, max(float(duration), w.model.opt.timestep))
        dt = w.model.opt.timestep
        limit = traj.duration + ctl['settle_time_limit']
        t = 0.0
        while t < limit:
            if slip_at is not None and t >= slip_at * traj.duration:
                w._finger_ref, slip_at = 0.04, None
            w._control_step(traj.at(t))
            t += dt
            self.tick(phase, t / traj.duration)
            if t >= traj.duration and self.steps % 10 == 0:
                p, q, speed_now = w._measured()
                if (np.linalg.norm(p - traj.p1) < ctl['position_tolerance']
                        and np.linalg.norm(quat_error(traj.q1, q)) < ctl['angle_tolerance']
                        and speed_now < ctl['settle_speed']):
                    break

    def grip(self, phase: str, width: float, *, speed: float | None = None) -> None:
        """Move the fingers to `width` at the finger speed (or `speed`, m/s of the opening);
        closing squeezes with the grip force (the servos' force limit). Ends when the fingers have
        stopped, or at the time limit."""
        w, ctl = self.w, self.w._ctl
        s = w._scene
        self.report(phase, 0.0)
        target = min(0.04, max(0.0, width / 2.0))
        dt = w.model.opt.timestep
        rate = (ctl['finger_speed'] if speed is None else float(speed)) / 2.0 * dt
        start = w._finger_ref
        t, still = 0.0, 0.0
        span = max(abs(target - start), 1e-6)
        # a slower gripper takes the time its travel needs (the limit is for the skills' own speed)
        limit = ctl['grasp_time_limit'] if speed is None else max(ctl['grasp_time_limit'], span / (rate / dt) + 0.5)
        while t < limit:
            ref = w._finger_ref
            w._finger_ref = ref + float(np.clip(target - ref, -rate, rate))
            w._control_step(None)   # the arm holds its joint reference meanwhile
            t += dt
            self.tick(phase, 1.0 - abs(target - w._finger_ref) / span)
            if w._finger_ref == target:
                with w._lock:
                    v = float(np.max(np.abs(s.data.qvel[s.finger_dadr])))
                still = still + dt if v < 0.002 else 0.0
                if still >= 0.04:
                    break

    def drive(self, call: SkillCall) -> None:
        """Drive the skill's phases (skills.PHASES: the paper's structure, transit at the transit
        height, move over, descend, act) with the arm's controllers."""
        w = self.w
        h, ctl = w.task.transit_height, w._ctl
        yaw = float(call.params[3])
        if call.skill in skill_defs.HALF_TURN_GRASP:
            # No half turn for a carried rod: it turns with the hand, so yaw + pi would put an
            # off-centre rod somewhere else than the call says (the generators keep the turn
            # under a quarter).
            yaw = self._reachable_yaw(yaw)
        if call.skill in skill_defs.STARTS_HOLDING:
            held = held_object(w.true_state())
            # the precondition made sure there is one, and nothing has stepped the physics since
            assert held is not None
            self.expect_held(held.name, after='start')
        grips_rod = ROD in skill_defs.SKILLS[call.skill].target_kinds
        slip = call.skill == 'lift_and_drop' and w._slip_pending
        w._slip_pending = w._slip_pending and not slip
        plan = skill_defs.steps(call, w.true_state().ee_position, w.task)
        for i, step in enumerate(plan):
            ph = step.phase
            if ph.action == 'move':
                if ph.rise:
                    # from where the hand is now, and only when it is below the transit height
                    here = w.true_state().ee_position
                    if here[2] >= h - skill_defs.RISE_SLACK:
                        continue
                    step = skill_defs.steps(call, here, w.task)[i]
                self.move(ph.name, step.point, self._current_yaw() if step.yaw is None else yaw,
                          ctl[f'{ph.speed}_speed'], slip_at=0.25 if slip and ph.name == 'transit' else None)
            else:
                if ph.release:
                    self.watch = None          # from here on the rod is meant to leave the fingers
                self.grip(ph.name, skill_defs.width_of(ph, ctl['drawer_pregrasp_width']))
                if ph.grasp and grips_rod:
                    self.expect_held(self.target, after=ph.name)

    def _current_yaw(self) -> float:
        return yaw_of(self.w.true_state().ee_quaternion)

    def _reachable_yaw(self, yaw: float) -> float:
        """The grasp is symmetric under a half turn: of yaw and yaw + pi, take the one joint 7 can
        reach with the most margin from its limits (pointing down, joint 7 turns the hand by -q7)."""
        q7 = float(self.w._q_ref[6])
        lo, hi = self.w.model.joint(ARM_JOINTS[6]).range
        best, best_margin = yaw, -math.inf
        cur = self._current_yaw()
        for cand in (yaw, yaw + math.pi, yaw - math.pi):
            q7_new = q7 - _wrap_pi(cand - cur)
            margin = min(q7_new - lo, hi - q7_new)
            if margin > best_margin + 0.3:      # prefer the literal yaw unless clearly worse
                best, best_margin = cand, margin
        return best
