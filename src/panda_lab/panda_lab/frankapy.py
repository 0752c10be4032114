"""frankapy's FrankaArm for the simulated lab: the same class name, calls, arguments and errors the
bridge's franka backend uses, answered by the lab's control PC (control_pc.py) over link.py instead
of by franka-interface over ROS 1. The backend takes it where it would take `frankapy`: the
bridge's `franka_module` parameter (`panda_lab.frankapy` instead of `frankapy`); nothing else in
the backend knows.
"""
from __future__ import annotations

import os
from typing import Any

import numpy as np
from panda_bridge.backends import make_pose

from .link import LinkClient, _Remote


class FrankaArmException(Exception):
    """franka-interface reported an error (frankapy's name for it)."""


class FrankaArmCommException(FrankaArmException):
    """The link to the control PC failed."""


class FrankaArm:
    """frankapy.FrankaArm's calls, on the simulated lab's arm."""

    def __init__(self, *args: Any, address: str | None = None, **kwargs: Any) -> None:
        timeout = float(os.environ.get('MDE_LAB_CONNECT_TIMEOUT_S', '60'))
        try:
            self._link = LinkClient(address, connect_timeout_s=timeout)
        except ConnectionError as exc:
            raise FrankaArmCommException(str(exc)) from None

    def _call(self, name: str, *args: Any, **kwargs: Any) -> Any:
        try:
            out = self._link.call(name, *args, **kwargs)
        except ConnectionError as exc:
            raise FrankaArmCommException(str(exc)) from None
        if isinstance(out, _Remote):
            raise FrankaArmException(out.message)
        return out

    # motions
    def goto_pose(self, tool_pose: Any, duration: float = 3.0, use_impedance: bool = True, block: bool = True,
                  **kwargs: Any) -> None:
        self._call('goto_pose', np.asarray(tool_pose.translation, float), np.asarray(tool_pose.rotation, float),
                   duration=float(duration), use_impedance=bool(use_impedance), block=bool(block))

    def goto_gripper(self, width: float, grasp: bool = False, speed: float = 0.04, force: float = 0.0,
                     block: bool = True, **kwargs: Any) -> None:
        self._call('goto_gripper', float(width), grasp=bool(grasp), speed=float(speed), force=float(force),
                   block=bool(block))

    def open_gripper(self, block: bool = True, **kwargs: Any) -> None:
        self._call('open_gripper', block=bool(block))

    def stop_skill(self) -> None:
        self._call('stop_skill')

    def is_skill_done(self) -> bool:
        return bool(self._call('is_skill_done'))

    # state
    def get_pose(self) -> Any:
        translation, rotation = self._call('get_pose')
        return make_pose(rotation, translation)

    def get_joints(self) -> np.ndarray:
        return np.asarray(self._call('get_joints'), float)

    def get_joint_velocities(self) -> np.ndarray:
        return np.asarray(self._call('get_joint_velocities'), float)

    def get_gripper_width(self) -> float:
        return float(self._call('get_gripper_width'))
