"""Arm-level motions of the emulated Panda, the ones a control PC running franka-interface offers
frankapy: move the grasp frame to a pose in a given time, move the fingers (a grasp squeezes with a
given force), stop and hold. The skills (emulator.py) are made of the same controllers; this is
the level below them, for a stand-in of the real arm's control PC (panda_lab).

Plain Python, no ROS. One motion at a time (the world's skill lock); a stop request or a fault ends
a motion part-way with the arm brought to rest where it stands.
"""
from __future__ import annotations

from collections.abc import Callable

import numpy as np

from .emulator import EmulatedWorld, SkillCanceled, _Run

ShouldStop = Callable[[], bool]


class MotionStopped(Exception):
    """The motion was stopped before its end (a stop request or a fault); the arm holds still."""


class ArmMotions:
    """goto / gripper / hold on one EmulatedWorld."""

    def __init__(self, world: EmulatedWorld) -> None:
        self.world = world
        s = world._scene
        self._default_force = float(s.model.actuator_forcerange[s.finger_act[0], 1])

    def _run(self, what: Callable[[_Run], None], should_stop: ShouldStop | None) -> None:
        w = self.world
        if not w._exec_lock.acquire(blocking=False):
            raise RuntimeError('the arm is busy: another motion is running')
        try:
            run = _Run(w, None, should_stop)
            try:
                what(run)
            except SkillCanceled:
                w._hold_after_cancel()
                raise MotionStopped(run.phase) from None
        finally:
            w._exec_lock.release()

    def goto(self, position, quaternion, duration: float, *, should_stop: ShouldStop | None = None) -> None:
        """The grasp frame to (position, quaternion w x y z) along a straight line with a
        minimum-jerk time law taking `duration` seconds (simulated), then settled."""
        pos, quat = np.asarray(position, float).reshape(3), np.asarray(quaternion, float).reshape(4)
        if not (np.isfinite(pos).all() and np.isfinite(quat).all()) or abs(np.linalg.norm(quat) - 1.0) > 1e-3:
            raise ValueError(f'not a pose: position {pos.tolist()}, quaternion {quat.tolist()}')
        self._run(lambda run: run.move('goto_pose', pos, 0.0, 0.0, quat=quat, duration=duration), should_stop)

    def gripper(self, width: float, *, speed: float | None = None, force: float | None = None,
                should_stop: ShouldStop | None = None) -> None:
        """The fingers to `width` (m, 0 to 0.08); with `force` (N per finger) the fingers squeeze
        with at most that force (a grasp), otherwise with the default limit."""
        s = self.world._scene
        limit = self._default_force if force is None or force <= 0 else float(force)
        with self.world._lock:
            s.model.actuator_forcerange[s.finger_act] = [-limit, limit]
        self._run(lambda run: run.grip('gripper', float(width), speed=speed), should_stop)

    def hold(self) -> None:
        """Stop where the arm is (as after a canceled motion)."""
        w = self.world
        if w._exec_lock.acquire(blocking=False):
            try:
                w._hold_after_cancel()
            finally:
                w._exec_lock.release()
