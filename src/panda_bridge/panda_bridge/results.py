"""Result types shared by every arm backend (no MuJoCo, no ROS)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mde_models.world import WorldState


@dataclass
class SkillResult:
    success: bool           # the skill's controller ran all its phases (not: the world did what a model said)
    message: str
    final_state: WorldState
    duration_s: float       # emulation: simulated seconds; hardware: wall seconds
    canceled: bool = False


@dataclass
class CameraModel:
    """Pinhole model (OpenCV axes: x right, y down, z forward); rotation maps camera to world."""
    name: str
    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    position: np.ndarray
    rotation: np.ndarray
