"""The franky lab's world: the task's scene around franky-sim's MuJoCo FR3, behind libfranka's protocol.

franky-sim (PyPI `franky-sim`) serves libfranka's network protocol (a TCP command port and the 1 kHz
UDP state) from a MuJoCo simulation of the FR3 arm and hand; `franky.Robot(address)` connects to it as
to a real arm. This module puts the task's own scene into that simulation (table, rods, box or chest
with its drawer, the overhead camera, and a wrist camera on the FR3's hand), runs the 1 kHz loop, and
gives the lab what the person at the table and the judge need: a reset of the objects, the true state,
and the cameras through the emulated sensor model (panda_emulation's EmulatedCameras).

It is a world the MDEs were not trained in: another arm (FR3), another hand (its geometry and
friction, and a position-target grip clipped at the force), another controller (libfranka's
impedance at 1 kHz, not the emulator's IK). Nothing here drives the arm: the bridge's franky backend
does, over the protocol.

The calibration board (mde_core.charuco, built as panda_emulation.calibration_cell builds it) is
in every scene, out of sight; `reset(seed, 'calibration')` lays it on the table and the rods aside
(for `./mde calibrate --cell`), any other reset takes it away again.

What franky-sim does not simulate and this lab adds, as the real arm behaves (NOTES, "Real hardware"):
- collision reflexes. The arm's net contact force from the scene (a rod held between the fingers is
  the hand's payload, not a collision) is compared with the upper force threshold the client set
  with set_collision_behavior; above it, the running motion ends with libfranka's reflex status
  (Move kReflexAborted, robot mode Reflex, `cartesian_reflex` in the motion's errors), and every
  motion is refused until the client calls automatic error recovery. `inject_reflex` makes the
  next motion end that way part-way (the lab's /lab/fault).
- real time, measured: the loop keeps 1 kHz of simulated time per second of wall time where it
  can; where it cannot, it runs slower (never skips physics) and counts it: the real-time factor
  over the last second, late cycles, and cycles of a motion in which no command arrived (what a
  real arm counts as a communication constraint violation).

Threading: the loop thread steps the physics under `lock`; every reader (true state, cameras,
reset) takes the same lock, so rendering never sees a half-stepped model. Plain Python, no ROS.
"""
from __future__ import annotations

import copy
import socket
import threading
import time
import xml.etree.ElementTree as ET
from collections import deque
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass

import mujoco
import numpy as np
from mde_core.geometry import gripper_down_quat
from mde_core.scene_mjcf import build_scene_xml, physics_options
from mde_core.tasks import TaskError, load_task, world_config
from mde_core.world import DRAWER, ROD, WorldState
from panda_emulation.arm import HAND_CAMERA
from panda_emulation.controllers import PandaKinematics
from panda_emulation.emulated_cameras import CAMERAS, EmulatedCameras
from panda_emulation.emulator import scene_state

PREFIX = 'robot0_'
ARM_JOINTS = [f'{PREFIX}fr3_joint{i}' for i in range(1, 8)]
FINGER_JOINTS = [f'{PREFIX}finger_joint1', f'{PREFIX}finger_joint2']
HAND_BODY = f'{PREFIX}hand'
FINGER_BODIES = (f'{PREFIX}left_finger', f'{PREFIX}right_finger')
GRASP_SITE = 'fr3_grasp'
TCP_Z = 0.1034            # the hand's TCP (libfranka's default NE_T_EE for the Franka Hand)
CARTESIAN_REFLEX = 7      # libfranka's Errors: index of cartesian_reflex
RATE_HZ = 1000.0
SETTLE_S = 0.3            # simulated seconds the objects settle after a reset
NOSLIP_ITERATIONS = 3
HAND_JITTER_M = 2e-4       # the hand has stopped: its width within this over franky-sim's settle window
BOARD_BODY = 'calibration_target'
BOARD_AWAY = (10.0, 10.0, -10.0)   # where the board waits, out of every camera's view
CALIBRATION = 'calibration'
REST_Q = (0.0, -0.6, 0.0, -2.4, 0.0, 1.8, 0.785)   # IK seed of the home pose


class LabError(RuntimeError):
    """The lab cannot do what was asked (a reset while the arm moves, another task)."""


