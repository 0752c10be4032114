"""Result types shared by every arm backend (no MuJoCo, no ROS)."""
from __future__ import annotations

from dataclasses import dataclass

from mde_core.camera import CameraModel  # noqa: F401  (re-exported: the backends' camera type)
from mde_core.world import WorldState


@dataclass
class SkillResult:
    success: bool           # the skill's controller ran all its phases (not: the world did what a model said)
    message: str
    final_state: WorldState
    duration_s: float       # emulation: simulated seconds; hardware: wall seconds
    canceled: bool = False
    # '' when nothing went wrong; 'missed': a pick's fingers closed on nothing; 'lost': the rod
    # that should stay held left the fingers (the message says when); 'fault': the arm stopped
    # itself (a real arm's reflex or another error it raised). All come with success False.
    outcome: str = ''
