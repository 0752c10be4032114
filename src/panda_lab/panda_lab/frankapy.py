"""frankapy's FrankaArm for the simulated lab: the calls the bridge's franka backend makes, with
frankapy's (iamlab-cmu, ROS 1) names, signatures, defaults, checks and errors, answered by the
lab's control PC (control_pc.py) over link.py instead of by franka-interface and franka_gripper
over ROS 1. The frankapy adapter (panda_bridge/frankapy_adapter.py) holds it where it would hold
frankapy's: `--franka-module panda_lab.frankapy` instead of `frankapy`; nothing else knows.

What frankapy does on the client side is done here, as frankapy does it:

- goto_pose checks the pose's frames (from_frame franka_tool, to_frame world) and, unless
  ignore_virtual_walls, that it lies strictly inside the virtual walls (-0.41 < x < 0.75,
  -0.46 < y < 0.46, -0.05 < z < 1.0), both with ValueError, before anything is sent; a skill
  still active refuses the next one (ValueError); block=True then waits with wait_for_skill(),
  which polls is_skill_done() with its default ignore_errors=True. goto_pose's own ignore_errors
  is accepted and unused, as in frankapy: a blocking goto_pose never raises franka-interface's
  errors.
- is_skill_done(ignore_errors=True) is True when no skill is active; when franka-interface
  reports an error for the active skill (a reflex), ignore_errors=True lets the skill end as if
  done and ignore_errors=False raises FrankaArmException with franka-interface's words.
- goto_gripper (franka_ros's gripper, frankapy's default) checks the width (0 to 0.08 m,
  ValueError), sends a grasp (width, speed, force: the whole hand's, epsilons) or a move (width,
  speed), never checks for an active skill and never reports what the gripper did (a grasp on
  nothing included); block=True returns 2 s after sending, as frankapy sleeps 2 s (here: once
  the control PC's hand has finished, what is left of the 2 s). The hand has a link of its own, as
  franka_gripper is a node of its own, so that a blocking gripper command never holds up a state
  read on the arm's link.

Not emulated, and refused rather than ignored: dynamic skills (streamed poses),
force_thresholds / torque_thresholds (the emulated arm measures no contact forces),
old_gripper=True (franka-interface's own gripper skill), a robot_num other than 1 (the lab has one
arm). offline=True connects to nothing: commands are checked and logged, not run; reads raise.
The lab is found from the environment: `MDE_LAB_ADDRESS`, else link.default_address() (one
socket per ROS domain).
"""
from __future__ import annotations

import logging
import os
import time
from typing import Any

import numpy as np
from panda_bridge.backends import make_pose

from .link import LinkClient, _Remote, default_address

# frankapy's constants (franka_constants.py) for what this class checks
WORKSPACE_WALLS_MIN = np.array([-0.41, -0.46, -0.05])
WORKSPACE_WALLS_MAX = np.array([0.75, 0.46, 1.0])
GRIPPER_WIDTH_MIN = 0.0
GRIPPER_WIDTH_MAX = 0.08
GRIPPER_MAX_FORCE = 60.0          # N, close_gripper's grasp force
GRIPPER_CMD_SLEEP_TIME = 2.0      # s, a blocking gripper command's wait
SKILL_POLL_S = 0.01               # s between is_skill_done() polls in wait_for_skill()

_log = logging.getLogger(__name__)


class FrankaArmException(Exception):
    """franka-interface reported an error (frankapy's name for it)."""


class FrankaArmCommException(FrankaArmException):
    """The link to the control PC failed."""


