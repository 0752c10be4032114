"""Batch versions of the skills' checks (skills.py) and of the models' shared helpers (base.py): the
same formulas on (N, ...) arrays, so that a model predicts a whole batch with array operations. The
geometry on arrays (poses, quaternions, angles) is mde_core.geometry's.

Each function mirrors one scalar function, named in its docstring; the models' tests compare the
vectorised models with the scalar implementation they replaced (tests/mde_models/reference_analytical.py).
Quaternions (w, x, y, z), as in mde_core.geometry.
"""
from __future__ import annotations

import math

import numpy as np
from mde_core.batch import CallBatch, StateBatch
from mde_core.geometry import norms, quat_products, quats_from_yaw, rod_offsets, wrap_half_turn, yaws_of
from mde_core.skills import DROP_RELEASE_WIDTH, GRIPPER_OPEN, PICK_LATERAL_TOL, SKILLS
from mde_core.tasks import Task
from mde_core.world import ROD

SKILL_NAMES = tuple(SKILLS)
PICK, DROP, OPEN = (SKILL_NAMES.index(s) for s in ('pick', 'lift_and_drop', 'open_drawer'))
N_PARAMS = np.array([len(SKILLS[s].params) for s in SKILL_NAMES] + [-1])   # index -1: unknown skill


def turned_to(quat: np.ndarray, yaw: np.ndarray) -> np.ndarray:
    """models.base.turned_to."""
    q = quat_products(quats_from_yaw(yaw - yaws_of(quat)), quat)
    return q / norms(q)[..., None]


def held_index(states: StateBatch, *, lateral_tol: float = 0.025, width_margin: float = 0.012) -> np.ndarray:
    """world.held_object: the object index of the rod between the fingers, -1 where none.
    Kept on the batch (the check and the prediction both ask; a batch's rows are not changed)."""
    key = ('held', lateral_tol, width_margin)
    cache = states.__dict__.setdefault('_cache', {})
    if key not in cache:
        cache[key] = _held_index(states, lateral_tol, width_margin)
    return cache[key]


def take(states: StateBatch, idx: np.ndarray) -> StateBatch:
    """states.take(idx) with what is kept on the batch per row (held_index) taken along: the rows are
    the same, so their answers are."""
    sub = states.take(idx)
    cache = states.__dict__.get('_cache')
    if cache:
        sub.__dict__['_cache'] = {k: v[np.asarray(idx, dtype=int)] for k, v in cache.items()}
    return sub


def _held_index(states: StateBatch, lateral_tol: float, width_margin: float) -> np.ndarray:
    n = len(states)
    rods = [k for k, kind in enumerate(states.kinds) if kind == ROD]
    flagged = np.full(n, -1)
    geometric = np.full(n, -1)
    # walk the rods backwards so that the first one in the state's order wins, as in the scalar loop
    for k in reversed(rods):
        flagged = np.where(states.held(k), k, flagged)
        size = states.size(k)
        width = np.minimum(size[:, 1], size[:, 2])
        along, lateral = rod_offsets(states.pos(k), states.quat(k), states.ee_pos)
        ok = ~(states.width > width + width_margin) & (np.abs(along) <= size[:, 0] / 2.0) & (lateral <= lateral_tol)
        geometric = np.where(ok, k, geometric)
    return np.where(flagged >= 0, flagged, geometric)


def skill_codes(calls: CallBatch) -> np.ndarray:
    return np.array([SKILL_NAMES.index(s) if s in SKILLS else -1 for s in calls.skills], dtype=int)


def target_indices(states: StateBatch, calls: CallBatch) -> np.ndarray:
    where = {name: k for k, name in enumerate(states.names)}
    return np.array([where.get(t, -1) for t in calls.targets], dtype=int)


def gather(values: np.ndarray, idx: np.ndarray) -> np.ndarray:
    """values[i, idx[i]] for (N, K, ...) values; rows with idx -1 get object 0's (mask them)."""
    return values[np.arange(values.shape[0]), np.maximum(idx, 0)]


