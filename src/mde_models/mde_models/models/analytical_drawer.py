"""Analytical (Drawer): a simplified articulation of the drawer, nothing else.

open_drawer    when the fingers are at the handle (the grasp point within the handle's length
               along x, start_y and z within tolerances of the handle's axis at the current
               opening, the fingers closing across the bar), the drawer front is taken as rigidly
               attached to the gripper: the opening grows by end_y - start_y, clamped to the slide
               range, and the drawer's pose moves with it. Otherwise the drawer stays.
pick,          only the end effector and fingers move.
lift_and_drop

What it gets wrong by design: rods never move, whatever the skill (a picked rod stays on the
table, a dropped one stays where it was, a rod lying in the drawer stays behind when the drawer
opens), and the gripper's pull is not limited by the drawer's slide friction or end stop.
"""
from __future__ import annotations

import math

from ..tasks import Task
from ..world import SkillCall, WorldState, wrap_half_turn
from .base import TransitionModel, commanded_end, released


class AnalyticalDrawer(TransitionModel):
    name = 'analytical_drawer'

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
        handle = task.drawer_handle_position(opening)
        x, start_y, z, yaw = (float(v) for v in call.params[:4])
        return (abs(x - handle[0]) <= d['handle_size'][0] / 2.0
                and abs(start_y - handle[1]) <= self.options['handle_tolerance_y']
                and abs(z - handle[2]) <= self.options['handle_tolerance_z']
                # the bar lies along x, so the grasp frame's x must lie along it too (mod pi)
                and abs(wrap_half_turn(yaw)) <= self.options['handle_tolerance_yaw'] + 1e-12
                and math.isfinite(opening))
