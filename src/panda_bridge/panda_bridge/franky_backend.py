"""The franky backend: a Panda or an FR3 over libfranka's network protocol, through franky.

franky (PyPI `franky-control`: C++ on libfranka with Python bindings, no ROS) drives both arms
through one API; what differs is the build: PyPI's wheel bundles libfranka 0.21.2, which speaks to
the FR3 (and to franky-sim, the franky lab's server); a Panda needs franky built for libfranka 0.9.2,
the last that drives one (franky's releases publish such builds). A build that does not match the
arm's firmware is refused at connect with libfranka's IncompatibleVersionException, named here.

- The skills are the steps of panda_bridge.backends.arm_steps: Cartesian moves of the grasp frame
  (absolute `CartesianMotion`s at a relative dynamics factor per kind of move) and the hand's grasp
  (`Gripper.grasp` closing towards 0 with the emulated squeeze as its force, then the width check).
- A motion runs asynchronously and is joined in short slices, so a cancel stops it (`Robot.stop`)
  and the arm holds where it is.
- libfranka's errors (a reflex, a joint or Cartesian limit, "motion aborted", a lost connection)
  end the skill with outcome `fault` and libfranka's own words. Nothing recovers them silently:
  the arm takes no skill until `recover()` (the bridge's ~/recover service, or check-cell) calls
  libfranka's automatic error recovery.
- The state (grasp frame, joints, velocities, gripper width) is read from franky's last received
  robot state, which never waits on the 1 kHz loop.
"""
from __future__ import annotations

import importlib.resources
import threading
import time
from dataclasses import dataclass
from typing import Any

import numpy as np
import yaml
from mde_core.geometry import gripper_down_quat
from mde_core.tasks import Task, load_task
from mde_core.world import WorldState

from .arm import TOOL_SPEED, ShouldCancel, ToolMoveCanceled, ToolMoveUnreached
from .real_arm import ArmStep, RealArmBackend, _Canceled


def lab_address(domain: int | None = None) -> str:
    """The franky lab's loopback address on a ROS domain (`MDE_FRANKY_ADDRESS` overrides it): one
    per domain, so that two labs on one machine never meet (franky-sim serves port 1337 on it)."""
    import os
    if os.environ.get('MDE_FRANKY_ADDRESS'):
        return os.environ['MDE_FRANKY_ADDRESS']
    d = int(os.environ.get('ROS_DOMAIN_ID', '0') or 0) if domain is None else int(domain)
    return f'127.0.{d % 256}.77'


TOOL_REACHED_M = 0.005      # a tool move reached its pose: the measured grasp frame this close
TOOL_SETTLE_S = 20.0        # the wait for rest after a motion's end, at most (wall clock)
TOOL_REST_M = 2e-5          # at rest: the measured grasp frame moved less than this ...
TOOL_REST_WINDOW_S = 0.1    # ... over this long of the arm's own time
PLANNER_RETRY_PAUSE_S = 0.2  # before a skill move is sent again after franky's planner failed

# joint names as the bridge publishes them (the real Panda's and FR3's order)
JOINTS = [f'panda_joint{i}' for i in range(1, 8)] + ['panda_finger_joint1', 'panda_finger_joint2']


@dataclass
class FrankySkillConfig:
    dynamics: dict[str, float]
    gripper_speed: float
    grasp_epsilon_inner: float
    grasp_epsilon_outer: float
    drawer_pregrasp_width: float
    motion_timeout_s: float
    tool_elbow: float | None           # rad, joint 3 held in a tool move's first try; None: the arm's own
    grasp_force: float                 # N, the whole hand's
    torque_thresholds: list[float]
    force_thresholds: list[float]

    @classmethod
    def from_yaml(cls, task: Task, **overrides: Any) -> FrankySkillConfig:
        text = (importlib.resources.files('panda_bridge') / 'config' / 'franky.yaml').read_text()
        raw = yaml.safe_load(text)
        values = dict(raw['skills'])
        values.update(raw['collision'])
        # the emulated squeeze: grip_force per finger (world.yaml), both fingers
        values['grasp_force'] = 2.0 * float(task.physics['grip_force'])
        values.update(overrides)
        return cls(**values)


def _franky():
    try:
        import franky
    except ImportError as exc:
        raise RuntimeError(f'the franky backend needs franky (PyPI franky-control, pinned in requirements.lock): {exc}') from None
    return franky


