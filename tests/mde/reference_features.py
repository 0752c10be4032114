"""The MDE features as they were computed before the fast path (commit c5636ca of
src/mde_estimators/mde_estimators/features.py, kept verbatim below this note but for its docstring): the reference that
tests/mde/test_mde_features_fast.py holds the shipped implementation to, number for number.
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from mde_core.batch import CallBatch, StateBatch
from mde_core.geometry import axes_of, wrap_half_turn, yaws_of
from mde_core.tasks import Task, load_task
from mde_core.world import DRAWER, ObjectState, SkillCall, WorldState
from mde_estimators.errors import MdeError

SKILL_NAMES = ('pick', 'lift_and_drop', 'open_drawer')

FEATURES: dict[str, tuple[str, ...]] = {
    'pick': ('xy_ee_rod', 'xy_ee_other', 'xy_rod_other', 'grasp_along_frac', 'grasp_from_end',
             'grasp_lateral', 'grasp_yaw_err', 'grasp_dz', 'rod_tilt', 'xy_grasp_other', 'rod_length',
             'grasp_dx_container', 'grasp_dy_container', 'gripper_width'),
    'lift_and_drop': ('xy_ee_rod', 'xy_ee_other', 'xy_rod_other', 'held_along_frac', 'held_lateral',
                      'held_dz', 'rod_tilt', 'drop_dx', 'drop_dy', 'drop_dz', 'drop_rod_yaw', 'xy_drop_other',
                      'other_dx', 'other_dy', 'drawer_opening', 'rod_length', 'gripper_width', 'xy_ee_drop'),
    'open_drawer': ('pull_dx', 'pull_dy', 'pull_dz', 'pull_yaw', 'pull_length', 'drawer_opening', 'xy_ee_handle',
                    'rod0_dx', 'rod0_dy', 'rod0_z', 'rod1_dx', 'rod1_dy', 'rod1_z', 'gripper_width'),
}


@dataclass
class _StateArrays:
    """The numbers of a batch's distinct states, one row per state."""
    ee: np.ndarray          # (S, 3)
    ee_yaw: np.ndarray      # (S,)
    width: np.ndarray       # (S,)
    rod_pos: np.ndarray     # (S, 2, 3)  rod_0, rod_1
    rod_quat: np.ndarray    # (S, 2, 4)
    rod_len: np.ndarray     # (S, 2)
    container: np.ndarray   # (S, 3)  centre of the container's top opening (box) or tray (drawer)
    opening: np.ndarray     # (S,)    drawer joint position (0 without a drawer)
    handle: np.ndarray      # (S, 3)


def _state_arrays(states: Sequence[WorldState], task: Task) -> _StateArrays:
    S = len(states)
    # np.concatenate of many small arrays is several times faster than np.array of a list of them
    ee = np.concatenate([s.ee_position for s in states]).reshape(S, 3)
    eq = np.concatenate([s.ee_quaternion for s in states]).reshape(S, 4)
    width = np.fromiter((s.gripper_width for s in states), dtype=float, count=S)
    unit = np.array([1.0, 0.0, 0.0, 0.0])
    zero3 = np.zeros(3)
    pos: list[list] = [[], []]
    quat: list[list] = [[], []]
    length: list[list] = [[], []]
    opening = np.zeros(S)
    for i, s in enumerate(states):
        found: list[ObjectState | None] = [None, None]
        for o in s.objects:
            if o.name == 'rod_0':
                found[0] = o
            elif o.name == 'rod_1':
                found[1] = o
            elif o.kind == DRAWER:
                opening[i] = o.joint_position
        for k in (0, 1):
            rod = found[k]
            pos[k].append(zero3 if rod is None else rod.position)
            quat[k].append(unit if rod is None else rod.quaternion)
            length[k].append(0.0 if rod is None else rod.size[0])
    rod_pos = np.stack([np.concatenate(pos[0]).reshape(S, 3), np.concatenate(pos[1]).reshape(S, 3)], axis=1)
    rod_quat = np.stack([np.concatenate(quat[0]).reshape(S, 4), np.concatenate(quat[1]).reshape(S, 4)], axis=1)
    rod_len = np.stack([np.array(length[0], dtype=float), np.array(length[1], dtype=float)], axis=1)
    return _with_container(ee, eq, width, rod_pos, rod_quat, rod_len, opening, task)


