"""What the bridge node needs from an arm: the ArmBackend interface, whatever drives the arm (the
emulation, frankapy, franky). Plain Python, no ROS."""
from __future__ import annotations

import abc
import math
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from mde_core.camera import CameraModel
from mde_core.skills import SkillResult
from mde_core.world import SkillCall, WorldState

Feedback = Callable[[str, float], None]
ShouldCancel = Callable[[], bool]
ToolFeedback = Callable[[float], None]        # progress 0..1 of a tool move

# A tool move (move_tool) is for calibration, the hand empty. Where the grasp frame may go: within
# REACH_M of the shoulder (the Panda's and FR3's 0.855 m, less a margin), above the table by
# TABLE_CLEARANCE_M. Open: the fingers at least OPEN_WIDTH_M apart (nothing between them).
SHOULDER = (0.0, 0.0, 0.333)
REACH_M = 0.80
TABLE_CLEARANCE_M = 0.05
OPEN_WIDTH_M = 0.07
TOOL_SPEED = 0.1                  # m/s, a tool move's default
TOOL_ANGULAR_SPEED = 0.6          # rad/s, at most


@dataclass
class ToolMove:
    """What a tool move came to: outcome '' (done), 'refused' (nothing moved), 'unreached' (the arm
    stopped short of the pose without an error), 'fault', 'canceled'."""
    success: bool
    message: str
    final_state: WorldState
    duration_s: float = 0.0
    outcome: str = ''


def tool_move_problem(position, quaternion, state: WorldState, *, held: bool = False) -> str:
    """'' or why a tool move to (position, quaternion w x y z) is refused before the arm moves."""
    pos = np.asarray(position, dtype=float).reshape(-1)
    quat = np.asarray(quaternion, dtype=float).reshape(-1)
    if pos.shape != (3,) or quat.shape != (4,) or not (np.isfinite(pos).all() and np.isfinite(quat).all()):
        return 'move_tool: the pose needs a finite position and orientation'
    if not math.isclose(float(np.linalg.norm(quat)), 1.0, abs_tol=1e-3):
        return f'move_tool: the orientation is not a unit quaternion (norm {np.linalg.norm(quat):.4f})'
    if held or state.gripper_width < OPEN_WIDTH_M:
        return (f'move_tool: the hand must be open and empty (width {state.gripper_width:.3f} m, below '
                f'{OPEN_WIDTH_M} m{"; it holds a rod" if held else ""}): a tool move is for calibration and would '
                'carry what the fingers hold into things; put it down and open the hand first')
    reach = float(np.linalg.norm(pos - np.asarray(SHOULDER)))
    if reach > REACH_M:
        return (f'move_tool: ({pos[0]:.3f}, {pos[1]:.3f}, {pos[2]:.3f}) is {reach:.3f} m from the shoulder, beyond the '
                f"arm's reach ({REACH_M} m): unreachable")
    if pos[2] < TABLE_CLEARANCE_M:
        return f'move_tool: z {pos[2]:.3f} m is below {TABLE_CLEARANCE_M} m above the table: unreachable without touching it'
    return ''


def tool_duration(start_position, start_quaternion, position, quaternion, speed: float) -> float:
    """s of a straight tool move at `speed` (m/s), its turn at TOOL_ANGULAR_SPEED at most."""
    from mde_core.geometry import quat_to_matrix
    d = float(np.linalg.norm(np.asarray(position, float) - np.asarray(start_position, float)))
    r = quat_to_matrix(np.asarray(start_quaternion, float)).T @ quat_to_matrix(np.asarray(quaternion, float))
    angle = math.acos(max(-1.0, min(1.0, (np.trace(r) - 1.0) / 2.0)))
    return max(0.5, d / max(speed, 1e-3), angle / TOOL_ANGULAR_SPEED)


