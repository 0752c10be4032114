"""Arm backends behind one small interface: the MuJoCo emulation and a real Panda via frankapy.

The ROS node talks to an ArmBackend only. MujocoBackend is a thin adapter over panda_emulation's
EmulatedWorld (true state, reset, cameras). FrankaInterfaceBackend drives a real Panda through
frankapy's FrankaArm (ROS 1 on the control PC, see NOTES 'Real hardware'); it has no true state
of the rods: state() holds the grasp frame and gripper width only, and the node merges
perception's objects in.
"""
from __future__ import annotations

import importlib.resources
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import yaml
from mde_core.camera import CameraModel
from mde_core.geometry import gripper_down_quat, quat_from_matrix, quat_to_matrix
from mde_core.skills import SkillResult
from mde_core.tasks import Task, load_task
from mde_core.world import WorldState, held_object

from mde_core import skills as skill_defs

from .arm import ArmBackend, Feedback, ShouldCancel, ToolMoveCanceled, ToolMoveRefused, tool_duration
from .real_arm import HELD_WIDTH_TOL, ArmStep, RealArmBackend, _Canceled, arm_steps, not_held_problem

__all__ = ['ArmBackend', 'ArmStep', 'Feedback', 'FrankaInterfaceBackend', 'FrankaSkillConfig', 'HELD_WIDTH_TOL',
           'MujocoBackend', 'RealArmBackend', 'ShouldCancel', 'SimpleRigidTransform', 'arm_steps', 'make_backend',
           'make_pose', 'not_held_problem', 'tool_pose']

class MujocoBackend(ArmBackend):
    emulated = True

    def __init__(self, world: Any = None, *, task: str = 'rod_in_box', **kwargs):
        if world is None:
            from panda_emulation.emulator import EmulatedWorld
            world = EmulatedWorld(task, **kwargs)
        self.world = world

    def execute(self, call, *, feedback=None, should_cancel=None, state=None) -> SkillResult:
        return self.world.execute(call, feedback=feedback, should_cancel=should_cancel)

    def state(self) -> WorldState:
        return self.world.true_state()

    def close_renderers(self) -> None:
        self.world.close_renderers()

    def joint_state(self):
        return self.world.joint_state()

    def state_and_joint_state(self):
        return self.world.state_and_joints()

    def reset(self, task: str, seed: int) -> WorldState:
        return self.world.reset(task, seed)

    def settle(self, duration_s: float, *, still_speed: float | None = None) -> WorldState:
        return self.world.settle(duration_s, still_speed=still_speed)

    def render(self, camera: str):
        return self.world.render(camera)

    def camera_model(self, camera: str) -> CameraModel:
        return self.world.camera_model(camera)

    def capture(self, cameras):
        return self.world.capture(cameras)

    def set_disturbance(self, name: str) -> None:
        from panda_emulation.emulator import check_disturbance
        self.world.disturbance = check_disturbance(name)

    def set_real_time_factor(self, factor: float) -> None:
        self.world.real_time_factor = float(factor)   # read by a running skill at its next step

    # --- tool moves (calibration) -------------------------------------------------------------
    def _holds(self, state: WorldState) -> bool:
        return held_object(state) is not None

    def _move_tool(self, position, quaternion, speed, feedback, should_cancel) -> bool:
        """The emulated controllers' straight line (panda_emulation.calibration_cell), the
        inverse kinematics asked first whether the pose is reachable."""
        from panda_emulation.calibration_cell import Unreachable, move_grasp_frame
        try:
            done = move_grasp_frame(self.world, position, quaternion, speed=speed, rest_s=0.3,
                                    should_stop=should_cancel, progress=feedback, check_reach=True)
        except Unreachable as exc:
            raise ToolMoveRefused(f'move_tool: {exc}') from None
        except RuntimeError as exc:     # a skill runs
            raise ToolMoveRefused(f'move_tool: {exc}') from None
        if should_cancel is not None and should_cancel():
            raise ToolMoveCanceled()
        return done


# --- poses for frankapy ------------------------------------------------------------------------

@dataclass
class SimpleRigidTransform:
    """Stand-in for autolab_core.RigidTransform when autolab_core is absent (same attribute names)."""
    rotation: np.ndarray = field(default_factory=lambda: np.eye(3))
    translation: np.ndarray = field(default_factory=lambda: np.zeros(3))
    from_frame: str = 'franka_tool'
    to_frame: str = 'world'

    @property
    def quaternion(self) -> np.ndarray:
        return quat_from_matrix(self.rotation)


def make_pose(rotation: np.ndarray, translation: np.ndarray, *, from_frame: str = 'franka_tool',
              to_frame: str = 'world') -> Any:
    try:
        from autolab_core import RigidTransform  # frankapy's pose library: on the real arm's machine only
    except ImportError:
        return SimpleRigidTransform(np.asarray(rotation, float), np.asarray(translation, float), from_frame, to_frame)
    return RigidTransform(rotation=np.asarray(rotation, float), translation=np.asarray(translation, float),
                          from_frame=from_frame, to_frame=to_frame)