def _state_arrays_batch(batch: StateBatch, task: Task) -> _StateArrays:
    """_state_arrays of a packed batch (mde_core.batch), read straight from its rows: one row per call,
    no WorldState built."""
    S = len(batch)
    rod_pos, rod_len = np.zeros((S, 2, 3)), np.zeros((S, 2))
    rod_quat = np.tile([1.0, 0.0, 0.0, 0.0], (S, 2, 1))
    opening = np.zeros(S)
    for k, (name, kind) in enumerate(zip(batch.names, batch.kinds)):
        if name in ('rod_0', 'rod_1'):
            j = 0 if name == 'rod_0' else 1
            rod_pos[:, j], rod_quat[:, j], rod_len[:, j] = batch.pos(k), batch.quat(k), batch.size(k)[:, 0]
        elif kind == DRAWER:
            opening = batch.joint(k).copy()
    return _with_container(batch.ee_pos, batch.ee_quat, batch.width, rod_pos, rod_quat, rod_len, opening, task)


def _with_container(ee, eq, width, rod_pos, rod_quat, rod_len, opening, task: Task) -> _StateArrays:
    S = len(ee)
    if task.drawer is not None:
        d = task.drawer
        container = np.tile(task.drawer_tray_center(0.0), (S, 1))
        container[:, 1] += opening
        container[:, 2] = d['chest_size'][2]
        handle = np.tile(task.drawer_handle_position(0.0), (S, 1))
        handle[:, 1] += opening
    else:
        b = task.box
        assert b is not None   # load_task: a task without a drawer has a box
        container = np.tile([b['center'][0], b['center'][1], b['size'][2]], (S, 1)).astype(float)
        handle = np.zeros((S, 3))
    return _StateArrays(ee, yaws_of(eq), width, rod_pos, rod_quat, rod_len, container, opening, handle)