class ArmBackend(abc.ABC):
    """What the bridge node needs from an arm."""
    emulated: bool = False

    @abc.abstractmethod
    def execute(self, call: SkillCall, *, feedback: Feedback | None = None,
                should_cancel: ShouldCancel | None = None, state: WorldState | None = None) -> SkillResult:
        """Run a skill. `state` is the world as perceived (the real arm needs it to check targets
        and preconditions; the emulation uses its own true state)."""

    @abc.abstractmethod
    def state(self) -> WorldState:
        """What the arm itself knows: grasp frame, gripper width (and, emulated, the objects)."""

    @abc.abstractmethod
    def joint_state(self) -> tuple[list[str], np.ndarray, np.ndarray]:
        ...

    def state_and_joint_state(self) -> tuple[WorldState, tuple[list[str], np.ndarray, np.ndarray]]:
        """state() and joint_state(), of one instant where the backend can read both at once."""
        return self.state(), self.joint_state()

    def move_tool(self, position, quaternion, *, speed: float = TOOL_SPEED, feedback: ToolFeedback | None = None,
                  should_cancel: ShouldCancel | None = None) -> ToolMove:
        """The grasp frame to (position, quaternion w x y z) in world along a straight line, the
        hand empty (tool_move_problem): for calibration. Never raises for the arm's own errors."""
        t0 = time.time()
        try:
            state = self.state()
        except Exception as exc:
            nowhere = WorldState(np.zeros(3), np.array([1.0, 0.0, 0.0, 0.0]), 0.0, [])
            return ToolMove(False, f'move_tool: the arm does not answer ({exc})', nowhere, outcome='refused')
        why = tool_move_problem(position, quaternion, state, held=self._holds(state)) or self._tool_refusal(position, quaternion)
        if why:
            return ToolMove(False, why, state, outcome='refused')
        try:
            done = self._move_tool(np.asarray(position, float), np.asarray(quaternion, float), float(speed or TOOL_SPEED),
                                   feedback, should_cancel)
        except ToolMoveCanceled:
            return ToolMove(False, 'move_tool canceled: the arm holds where it is', self._state_or_none(state),
                            time.time() - t0, outcome='canceled')
        except ToolMoveRefused as exc:
            return ToolMove(False, str(exc), self._state_or_none(state), time.time() - t0, outcome='refused')
        except ToolMoveUnreached as exc:
            return ToolMove(False, str(exc), self._state_or_none(state), time.time() - t0, outcome='unreached')
        except Exception as exc:   # the arm's own error: a fault, reported
            return ToolMove(False, f'move_tool failed: {exc}', self._state_or_none(state), time.time() - t0, outcome='fault')
        final = self._state_or_none(state)
        if not done:
            off = float(np.linalg.norm(final.ee_position - np.asarray(position, float))) * 1e3
            return ToolMove(False, f'move_tool: the arm ended {off:.0f} mm from the pose without an error (a joint limit '
                                   'or the controller\'s own reach on the way): unreached', final, time.time() - t0,
                            outcome='unreached')
        return ToolMove(True, 'move_tool completed', final, time.time() - t0)

    def _holds(self, state: WorldState) -> bool:
        """Whether a rod is between the fingers (beyond the width: what the backend knows)."""
        return False

    def _tool_refusal(self, position, quaternion) -> str:
        """'' or a backend's own reason to refuse the pose (its virtual walls, its reach)."""
        return ''

    def _move_tool(self, position: np.ndarray, quaternion: np.ndarray, speed: float, feedback: ToolFeedback | None,
                   should_cancel: ShouldCancel | None) -> bool:
        """Run the tool move; True when the arm rests at the pose. Raise ToolMoveCanceled on a
        cancel (the arm stopped), ToolMoveRefused where nothing moved."""
        raise ToolMoveRefused(f'move_tool: the {type(self).__name__} cannot move the tool to a pose')

    def _state_or_none(self, fallback: WorldState) -> WorldState:
        try:
            return self.state()
        except Exception:
            return fallback

    # emulation only
    def reset(self, task: str, seed: int) -> WorldState:
        raise NotImplementedError(f'{type(self).__name__} cannot reset the scene: only the emulation can')

    def settle(self, duration_s: float, *, still_speed: float | None = None) -> WorldState:
        raise NotImplementedError(f'{type(self).__name__} cannot run the world on: only the emulation can')

    def render(self, camera: str) -> tuple[np.ndarray, np.ndarray]:
        raise NotImplementedError(f'{type(self).__name__} has no simulated cameras')

    def camera_model(self, camera: str) -> CameraModel:
        raise NotImplementedError(f'{type(self).__name__} has no simulated cameras')

    def capture(self, cameras) -> tuple[WorldState, dict[str, tuple[np.ndarray, np.ndarray, CameraModel]]]:
        """The state and each camera's (rgb, depth, camera model), all of one instant."""
        raise NotImplementedError(f'{type(self).__name__} has no simulated cameras')

    def close_renderers(self) -> None:  # noqa: B027 - a no-op by default: only the emulation renders
        """Release the calling thread's rendering resources (emulation only)."""

    def set_disturbance(self, name: str) -> None:
        """Make the world differ from any plan from the next reset on (emulation only)."""
        raise ValueError(f'{type(self).__name__} is a real arm: disturbances exist only in the emulation')

    def set_real_time_factor(self, factor: float) -> None:
        """Pace the simulation at `factor` x real time from now on, 0: as fast as it runs (emulation only)."""
        raise ValueError(f'{type(self).__name__} is a real arm: it moves in real time')


class ToolMoveCanceled(Exception):
    """A tool move stopped by a cancel: the arm holds where it is."""


class ToolMoveRefused(Exception):
    """A tool move the backend refused before the arm moved."""


class ToolMoveUnreached(Exception):
    """A tool move that ended short of its pose without an error of the arm's (its planner found
    no way there): the arm holds where it stopped and takes the next move."""
