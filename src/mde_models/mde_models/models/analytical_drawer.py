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

Vectorised: a batch is predicted with array operations (models/vector.py). The scalar
implementation it replaced (analytical_scalar.py) predicts batches below `scalar_below` and is the
reference the tests compare with.
"""
from __future__ import annotations

import numpy as np
from mde_core.batch import CallBatch, StateBatch
from mde_core.geometry import wrap_half_turn
from mde_core.tasks import Task
from mde_core.world import SkillCall

from . import vector as V
from .analytical_scalar import ScalarDrawer
from .base import TransitionModel


class AnalyticalDrawer(TransitionModel):
    name = 'analytical_drawer'

    def __init__(self, **options) -> None:
        super().__init__(**options)
        self._scalar = ScalarDrawer(self.options)

    def _predict_valid(self, state, call, task: Task):
        return self._scalar._predict_valid(state, call, task)

    def _predict_rows(self, states: StateBatch, calls: CallBatch, task: Task) -> np.ndarray:
        out = states.rows.copy()
        nxt = StateBatch(out, states.names, states.kinds)
        code = V.skill_codes(calls)
        target = V.target_indices(states, calls)
        ee_pos, ee_quat, width = V.commanded_end(states, calls, code, target, task)
        pull = np.flatnonzero(code == V.OPEN)
        if pull.size and task.drawer is not None:
            k = target[pull]
            block = nxt.objects
            joint = block[pull, k, 10]
            p = calls.params[pull]
            # Fingers not at the handle close on nothing: the pull leaves the drawer where it was.
            at = self.at_handle_rows(p, joint, task)
            lo, hi = (float(v) for v in task.drawer['slide'])
            opening = np.where(at, np.minimum(hi, np.maximum(lo, joint + (p[:, 4] - p[:, 1]))), joint)
            # the drawer slides along world +y: its pose moves by as much as its joint
            block[pull, k, 1] = block[pull, k, 1] + (opening - joint)
            block[pull, k, 10] = opening
        V.release(nxt, np.flatnonzero(code == V.DROP))
        out[:, 1:4], out[:, 4:8], out[:, 8] = ee_pos, ee_quat, width
        return out

    def at_handle_rows(self, params: np.ndarray, opening: np.ndarray, task: Task) -> np.ndarray:
        """at_handle over a batch: params (N, 5), openings (N,)."""
        d = task.drawer
        assert d is not None   # a drawer task's question (its callers check; drawer_handle_position asserts it too)
        # the handle moves with the opening along +y: linear in it (Task.drawer_handle_position)
        h0 = task.drawer_handle_position(0.0)
        dh = task.drawer_handle_position(1.0) - h0
        handle = h0 + opening[:, None] * dh
        x, start_y, z, yaw = params[:, 0], params[:, 1], params[:, 2], params[:, 3]
        return ((np.abs(x - handle[:, 0]) <= d['handle_size'][0] / 2.0)
                & (np.abs(start_y - handle[:, 1]) <= self.options['handle_tolerance_y'])
                & (np.abs(z - handle[:, 2]) <= self.options['handle_tolerance_z'])
                # the bar lies along x, so the grasp frame's x must lie along it too (mod pi)
                & (np.abs(wrap_half_turn(yaw)) <= self.options['handle_tolerance_yaw'] + 1e-12)
                & np.isfinite(opening))

    def at_handle(self, call: SkillCall, opening: float, task: Task) -> bool:
        """Whether an open_drawer call's grasp closes on the handle at this opening."""
        return self._scalar.at_handle(call, opening, task)