def _xy(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.linalg.norm(a[..., :2] - b[..., :2], axis=-1)


def _skill_features(skill: str, st: _StateArrays, si: np.ndarray, params: np.ndarray, target: np.ndarray) -> np.ndarray:
    """Feature rows (n, len(FEATURES[skill])) for pairs of one skill: state rows `si`, parameter
    rows `params` (n, 5), target rod index (pick) `target`."""
    n = len(si)
    ee = st.ee[si]
    rods = st.rod_pos[si]                       # (n, 2, 3)
    axes = axes_of(st.rod_quat[si])               # (n, 2, 3)
    lens = st.rod_len[si]
    ar = np.arange(n)
    if skill == 'pick':
        t, o = target, 1 - target
        rod, other, axis, length = rods[ar, t], rods[ar, o], axes[ar, t], lens[ar, t]
        g = params[:, :3]
        axy = axis[:, :2] / np.maximum(np.linalg.norm(axis[:, :2], axis=1, keepdims=True), 1e-9)
        rel = g[:, :2] - rod[:, :2]
        along = np.einsum('ij,ij->i', rel, axy)
        lateral = np.abs(rel[:, 0] * axy[:, 1] - rel[:, 1] * axy[:, 0])
        half = np.maximum(length / 2.0, 1e-6)
        yaw_err = np.abs(wrap_half_turn(params[:, 3] - np.arctan2(axis[:, 1], axis[:, 0])))
        c = st.container[si]
        cols = [_xy(ee, rod), _xy(ee, other), _xy(rod, other), np.abs(along) / half, half - np.abs(along), lateral,
                yaw_err, g[:, 2] - rod[:, 2], np.abs(axis[:, 2]), _xy(g, other), length,
                g[:, 0] - c[:, 0], g[:, 1] - c[:, 1], st.width[si]]
    elif skill == 'lift_and_drop':
        # the held rod: the one nearest the grasp frame
        dist = np.linalg.norm(rods - ee[:, None, :], axis=2)
        h = np.argmin(dist, axis=1)
        o = 1 - h
        rod, other, axis, length = rods[ar, h], rods[ar, o], axes[ar, h], lens[ar, h]
        rel = ee - rod
        along = np.einsum('ij,ij->i', rel, axis)
        lateral = np.linalg.norm(rel - along[:, None] * axis, axis=1)
        half = np.maximum(length / 2.0, 1e-6)
        p = params[:, :3]
        c = st.container[si]
        # the rod turns with the hand: its yaw after the drop, relative to the container's x axis
        rod_yaw = np.abs(wrap_half_turn(params[:, 3] + np.arctan2(axis[:, 1], axis[:, 0]) - st.ee_yaw[si]))
        cols = [_xy(ee, rod), _xy(ee, other), _xy(rod, other), np.abs(along) / half, lateral, ee[:, 2] - rod[:, 2],
                np.abs(axis[:, 2]), p[:, 0] - c[:, 0], p[:, 1] - c[:, 1], p[:, 2] - c[:, 2], rod_yaw, _xy(p, other),
                other[:, 0] - c[:, 0], other[:, 1] - c[:, 1], st.opening[si], length, st.width[si], _xy(ee, p)]
    elif skill == 'open_drawer':
        hd = st.handle[si]
        c = st.container[si]
        cols = [params[:, 0] - hd[:, 0], params[:, 1] - hd[:, 1], params[:, 2] - hd[:, 2],
                np.abs(wrap_half_turn(params[:, 3])), params[:, 4] - params[:, 1], st.opening[si], _xy(ee, hd),
                rods[:, 0, 0] - c[:, 0], rods[:, 0, 1] - c[:, 1], rods[:, 0, 2],
                rods[:, 1, 0] - c[:, 0], rods[:, 1, 1] - c[:, 1], rods[:, 1, 2], st.width[si]]
    else:
        raise MdeError(f'unknown skill {skill!r}: expected one of {", ".join(SKILL_NAMES)}')
    return np.stack(cols, axis=1)


_SKILL_CODE = {name: k for k, name in enumerate(SKILL_NAMES)}
_N_PARAMS = {'pick': 4, 'lift_and_drop': 4, 'open_drawer': 5}


def features(states: Sequence[WorldState], calls: Sequence[SkillCall], task: Task | str) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """phi(s, a) per skill: {skill: (indices into the batch, feature rows)}. A state object shared
    by several calls (what a planner's expansion sends) is read once."""
    n = len(calls)
    if len(states) != n:
        raise MdeError(f'{len(states)} states but {n} skill calls: the lists must have the same length')
    task = load_task(task) if isinstance(task, str) else task
    if n == 0:
        return {}
    # the batch's distinct state objects, found without a Python loop per pair
    ids = np.fromiter(map(id, states), dtype=np.int64, count=n)
    _, first, si = np.unique(ids, return_index=True, return_inverse=True)
    codes = np.fromiter((_SKILL_CODE.get(c.skill, -1) for c in calls), dtype=np.int64, count=n)
    if (codes < 0).any():
        bad = calls[int(np.argmax(codes < 0))].skill
        raise MdeError(f'unknown skill {bad!r}: expected one of {", ".join(SKILL_NAMES)}')
    target = np.fromiter((c.target == 'rod_1' for c in calls), dtype=bool, count=n).astype(np.int64)
    st = _state_arrays([states[i] for i in first.tolist()], task)
    out = {}
    for k, skill in enumerate(SKILL_NAMES):
        ix = np.flatnonzero(codes == k)
        if not len(ix):
            continue
        plist = [calls[i].params for i in ix.tolist()]
        want = _N_PARAMS[skill]
        if any(len(p) != want for p in plist):
            raise MdeError(f'{skill} takes {want} params; some calls of this batch have another count')
        params = np.concatenate(plist).reshape(len(ix), want)
        if params.shape[1] < 5:
            params = np.pad(params, ((0, 0), (0, 5 - params.shape[1])))
        out[skill] = (ix, _skill_features(skill, st, si[ix], params, target[ix]))
    return out


def features_batch(states: StateBatch, calls: CallBatch, task: Task | str) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """features() of a packed batch, read from its arrays (what the MDE service gets from the
    planner): the same rows as features() of the same states and calls."""
    n = len(calls)
    if len(states) != n:
        raise MdeError(f'{len(states)} states but {n} skill calls: the batch must have one state per call')
    task = load_task(task) if isinstance(task, str) else task
    if n == 0:
        return {}
    codes = np.fromiter((_SKILL_CODE.get(c, -1) for c in calls.skills), dtype=np.int64, count=n)
    if (codes < 0).any():
        raise MdeError(f'unknown skill {calls.skills[int(np.argmax(codes < 0))]!r}: expected one of {", ".join(SKILL_NAMES)}')
    target = np.fromiter((t == 'rod_1' for t in calls.targets), dtype=bool, count=n).astype(np.int64)
    counts = calls.n_params
    params = np.where(np.arange(calls.params.shape[1]) < counts[:, None], calls.params, 0.0)
    st = _state_arrays_batch(states, task)
    out = {}
    for k, skill in enumerate(SKILL_NAMES):
        ix = np.flatnonzero(codes == k)
        if not len(ix):
            continue
        if (counts[ix] != _N_PARAMS[skill]).any():
            raise MdeError(f'{skill} takes {_N_PARAMS[skill]} params; some calls of this batch have another count')
        out[skill] = (ix, _skill_features(skill, st, ix, params[ix], target[ix]))
    return out

