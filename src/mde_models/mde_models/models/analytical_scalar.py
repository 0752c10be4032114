"""The analytical models one state at a time (scalar numpy): the implementation the vectorised
models replaced, kept for batches too small to pay for the arrays' fixed cost (option
`scalar_below`) and as the reference the vectorised models are tested against
(tests/mde_models/test_vectorised.py). The physics of each model is described in its module.
"""
from __future__ import annotations

import math

import numpy as np
from mde_core.geometry import compose_pose, quat_from_yaw, relative_pose, rod_offset, wrap_half_turn, yaw_of
from mde_core.tasks import Task
from mde_core.world import DRAWER, ObjectState, SkillCall, WorldState, held_object

from .base import commanded_end, heading_frame, released

# --- Analytical (Pick & Place) -------------------------------------------------------------------

class ScalarPickPlace:
    def __init__(self, options):
        self.options = options

    def _predict_valid(self, state: WorldState, call: SkillCall, task: Task) -> WorldState:
        nxt = state.copy()
        ee_pos, ee_quat, width = commanded_end(state, call, task)
        if call.skill == 'pick':
            rod = nxt.object(call.target)
            rod.position, rod.quaternion = self._attached(state, call, ee_pos, ee_quat)
        elif call.skill == 'lift_and_drop':
            held = held_object(state)
            assert held is not None  # the skill precondition guarantees it
            rel = relative_pose(*heading_frame(state.ee_position, state.ee_quaternion), held.position, held.quaternion)
            pos, quat = compose_pose(*heading_frame(ee_pos, ee_quat), *rel)
            pos, quat = self._fall(nxt, held.name, pos, quat, task)
            rod = nxt.object(held.name)
            rod.position, rod.quaternion = pos, quat
            nxt.objects = released(nxt.objects)
        nxt.ee_position, nxt.ee_quaternion, nxt.gripper_width = ee_pos, ee_quat, width
        return nxt

    @staticmethod
    def _attached(state: WorldState, call: SkillCall, ee_pos: np.ndarray, ee_quat: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The rod's pose once grasped and carried to the end pose of the pick."""
        rod = state.object(call.target)
        grasp = np.array(call.params[:3])
        yaw = float(call.params[3])
        closing = np.array([-math.sin(yaw), math.cos(yaw), 0.0])  # the grasp frame's y axis
        axis = rod.axis
        # Slide the rod along the closing direction until its axis passes through the grasp point
        # (seen from above): parallel jaws centre what they close on.
        rel = rod.position - grasp
        cross_closing = axis[0] * closing[1] - axis[1] * closing[0]
        if abs(cross_closing) > 1e-6:
            t = -(axis[0] * rel[1] - axis[1] * rel[0]) / cross_closing
            centred = rod.position + t * closing
        else:
            centred = rod.position.copy()
        rel_pos, rel_quat = relative_pose(grasp, quat_from_yaw(yaw), centred, rod.quaternion)
        return compose_pose(*heading_frame(ee_pos, ee_quat), rel_pos, rel_quat)

    def _fall(self, state: WorldState, rod_name: str, pos: np.ndarray, quat: np.ndarray, task: Task) -> tuple[np.ndarray, np.ndarray]:
        """Straight down from (pos, quat), level, onto the highest thing under the rod's centre."""
        rod = state.object(rod_name)
        half_h = float(rod.size[2]) / 2.0
        bottom = float(pos[2]) - half_h
        tol = float(self.options['support_tolerance'])
        drawer = state.get(DRAWER)
        opening = drawer.joint_position if drawer is not None else 0.0
        top = task.support_below(float(pos[0]), float(pos[1]), bottom, opening, tolerance=tol).top
        for other in state.rods():
            if other.name != rod_name:
                other_top = _rod_top_under(other, float(pos[0]), float(pos[1]))
                if other_top is not None and top < other_top <= bottom + tol:
                    top = other_top
        yaw = yaw_of(quat)
        return np.array([pos[0], pos[1], top + half_h]), quat_from_yaw(yaw)


def _rod_top_under(rod: ObjectState, x: float, y: float) -> float | None:
    """Top of a (level) rod's footprint at (x, y), None if (x, y) is not over it."""
    along, lateral = rod_offset(rod.position, rod.quaternion, [x, y, 0.0], planar=True)
    if abs(along) <= rod.size[0] / 2.0 and lateral <= rod.size[1] / 2.0:
        return float(rod.position[2] + rod.size[2] / 2.0)
    return None


# --- Analytical (Drawer) ---------------------------------------------------------------------------

class ScalarDrawer:
    def __init__(self, options):
        self.options = options

    def _predict_valid(self, state: WorldState, call: SkillCall, task: Task) -> WorldState:
        nxt = state.copy()
        ee_pos, ee_quat, width = commanded_end(state, call, task)
        if call.skill == 'open_drawer' and task.drawer is not None:
            drawer = nxt.object(call.target)
            # Fingers not at the handle close on nothing: the pull leaves the drawer where it was.
            if self.at_handle(call, drawer.joint_position, task):
                lo, hi = (float(v) for v in task.drawer['slide'])
                opening = min(hi, max(lo, drawer.joint_position + float(call.params[4] - call.params[1])))
                # the drawer slides along world +y: its pose moves by as much as its joint
                drawer.position = drawer.position + [0.0, opening - drawer.joint_position, 0.0]
                drawer.joint_position = opening
        if call.skill == 'lift_and_drop':
            nxt.objects = released(nxt.objects)
        nxt.ee_position, nxt.ee_quaternion, nxt.gripper_width = ee_pos, ee_quat, width
        return nxt

    def at_handle(self, call: SkillCall, opening: float, task: Task) -> bool:
        """Whether an open_drawer call's grasp closes on the handle at this opening."""
        d = task.drawer
        assert d is not None   # a drawer task's question (its callers check; drawer_handle_position asserts it too)
        handle = task.drawer_handle_position(opening)
        x, start_y, z, yaw = (float(v) for v in call.params[:4])
        return (abs(x - handle[0]) <= d['handle_size'][0] / 2.0
                and abs(start_y - handle[1]) <= self.options['handle_tolerance_y']
                and abs(z - handle[2]) <= self.options['handle_tolerance_z']
                # the bar lies along x, so the grasp frame's x must lie along it too (mod pi)
                and abs(wrap_half_turn(yaw)) <= self.options['handle_tolerance_yaw'] + 1e-12
                and math.isfinite(opening))