class FrankyBackend(RealArmBackend):
    """A Franka arm at `address` (the FCI address of a real arm, or franky-sim's loopback one)."""

    def __init__(self, task: str = 'rod_in_box', *, address: str = '', config: FrankySkillConfig | None = None,
                 connect_timeout_s: float = 60.0, motion_timeout_s: float = 0.0):
        """`motion_timeout_s` > 0 replaces franky.yaml's (a simulated arm slower than the clock)."""
        if not address:
            raise RuntimeError("the franky backend needs the arm's address (parameter franky_address)")
        self.franky = _franky()
        self.task = load_task(task)
        self.cfg = config or FrankySkillConfig.from_yaml(
            self.task, **({'motion_timeout_s': float(motion_timeout_s)} if motion_timeout_s > 0 else {}))
        self.drawer_pregrasp_width = self.cfg.drawer_pregrasp_width
        self.address = address
        self._fault: str = ''
        self.replanned_moves = 0     # skill moves sent a second time after franky's planner failed
        self.robot: Any = None
        self.gripper: Any = None
        self._model: Any = None
        try:
            self._connect(connect_timeout_s)
        except RuntimeError as exc:
            # the bridge goes on serving (its state says the arm is unavailable, every skill is
            # refused with this message) until ~/recover reaches the arm
            self._fault = str(exc)

    def _connect(self, timeout_s: float) -> None:
        """Connect to the arm and its hand, and set the collision behaviour."""
        franky, address = self.franky, self.address
        deadline = time.monotonic() + timeout_s
        while True:
            # an arm (or the franky lab) that is still starting refuses the connection: try again
            # until the deadline, then say where nothing answered
            try:
                left = max(1.0, deadline - time.monotonic())
                self.robot = _with_timeout(lambda: franky.Robot(address, realtime_config=franky.RealtimeConfig.Ignore),
                                           left, f'no Franka arm answers at {address}')
                self.gripper = _with_timeout(lambda: franky.Gripper(address), left, f'no Franka Hand answers at {address}')
                break
            except franky.IncompatibleVersionException as exc:
                raise RuntimeError(f'the arm at {address} speaks another libfranka protocol version than this franky '
                                   f'build (PyPI\'s wheel: libfranka 0.21.2, for the FR3; a Panda needs franky built '
                                   f'for libfranka 0.9.2): {exc}') from None
            except franky.Exception as exc:
                if time.monotonic() >= deadline:
                    raise RuntimeError(f'cannot connect to the arm at {address} within {timeout_s:g} s: '
                                       f'{exc}') from None
                time.sleep(0.5)
        self.robot.set_collision_behavior(self.cfg.torque_thresholds, self.cfg.force_thresholds)
        # the grasp frame from the measured joints, through the arm's own kinematic model (libfranka's
        # Model, as O_T_EE is documented); franky-sim's O_T_EE follows the desired joints instead,
        # and at rest its joint 7 stays about 0.1 deg from them (docs/notes.md)
        try:
            self._model = self.robot.model
        except franky.Exception:
            self._model = None

    # --- state -------------------------------------------------------------------------------
    def state(self) -> WorldState:
        return self.state_and_joint_state()[0]

    def gripper_width(self) -> float:
        return float(self.gripper.width)

    def joint_state(self):
        return self.state_and_joint_state()[1]

    def state_and_joint_state(self):
        """The grasp frame and the joints of one robot state (one read of franky's latest), the
        hand's width beside it."""
        if self.robot is None:
            raise RuntimeError(f'the arm is unavailable: {self._fault}')
        try:
            s = self.robot.state
            w = self.gripper_width()
        except self.franky.Exception as exc:
            raise RuntimeError(f'no robot state from the arm at {self.address}: {exc}') from None
        pose = self._grasp_pose(s)
        xyzw = np.asarray(pose.quaternion, float)
        quat = np.array([xyzw[3], xyzw[0], xyzw[1], xyzw[2]])
        state = WorldState(np.asarray(pose.translation, float), quat if quat[0] >= 0 else -quat, w, [], stamp=time.time())
        joints = (list(JOINTS), np.concatenate([np.asarray(s.q, float), [w / 2, w / 2]]),
                  np.concatenate([np.asarray(s.dq, float), [0.0, 0.0]]))
        return state, joints

    def _grasp_pose(self, s: Any) -> Any:
        """The grasp frame of one robot state, from its measured joints (franky's Affine)."""
        return self._model.pose(self.franky.Frame.EndEffector, s) if self._model is not None else s.O_T_EE

    # --- faults ----------------------------------------------------------------------------------
    def refusal(self) -> str:
        if self.robot is None:
            return (f'the arm is unavailable ({self._fault}); once it answers, recover it '
                    f'(ros2 service call /panda_bridge/recover std_srvs/srv/Trigger)')
        if self._fault:
            return (f'the arm stopped with an error and takes no skill until it is recovered '
                    f'(ros2 service call /panda_bridge/recover std_srvs/srv/Trigger): {self._fault}')
        return ''

    def recover(self) -> str:
        """libfranka's automatic error recovery: the operator's call after a reflex. '' or why not."""
        if self.robot is None:
            try:
                self._connect(10.0)
            except RuntimeError as exc:
                return f'recovery failed: {exc}'
        try:
            ok = self.robot.recover_from_errors()
        except self.franky.NetworkException:
            # the connection itself was lost (the arm or its server restarted): connect anew
            try:
                self._connect(10.0)
                ok = self.robot.recover_from_errors()
            except (RuntimeError, self.franky.Exception) as exc:
                return f'recovery failed: {exc}'
        except self.franky.Exception as exc:
            return f'recovery failed: {exc}'
        if not ok:
            return 'the arm still reports errors after the recovery'
        self._fault = ''
        return ''

    # --- skills ----------------------------------------------------------------------------------
    def execute(self, call, *, feedback=None, should_cancel=None, state=None):
        """The shared template (RealArmBackend.execute); a skill that completed after a move was
        sent again (`_move_replanned`) says so in its message, for the operator's log."""
        before = self.replanned_moves
        out = super().execute(call, feedback=feedback, should_cancel=should_cancel, state=state)
        again = self.replanned_moves - before
        if again and out.success:
            out.message += (f' ({again} move{"s" if again > 1 else ""} sent again after franky\'s trajectory '
                            f'generator found no trajectory at first)')
        return out

    def _run(self, step: ArmStep, should_cancel: ShouldCancel | None) -> None:
        franky, c = self.franky, self.cfg
        try:
            if step.kind == 'move':
                q = gripper_down_quat(step.yaw)   # w, x, y, z; franky's Affine takes x, y, z, w
                target = franky.Affine(list(step.point), [q[1], q[2], q[3], q[0]])
                self._move_replanned(lambda: franky.CartesianMotion(
                    target, franky.ReferenceType.Absolute, relative_dynamics_factor=float(c.dynamics[step.speed])),
                    step.phase, should_cancel)
            elif step.kind == 'grasp':
                self._gripper(lambda: self.gripper.grasp_async(0.0, c.gripper_speed, c.grasp_force,
                                                               epsilon_inner=c.grasp_epsilon_inner,
                                                               epsilon_outer=c.grasp_epsilon_outer), should_cancel)
            else:
                self._gripper(lambda: self.gripper.move_async(float(step.width), c.gripper_speed), should_cancel)
        except _Canceled:
            raise
        except franky.Exception as exc:
            self._fault = f'{type(exc).__name__}: {exc}'
            raise RealArmBackend.Fault(f'libfranka ({self.address}): {exc}') from None

    def _move_replanned(self, make_motion, phase: str, should_cancel: ShouldCancel | None) -> None:
        """An absolute move, sent once more where franky's own trajectory generator (ruckig) found
        no trajectory ("Motion planner failed with error code -111"). That error is franky's, not
        the arm's: the arm holds where the motion stopped and takes the next one, and a second
        try from there (its state read anew) usually finds one. Seen on the franky lab under load (a
        drop's move on a clean-clone CI run; 1 pose in 11 of a calibration) and reported on real
        arms (franky issue #76). A second failure ends the skill as a fault, with both errors."""
        errors: list[str] = []
        for attempt in range(2):
            try:
                self._move(make_motion(), should_cancel)
                return
            except RuntimeError as exc:
                if not _planner_failed(exc):
                    raise
                errors.append(str(exc))
            if attempt == 0:
                self.replanned_moves += 1
                time.sleep(PLANNER_RETRY_PAUSE_S)   # the arm's state a moment later, not the one ruckig failed from
        raise RealArmBackend.Fault(f'franky found no trajectory for the {phase} move, twice '
                                   f'({errors[0]}; then {errors[1]}); the arm holds where it stopped')

    def _move(self, motion: Any, should_cancel: ShouldCancel | None) -> None:
        self.robot.move(motion, asynchronous=True)
        deadline = time.monotonic() + self.cfg.motion_timeout_s
        while not self.robot.join_motion(0.02):
            if should_cancel is not None and should_cancel():
                raise _Canceled('motion')
            if time.monotonic() > deadline:
                self._stop()
                raise RealArmBackend.Fault(f'the motion had not ended after {self.cfg.motion_timeout_s:g} s; stopped')

    def _gripper(self, start, should_cancel: ShouldCancel | None) -> None:
        future = start()
        deadline = time.monotonic() + self.cfg.motion_timeout_s
        while not future.wait(0.02):
            if should_cancel is not None and should_cancel():
                raise _Canceled('gripper')
            if time.monotonic() > deadline:
                raise RealArmBackend.Fault(f'the hand had not finished after {self.cfg.motion_timeout_s:g} s')
        future.get()   # raises the hand's own error, if any (a grasp that found no object is not one)

    # --- tool moves (calibration) -------------------------------------------------------------
    def _tool_refusal(self, position, quaternion) -> str:
        return self.refusal()

    def _move_tool(self, position, quaternion, speed, feedback, should_cancel) -> bool:
        """An absolute CartesianMotion of the grasp frame, at the transit's dynamics factor
        scaled by the speed asked (TOOL_SPEED: as a transit). Its first try holds libfranka's elbow
        (joint 3) at franky.yaml's `tool_elbow`, so that a calibration's circle of poses does not
        wind the redundant joints into their limits (left to the arm, franky-sim's FR3 ended three
        poses 0.25-0.56 m short, then reflexed); where that ends short of the pose, a second try
        leaves the elbow to the arm, from the held configuration."""
        franky = self.franky
        factor = float(min(1.0, max(0.01, self.cfg.dynamics['transit'] * speed / TOOL_SPEED)))
        q = np.asarray(quaternion, float)
        affine = franky.Affine(list(map(float, position)), [q[1], q[2], q[3], q[0]])
        elbows = [None] if self.cfg.tool_elbow is None else [float(self.cfg.tool_elbow), None]
        start = self.state().ee_position
        span = max(float(np.linalg.norm(position - start)), 1e-6)

        def cancel() -> bool:
            if feedback is not None:
                try:
                    feedback(min(1.0, 1.0 - float(np.linalg.norm(position - self.state().ee_position)) / span))
                except RuntimeError:
                    pass
            return should_cancel is not None and should_cancel()
        for elbow in elbows:
            pose = affine if elbow is None else franky.RobotPose(affine, franky.ElbowState(elbow))
            motion = franky.CartesianMotion(pose, franky.ReferenceType.Absolute, relative_dynamics_factor=factor)
            try:
                self._move(motion, cancel)
            except _Canceled:
                self._stop()
                raise ToolMoveCanceled() from None
            except franky.Exception as exc:
                self._fault = f'{type(exc).__name__}: {exc}'
                raise RealArmBackend.Fault(f'libfranka ({self.address}): {exc}') from None
            except RuntimeError as exc:
                # franky's own trajectory generator (ruckig) finding no trajectory from here to the
                # pose ("Motion planner failed with error code -111"): not an error of the arm's,
                # which takes the next motion; seen for 1 pose in 11 of a calibration on the franky lab
                if not _planner_failed(exc):
                    raise
                raise ToolMoveUnreached(f'move_tool: franky\'s motion planner found no trajectory to the pose ({exc}): '
                                        'unreached') from None
            if self._settled_at(position, cancel):
                return True
        return False

    def _settled_at(self, position, should_cancel: ShouldCancel) -> bool:
        """Whether the measured grasp frame comes to rest within TOOL_REACHED_M of `position`. A
        motion ends when its desired trajectory does, and the impedance-controlled arm trails it by
        a few mm for a moment longer (on franky-sim, slower than the wall clock, for seconds of it).
        At rest: the frame moved under TOOL_REST_M over TOOL_REST_WINDOW_S of the arm's own time
        (the robot state's, whatever the wall clock does; franky-sim's joint speeds cannot tell it,
        its joint 7 reports 0.08 rad/s standing still). Waited for up to TOOL_SETTLE_S."""
        deadline = time.monotonic() + TOOL_SETTLE_S
        start = None
        while time.monotonic() < deadline:
            if should_cancel():
                self._stop()
                raise ToolMoveCanceled()
            s = self.robot.state      # one read: its time and its pose
            now, here = float(s.time.to_sec()), np.asarray(self._grasp_pose(s).translation, float)
            if start is None or float(np.linalg.norm(here - start[1])) > TOOL_REST_M:
                start = (now, here)
            elif now - start[0] >= TOOL_REST_WINDOW_S:
                break
            time.sleep(0.005)
        return bool(np.linalg.norm(self.state().ee_position - position) < TOOL_REACHED_M)

    def _stop(self) -> None:
        if self.robot is None:
            return
        try:
            self.robot.stop()
        except self.franky.Exception:
            pass
        try:
            self.robot.join_motion(1.0)
        except self.franky.Exception:
            pass        # the stop itself ends the motion with "preempted"

    def close(self) -> None:
        self._stop()


def _planner_failed(exc: BaseException) -> bool:
    """franky's own trajectory generator found no trajectory (a RuntimeError of franky's, not libfranka's)."""
    return isinstance(exc, RuntimeError) and 'Motion planner failed' in str(exc)


def _with_timeout(make, timeout_s: float, what: str):
    """libfranka's connect waits on its own socket timeouts; bound it so a wrong address gives a
    message in seconds."""
    out: dict[str, Any] = {}

    def run() -> None:
        try:
            out['value'] = make()
        except BaseException as exc:   # re-raised in the caller
            out['error'] = exc
    t = threading.Thread(target=run, daemon=True)
    t.start()
    t.join(timeout_s)
    if t.is_alive():
        raise RuntimeError(f'{what} (no answer within {timeout_s:g} s)')
    if 'error' in out:
        raise out['error']
    return out['value']