def tool_pose(xyz, yaw: float) -> Any:
    """frankapy's franka_tool frame pointing down at heading yaw (x forward, z down at yaw 0, as
    at frankapy's home pose): the same frame as the project's grasp frame."""
    return make_pose(quat_to_matrix(gripper_down_quat(yaw)), np.asarray(xyz, float))


@dataclass
class FrankaSkillConfig:
    """The real arm's skill numbers; their values live in panda_bridge/config/franka.yaml
    (from_yaml), the grip force in the emulated world's physics set (world.yaml)."""
    transit_speed: float             # m/s average for goto_pose durations
    approach_speed: float
    lift_speed: float
    pull_speed: float
    min_duration: float              # s, the shortest goto_pose
    gripper_speed: float             # m/s
    grasp_epsilon_inner: float       # m, franka_gripper's grasp tolerances around the rod's width
    grasp_epsilon_outer: float
    pull_cartesian_impedances: list[float]   # N/m (x, y, z), Nm/rad (about x, y, z): the drawer pull's
    drawer_pregrasp_width: float
    grip_force: float                # N per finger (world.yaml physics.grip_force)

    @property
    def grasp_force(self) -> float:
        """N, the whole hand's grasp force, as franka_gripper's grasp takes it: both fingers."""
        return 2.0 * self.grip_force

    @classmethod
    def from_yaml(cls, **overrides: Any) -> FrankaSkillConfig:
        text = (importlib.resources.files('panda_bridge') / 'config' / 'franka.yaml').read_text()
        values = dict(yaml.safe_load(text)['skills'])
        values.update(overrides)
        return cls(**values)


