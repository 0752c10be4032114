"""The emulated Panda seen as the graph's perception sees it, in one process, without a graph.

`PerceivedWorld` wraps an EmulatedWorld: after a reset and after every skill (and at each of the
skill's phase changes, so that a held rod is tracked through the move as the node tracks it from
the cameras' stream) it renders both cameras through the world's sensor model, tells perception
each camera's pose from a calibration file (the hand camera's through the arm's own grasp-frame
pose of that instant), never the emulator's true poses, and returns the state perception makes of
the frames. What `./mde collect --direct` uses so that its transitions hold states as perceived,
as planner collections hold them; bench_perception.py tells perception its camera poses the same way.
"""
from __future__ import annotations

import pathlib
from typing import Any

ROOT = pathlib.Path(__file__).resolve().parents[1]
OVERHEAD, HAND = 'overhead_camera', 'hand_camera'
# the calibration of the emulated cell (cell_seed 0, sensor model d435) and the design poses, where
# the cameras sit without a sensor model's mounting error
CALIBRATION = ROOT / 'config' / 'calibration' / 'emulated.yaml'
NOMINAL = ROOT / 'config' / 'calibration' / 'nominal.yaml'


def calibration_for(sensor_model: str) -> pathlib.Path:
    """The calibration file the emulated cell's perception is told under a sensor model."""
    return NOMINAL if sensor_model == 'none' else CALIBRATION


def told(model: Any, calibration: Any, camera: str, state: Any) -> Any:
    """A camera model with the pose the calibration gives (intrinsics as the camera_info has them)."""
    from mde_perception.camera import CameraModel
    pos, rot = calibration.mount(camera).pose(state.ee_position, state.ee_quaternion)
    return CameraModel(model.width, model.height, model.fx, model.fy, model.cx, model.cy, pos, rot, name=camera)


class PerceivedWorld:
    """An EmulatedWorld and a perception pipeline: reset and execute return perceived states."""

    def __init__(self, world: Any, calibration_file: str | pathlib.Path | None = None) -> None:
        from mde_perception.calibration import Calibration
        self.world = world
        self.sensor_model = world.cameras.sensor_model
        self.calibration = Calibration.load(calibration_file or calibration_for(self.sensor_model))
        self.pipeline: Any = None
        self.problems: list[str] = []

    def look(self) -> Any:
        """The state perception makes of both cameras' frames of this instant."""
        from mde_perception import Frame
        truth, frames = self.world.capture([OVERHEAD, HAND])
        fr = {cam: Frame(rgb, depth, told(model, self.calibration, cam, truth), truth.stamp)
              for cam, (rgb, depth, model) in frames.items()}
        r = self.pipeline.update(fr[OVERHEAD], fr[HAND], truth.ee_position, truth.ee_quaternion,
                                 truth.gripper_width, truth.stamp)
        self.problems = list(r.problems)
        return r.state

    def reset(self, task: str, seed: int) -> Any:
        """A new scene; perception starts from nothing, as the node does after a reset."""
        from mde_perception import PerceptionPipeline
        self.world.reset(task, seed)
        self.pipeline = PerceptionPipeline(self.world.task)
        return self.look()

    def execute(self, call: Any) -> tuple[Any, Any]:
        """(skill result, perceived state after it); frames at each of the skill's phase changes."""
        last: list[Any] = [None]

        def feedback(phase: str, _progress: float) -> None:
            if phase != last[0]:
                last[0] = phase
                self.look()
        result = self.world.execute(call, feedback=feedback)
        return result, self.look()