@dataclass
class RealTime:
    """What the loop kept over the last window: simulated s per wall s, and what it missed."""
    factor: float = 0.0
    late_cycles: int = 0          # cycles that started more than 2 ms behind their slot (all time)
    motion_cycles: int = 0        # cycles while a motion ran
    cycles_without_command: int = 0   # ... in which no command of the client arrived
    reflexes: int = 0


def _import_franky_sim():
    try:
        from franky_sim.franka_robot_protocol import (
            AutomaticErrorRecoveryCommand,
            BaseCommand,
            MoveCommand,
            MoveStatus,
            RobotCommand,
            RobotMode,
            SetCollisionBehaviorCommand,
        )
        from franky_sim.franka_robot_server import FrankaRobotServer
        from franky_sim.mujoco_simulator import MujocoSimulator
    except ImportError as exc:
        raise LabError(f'the franky lab needs franky-sim (pinned in requirements.lock; ./mde setup installs it): {exc}') from None
    return (MujocoSimulator, FrankaRobotServer, AutomaticErrorRecoveryCommand, BaseCommand, MoveCommand, MoveStatus,
            RobotCommand, RobotMode, SetCollisionBehaviorCommand)


def _make_server_class():
    """franky-sim's robot server with the reflexes a real arm has (see the module docstring)."""
    (_, FrankaRobotServer, Recovery, BaseCommand, MoveCommand, MoveStatus, RobotCommand, RobotMode,
     SetCollision) = _import_franky_sim()

    class _Recovery(Recovery):
        def handle(self, server):
            server.clear_reflex()
            super().handle(server)

    class _SetCollision(SetCollision):
        def handle(self, server):
            server.force_threshold = float(max(self.upper_force_thresholds_nominal[:3]))
            super().handle(server)

    class _Move(MoveCommand):
        def handle(self, server):
            if server.reflex is not None:
                # a real arm in Reflex mode takes no motion before automatic error recovery
                self.reply(MoveStatus.kCommandRejectedDueToActivatedSafetyFunctions)
                return
            super().handle(server)

    from franky_sim.franka_gripper_server import _SETTLE_STEPS, FrankaGripperServer, _MotionState

    class LabGripperServer(FrankaGripperServer):
        """franky-sim's hand, a grasp done when its fingers have stopped on the object as the real
        hand's grasp is: the width within HAND_JITTER_M over the last _SETTLE_STEPS steps of the
        command. franky-sim's own test (every step below 1e-5 m) is never met by fingers squeezing
        a bar or a handle, whose contact jitters by up to 0.1 mm, and the grasp then never ends.
        Moves (no squeeze) keep franky-sim's test."""

        def _start_motion(self, *args, **kwargs):
            self._widths = deque(maxlen=_SETTLE_STEPS)
            super()._start_motion(*args, **kwargs)

        def _check_motion_state(self):
            w = float(self._robot.hand_width)
            widths = getattr(self, '_widths', None)
            if widths is not None and self._motion_state is _MotionState.GRASPING:
                widths.append(w)
                if len(widths) == widths.maxlen and max(widths) - min(widths) < HAND_JITTER_M:
                    # stopped: let franky-sim's own bookkeeping end the command on this step
                    self._prev_width = w
                    self._settling_steps = max(self._settling_steps, _SETTLE_STEPS - 1)
            super()._check_motion_state()

    class LabRobotServer(FrankaRobotServer):
        def __init__(self, robot, hostnames):
            super().__init__(robot, hostnames)
            commands = self._FrankaServer__command_class_map     # franky-sim keeps its command map private
            commands[RobotCommand.kAutomaticErrorRecovery] = _Recovery
            commands[RobotCommand.kSetCollisionBehavior] = _SetCollision
            commands[RobotCommand.kMove] = _Move
            self.reflex: str | None = None
            self.force_threshold: float | None = None   # N; None until the client sets one
            self.motion_cycles = 0
            self.cycles_without_command = 0

        def _bind_children(self, hostname):
            if self.robot.has_gripper:
                hand = LabGripperServer(self.robot, hostname)
                hand.init()
                self._FrankaRobotServer__gripper_server = hand   # franky-sim keeps its hand private

        def process_commands(self):
            super().process_commands()
            udp = self._FrankaServer__udp_socket     # franky-sim opens it when a client connects
            if udp is not None and udp is not getattr(self, '_enlarged', None):
                # room for seconds of libfranka's 1 kHz commands: a loop that stalls (a starved
                # core) must not drop the one that ends a motion, or that motion never ends
                udp.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 8 << 20)
                self._enlarged = udp

        def _post_process_commands(self):
            if self.current_motion_id:
                self.motion_cycles += 1
                if not self._FrankaRobotServer__has_new_command:
                    self.cycles_without_command += 1
            super()._post_process_commands()

        def trigger_reflex(self, reason: str) -> None:
            """End the running motion as libfranka's reflex does; motions refused until recovery."""
            motion = self.current_motion_id
            self.reflex = reason
            self.stop_motion(send_preemption_signal=False)
            if motion and self._tcp_socket is not None:
                BaseCommand.send_response(self._tcp_socket, RobotCommand.kMove, motion, MoveStatus.kReflexAborted)
            self.reset_current_motion_id()

        def clear_reflex(self) -> None:
            self.reflex = None

        @property
        def robot_state(self):
            state = super().robot_state
            if self.reflex is None:
                return state
            errors = tuple(i == CARTESIAN_REFLEX for i in range(41))
            return state.replace(robot_mode=RobotMode.kReflex, current_errors=errors, last_motion_errors=errors,
                                 reflex_reason=errors)

    return LabRobotServer