class FrankaInterfaceBackend(RealArmBackend):
    """A real Panda through frankapy. `arm` may be injected (anything with FrankaArm's calls);
    by default it is the frankapy adapter at `adapter` (HOST:PORT or a Unix socket;
    panda_bridge.frankapy_link.AdapterArm), which holds frankapy's FrankaArm in frankapy's own
    ROS 1 environment: the real one on a cell, panda_lab.frankapy's on the simulated lab.

    A move is goto_pose(block=False) polled with is_skill_done(ignore_errors=False): frankapy's
    blocking goto_pose (and its default is_skill_done) swallow franka-interface's errors, so a
    reflex would pass for a finished motion; polled this way it raises, and the skill ends as a
    fault with franka-interface's words, and a cancel can stop the skill between polls. Gripper
    commands block (frankapy's 2 s) and report nothing: the width read after a grasp tells
    whether the rod is between the fingers. A call with a way-point outside frankapy's virtual
    walls (which the task's workspace overlaps) is refused before the arm moves, where frankapy
    would refuse it part-way through the skill."""

    # frankapy's virtual walls (FrankaConstants.WORKSPACE_WALLS): goto_pose refuses a pose on or
    # outside them
    VIRTUAL_WALLS = ((-0.41, 0.75), (-0.46, 0.46), (-0.05, 1.0))

    def __init__(self, task: str = 'rod_in_box', *, arm: Any = None, config: FrankaSkillConfig | None = None,
                 adapter: str = '', connect_timeout_s: float = 10.0):
        if arm is None:
            # frankapy is ROS 1 and lives in a process of its own: the frankapy adapter
            # (frankapy_adapter.py) holds the FrankaArm and answers over a local socket
            from .frankapy_link import AdapterArm
            arm = AdapterArm(adapter, connect_timeout_s=connect_timeout_s)
        self.arm = arm
        self.task: Task = load_task(task)
        self.cfg = config or FrankaSkillConfig.from_yaml(grip_force=float(self.task.physics['grip_force']))
        self.drawer_pregrasp_width = self.cfg.drawer_pregrasp_width
        self._cursor: np.ndarray | None = None

    # --- state -------------------------------------------------------------------------------
    def state(self) -> WorldState:
        pose = self.arm.get_pose()
        quat = quat_from_matrix(np.asarray(pose.rotation, float))
        return WorldState(np.asarray(pose.translation, float), quat, float(self.arm.get_gripper_width()), [],
                          stamp=time.time())

    def gripper_width(self) -> float:
        return float(self.arm.get_gripper_width())

    def joint_state(self):
        from panda_emulation.arm import ARM_JOINTS, FINGER_JOINTS
        q = np.asarray(self.arm.get_joints(), float).reshape(7)
        w = float(self.arm.get_gripper_width())
        dq = np.asarray(self.arm.get_joint_velocities(), float).reshape(7)
        return ARM_JOINTS + FINGER_JOINTS, np.concatenate([q, [w / 2, w / 2]]), np.concatenate([dq, [0.0, 0.0]])

    # --- skills ------------------------------------------------------------------------------
    def _checked(self, call, state, own) -> str:
        why = super()._checked(call, state, own)
        if why:
            return why
        for step in arm_steps(call, state, own, self.task, self.drawer_pregrasp_width):
            p = step.point
            if step.kind == 'move' and not all(lo < v < hi for v, (lo, hi) in zip(p, self.VIRTUAL_WALLS)):
                return (f'{call.skill}: the {step.phase} way-point ({p[0]:.3f}, {p[1]:.3f}, {p[2]:.3f}) is outside '
                        "frankapy's virtual walls (-0.41 < x < 0.75, -0.46 < y < 0.46, -0.05 < z < 1.0)")
        return ''

    def execute(self, call, *, feedback=None, should_cancel=None, state=None) -> SkillResult:
        self._cursor = None
        return super().execute(call, feedback=feedback, should_cancel=should_cancel, state=state)

    def _run(self, step: ArmStep, should_cancel: ShouldCancel | None) -> None:
        c = self.cfg
        if step.kind == 'move':
            speeds = {'transit': c.transit_speed, 'approach': c.approach_speed, 'lift': c.lift_speed, 'pull': c.pull_speed}
            start = self._cursor if self._cursor is not None else np.asarray(self.arm.get_pose().translation, float)
            goal = np.asarray(step.point, float)
            duration = max(c.min_duration, float(np.linalg.norm(goal - start)) / speeds[step.speed])
            self._cursor = goal
            # the pull follows the drawer's slide: softer than frankapy's default impedance
            soft = {'cartesian_impedances': list(c.pull_cartesian_impedances)} if step.speed == 'pull' else {}
            self.arm.goto_pose(tool_pose(goal, step.yaw), duration=duration, use_impedance=True, block=False,
                               ignore_errors=False, skill_desc=step.phase, **soft)
            # a reflex raises here (FrankaArmException): the skill ends as a fault
            while not self.arm.is_skill_done(ignore_errors=False):
                if should_cancel is not None and should_cancel():
                    raise _Canceled(step.phase)
                time.sleep(0.01)
        elif step.kind == 'grasp':
            self.arm.goto_gripper(step.width, grasp=True, speed=c.gripper_speed, force=c.grasp_force,
                                  epsilon_inner=c.grasp_epsilon_inner, epsilon_outer=c.grasp_epsilon_outer,
                                  block=True, ignore_errors=False, skill_desc=step.phase)
        elif step.width == skill_defs.GRIPPER_OPEN:
            self.arm.open_gripper(block=True, skill_desc=step.phase)
        else:
            self.arm.goto_gripper(step.width, speed=c.gripper_speed, block=True, ignore_errors=False,
                                  skill_desc=step.phase)

    def _stop(self) -> None:
        self.arm.stop_skill()

    # --- tool moves (calibration) -------------------------------------------------------------
    def _tool_refusal(self, position, quaternion) -> str:
        if not all(lo < v < hi for v, (lo, hi) in zip(position, self.VIRTUAL_WALLS)):
            return (f'move_tool: ({position[0]:.3f}, {position[1]:.3f}, {position[2]:.3f}) is outside frankapy\'s virtual '
                    'walls (-0.41 < x < 0.75, -0.46 < y < 0.46, -0.05 < z < 1.0): unreachable')
        return ''

    def _move_tool(self, position, quaternion, speed, feedback, should_cancel) -> bool:
        """goto_pose(block=False) polled with is_skill_done(ignore_errors=False), as the skills'
        moves are (a reflex raises; a cancel stops the skill between polls)."""
        here = self.arm.get_pose()
        start_q = quat_from_matrix(np.asarray(here.rotation, float))
        duration = max(self.cfg.min_duration, tool_duration(here.translation, start_q, position, quaternion, speed))
        self.arm.goto_pose(make_pose(quat_to_matrix(quaternion), position), duration=duration, use_impedance=True,
                           block=False, ignore_errors=False, skill_desc='move_tool')
        t0 = time.monotonic()
        while not self.arm.is_skill_done(ignore_errors=False):
            if should_cancel is not None and should_cancel():
                self.arm.stop_skill()
                raise ToolMoveCanceled()
            if feedback is not None:
                feedback(min(1.0, (time.monotonic() - t0) / duration))
            time.sleep(0.02)
        return bool(np.linalg.norm(np.asarray(self.arm.get_pose().translation, float) - position) < 0.005)


def make_backend(kind: str, **kwargs) -> ArmBackend:
    """'mujoco' (the default emulation), 'franka_interface' (a real Panda via frankapy) or
    'franky' (a Panda or FR3 over libfranka's protocol, panda_bridge.franky_backend)."""
    if kind == 'mujoco':
        return MujocoBackend(**kwargs)
    if kind == 'franka_interface':
        return FrankaInterfaceBackend(**kwargs)
    if kind == 'franky':
        from .franky_backend import FrankyBackend
        return FrankyBackend(**kwargs)
    raise ValueError(f'unknown arm backend {kind!r}: expected mujoco, franka_interface or franky')