class FrankaArm:
    """frankapy.FrankaArm's calls, on the simulated lab's arm."""

    GRIPPER_CMD_SLEEP_S = GRIPPER_CMD_SLEEP_TIME    # frankapy's wait after a blocking gripper command

    def __init__(self, rosnode_name: str = 'franka_arm_client', ros_log_level: Any = None, robot_num: int = 1,
                 with_gripper: bool = True, old_gripper: bool = False, offline: bool = False,
                 init_node: bool = True) -> None:
        # rosnode_name, ros_log_level, init_node: there is no ROS node to start here
        self._in_skill = False
        self._offline = bool(offline)
        self._with_gripper = bool(with_gripper)
        self._link: LinkClient | None = None
        self._hand: LinkClient | None = None
        if old_gripper:
            raise ValueError("the simulated lab's control PC has franka_ros's gripper only: old_gripper=False")
        if self._offline:
            return
        if robot_num != 1:
            raise FrankaArmCommException(f'the simulated lab has one arm, robot_num 1: no control PC for robot_num {robot_num}')
        address = default_address()
        timeout = float(os.environ.get('MDE_LAB_CONNECT_TIMEOUT_S', '60'))
        self._link = self._connect(address, timeout)
        if self._with_gripper:
            self._hand = self._connect(address, timeout)

    @staticmethod
    def _connect(address: str, timeout: float) -> LinkClient:
        try:
            return LinkClient(address, connect_timeout_s=timeout)
        except ConnectionError as exc:
            raise FrankaArmCommException(str(exc)) from None

    @staticmethod
    def _call(link: LinkClient | None, name: str, *args: Any, **kwargs: Any) -> Any:
        if link is None:
            raise FrankaArmCommException(f'{name}: FrankaArm is offline: there is no control PC to ask')
        try:
            out = link.call(name, *args, **kwargs)
        except ConnectionError as exc:
            raise FrankaArmCommException(str(exc)) from None
        if isinstance(out, _Remote):
            raise FrankaArmException(out.message if out.kind == 'FrankaArmException' else f'{out.kind}: {out.message}')
        return out

    # --- skills ----------------------------------------------------------------------------------
    def wait_for_skill(self) -> None:
        """Blocks until the skill is done (errors ignored, as frankapy's is_skill_done() default)."""
        while not self.is_skill_done():
            time.sleep(SKILL_POLL_S)

    def is_skill_done(self, ignore_errors: bool = True) -> bool:
        if not self._in_skill:
            return True
        try:
            done = bool(self._call(self._link, 'is_skill_done'))
        except FrankaArmCommException:
            raise
        except FrankaArmException:
            # franka-interface's error for the active skill; the control PC reports it once the
            # arm is at rest, and is ready again at once (frankapy's wait_for_franka_interface)
            if not ignore_errors:
                raise
            done = True
        if done:
            self._in_skill = False
        return done

    def stop_skill(self) -> None:
        if self._link is not None and self._in_skill:
            self._call(self._link, 'stop_skill', include_hand=False)
        self.wait_for_skill()

    def goto_pose(self, tool_pose: Any, duration: float = 3, use_impedance: bool = True, dynamic: bool = False,
                  buffer_time: float = 0.2, force_thresholds: Any = None, torque_thresholds: Any = None,
                  cartesian_impedances: Any = None, joint_impedances: Any = None, block: bool = True,
                  ignore_errors: bool = True, ignore_virtual_walls: bool = False, skill_desc: str = 'GoToPose') -> None:
        # ignore_errors is frankapy's and unused there too: wait_for_skill() ignores errors
        if dynamic:
            raise NotImplementedError('goto_pose(dynamic=True) streams poses to franka-interface: '
                                      'the simulated lab runs min-jerk skills only')
        if tool_pose.from_frame != 'franka_tool' or tool_pose.to_frame != 'world':
            raise ValueError('pose has invalid frame names! Make sure pose has from_frame=franka_tool and to_frame=world')
        # the tool delta pose is frankapy's default, the identity: the tool base pose is the tool pose
        translation = np.asarray(tool_pose.translation, float).reshape(3)
        rotation = np.asarray(tool_pose.rotation, float).reshape(3, 3)
        if not ignore_virtual_walls and (np.any(translation <= WORKSPACE_WALLS_MIN)
                                         or np.any(translation >= WORKSPACE_WALLS_MAX)):
            raise ValueError('Target pose is outside of workspace virtual walls!')
        if force_thresholds is not None or torque_thresholds is not None:
            raise NotImplementedError('goto_pose with force_thresholds or torque_thresholds stops on contact: '
                                      'the emulated arm measures no contact forces')
        impedances = {'cartesian_impedances': _numbers('cartesian_impedances', cartesian_impedances, 6),
                      'joint_impedances': _numbers('joint_impedances', joint_impedances, 7)}
        if self._offline:
            _log.warning('In offline mode, FrankaArm will not execute real robot commands.')
            return
        if not self.is_skill_done():
            raise ValueError('Cannot send another command when the previous skill is active!')
        self._in_skill = True
        try:
            self._call(self._link, 'goto_pose', translation, rotation, duration=float(duration),
                       use_impedance=bool(use_impedance), buffer_time=float(buffer_time),
                       skill_desc=str(skill_desc), block=False, **impedances)
        except BaseException:
            self._in_skill = False      # the goal was not taken
            raise
        if block:
            self.wait_for_skill()

    # --- the gripper (franka_ros's franka_gripper) -----------------------------------------------
    def goto_gripper(self, width: float, grasp: bool = False, speed: float = 0.04, force: float = 0.0,
                     epsilon_inner: float = 0.08, epsilon_outer: float = 0.08, block: bool = True,
                     ignore_errors: bool = True, skill_desc: str = 'GoToGripper') -> None:
        # ignore_errors and skill_desc are frankapy's and unused on franka_gripper's path there too
        if width < GRIPPER_WIDTH_MIN or width > GRIPPER_WIDTH_MAX:
            raise ValueError('gripper width must be within the gripper limits of 0 and 0.08')
        if self._offline:
            _log.warning('In offline mode, FrankaArm will not execute real robot commands.')
            return
        if not self._with_gripper:
            raise FrankaArmException('FrankaArm(with_gripper=False) has no gripper to command')
        t0 = time.monotonic()
        if grasp:
            self._call(self._hand, 'goto_gripper', float(width), grasp=True, speed=float(speed), force=float(force),
                       epsilon_inner=float(epsilon_inner), epsilon_outer=float(epsilon_outer), block=bool(block))
        else:
            self._call(self._hand, 'goto_gripper', float(width), grasp=False, speed=float(speed), block=bool(block))
        if block:
            time.sleep(max(0.0, self.GRIPPER_CMD_SLEEP_S - (time.monotonic() - t0)))

    def open_gripper(self, block: bool = True, skill_desc: str = 'OpenGripper') -> None:
        self.goto_gripper(GRIPPER_WIDTH_MAX, block=block, skill_desc=skill_desc)

    def close_gripper(self, grasp: bool = True, block: bool = True, skill_desc: str = 'CloseGripper') -> None:
        self.goto_gripper(GRIPPER_WIDTH_MIN, grasp=grasp, force=GRIPPER_MAX_FORCE if grasp else 0.0, block=block,
                          skill_desc=skill_desc)

    # --- state -----------------------------------------------------------------------------------
    def get_pose(self, include_tool_offset: bool = True) -> Any:
        """The franka_tool frame in the world; include_tool_offset=False: the tool base frame,
        the same pose under frankapy's default (identity) tool delta pose."""
        translation, rotation = self._call(self._link, 'get_pose')
        if include_tool_offset:
            return make_pose(rotation, translation)
        return make_pose(rotation, translation, from_frame='franka_tool_base')

    def get_joints(self) -> np.ndarray:
        return np.asarray(self._call(self._link, 'get_joints'), float)

    def get_joint_velocities(self) -> np.ndarray:
        return np.asarray(self._call(self._link, 'get_joint_velocities'), float)

    def get_gripper_width(self) -> float:
        return float(self._call(self._link, 'get_gripper_width'))


def _numbers(name: str, values: Any, n: int) -> list[float] | None:
    """None (franka-interface's defaults) or a list of n numbers, as frankapy's skill takes them."""
    if values is None:
        return None
    out = [float(v) for v in np.asarray(values, float).reshape(-1)]
    if len(out) != n:
        raise ValueError(f'{name} must be a list of {n} numbers, got {len(out)}')
    return out
