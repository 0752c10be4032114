"""The simulated lab's control PC: what franka-interface (the arm's skills) and franka_gripper (the
Franka Hand's move and grasp actions) do for frankapy, done on the emulated Panda (MuJoCo,
panda_emulation.emulator). The lab's FrankaArm (frankapy.py) keeps frankapy's client side (frame
and virtual-wall checks, the in-skill flag, ignore_errors, the 2 s after a gripper command) and
calls these over link.py:

  goto_pose(translation, rotation, duration, use_impedance, *, buffer_time, cartesian_impedances,
      joint_impedances, skill_desc, block)   the franka_tool frame (the grasp frame between the
      fingertips) to a pose in `duration` seconds: an arm skill
  goto_gripper(width, grasp, speed, force, epsilon_inner, epsilon_outer, block)   grasp=True is the
      Franka Hand's grasp: the fingers close at `speed` until they meet what is between them and
      squeeze with `force`, the whole hand's force (each emulated finger pushes with force / 2);
      franka_gripper's result (the final width within width - epsilon_inner .. width +
      epsilon_outer) is kept in `gripper_result`, never raised, since frankapy never reads it;
      grasp=False moves the fingers to `width` at `speed`
  open_gripper(block)   the fingers to 0.08 m
  stop_skill(include_hand=True)   stops the running motion (frankapy's stop_skill: the arm's only)
  is_skill_done()   False while an arm skill runs; an arm skill that ended in an error raises it
      once (FrankaArmException with libfranka's words), then franka-interface is ready again
  get_pose() -> (translation, rotation), get_joints(), get_joint_velocities(), get_gripper_width()

A motion runs on a thread of its own, as the control PC runs it while frankapy waits or polls;
`block=True` waits for it. The emulation moves one thing at a time, where the real arm and hand
are two devices: a hand command waits for nothing and preempts a running hand command (as
franka_gripper takes the newer goal), an arm skill waits for a running hand command to finish,
and a hand command while an arm skill runs is refused (FrankaArmException). A reflex is injected
by the lab (`inject_reflex`), since the emulated arm does not measure the external torques that
trigger one. The Cartesian and joint impedances are checked and kept (`last_skill`) but do not
change the emulated servos. Plain Python, no ROS.
"""
from __future__ import annotations

import threading
from collections.abc import Callable
from typing import Any

import numpy as np
from mde_core.geometry import quat_from_matrix, quat_to_matrix
from mde_core.world import WorldState
from panda_emulation.arm_motions import ArmMotions, MotionStopped
from panda_emulation.emulator import EmulatedWorld

GRIPPER_MAX_WIDTH = 0.08

ARM, HAND = 'arm', 'hand'


class FrankaArmException(Exception):
    """What frankapy raises when franka-interface reports an error (its own name for it)."""


