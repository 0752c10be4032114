"""Analytical (Pick & Place): kinematics of a rigid grasp and a straight fall.

pick           the grasped rod is rigidly attached at the grasp: the closing fingers centre it
               across the grasp frame (along the closing y axis), then it keeps its pose relative
               to the grasp frame while the end effector lifts to the transit height; the gripper
               width becomes the rod's width.
lift_and_drop  the held rod moves rigidly with the end effector to the release pose, then falls
               straight down, level and keeping its yaw, onto whatever is below its centre
               (table, box floor or wall top, chest top, drawer tray floor, rim or front, another
               rod); the fingers open to the release width.
open_drawer    not modelled: only the end effector and fingers move.

What it gets wrong by design (the paper's Figure 6a): a rod grasped off centre pivots or slips in
a real grasp, and a falling rod tips, bounces and slides; here neither happens.
"""
from __future__ import annotations

import math

import numpy as np

from ..tasks import Task
from ..world import DRAWER, ObjectState, SkillCall, WorldState, held_object, quat_from_yaw, yaw_of
from ..world import compose_pose, relative_pose, rod_offset
from .base import TransitionModel, commanded_end, heading_frame, released


class AnalyticalPickPlace(TransitionModel):
    name = 'analytical_pick_place'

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