class _Scene:
    """What EmulatedCameras reads (panda_emulation.emulated_cameras.Scene)."""

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        self.model, self.data = model, data
        self.cameras = {c: model.camera(c).id for c in CAMERAS}
        self.generation = 1


class FrankySimWorld:
    """The task's scene on franky-sim's FR3, served on a loopback address (`address`)."""

    def __init__(self, task: str = 'rod_in_box', *, sensor_model: str = '', camera_width: int = 640,
                 camera_height: int = 480, hostname: str | None = None, real_time_factor: float = 1.0,
                 cell_seed: int | None = None) -> None:
        MujocoSimulator = _import_franky_sim()[0]
        try:
            self.task = load_task(task)
        except TaskError as exc:
            raise LabError(str(exc)) from None
        self.real_time_factor = float(real_time_factor)
        self.lock = threading.Lock()
        self.sim = MujocoSimulator()
        self.sim.init()
        self.robot = self.sim.add_robot(initial_q=REST_Q, initial_hand_width=0.08)
        self._build_scene(camera_width, camera_height)
        server_cls = _make_server_class()
        from franky_sim.simulation_server import LocalHostnames
        self.server = server_cls(self.robot, [hostname] if hostname else LocalHostnames())
        try:
            self.server.init()
        except Exception as exc:
            raise LabError(f'franky-sim could not bind {hostname or "a loopback address"}: {exc}') from None
        self.sim.start()
        m, d = self.sim.model, self.sim.data
        self.scene = _Scene(m, d)
        try:
            # empty: the world file's sensor model, as for the emulated world
            self.cameras = EmulatedCameras(self, int(camera_width), int(camera_height),
                                           sensor_model or str(world_config().get('sensor_model', 'none')))
        except ValueError as exc:
            self.server.cleanup()
            raise LabError(str(exc)) from None
        self.cameras.mount(m)
        self._arm_qadr = np.array([m.joint(j).qposadr[0] for j in ARM_JOINTS])
        self._arm_dadr = np.array([m.joint(j).dofadr[0] for j in ARM_JOINTS])
        self._finger_qadr = np.array([m.joint(j).qposadr[0] for j in FINGER_JOINTS])
        self._site = m.site(GRASP_SITE).id
        self._finger_bodies = tuple(m.body(b).id for b in FINGER_BODIES)
        self._robot_bodies = self._bodies_under(m, m.body(f'{PREFIX}base').id if _has_body(m, f'{PREFIX}base')
                                                else m.body(HAND_BODY).rootid)
        self._rod_geoms = {r.name: m.geom(r.name).id for r in self.task.rods}
        self._drawer_qadr = m.joint('drawer_slide').qposadr[0] if self.task.drawer is not None else None
        kin = PandaKinematics(m, GRASP_SITE, ARM_JOINTS)
        home = np.array(self.task.start.get('ee_position', [0.30, 0.0, 0.40]), float)
        q, ok = kin.solve(np.array(REST_Q), home, gripper_down_quat(0.0), q_rest=np.array(REST_Q))
        if not ok:
            raise LabError(f'no FR3 joint configuration reaches the home pose {home.tolist()}')
        self.q_home = q
        self._reflex_at: float | None = None      # sim time at which the running motion gets a reflex
        self._reflex_fraction: float | None = None
        self._motion_started_at: float | None = None
        self._stats = RealTime()
        self._window: deque[tuple[float, float]] = deque()
        self._closing = threading.Event()
        self.reset(0)
        self._thread = threading.Thread(target=self._loop, daemon=True, name='franky-sim 1 kHz')
        self._thread.start()

    # --- the scene --------------------------------------------------------------------------
    def _build_scene(self, width: int, height: int) -> None:
        """The task's scene (mde_core.scene_mjcf, the emulated world's) merged into franky-sim's
        MJCF: its table replaces franky-sim's ground plane, and the FR3's hand gets the wrist
        camera and the TCP site, where the emulated Panda's hand has them."""
        phys = physics_options(self.task, {'offscreen_width': max(640, width), 'offscreen_height': max(480, height)})
        task_xml = ET.fromstring(build_scene_xml(self.task, options=phys))
        root, world = self.sim.scene, self.sim.worldbody
        # the cell's light is the emulated world's (perception sees the same colours), not franky-sim's
        for el in [g for g in world if (g.tag == 'geom' and g.get('name') == 'ground') or g.tag == 'light']:
            world.remove(el)
        for child in task_xml.find('worldbody'):
            world.append(copy.deepcopy(child))
        # the solver stays franky-sim's (implicitfast, pyramidal cone, 1 ms): with the
        # emulated world's elliptic cone and noslip passes the squeezed fingers jitter by more
        # than franky-sim's hand takes for settled (1e-5 m a step), and no grasp ever ends. The
        # rods' contacts are plain frictional ones (condim 3) for the same reason: with the
        # emulated world's torsional and rolling friction (condim 6) the squeeze never settles,
        # with torsional alone (4) it takes 3.6 s. So nothing but sliding friction resists a rod
        # turning in the fingers here: it pivots further than on the emulated Panda.
        # A few noslip passes, or soft contacts let a held rod creep down through the fingers
        # (1 cm in 1.5 s, then it falls): the emulated world needs them for the same reason.
        root.find('option').set('noslip_iterations', str(NOSLIP_ITERATIONS))
        rods = {r.name for r in self.task.rods}
        for geom in world.iter('geom'):
            if geom.get('name') in rods:
                geom.set('condim', '3')
        for visual in root.findall('visual'):
            root.remove(visual)
        root.insert(2, copy.deepcopy(task_xml.find('visual')))
        task_contact = task_xml.find('contact')
        if task_contact is not None:
            contact = root.find('contact')
            for c in task_contact:
                contact.append(copy.deepcopy(c))
        # the calibration board, out of sight until a calibration reset lays it on the table
        from panda_emulation.calibration_cell import CharucoProp, charuco_parts
        parts = charuco_parts(CharucoProp(), name=BOARD_BODY)
        board = ET.fromstring(parts.worldbody)
        self._board_pos = np.array([float(v) for v in board.get('pos', '0 0 0').split()])
        board.set('pos', ' '.join(str(v) for v in BOARD_AWAY))
        world.append(board)
        asset = root.find('asset')
        if asset is None:
            asset = ET.SubElement(root, 'asset')
        for el in ET.fromstring(f'<asset>{parts.asset}</asset>'):
            asset.append(el)
        hand = next(b for b in root.iter('body') if b.get('name') == HAND_BODY)
        ET.SubElement(hand, 'site', name=GRASP_SITE, pos=f'0 0 {TCP_Z}', size='0.004', rgba='1 0 0 0', group='4')
        ET.SubElement(hand, 'camera', name=HAND_CAMERA, pos='0 0 0.068', xyaxes='0 1 0 1 0 0', fovy='70')

    @staticmethod
    def _bodies_under(m: mujoco.MjModel, root_body: int) -> set[int]:
        out = set()
        for b in range(m.nbody):
            a = b
            while a > 0 and a != root_body:
                a = int(m.body_parentid[a])
            if a == root_body:
                out.add(b)
        return out

    @property
    def address(self) -> str:
        return str(self.server.hostname)

    # --- the World protocol of EmulatedCameras ------------------------------------------------
    @contextmanager
    def reading(self) -> Iterator[_Scene]:
        with self.lock:
            yield self.scene

    def true_state(self) -> WorldState:
        with self.lock:
            return self.true_state_locked()

    def true_state_locked(self) -> WorldState:
        return scene_state(self.task, self.scene.data, self._site, self._finger_qadr, self._held_rods(),
                           self._drawer_qadr)

    def _held_rods(self) -> set[str]:
        """Rods touched by both fingers: held by friction between them."""
        m, d = self.scene.model, self.scene.data
        touching: dict[int, set[int]] = {}
        for g1, g2 in d.contact.geom[:d.ncon].tolist():
            b1, b2 = int(m.geom_bodyid[g1]), int(m.geom_bodyid[g2])
            if b1 in self._finger_bodies:
                touching.setdefault(g2, set()).add(b1)
            elif b2 in self._finger_bodies:
                touching.setdefault(g1, set()).add(b2)
        return {r for r, g in self._rod_geoms.items() if len(touching.get(g, ())) == 2}

    def capture(self, cameras: Sequence[str] = CAMERAS):
        return self.cameras.capture(cameras)

    def close_renderers(self) -> None:
        self.cameras.close_renderers()

    # --- the person at the table ---------------------------------------------------------------
    def reset(self, seed: int, task: str | None = None) -> WorldState:
        """The objects where the task's start distribution puts them for `seed`, the arm at its
        home pose with the hand open; refused while the arm moves or for another task (one
        franky-sim world is compiled for one scene)."""
        if task and task not in (self.task.name, CALIBRATION):
            raise LabError(f'this franky lab holds the {self.task.name} scene (and {CALIBRATION}); start another lab '
                           f'for {task} (franky_lab task:={task})')
        start = self.task.start_state(np.random.default_rng(int(seed)))
        calibrating = task == CALIBRATION
        if calibrating:
            # the rods laid aside near the base, out of the board's way (as the emulated cell does)
            for k, obj in enumerate(o for o in start.objects if o.kind == ROD):
                obj.position = np.array([0.16, 0.36 + 0.05 * k, obj.size[2] / 2.0])
                obj.quaternion = np.array([1.0, 0.0, 0.0, 0.0])
        with self.lock:
            if self.server.current_motion_id:
                raise LabError('cannot reset the scene while the arm is moving')
            m, d = self.scene.model, self.scene.data
            for obj in start.objects:
                if obj.kind == ROD:
                    adr = m.joint(obj.name).qposadr[0]
                    d.qpos[adr:adr + 3] = obj.position + np.array([0.0, 0.0, 0.0005])
                    d.qpos[adr + 3:adr + 7] = obj.quaternion
                    dadr = m.joint(obj.name).dofadr[0]
                    d.qvel[dadr:dadr + 6] = 0.0
                elif obj.kind == DRAWER:
                    d.qpos[self._drawer_qadr] = obj.joint_position
                    d.qvel[m.joint('drawer_slide').dofadr[0]] = 0.0
            m.body_pos[m.body(BOARD_BODY).id] = self._board_pos if calibrating else np.array(BOARD_AWAY)
            d.qpos[self._arm_qadr] = self.q_home
            d.qvel[self._arm_dadr] = 0.0
            d.qpos[self._finger_qadr] = 0.04
            self.robot.set_hand_goal(0.08, 0.05, 70.0)
            mujoco.mj_forward(m, d)
            self.server._reset_state()      # hold the arm where it now is
            self.cameras.reseed(f'{task if calibrating else self.task.name}/{int(seed)}')
            settle_until = float(d.time) + SETTLE_S
        while self._thread_alive() and self.sim_time < settle_until:
            time.sleep(0.01)
        if not self._thread_alive():
            with self.lock:
                for _ in range(int(SETTLE_S * RATE_HZ)):
                    self._step_locked()
        return self.true_state()

    @property
    def sim_time(self) -> float:
        return float(self.scene.data.time)

    def inject_reflex(self, fraction: float = 0.5) -> None:
        """The next motion ends with a reflex `fraction` of the way (in simulated time after it starts)."""
        self._reflex_fraction = float(min(1.0, max(0.0, fraction)))

    # --- the 1 kHz loop ---------------------------------------------------------------------------
    def _thread_alive(self) -> bool:
        t = getattr(self, '_thread', None)
        return t is not None and t.is_alive()

    def _step_locked(self) -> None:
        self.server.process_commands()
        self._watch_for_reflexes()
        self.sim.step()
        self.server.send_state()

    def _watch_for_reflexes(self) -> None:
        srv = self.server
        if not srv.current_motion_id:
            self._motion_started_at = None
            return
        now = self.sim_time
        if self._motion_started_at is None:
            self._motion_started_at = now
            if self._reflex_fraction is not None:
                # part-way: the motion's duration is not known here; its fraction of 2 s at most
                self._reflex_at = now + 2.0 * self._reflex_fraction
                self._reflex_fraction = None
        if self._reflex_at is not None and now >= self._reflex_at:
            self._reflex_at = None
            self._reflex(f'reflex commanded by the lab at {now:.3f} s')
            return
        if srv.force_threshold is not None and int(round(now * RATE_HZ)) % 10 == 0:
            force = self.contact_force()
            if force > srv.force_threshold:
                self._reflex(f'contact force {force:.1f} N over the threshold {srv.force_threshold:.1f} N')

    def _reflex(self, why: str) -> None:
        self._stats.reflexes += 1
        self.server.trigger_reflex(why)

    def contact_force(self) -> float:
        """The net force (N) the scene puts on the arm and hand through contacts, a rod held by
        both fingers excepted (the hand's payload). Caller holds the lock."""
        m, d = self.scene.model, self.scene.data
        held = {self._rod_geoms[r] for r in self._held_rods()}
        total = np.zeros(3)
        f6 = np.zeros(6)
        for i in range(d.ncon):
            g1, g2 = int(d.contact.geom1[i]), int(d.contact.geom2[i])
            r1, r2 = int(m.geom_bodyid[g1]) in self._robot_bodies, int(m.geom_bodyid[g2]) in self._robot_bodies
            if r1 == r2 or (g1 in held or g2 in held):
                continue
            mujoco.mj_contactForce(m, d, i, f6)
            frame = d.contact.frame[i].reshape(3, 3)
            world = frame.T @ f6[:3]            # on geom2 from geom1, in world axes
            total += world if r2 else -world
        return float(np.linalg.norm(total))

    def _loop(self) -> None:
        period = 1.0 / RATE_HZ
        next_t = time.perf_counter()
        while not self._closing.is_set():
            rtf = self.real_time_factor
            with self.lock:
                try:
                    self._step_locked()
                except Exception:
                    if self._closing.is_set():
                        return
                    raise
                sim_t = self.sim_time
            now = time.perf_counter()
            self._measure(now, sim_t)
            if rtf <= 0:
                continue
            next_t += period / rtf
            lag = now - next_t
            if lag > 0.002:
                self._stats.late_cycles += 1
                if lag > 0.05:
                    next_t = now        # slow the world rather than race to catch up
            elif lag < 0:
                time.sleep(-lag)

    def _measure(self, wall: float, sim_t: float) -> None:
        w = self._window
        w.append((wall, sim_t))
        while len(w) > 2 and w[-1][0] - w[0][0] > 1.0:
            w.popleft()

    def real_time(self) -> RealTime:
        w = self._window
        if len(w) >= 2 and w[-1][0] > w[0][0]:
            self._stats.factor = (w[-1][1] - w[0][1]) / (w[-1][0] - w[0][0])
        self._stats.motion_cycles = self.server.motion_cycles
        self._stats.cycles_without_command = self.server.cycles_without_command
        return RealTime(**vars(self._stats))

    def close(self) -> None:
        self._closing.set()
        if self._thread_alive():
            self._thread.join(timeout=5.0)
        try:
            self.server.cleanup()
        except Exception:
            pass


def _has_body(m: mujoco.MjModel, name: str) -> bool:
    return mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, name) >= 0
