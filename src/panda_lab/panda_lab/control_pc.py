"""The simulated lab's control PC: what franka-interface does for frankapy, done on the emulated
Panda (MuJoCo, panda_emulation.emulator). Each call of frankapy's FrankaArm that the bridge's franka
backend makes has a method here with the same name and meaning:

  goto_pose(translation, rotation, duration, use_impedance, block)   the franka_tool frame (the
      grasp frame between the fingertips) to a pose in `duration` seconds
  goto_gripper(width, grasp, speed, force, block)   grasp=True closes until the fingers meet what
      is between them and squeezes with `force` (the Franka Hand's grasp action); otherwise a move
  open_gripper(block), stop_skill(), is_skill_done()
  get_pose() -> (translation, rotation), get_joints(), get_joint_velocities(), get_gripper_width()

A skill (motion) runs on a thread of its own, as the control PC runs it while frankapy waits or
polls; `block=True` waits for it. Faults are raised as frankapy raises them (FrankaArmException
with libfranka's words): a reflex (injected by the lab, `inject_reflex`, since the emulated arm
does not measure the external torques that trigger one), a command while a skill runs, a pose
that is not one. Plain Python, no ROS.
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


class FrankaArmException(Exception):
    """What frankapy raises when franka-interface reports an error (its own name for it)."""


class SimulatedControlPC:
    def __init__(self, world: EmulatedWorld) -> None:
        self.world = world
        self.motions = ArmMotions(world)
        self._lock = threading.Lock()
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._error: FrankaArmException | None = None
        self._reflex_at: float | None = None     # fraction of the next goto_pose at which a reflex stops it
        self.skills_run = 0

    # --- the lab's own controls ------------------------------------------------------------------
    def inject_reflex(self, fraction: float = 0.5) -> None:
        """The next goto_pose stops with a reflex `fraction` of the way (0 to 1)."""
        self._reflex_at = float(min(1.0, max(0.0, fraction)))

    def busy(self) -> bool:
        t = self._thread
        return t is not None and t.is_alive()

    def reset(self, task: str, seed: int) -> WorldState:
        """The table set up anew (a person's job between trials): refused while a skill runs."""
        if self.busy():
            raise RuntimeError('cannot reset the scene while the arm is moving')
        self._error = None
        return self.world.reset(task, seed)

    # --- frankapy's FrankaArm ------------------------------------------------------------------------
    def goto_pose(self, translation: Any, rotation: Any, duration: float = 3.0, use_impedance: bool = True,
                  block: bool = True, **_ignored: Any) -> None:
        pos = np.asarray(translation, float).reshape(3)
        rot = np.asarray(rotation, float).reshape(3, 3)
        if not (np.isfinite(pos).all() and np.isfinite(rot).all()) or abs(np.linalg.det(rot) - 1.0) > 1e-3:
            raise FrankaArmException(f'goto_pose: not a rigid transform (translation {pos.tolist()}, det(R) {np.linalg.det(rot):.4f})')
        if not duration or duration <= 0:
            raise FrankaArmException(f'goto_pose: duration must be positive, got {duration}')
        quat = quat_from_matrix(rot)
        reflex = self._reflex_at
        self._reflex_at = None
        if reflex is None:
            self._start(lambda stop: self.motions.goto(pos, quat, duration, should_stop=stop), block)
            return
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
        self._start(move, block)

    def goto_gripper(self, width: float, grasp: bool = False, speed: float = 0.04, force: float = 0.0,
                     block: bool = True, **_ignored: Any) -> None:
        width = float(width)
        if not 0.0 <= width <= GRIPPER_MAX_WIDTH + 1e-6:
            raise FrankaArmException(f'goto_gripper: width {width} m outside 0 to {GRIPPER_MAX_WIDTH} m')
        if grasp:
            # the Franka Hand's grasp: close until blocked, then hold `force`
            self._start(lambda stop: self.motions.gripper(0.0, speed=speed, force=force, should_stop=stop), block)
        else:
            self._start(lambda stop: self.motions.gripper(width, speed=speed, should_stop=stop), block)

    def open_gripper(self, block: bool = True, **_ignored: Any) -> None:
        self._start(lambda stop: self.motions.gripper(GRIPPER_MAX_WIDTH, should_stop=stop), block)

    def stop_skill(self) -> None:
        t = self._thread
        if t is not None and t.is_alive():
            self._stop.set()
            t.join(timeout=30.0)

    def is_skill_done(self) -> bool:
        if self.busy():
            return False
        self._raise_error()
        return True

    def get_pose(self) -> tuple[np.ndarray, np.ndarray]:
        s = self.world.true_state()
        return s.ee_position, quat_to_matrix(s.ee_quaternion)

    def get_joints(self) -> np.ndarray:
        return self.world.joint_state()[1][:7]

    def get_joint_velocities(self) -> np.ndarray:
        return self.world.joint_state()[2][:7]

    def get_gripper_width(self) -> float:
        return float(self.world.joint_state()[1][7:].sum())

    # --- running skills ----------------------------------------------------------------------------
    def _start(self, motion: Callable[[Callable[[], bool]], None], block: bool) -> None:
        with self._lock:
            if self.busy():
                raise FrankaArmException('cannot start a skill while another one is running: '
                                         'wait for is_skill_done() or call stop_skill()')
            self._raise_error()
            self._stop.clear()

            def body() -> None:
                try:
                    motion(self._stop.is_set)
                except MotionStopped:
                    pass           # stop_skill: the arm holds where it is, no error
                except FrankaArmException as exc:
                    self._error = exc
                except Exception as exc:   # anything else the control PC meets ends the skill as a fault
                    self._error = FrankaArmException(f'franka-interface: skill failed: {exc}')
                finally:
                    self.skills_run += 1
            self._thread = threading.Thread(target=body, daemon=True, name='skill')
            self._thread.start()
        if block:
            self._thread.join()
            self._raise_error()

    def _raise_error(self) -> None:
        err, self._error = self._error, None
        if err is not None:
            raise err
