"""phi(s, a): the MDEs' features, local to what each skill acts on, vectorised over a batch.

The authors' xy distances ee-rod and rod-rod, plus where along the rod a grasp is, where a drop
lands relative to the container, where a pull grips relative to the handle. `FEATURES` names each
skill's columns (artifacts store the list and refuse to load where it differs). `features` reads
world states, `features_batch` a packed batch (mde_core.batch) with the same rows. `FeatureCache`
gives both with each (state, call) pair featurised once (keyed by the numbers the features read):
what DeviationEstimator uses, so a search that asks another model about the same actions, in
process or through the MDE service, does not featurise them again. Every row is the one the
implementation before issue 41 computed, bit for bit (tests/mde/test_mde_features_fast.py against
tests/mde/reference_features.py). Plain Python (numpy only).
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from mde_core.batch import CallBatch, StateBatch
from mde_core.geometry import axes_of, wrap_half_turn, yaws_of
from mde_core.tasks import Task, load_task
from mde_core.world import DRAWER, ObjectState, SkillCall, WorldState

from .errors import MdeError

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
    axes: np.ndarray        # (S, 2, 3) the rods' x axes (geometry.axes_of of rod_quat)


_UNIT = np.array([1.0, 0.0, 0.0, 0.0])
_ZERO3 = np.zeros(3)


# the numbers of a state the features read, one row of ROW_WIDTH: ee position (0:3), ee quaternion
# (3:7), gripper width (7), drawer opening (8), then rod_0 and rod_1 (9:17, 17:25), each its position,
# quaternion and length (a rod the state lacks: at the origin, unit quaternion, length 0)
ROW_WIDTH = 25
_NO_ROD = (0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0)


def _state_rows(states: Sequence[WorldState]) -> np.ndarray:
    """(S, ROW_WIDTH) rows of world states: one flat list of numbers, one np.array."""
    flat: list[float] = []
    for s in states:
        found: list[ObjectState | None] = [None, None]
        opening = 0.0
        for o in s.objects:
            if o.name == 'rod_0':
                found[0] = o
            elif o.name == 'rod_1':
                found[1] = o
            elif o.kind == DRAWER:
                opening = o.joint_position
        flat += s.ee_position.tolist()
        flat += s.ee_quaternion.tolist()
        flat.append(s.gripper_width)
        flat.append(opening)
        for rod in found:
            if rod is None:
                flat += _NO_ROD
            else:
                flat += rod.position.tolist()
                flat += rod.quaternion.tolist()
                flat.append(rod.size[0])
    return np.array(flat, dtype=float).reshape(len(states), ROW_WIDTH)


def _state_rows_batch(batch: StateBatch) -> np.ndarray:
    """_state_rows of a packed batch (mde_core.batch), read straight from its rows: one row per call,
    no WorldState built."""
    S = len(batch)
    rows = np.zeros((S, ROW_WIDTH))
    rows[:, 0:3], rows[:, 3:7], rows[:, 7] = batch.ee_pos, batch.ee_quat, batch.width
    rows[:, 9:] = np.tile(_NO_ROD, 2)
    for k, (name, kind) in enumerate(zip(batch.names, batch.kinds)):
        if name in ('rod_0', 'rod_1'):
            j = 9 if name == 'rod_0' else 17
            rows[:, j:j + 3], rows[:, j + 3:j + 7], rows[:, j + 7] = batch.pos(k), batch.quat(k), batch.size(k)[:, 0]
        elif kind == DRAWER:
            rows[:, 8] = batch.joint(k)
    return rows


def _state_arrays(rows: np.ndarray, task: Task) -> _StateArrays:
    """The arrays the features compute on, from state rows (_state_rows)."""
    rods = rows[:, 9:].reshape(len(rows), 2, 8)
    return _with_container(rows[:, 0:3], rows[:, 3:7], rows[:, 7], np.ascontiguousarray(rods[:, :, 0:3]),
                           np.ascontiguousarray(rods[:, :, 3:7]), np.ascontiguousarray(rods[:, :, 7]),
                           rows[:, 8].copy(), task)


# per task: the container's and the handle's positions with the drawer closed (Task is immutable once
# loaded; the task object is kept beside its numbers, so that its id is never another task's)
_TASK_PLACES: dict[int, tuple[Task, np.ndarray, np.ndarray]] = {}


def _task_places(task: Task) -> tuple[np.ndarray, np.ndarray]:
    hit = _TASK_PLACES.get(id(task))
    if hit is None or hit[0] is not task:
        if task.drawer is not None:
            container = np.array(task.drawer_tray_center(0.0), dtype=float)
            container[2] = task.drawer['chest_size'][2]
            handle = np.array(task.drawer_handle_position(0.0), dtype=float)
        else:
            b = task.box
            assert b is not None   # load_task: a task without a drawer has a box
            container = np.array([b['center'][0], b['center'][1], b['size'][2]], dtype=float)
            handle = np.zeros(3)
        if len(_TASK_PLACES) > 64:
            _TASK_PLACES.clear()
        hit = _TASK_PLACES[id(task)] = (task, container, handle)
    return hit[1], hit[2]


def _with_container(ee, eq, width, rod_pos, rod_quat, rod_len, opening, task: Task) -> _StateArrays:
    S = len(ee)
    container0, handle0 = _task_places(task)
    container = np.tile(container0, (S, 1))
    if task.drawer is not None:
        container[:, 1] += opening
        handle = np.tile(handle0, (S, 1))
        handle[:, 1] += opening
    else:
        handle = np.zeros((S, 3))
    return _StateArrays(ee, yaws_of(eq), width, rod_pos, rod_quat, rod_len, container, opening, handle,
                        axes_of(rod_quat))


def _xy(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    # np.linalg.norm over the last axis of 2 numbers is sqrt(dx * dx + dy * dy): the same numbers,
    # without its checks and copies
    dx = a[..., 0] - b[..., 0]
    dy = a[..., 1] - b[..., 1]
    return np.sqrt(dx * dx + dy * dy)


def _columns(cols: list) -> np.ndarray:
    n = len(cols[0])
    out = np.empty((n, len(cols)))
    for j, c in enumerate(cols):
        out[:, j] = c
    return out


def _skill_features(skill: str, st: _StateArrays, si: np.ndarray, params: np.ndarray, target: np.ndarray) -> np.ndarray:
    """Feature rows (n, len(FEATURES[skill])) for pairs of one skill: state rows `si`, parameter
    rows `params` (n, 5), target rod index (pick) `target`."""
    n = len(si)
    ee = st.ee[si]
    rods = st.rod_pos[si]                       # (n, 2, 3)
    axes = st.axes[si]                          # (n, 2, 3)
    lens = st.rod_len[si]
    ar = np.arange(n)
    if skill == 'pick':
        t, o = target, 1 - target
        rod, other, axis, length = rods[ar, t], rods[ar, o], axes[ar, t], lens[ar, t]
        g = params[:, :3]
        ax, ay = axis[:, 0], axis[:, 1]
        axy = axis[:, :2] / np.maximum(np.sqrt(ax * ax + ay * ay), 1e-9)[:, None]
        rel = g[:, :2] - rod[:, :2]
        along = np.einsum('ij,ij->i', rel, axy)   # einsum's own order of the sum: keep it
        lateral = np.abs(rel[:, 0] * axy[:, 1] - rel[:, 1] * axy[:, 0])
        half = np.maximum(length / 2.0, 1e-6)
        yaw_err = np.abs(wrap_half_turn(params[:, 3] - np.arctan2(ay, ax)))
        c = st.container[si]
        abs_along = np.abs(along)
        cols = [_xy(ee, rod), _xy(ee, other), _xy(rod, other), abs_along / half, half - abs_along, lateral,
                yaw_err, g[:, 2] - rod[:, 2], np.abs(axis[:, 2]), _xy(g, other), length,
                g[:, 0] - c[:, 0], g[:, 1] - c[:, 1], st.width[si]]
    elif skill == 'lift_and_drop':
        # the held rod: the one nearest the grasp frame
        d = rods - ee[:, None, :]
        dist = np.sqrt((d * d).sum(axis=2))
        h = np.argmin(dist, axis=1)
        o = 1 - h
        rod, other, axis, length = rods[ar, h], rods[ar, o], axes[ar, h], lens[ar, h]
        rel = ee - rod
        along = np.einsum('ij,ij->i', rel, axis)   # einsum's own order of the sum: keep it
        perp = rel - along[:, None] * axis
        lateral = np.sqrt((perp * perp).sum(axis=1))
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
    return _columns(cols)


_SKILL_CODE = {name: k for k, name in enumerate(SKILL_NAMES)}
_N_PARAMS = {'pick': 4, 'lift_and_drop': 4, 'open_drawer': 5}


@dataclass
class _Pairs:
    """A batch read and checked: its distinct states' rows, each pair's state row, skill code, target
    rod index (1: rod_1) and parameters (n, 5), zero-padded."""
    rows: np.ndarray
    si: np.ndarray
    codes: np.ndarray
    target: np.ndarray
    params: np.ndarray


def _read(states: Sequence[WorldState], calls: Sequence[SkillCall]) -> _Pairs:
    n = len(calls)
    if len(states) != n:
        raise MdeError(f'{len(states)} states but {n} skill calls: the lists must have the same length')
    first_state = states[0]
    if all(s is first_state for s in states):
        # a planner's expansion: one state object for every call
        si = np.zeros(n, dtype=np.int64)
        distinct = [first_state]
    else:
        # the batch's distinct state objects, found without a Python loop per pair
        ids = np.fromiter(map(id, states), dtype=np.int64, count=n)
        _, first, si = np.unique(ids, return_index=True, return_inverse=True)
        distinct = [states[i] for i in first.tolist()]
    skills = [c.skill for c in calls]
    codes = np.fromiter((_SKILL_CODE.get(c, -1) for c in skills), dtype=np.int64, count=n)
    if (codes < 0).any():
        bad = skills[int(np.argmax(codes < 0))]
        raise MdeError(f'unknown skill {bad!r}: expected one of {", ".join(SKILL_NAMES)}')
    target = np.fromiter((c.target == 'rod_1' for c in calls), dtype=bool, count=n).astype(np.int64)
    params = np.zeros((n, 5))
    for k, skill in enumerate(SKILL_NAMES):
        ix = np.flatnonzero(codes == k)
        if not len(ix):
            continue
        plist = [calls[i].params for i in ix.tolist()]
        want = _N_PARAMS[skill]
        if any(len(p) != want for p in plist):
            raise MdeError(f'{skill} takes {want} params; some calls of this batch have another count')
        params[ix, :want] = np.concatenate(plist).reshape(len(ix), want)
    return _Pairs(_state_rows(distinct), si.astype(np.int64, copy=False), codes, target, params)


def _read_batch(states: StateBatch, calls: CallBatch) -> _Pairs:
    n = len(calls)
    if len(states) != n:
        raise MdeError(f'{len(states)} states but {n} skill calls: the batch must have one state per call')
    codes = np.fromiter((_SKILL_CODE.get(c, -1) for c in calls.skills), dtype=np.int64, count=n)
    if (codes < 0).any():
        raise MdeError(f'unknown skill {calls.skills[int(np.argmax(codes < 0))]!r}: expected one of {", ".join(SKILL_NAMES)}')
    target = np.fromiter((t == 'rod_1' for t in calls.targets), dtype=bool, count=n).astype(np.int64)
    counts = calls.n_params
    for k, skill in enumerate(SKILL_NAMES):
        ix = np.flatnonzero(codes == k)
        if len(ix) and (counts[ix] != _N_PARAMS[skill]).any():
            raise MdeError(f'{skill} takes {_N_PARAMS[skill]} params; some calls of this batch have another count')
    params = np.where(np.arange(calls.params.shape[1]) < counts[:, None], calls.params, 0.0)
    return _Pairs(_state_rows_batch(states), np.arange(n), codes, target, params)


def _compute(pairs: _Pairs, task: Task, which: np.ndarray | None = None) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """The feature rows of the pairs `which` (all: None), per skill, as features() returns them."""
    st = _state_arrays(pairs.rows, task)
    codes = pairs.codes if which is None else pairs.codes[which]
    out = {}
    for k, skill in enumerate(SKILL_NAMES):
        ix = np.flatnonzero(codes == k)
        if not len(ix):
            continue
        j = ix if which is None else which[ix]
        out[skill] = (ix, _skill_features(skill, st, pairs.si[j], pairs.params[j], pairs.target[j]))
    return out


def features(states: Sequence[WorldState], calls: Sequence[SkillCall], task: Task | str) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """phi(s, a) per skill: {skill: (indices into the batch, feature rows)}. A state object shared
    by several calls (what a planner's expansion sends) is read once."""
    task = load_task(task) if isinstance(task, str) else task
    if len(calls) == 0:
        if len(states):
            raise MdeError(f'{len(states)} states but 0 skill calls: the lists must have the same length')
        return {}
    return _compute(_read(states, calls), task)


def features_batch(states: StateBatch, calls: CallBatch, task: Task | str) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """features() of a packed batch, read from its arrays (what the MDE service gets from the
    planner): the same rows as features() of the same states and calls."""
    task = load_task(task) if isinstance(task, str) else task
    if len(calls) == 0:
        if len(states):
            raise MdeError(f'{len(states)} states but 0 skill calls: the batch must have one state per call')
        return {}
    return _compute(_read_batch(states, calls), task)


class FeatureCache:
    """features() and features_batch() that featurise a (state, call) pair once: a pair met again
    (the same numbers: what a search asks of another model, or of another queue, for an action
    it has featurised before) takes its row from here. Keyed by content (the numbers the features
    read, the skill, the target rod, the parameters, the task), never by identity, so a state
    changed in place is a new key. The rows are those features() computes, bit for bit (each row is
    computed on its own numbers alone). Batches above `max_batch` pairs bypass it (training-size
    batches gain nothing); it forgets everything past `max_pairs`."""

    def __init__(self, *, max_pairs: int = 20000, max_batch: int = 256) -> None:
        self.max_pairs, self.max_batch = max_pairs, max_batch
        self._rows: dict[tuple, tuple[int, np.ndarray]] = {}
        self.hits = self.misses = 0

    def features(self, states: Sequence[WorldState], calls: Sequence[SkillCall],
                 task: Task | str) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        task = load_task(task) if isinstance(task, str) else task
        if len(calls) == 0 or len(calls) > self.max_batch:
            return features(states, calls, task)
        return self._cached(_read(states, calls), task)

    def features_batch(self, states: StateBatch, calls: CallBatch, task: Task | str) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        task = load_task(task) if isinstance(task, str) else task
        if len(calls) == 0 or len(calls) > self.max_batch:
            return features_batch(states, calls, task)
        return self._cached(_read_batch(states, calls), task)

    def _cached(self, pairs: _Pairs, task: Task) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        n = len(pairs.codes)
        state_keys = [r.tobytes() for r in pairs.rows]
        codes, target = pairs.codes.tolist(), pairs.target.tolist()
        keys = [(task.name, id(task), state_keys[j], codes[i], target[i], pairs.params[i].tobytes())
                for i, j in enumerate(pairs.si.tolist())]
        got: list[Any] = [self._rows.get(k, (0, None))[1] for k in keys]   # a row, or None: not cached
        missing = np.array([i for i in range(n) if got[i] is None], dtype=np.int64)
        self.misses += len(missing)
        self.hits += n - len(missing)
        if len(missing):
            if len(self._rows) + len(missing) > self.max_pairs:
                self._rows.clear()
            for skill, (ix, x) in _compute(pairs, task, missing).items():
                for i, row in zip(missing[ix].tolist(), x):
                    got[i] = row
                    self._rows[keys[i]] = (_SKILL_CODE[skill], row)
        out = {}
        for k, skill in enumerate(SKILL_NAMES):
            ix = np.flatnonzero(pairs.codes == k)
            if len(ix):
                out[skill] = (ix, np.stack([got[i] for i in ix.tolist()]))
        return out
