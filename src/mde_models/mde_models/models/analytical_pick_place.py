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

Vectorised: a batch is predicted with array operations (models/vector.py). The scalar
implementation it replaced (analytical_scalar.py) predicts batches below `scalar_below` and is the
reference the tests compare with.
"""
from __future__ import annotations

from collections import OrderedDict

import numpy as np
from mde_core.batch import CallBatch, StateBatch
from mde_core.geometry import axes_of, compose_poses, quats_from_yaw, relative_poses, rod_offsets, yaws_of
from mde_core.tasks import Task
from mde_core.world import DRAWER, ROD

from . import vector as V
from .analytical_scalar import ScalarPickPlace
from .base import TransitionModel


class AnalyticalPickPlace(TransitionModel):
    name = 'analytical_pick_place'

    def __init__(self, **options) -> None:
        super().__init__(**options)
        self._surfaces: OrderedDict = OrderedDict()   # (task, drawer opening) -> surface arrays
        self._scalar = ScalarPickPlace(self.options)

    def _predict_valid(self, state, call, task: Task):
        return self._scalar._predict_valid(state, call, task)

    def _predict_rows(self, states: StateBatch, calls: CallBatch, task: Task) -> np.ndarray:
        out = states.rows.copy()
        nxt = StateBatch(out, states.names, states.kinds)
        code = V.skill_codes(calls)
        target = V.target_indices(states, calls)
        ee_pos, ee_quat, width = V.commanded_end(states, calls, code, target, task)
        p = calls.params
        pick = np.flatnonzero(code == V.PICK)
        if pick.size:
            k = target[pick]
            obj = states.objects[pick]
            rod_pos, rod_quat = obj[np.arange(pick.size), k, 0:3], obj[np.arange(pick.size), k, 3:7]
            pos, quat = self._attached(rod_pos, rod_quat, p[pick], ee_pos[pick], ee_quat[pick])
            block = nxt.objects
            block[pick, k, 0:3] = pos
            block[pick, k, 3:7] = quat
        drop = np.flatnonzero(code == V.DROP)
        if drop.size:
            sub = V.take(states, drop)
            held = V.held_index(sub)   # >= 0: the skill precondition guarantees it
            obj = sub.objects
            j = np.arange(drop.size)
            h_pos, h_quat = obj[j, held, 0:3], obj[j, held, 3:7]
            rel = relative_poses(sub.ee_pos, quats_from_yaw(yaws_of(sub.ee_quat)), h_pos, h_quat)
            pos, quat = compose_poses(ee_pos[drop], quats_from_yaw(yaws_of(ee_quat[drop])), *rel)
            pos, quat = self._fall(sub, held, pos, quat, task)
            block = nxt.objects
            block[drop, held, 0:3] = pos
            block[drop, held, 3:7] = quat
            V.release(nxt, drop)
        out[:, 1:4], out[:, 4:8], out[:, 8] = ee_pos, ee_quat, width
        return out

    @staticmethod
    def _attached(rod_pos, rod_quat, params, ee_pos, ee_quat) -> tuple[np.ndarray, np.ndarray]:
        """The rods' poses once grasped and carried to the end pose of the pick."""
        grasp = params[:, :3]
        yaw = params[:, 3]
        closing = np.stack([-np.sin(yaw), np.cos(yaw), np.zeros_like(yaw)], axis=1)  # the grasp frame's y axis
        axis = axes_of(rod_quat)
        # Slide the rod along the closing direction until its axis passes through the grasp point
        # (seen from above): parallel jaws centre what they close on.
        rel = rod_pos - grasp
        cross = axis[:, 0] * closing[:, 1] - axis[:, 1] * closing[:, 0]
        slides = np.abs(cross) > 1e-6
        t = np.where(slides, -(axis[:, 0] * rel[:, 1] - axis[:, 1] * rel[:, 0]) / np.where(slides, cross, 1.0), 0.0)
        centred = rod_pos + t[:, None] * closing
        rel_pos, rel_quat = relative_poses(grasp, quats_from_yaw(yaw), centred, rod_quat)
        return compose_poses(ee_pos, quats_from_yaw(yaws_of(ee_quat)), rel_pos, rel_quat)

    def _fall(self, states: StateBatch, held: np.ndarray, pos: np.ndarray, quat: np.ndarray, task: Task
              ) -> tuple[np.ndarray, np.ndarray]:
        """Straight down from (pos, quat), level, onto the highest thing under each rod's centre."""
        n = len(states)
        j = np.arange(n)
        obj = states.objects
        half_h = obj[j, held, 9] / 2.0
        bottom = pos[:, 2] - half_h
        tol = float(self.options['support_tolerance'])
        d = states.index(DRAWER)
        opening = states.joint(d) if d >= 0 else np.zeros(n)
        top = self._support_top(task, pos[:, 0], pos[:, 1], bottom, opening, tol)
        for k, kind in enumerate(states.kinds):
            if kind != ROD:
                continue
            other = held != k
            along, lateral = rod_offsets(states.pos(k), states.quat(k), np.stack([pos[:, 0], pos[:, 1], np.zeros(n)], axis=1),
                                         planar=True)
            size = states.size(k)
            over = other & (np.abs(along) <= size[:, 0] / 2.0) & (lateral <= size[:, 1] / 2.0)
            other_top = states.pos(k)[:, 2] + size[:, 2] / 2.0
            top = np.where(over & (top < other_top) & (other_top <= bottom + tol), other_top, top)
        return np.stack([pos[:, 0], pos[:, 1], top + half_h], axis=1), quats_from_yaw(yaws_of(quat))

    def _support_top(self, task: Task, x, y, z, opening, tol) -> np.ndarray:
        """tasks.Task.support_below(...).top over a batch: the surfaces come from the task itself,
        once per distinct drawer opening (a planner's batch shares a few)."""
        top = np.zeros(len(x))
        for value in np.unique(opening):
            rows = opening == value
            x0, x1, y0, y1, tops = self._surface_arrays(task, float(value))
            # the scalar loop keeps the highest surface reached (a later one wins a tie, which
            # changes its name, not its top): the table's plane (0) or the highest hit
            hit = ((x0[:, None] <= x) & (x <= x1[:, None]) & (y0[:, None] <= y) & (y <= y1[:, None])
                   & (tops[:, None] <= z + tol))
            best = np.max(np.where(hit, tops[:, None], 0.0), axis=0)
            top = np.where(rows, np.maximum(best, 0.0), top)
        return top

    def _surface_arrays(self, task: Task, opening: float):
        key = (task.name, id(task), opening)
        hit = self._surfaces.get(key)
        if hit is None:
            surfaces = task.support_surfaces(opening)
            hit = tuple(np.array(v, dtype=float) for v in (
                [s.x[0] for s in surfaces], [s.x[1] for s in surfaces], [s.y[0] for s in surfaces],
                [s.y[1] for s in surfaces], [s.top for s in surfaces]))
            self._surfaces[key] = hit
            if len(self._surfaces) > 256:
                self._surfaces.popitem(last=False)
        return hit
