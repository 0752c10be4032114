"""What the bridge node needs from an arm: the ArmBackend interface, whatever drives the arm (the
emulation, frankapy, franky). Plain Python, no ROS."""
from __future__ import annotations

import abc
from collections.abc import Callable

import numpy as np
from mde_core.camera import CameraModel
from mde_core.skills import SkillResult
from mde_core.world import SkillCall, WorldState

Feedback = Callable[[str, float], None]
ShouldCancel = Callable[[], bool]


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