def check_mask(states: StateBatch, calls: CallBatch, task: Task) -> np.ndarray:
    """True where base.TransitionModel._check would pass (finite state, valid call, the skill's own
    precondition holds). The reasons of the others come from the scalar check itself."""
    n = len(states)
    rows, obj = states.rows, states.objects
    ok = np.all(np.isfinite(rows[:, 1:9]), axis=1)
    if obj.shape[1]:
        ok &= np.all(np.isfinite(obj[:, :, :11]), axis=(1, 2))
        ok &= np.all(np.linalg.norm(obj[:, :, 3:7], axis=2) >= 1e-9, axis=1)
    code = skill_codes(calls)
    count = calls.n_params
    ok &= (code >= 0) & (count == N_PARAMS[code])
    p = calls.params
    with np.errstate(invalid='ignore'):
        finite4 = np.all(np.isfinite(p[:, :4]), axis=1)
        ok &= finite4 & ((code != OPEN) | np.isfinite(p[:, 4]))
        ws = task.workspace
        lo = np.array([ws['x'][0], ws['y'][0], ws['z'][0]])
        hi = np.array([ws['x'][1], ws['y'][1], ws['z'][1]])
        ok &= np.all((lo <= p[:, :3]) & (p[:, :3] <= hi), axis=1)
        second = np.stack([p[:, 0], p[:, 4], p[:, 2]], axis=1)
        ok &= (code != OPEN) | np.all((lo <= second) & (second <= hi), axis=1)
    target = target_indices(states, calls)
    # may skill c act on object k: a (skills + 1, objects + 1) table, the last row and column for
    # an unknown skill or target
    allowed = np.zeros((len(SKILL_NAMES) + 1, len(states.kinds) + 1), dtype=bool)
    for c, name in enumerate(SKILL_NAMES):
        allowed[c, :-1] = [kind in SKILLS[name].target_kinds for kind in states.kinds]
    ok &= allowed[code, target]     # -1 (unknown) reads the last row or column
    # the skills' own preconditions (skills.precondition)
    held = held_index(states)
    if n and obj.shape[1]:
        rod_pos, rod_quat, rod_size = gather(obj[:, :, 0:3], target), gather(obj[:, :, 3:7], target), gather(obj[:, :, 7:10], target)
        point = np.stack([p[:, 0], p[:, 1], np.zeros(n)], axis=1)
        with np.errstate(invalid='ignore'):
            along, lateral = rod_offsets(rod_pos, rod_quat, point, planar=True)
            on_rod = (np.abs(along) <= rod_size[:, 0] / 2.0) & (lateral <= PICK_LATERAL_TOL)
            across = np.abs(wrap_half_turn(p[:, 3] - yaws_of(rod_quat))) <= math.radians(30)
        pick_ok = (held < 0) & on_rod & across
    else:
        pick_ok = np.zeros(n, dtype=bool)
    with np.errstate(invalid='ignore'):
        open_ok = (held < 0) & (p[:, 4] > p[:, 1])
    ok &= np.where(code == PICK, pick_ok, np.where(code == DROP, held >= 0, np.where(code == OPEN, open_ok, False)))
    return ok


def commanded_end(states: StateBatch, calls: CallBatch, code: np.ndarray, target: np.ndarray, task: Task
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """models.base.commanded_end over a batch of valid calls: (ee positions, quaternions, widths)."""
    from mde_core.skills import nominal_ee_paths
    p = calls.params
    pos = nominal_ee_paths(states.ee_pos, code == OPEN, p, task)[:, -1]
    quat = turned_to(states.ee_quat, p[:, 3])
    obj = states.objects
    if obj.shape[1]:
        size = gather(obj[:, :, 7:10], target)
        rod_width = np.minimum(size[:, 1], size[:, 2])
    else:
        rod_width = np.full(len(states), GRIPPER_OPEN)
    width = np.where(code == PICK, rod_width, np.where(code == DROP, DROP_RELEASE_WIDTH, GRIPPER_OPEN))
    return pos, quat, width


def release(states: StateBatch, rows: np.ndarray) -> None:
    """models.base.released, in place on the given rows: every 'held' flag cleared."""
    if states.objects.shape[1]:
        states.objects[rows, :, 12] = 0.0