class SimulatedControlPC:
    def __init__(self, world: EmulatedWorld) -> None:
        self.world = world
        self.motions = ArmMotions(world)
        self._lock = threading.Lock()
        self._thread: threading.Thread | None = None
        self._kind = ''                          # ARM or HAND: what the thread moves
        self._stop = threading.Event()
        self._error: FrankaArmException | None = None   # the last arm skill's, until reported
        self._reflex_at: float | None = None     # fraction of the next goto_pose at which a reflex stops it
        self.skills_run = 0
        # what the last commands asked for and what the hand's last command came to (for the lab)
        self.last_skill: dict[str, Any] | None = None
        self.last_gripper_command: dict[str, Any] | None = None
        self.gripper_result: dict[str, Any] | None = None

    # --- the lab's own controls ------------------------------------------------------------------
    def inject_reflex(self, fraction: float = 0.5) -> None:
        """The next goto_pose stops with a reflex `fraction` of the way (0 to 1)."""
        self._reflex_at = float(min(1.0, max(0.0, fraction)))

    def busy(self) -> bool:
        """Something moves: an arm skill or a hand command."""
        t = self._thread
        return t is not None and t.is_alive()

    def reset(self, task: str, seed: int) -> WorldState:
        """The table set up anew (a person's job between trials): refused while a skill runs."""
        if self.busy():
            raise RuntimeError('cannot reset the scene while the arm is moving')
        self._error = None
        return self.world.reset(task, seed)

    # --- franka-interface: the arm's skills ---------------------------------------------------------
    def goto_pose(self, translation: Any, rotation: Any, duration: float = 3.0, use_impedance: bool = True, *,
                  buffer_time: float = 0.2, cartesian_impedances: Any = None, joint_impedances: Any = None,
                  skill_desc: str = 'GoToPose', block: bool = True) -> None:
        pos = np.asarray(translation, float).reshape(3)
        rot = np.asarray(rotation, float).reshape(3, 3)
        if not (np.isfinite(pos).all() and np.isfinite(rot).all()) or abs(np.linalg.det(rot) - 1.0) > 1e-3:
            raise FrankaArmException(f'goto_pose: not a rigid transform (translation {pos.tolist()}, det(R) {np.linalg.det(rot):.4f})')
        if not duration or not np.isfinite(duration) or duration <= 0:
            raise FrankaArmException(f'goto_pose: duration must be positive, got {duration}')
        skill = {'skill_desc': str(skill_desc), 'translation': pos.tolist(), 'duration': float(duration),
                 'use_impedance': bool(use_impedance), 'buffer_time': float(buffer_time),
                 'cartesian_impedances': _impedances('cartesian_impedances', cartesian_impedances, 6),
                 'joint_impedances': _impedances('joint_impedances', joint_impedances, 7)}
        quat = quat_from_matrix(rot)
        reflex, self._reflex_at = self._reflex_at, None
        if reflex is None:
            def move(stop: Callable[[], bool]) -> None:
                self.motions.goto(pos, quat, duration, should_stop=stop)
        else:
            # a reflex part-way: the arm stops where it is and the skill ends in an error
            t_stop = self.world.sim_time + reflex * float(duration)

            def move(stop: Callable[[], bool]) -> None:
                try:
                    self.motions.goto(pos, quat, duration, should_stop=lambda: stop() or self.world.sim_time >= t_stop)
                except MotionStopped:
                    if not self._stop.is_set():
                        raise FrankaArmException('libfranka: Move command aborted: motion aborted by reflex! '
                                                 '["cartesian_reflex"]') from None
                    raise
        try:
            self._start(ARM, move, block, started=lambda: setattr(self, 'last_skill', skill))
        except FrankaArmException:
            if reflex is not None and self._reflex_at is None:
                self._reflex_at = reflex    # the skill never started: the reflex waits for the next one
            raise

    def stop_skill(self, include_hand: bool = True) -> None:
        """Stop the running motion where it is (include_hand=False: only an arm skill, as
        frankapy's stop_skill cancels the skill and leaves the hand alone)."""
        t = self._thread
        if t is not None and t.is_alive() and (include_hand or self._kind == ARM):
            self._stop.set()
            t.join(timeout=30.0)

    def is_skill_done(self) -> bool:
        """Whether no arm skill runs; an arm skill's error is raised once, when it has ended."""
        if self.busy() and self._kind == ARM:
            return False
        self._raise_error()
        return True

    # --- franka_gripper: the hand's move and grasp ---------------------------------------------------
    def goto_gripper(self, width: float, grasp: bool = False, speed: float = 0.04, force: float = 0.0,
                     epsilon_inner: float = 0.08, epsilon_outer: float = 0.08, block: bool = True) -> None:
        width, speed, force = float(width), float(speed), float(force)
        if not 0.0 <= width <= GRIPPER_MAX_WIDTH + 1e-6:
            raise FrankaArmException(f'goto_gripper: width {width} m outside 0 to {GRIPPER_MAX_WIDTH} m')
        if not (np.isfinite(speed) and speed > 0):
            raise FrankaArmException(f'goto_gripper: speed must be positive, got {speed}')
        command: dict[str, Any] = {'width': width, 'grasp': bool(grasp), 'speed': speed}
        if grasp:
            if not (np.isfinite(force) and force >= 0):
                raise FrankaArmException(f'goto_gripper: grasp force must be 0 or more, got {force}')
            command.update(force=force, epsilon_inner=float(epsilon_inner), epsilon_outer=float(epsilon_outer))

            def motion(stop: Callable[[], bool]) -> None:
                # the Franka Hand's grasp: close until blocked, each finger pushing with half the
                # hand's force (ArmMotions' force is per finger; 0 leaves the servos' own limit)
                self.motions.gripper(0.0, speed=speed, force=force / 2.0, should_stop=stop)
                final = self.get_gripper_width()
                self.gripper_result = {**command, 'final_width': final,
                                       'success': width - epsilon_inner < final < width + epsilon_outer}
        else:
            def motion(stop: Callable[[], bool]) -> None:
                self.motions.gripper(width, speed=speed, should_stop=stop)
                final = self.get_gripper_width()
                self.gripper_result = {**command, 'final_width': final, 'success': True}
        self._start(HAND, motion, block, started=lambda: setattr(self, 'last_gripper_command', command))

    def open_gripper(self, block: bool = True) -> None:
        self.goto_gripper(GRIPPER_MAX_WIDTH, block=block)

    # --- state ---------------------------------------------------------------------------------------
    def get_pose(self) -> tuple[np.ndarray, np.ndarray]:
        s = self.world.true_state()
        return s.ee_position, quat_to_matrix(s.ee_quaternion)

    def get_joints(self) -> np.ndarray:
        return self.world.joint_state()[1][:7]

    def get_joint_velocities(self) -> np.ndarray:
        return self.world.joint_state()[2][:7]

    def get_gripper_width(self) -> float:
        return float(self.world.joint_state()[1][7:].sum())

    # --- running motions -----------------------------------------------------------------------------
    def _start(self, kind: str, motion: Callable[[Callable[[], bool]], None], block: bool,
               started: Callable[[], None]) -> None:
        with self._lock:
            t = self._thread
            if t is not None and t.is_alive():
                if self._kind == ARM:
                    if kind == ARM:
                        raise FrankaArmException('cannot start a skill while another one is running: '
                                                 'wait for is_skill_done() or call stop_skill()')
                    raise FrankaArmException('the emulated hand cannot move while the arm runs a skill (the '
                                             'emulation moves one at a time): wait for is_skill_done()')
                if kind == HAND:
                    self._stop.set()     # franka_gripper takes the newer goal: the running one stops
                t.join()                 # an arm skill starts once the hand has finished
            if kind == ARM:
                self._raise_error()
            self._stop.clear()
            started()

            def body() -> None:
                try:
                    motion(self._stop.is_set)
                except MotionStopped:
                    pass           # stop_skill: the arm holds where it is, no error
                except Exception as exc:
                    if kind == HAND:
                        # franka_gripper's goal fails; frankapy never asks
                        self.gripper_result = {'success': False, 'error': str(exc)}
                    elif isinstance(exc, FrankaArmException):
                        self._error = exc
                    else:          # anything else the control PC meets ends the skill as a fault
                        self._error = FrankaArmException(f'franka-interface: skill failed: {exc}')
                finally:
                    self.skills_run += 1
            self._kind = kind
            thread = self._thread = threading.Thread(target=body, daemon=True, name=f'{kind}-skill')
            thread.start()
        if block:
            thread.join()
            if kind == ARM:
                self._raise_error()

    def _raise_error(self) -> None:
        err, self._error = self._error, None
        if err is not None:
            raise err


def _impedances(name: str, values: Any, n: int) -> list[float] | None:
    """None (the controller's defaults) or n stiffnesses, each finite and not negative."""
    if values is None:
        return None
    try:
        out = [float(v) for v in values]
    except (TypeError, ValueError):
        raise FrankaArmException(f'goto_pose: {name} must be {n} numbers, got {values!r}') from None
    if len(out) != n or not all(np.isfinite(v) and v >= 0 for v in out):
        raise FrankaArmException(f'goto_pose: {name} must be {n} finite stiffnesses of 0 or more, got {out}')
    return out
