"""Model deviation estimators (MDEs): the learned model preconditions of the paper (Section 4.1).

An MDE predicts d_hat(s, a), how far a transition model's prediction M(s, a) will be from what
really happens (the deviation d of `deviation.py`). A model's precondition holds where
d_hat(s, a) < d_max(skill, model). One small MLP per skill and model; this module holds, in one
place, everything the trainer, the service node and an in-process user (the planner) share:

- `features(states, calls, task)`: phi(s, a), local features per skill (the authors' xy distances
  ee-rod and rod-rod, plus where along the rod a grasp is, where a drop lands relative to the
  container, where a pull grips relative to the handle), vectorised over a batch;
- `MdeNet` (3 hidden layers of 32 units) and `asymmetric_loss` (c1 max(0, d - d_hat)^2 +
  c2 max(0, d_hat - d)^2 with c1 > c2: underestimates cost more, since they make a precondition
  hold where the model is wrong);
- `label_transitions(transitions, models)`: each model's prediction for each recorded transition
  (batched through the model's own `predict`) and the label d(s', M(s, a));
- the artifacts: `weights.safetensors` (weights and scalers; no pickle anywhere) and
  `metadata.json` (features, network shape, d_max per skill and model, the weights file's sha256,
  the training data's hash, versions), checked against each other at load;
- `DeviationEstimator`: loads artifacts and answers batches.

In process (the planner's interface):

    from mde_estimators.mde import DeviationEstimator
    mde = DeviationEstimator.load()                      # the shipped defaults (or a directory)
    d_hat = mde.predict('simulator', states, calls, 'rod_in_box')   # np.ndarray, metres
    holds = d_hat < mde.d_max_for('simulator', [c.skill for c in calls])
    mde.d_max('lift_and_drop', 'simulator')              # from metadata.json
    mde.deviations(model, states, calls, task)           # = predict: mde_planner's Preconditions protocol

`predict` raises `MdeError` for an unknown model or skill (its message lists what the artifacts
serve) and for lists of different lengths. Plain Python (numpy, torch): no ROS imports.
"""
from __future__ import annotations

import hashlib
import json
import math
import pathlib
import time
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from mde_core.batch import CallBatch, StateBatch
from mde_core.tasks import Task, d_max_by_skill, load_task
from mde_core.world import DRAWER, ObjectState, SkillCall, Transition, WorldState

from .deviation import state_deviation

SKILL_NAMES = ('pick', 'lift_and_drop', 'open_drawer')
FORMAT_VERSION = 1
WEIGHTS_FILE = 'weights.safetensors'
METADATA_FILE = 'metadata.json'
# d_max lives in the task files (mde_core.tasks.d_max_by_skill: the authors' 0.03 m for pick, 0.08 for
# lift_and_drop, 0.06 for open_drawer); an artifact keeps a copy, checked against them on load
LABEL_CUTOFF = 0.5   # the authors drop samples with d >= 0.5 m (failed executions, not model error)


class MdeError(ValueError):
    """A request the estimators cannot answer (unknown model or skill, malformed batch)."""


class ArtifactError(RuntimeError):
    """Artifacts that cannot be loaded; the message names the file and what is wrong."""


def default_artifact_dir() -> pathlib.Path:
    """The shipped defaults, inside the package (trained by `./mde train`, see docs/results.md)."""
    return pathlib.Path(__file__).resolve().with_name('mde_default')


# --- features ---------------------------------------------------------------------------------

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


def _wrap_half(a: np.ndarray) -> np.ndarray:
    return (a + math.pi / 2.0) % math.pi - math.pi / 2.0


def _axes(q: np.ndarray) -> np.ndarray:
    """x axes of (w, x, y, z) quaternions, shape (..., 3)."""
    n = np.linalg.norm(q, axis=-1, keepdims=True)
    w, x, y, z = np.moveaxis(q / np.maximum(n, 1e-12), -1, 0)
    return np.stack([1 - 2 * (y * y + z * z), 2 * (x * y + z * w), 2 * (x * z - y * w)], axis=-1)


def _yaw(q: np.ndarray) -> np.ndarray:
    a = _axes(q)
    return np.arctan2(a[..., 1], a[..., 0])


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
    return _StateArrays(ee, _yaw(eq), width, rod_pos, rod_quat, rod_len, container, opening, handle)


def _xy(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.linalg.norm(a[..., :2] - b[..., :2], axis=-1)


def _skill_features(skill: str, st: _StateArrays, si: np.ndarray, params: np.ndarray, target: np.ndarray) -> np.ndarray:
    """Feature rows (n, len(FEATURES[skill])) for pairs of one skill: state rows `si`, parameter
    rows `params` (n, 5), target rod index (pick) `target`."""
    n = len(si)
    ee = st.ee[si]
    rods = st.rod_pos[si]                       # (n, 2, 3)
    axes = _axes(st.rod_quat[si])               # (n, 2, 3)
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
        yaw_err = np.abs(_wrap_half(params[:, 3] - np.arctan2(axis[:, 1], axis[:, 0])))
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
        rod_yaw = np.abs(_wrap_half(params[:, 3] + np.arctan2(axis[:, 1], axis[:, 0]) - st.ee_yaw[si]))
        cols = [_xy(ee, rod), _xy(ee, other), _xy(rod, other), np.abs(along) / half, lateral, ee[:, 2] - rod[:, 2],
                np.abs(axis[:, 2]), p[:, 0] - c[:, 0], p[:, 1] - c[:, 1], p[:, 2] - c[:, 2], rod_yaw, _xy(p, other),
                other[:, 0] - c[:, 0], other[:, 1] - c[:, 1], st.opening[si], length, st.width[si], _xy(ee, p)]
    elif skill == 'open_drawer':
        hd = st.handle[si]
        c = st.container[si]
        cols = [params[:, 0] - hd[:, 0], params[:, 1] - hd[:, 1], params[:, 2] - hd[:, 2],
                np.abs(_wrap_half(params[:, 3])), params[:, 4] - params[:, 1], st.opening[si], _xy(ee, hd),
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


# --- labels -----------------------------------------------------------------------------------

@dataclass
class LabeledSet:
    """Per (skill, model): feature rows, labels d, and where each came from."""
    x: dict[tuple[str, str], np.ndarray] = field(default_factory=dict)
    d: dict[tuple[str, str], np.ndarray] = field(default_factory=dict)
    source: dict[tuple[str, str], np.ndarray] = field(default_factory=dict)   # index into the transitions
    not_applicable: dict[tuple[str, str], int] = field(default_factory=dict)
    dropped: dict[tuple[str, str], int] = field(default_factory=dict)         # d >= LABEL_CUTOFF


def label_transitions(transitions: Iterable[Transition], models: Sequence[str] | None = None, *,
                      built: dict[str, Any] | None = None, progress=None) -> list[dict]:
    """For every transition and model: the model's prediction from the transition's state (batched
    through `predict`, in process, one batch per task) and the label d(s', M(s, a)).
    Returns one dict per (transition, model): index, skill, model, task, applicable, d (NaN where
    the model had no prediction). Transitions without a task name are rod_in_box."""
    from mde_models.models import MODEL_NAMES, make_model
    transitions = list(transitions)
    models = list(models or MODEL_NAMES)
    built = built if built is not None else {}
    for m in models:
        if m not in built:
            built[m] = make_model(m)
    by_task: dict[str, list[int]] = {}
    for i, t in enumerate(transitions):
        by_task.setdefault(t.task or 'rod_in_box', []).append(i)
    out = []
    for task_name, idx in by_task.items():
        task = load_task(task_name)
        for m in models:
            preds = built[m].predict([transitions[i].state for i in idx], [transitions[i].skill for i in idx], task)
            for i, p in zip(idx, preds):
                tr = transitions[i]
                d = state_deviation(p.next_state, tr.next_state) if p.applicable else float('nan')
                out.append({'index': i, 'skill': tr.skill.skill, 'model': m, 'task': task_name,
                            'applicable': bool(p.applicable), 'd': d})
            if progress:
                progress(len(idx))
    return out


# --- network and loss -------------------------------------------------------------------------

def _torch():
    import torch
    return torch


def make_net(n_in: int, hidden: int = 32, layers: int = 3, dropout: float = 0.0):
    """The MLP: `layers` hidden layers of `hidden` units (ReLU), one output (standardised d)."""
    torch = _torch()
    mods: list = []
    width = n_in
    for _ in range(layers):
        mods += [torch.nn.Linear(width, hidden), torch.nn.ReLU()]
        if dropout > 0:
            mods.append(torch.nn.Dropout(dropout))
        width = hidden
    mods.append(torch.nn.Linear(width, 1))
    return torch.nn.Sequential(*mods)


def asymmetric_loss(d_hat, d, c1: float = 3.0, c2: float = 1.0):
    """c1 max(0, d - d_hat)^2 + c2 max(0, d_hat - d)^2, mean over the batch (c1 > c2 penalises
    underestimates, the errors that make a precondition hold where it should not)."""
    torch = _torch()
    under = torch.clamp(d - d_hat, min=0.0)
    over = torch.clamp(d_hat - d, min=0.0)
    return (c1 * under ** 2 + c2 * over ** 2).mean()


@dataclass
class TrainConfig:
    hidden: int = 32
    layers: int = 3
    dropout: float = 0.05
    c1: float = 3.0
    c2: float = 1.0
    lr: float = 3e-3
    weight_decay: float = 1e-4
    batch_size: int = 64
    max_epochs: int = 600
    patience: int = 60
    val_fraction: float = 0.2
    noise_copies: int = 2        # Gaussian input-noise copies of each training row (authors' augmentation)
    noise_std: float = 0.05      # in standardised units
    seed: int = 0
    # refining given MDEs with new data (./mde train --init): the given weights and scalers are the
    # start, the learning rate this fraction of lr (large steps would forget what the weights know)
    refine_lr_scale: float = 0.3


@dataclass
class TrainedNet:
    skill: str
    model: str
    net: Any
    x_mean: np.ndarray
    x_std: np.ndarray
    y_mean: float
    y_std: float
    n_train: int = 0
    n_val: int = 0
    epochs: int = 0
    val_loss: float = float('nan')


def train_net(skill: str, model: str, x: np.ndarray, d: np.ndarray, cfg: TrainConfig, *,
              init: _Loaded | None = None) -> TrainedNet:
    """One MDE: standardised inputs and labels, a validation split for early stopping, Adam.
    `init`: refine a given MDE (its weights and scalers are the start; the validation loss of the
    given net is the one to beat, so refining never returns a net worse on the new data's split)."""
    torch = _torch()
    torch.manual_seed(cfg.seed)
    rng = np.random.default_rng(cfg.seed)
    n = len(x)
    order = rng.permutation(n)
    n_val = max(1, int(round(cfg.val_fraction * n))) if n >= 5 else 0
    val, tr = order[:n_val], order[n_val:]
    if init is not None:
        x_mean, x_std, y_mean, y_std = init.x_mean.astype(np.float64), init.x_std.astype(np.float64), init.y_mean, init.y_std
    else:
        x_mean = x[tr].mean(axis=0)
        x_std = np.maximum(x[tr].std(axis=0), 1e-6)
        y_mean = float(d[tr].mean())
        y_std = float(max(d[tr].std(), 1e-4))
    xs = (x - x_mean) / x_std
    ys = (d - y_mean) / y_std
    xt = [xs[tr]] + [xs[tr] + rng.normal(0.0, cfg.noise_std, xs[tr].shape) for _ in range(cfg.noise_copies)]
    xt = torch.tensor(np.concatenate(xt), dtype=torch.float32)
    yt = torch.tensor(np.tile(ys[tr], cfg.noise_copies + 1), dtype=torch.float32)
    xv = torch.tensor(xs[val], dtype=torch.float32)
    yv = torch.tensor(ys[val], dtype=torch.float32)
    lr = cfg.lr
    if init is None:
        net = make_net(x.shape[1], cfg.hidden, cfg.layers, cfg.dropout)
    else:   # the given net's own layout (no dropout layers: as loaded), a copy of its weights
        import copy
        net = copy.deepcopy(init.net)
        lr = cfg.lr * cfg.refine_lr_scale
    opt = torch.optim.Adam(net.parameters(), lr=lr, weight_decay=cfg.weight_decay)
    best, best_state, best_epoch, epoch = math.inf, None, 0, 0
    if init is not None and n_val:
        net.eval()
        with torch.no_grad():
            best = float(asymmetric_loss(net(xv).squeeze(1), yv, cfg.c1, cfg.c2))
        best_state = {k: v.clone() for k, v in net.state_dict().items()}
    g = torch.Generator().manual_seed(cfg.seed)
    for epoch in range(cfg.max_epochs):
        net.train()
        perm = torch.randperm(len(xt), generator=g)
        for k in range(0, len(xt), cfg.batch_size):
            b = perm[k:k + cfg.batch_size]
            opt.zero_grad()
            loss = asymmetric_loss(net(xt[b]).squeeze(1), yt[b], cfg.c1, cfg.c2)
            loss.backward()
            opt.step()
        net.eval()
        with torch.no_grad():
            vl = float(asymmetric_loss(net(xv).squeeze(1), yv, cfg.c1, cfg.c2)) if n_val else float(loss)
        if vl < best - 1e-6:
            best, best_epoch = vl, epoch
            best_state = {k: v.clone() for k, v in net.state_dict().items()}
        elif epoch - best_epoch >= cfg.patience:
            break
    if best_state is not None:
        net.load_state_dict(best_state)
    net.eval()
    return TrainedNet(skill, model, net, x_mean, x_std, y_mean, y_std, len(tr), n_val, epoch + 1, best)


# --- artifacts --------------------------------------------------------------------------------

def _sha256(path: pathlib.Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def save_artifacts(out: str | pathlib.Path, nets: Sequence[TrainedNet], cfg: TrainConfig, *,
                   data: dict | None = None) -> pathlib.Path:
    """Write weights.safetensors (weights and scalers) and metadata.json into `out`; each MDE's
    d_max is copied from the task files (mde_core.tasks.d_max_by_skill)."""
    import platform

    import torch
    from safetensors.torch import save_file
    out = pathlib.Path(out)
    out.mkdir(parents=True, exist_ok=True)
    tensors: dict[str, Any] = {}
    entries = []
    for tn in nets:
        key = f'{tn.skill}/{tn.model}'
        for name, v in tn.net.state_dict().items():
            tensors[f'{key}/net.{name}'] = v.detach().to(torch.float32).contiguous()
        tensors[f'{key}/x_mean'] = torch.tensor(tn.x_mean, dtype=torch.float64)
        tensors[f'{key}/x_std'] = torch.tensor(tn.x_std, dtype=torch.float64)
        tensors[f'{key}/y'] = torch.tensor([tn.y_mean, tn.y_std], dtype=torch.float64)
        entries.append({'skill': tn.skill, 'model': tn.model, 'n_train': tn.n_train, 'n_val': tn.n_val,
                        'epochs': tn.epochs, 'val_loss': tn.val_loss,
                        'd_max': d_max_by_skill()[tn.skill]})
    weights = out / WEIGHTS_FILE
    save_file(tensors, str(weights))
    meta = {
        'format_version': FORMAT_VERSION,
        'weights_file': WEIGHTS_FILE,
        'weights_sha256': _sha256(weights),
        'features': {s: list(FEATURES[s]) for s in SKILL_NAMES},
        'network': {'hidden': cfg.hidden, 'layers': cfg.layers, 'dropout': cfg.dropout, 'activation': 'relu'},
        'loss': {'c1': cfg.c1, 'c2': cfg.c2},
        'train_config': dict(cfg.__dict__),
        'label': 'd = |ee error| + 0.5 (|rod_0 error| + |rod_1 error|) + |drawer opening error| (m); '
                 f'samples with d >= {LABEL_CUTOFF} dropped',
        'estimators': entries,
        'training_data': data or {},
        'versions': {'python': platform.python_version(), 'torch': torch.__version__, 'numpy': np.__version__},
    }
    (out / METADATA_FILE).write_text(json.dumps(meta, indent=1) + '\n')
    return out


def save_ensemble(out: str | pathlib.Path, members: Sequence[str | pathlib.Path], kappas: dict[tuple[str, str], float], *,
                  chosen_on: dict | None = None) -> pathlib.Path:
    """Write an ensemble artifact into `out` from member artifact directories trained on the same
    bags with different seeds (`./mde train --seed`): every member's networks and scalers under
    `<skill>/<model>#<j>`, each estimator's `members` and `kappa` (from `kappas`, 0 where absent)
    in metadata.json, and where the members and the kappas came from (`chosen_on`)."""
    from safetensors.torch import save_file
    if len(members) < 2:
        raise MdeError(f'an ensemble needs at least 2 member artifact directories, got {len(members)}')
    loaded = [DeviationEstimator.load(m) for m in members]
    first = loaded[0].metadata
    for est in loaded[1:]:
        for part in ('features', 'network'):
            if est.metadata.get(part) != first.get(part):
                raise MdeError(f'{est.directory}: its {part} differ from {loaded[0].directory}\'s: members must be '
                               'trained by the same code and settings')
        if set(est._nets) != set(loaded[0]._nets):
            raise MdeError(f'{est.directory}: serves other (skill, model) pairs than {loaded[0].directory}')
        if est.metadata.get('training_data', {}).get('bags_sha256') != first.get('training_data', {}).get('bags_sha256'):
            raise MdeError(f'{est.directory}: trained on other bags than {loaded[0].directory} (bags_sha256 differs)')
    out = pathlib.Path(out)
    out.mkdir(parents=True, exist_ok=True)
    tensors: dict[str, Any] = {}
    for j, est in enumerate(loaded):
        src = _read_safetensors(est.directory / WEIGHTS_FILE)
        for skill, model in est._nets:
            if isinstance(est._nets[(skill, model)], _Ensemble):
                raise MdeError(f'{est.directory}: {skill}/{model} is an ensemble already: give single MDEs')
            prefix = f'{skill}/{model}/'
            for k, v in src.items():
                if k.startswith(prefix):
                    tensors[member_key(skill, model, j) + '/' + k[len(prefix):]] = v.contiguous()
    weights = out / WEIGHTS_FILE
    save_file(tensors, str(weights))
    entries = []
    for e in first.get('estimators', []):
        key = (e['skill'], e['model'])
        rows = [next(x for x in est.metadata['estimators'] if (x['skill'], x['model']) == key) for est in loaded]
        entries.append({**e, 'members': len(loaded), 'kappa': float(kappas.get(key, 0.0)),
                        'member_epochs': [r.get('epochs') for r in rows], 'member_val_loss': [r.get('val_loss') for r in rows]})
    meta = {**first, 'weights_sha256': _sha256(weights), 'estimators': entries,
            'ensemble': {'members': [{'directory': est.directory.name, 'weights_sha256': est.hash,
                                      'seed': est.metadata.get('train_config', {}).get('seed')} for est in loaded],
                         'rule': 'd_hat = mean + kappa * std over the members', **(chosen_on or {})}}
    (out / METADATA_FILE).write_text(json.dumps(meta, indent=1) + '\n')
    return out


@dataclass
class _Loaded:
    net: Any
    x_mean: np.ndarray
    x_std: np.ndarray
    y_mean: float
    y_std: float
    d_max: float


@dataclass
class _Ensemble:
    """Several MDEs of one (skill, model), trained on the same data from different seeds: d_hat is
    their mean plus `kappa` times their spread (standard deviation), kappa chosen on validation
    bags (`./mde ensemble`): where the members disagree, the estimate is the more cautious.
    The members' layers are stacked once into arrays, so that all of them run as one batched
    matrix product per layer (a forward pass each through torch cost 4 to 5 times one)."""
    members: list[_Loaded]
    kappa: float
    d_max: float
    layers: list[tuple[np.ndarray, np.ndarray]] = field(default_factory=list)   # (K, in, out), (K, 1, out)
    x_mean: np.ndarray = field(default_factory=lambda: np.zeros(0))   # (K, 1, in)
    x_std: np.ndarray = field(default_factory=lambda: np.ones(0))
    y_mean: np.ndarray = field(default_factory=lambda: np.zeros(0))   # (K, 1)
    y_std: np.ndarray = field(default_factory=lambda: np.ones(0))

    def __post_init__(self) -> None:
        torch = _torch()
        linear = [[m for m in member.net if isinstance(m, torch.nn.Linear)] for member in self.members]
        self.layers = [(np.stack([ls[i].weight.detach().numpy().T for ls in linear]).astype(np.float32),
                        np.stack([ls[i].bias.detach().numpy()[None, :] for ls in linear]).astype(np.float32))
                       for i in range(len(linear[0]))]
        self.x_mean = np.stack([m.x_mean for m in self.members])[:, None, :]
        self.x_std = np.stack([m.x_std for m in self.members])[:, None, :]
        self.y_mean = np.array([m.y_mean for m in self.members])[:, None]
        self.y_std = np.array([m.y_std for m in self.members])[:, None]

    def members_forward(self, x: np.ndarray) -> np.ndarray:
        """Every member's d_hat before the clip at 0: (K, n)."""
        h = ((x[None] - self.x_mean) / self.x_std).astype(np.float32)
        for i, (w, b) in enumerate(self.layers):
            h = h @ w + b
            if i < len(self.layers) - 1:
                np.maximum(h, 0.0, out=h)
        return h[..., 0].astype(np.float64) * self.y_std + self.y_mean


def member_key(skill: str, model: str, j: int) -> str:
    """An ensemble member's tensor prefix in weights.safetensors."""
    return f'{skill}/{model}#{j}'


class DeviationEstimator:
    """The MDEs of one artifact directory. `predict(model, states, calls, task)` -> d_hat (m)."""

    def __init__(self, directory: pathlib.Path, meta: dict, nets: dict[tuple[str, str], _Loaded | _Ensemble]):
        self.directory = directory
        self.metadata = meta
        self._nets = nets
        self.hash = meta['weights_sha256']
        self.models = sorted({m for _, m in nets})
        self.skills = sorted({s for s, _ in nets})
        self.threads = 1     # torch intra-op threads during predict
        # the last predict's (featurisation, networks) seconds: the MDE service reports them
        self.last_split = (0.0, 0.0)

    @classmethod
    def load(cls, directory: str | pathlib.Path | None = None) -> DeviationEstimator:
        """Load and check artifacts (ArtifactError naming the file on any mismatch). Weights are
        read with safetensors only: no file is ever unpickled."""
        directory = pathlib.Path(directory) if directory else default_artifact_dir()
        meta_path = directory / METADATA_FILE
        if not meta_path.is_file():
            raise ArtifactError(f'{meta_path}: no such file (an MDE artifact directory holds {METADATA_FILE} '
                                f'and {WEIGHTS_FILE}; train one with ./mde train)')
        try:
            meta = json.loads(meta_path.read_text())
        except (json.JSONDecodeError, UnicodeDecodeError) as exc:
            raise ArtifactError(f'{meta_path}: not valid JSON: {exc}') from exc
        if not isinstance(meta, dict) or meta.get('format_version') != FORMAT_VERSION:
            raise ArtifactError(f'{meta_path}: format_version {meta.get("format_version") if isinstance(meta, dict) else None!r}, '
                                f'expected {FORMAT_VERSION}')
        weights = directory / str(meta.get('weights_file', WEIGHTS_FILE))
        if weights.name != WEIGHTS_FILE or not weights.is_file():
            raise ArtifactError(f'{weights}: missing (metadata names {meta.get("weights_file")!r})')
        digest = _sha256(weights)
        if digest != meta.get('weights_sha256'):
            raise ArtifactError(f'{weights}: sha256 {digest[:12]}... does not match metadata.json '
                                f'({str(meta.get("weights_sha256"))[:12]}...): not the file the metadata describes')
        tensors = _read_safetensors(weights)
        for skill, names in meta.get('features', {}).items():
            if skill in FEATURES and list(names) != list(FEATURES[skill]):
                raise ArtifactError(f'{meta_path}: the features of {skill} differ from this code '
                                    f'({names} vs {list(FEATURES[skill])}): retrain')
        nets: dict[tuple[str, str], _Loaded | _Ensemble] = {}
        d_max = d_max_by_skill()
        for e in meta.get('estimators', []):
            key = (e['skill'], e['model'])
            if e['skill'] in d_max and abs(float(e['d_max']) - d_max[e['skill']]) > 1e-9:
                raise ArtifactError(f'{meta_path}: d_max {float(e["d_max"]):g} m for {e["skill"]}/{e["model"]} differs from '
                                    f'the task files\' {d_max[e["skill"]]:g} m (planner.d_max in mde_core/tasks): '
                                    'trained for other thresholds; retrain, or set the task files back')
            n_in, network = len(FEATURES[e['skill']]), meta.get('network', {})
            members = int(e.get('members', 0) or 0)
            if members:
                kappa = float(e.get('kappa', 0.0))
                if members < 2 or not (math.isfinite(kappa) and kappa >= 0.0):
                    raise ArtifactError(f'{meta_path}: {e["skill"]}/{e["model"]}: an ensemble needs 2 or more members '
                                        f'and a kappa >= 0, got {members} and {e.get("kappa")!r}')
                nets[key] = _Ensemble([_build(weights, tensors, member_key(e['skill'], e['model'], j), n_in, network,
                                              float(e['d_max'])) for j in range(members)], kappa, float(e['d_max']))
            else:
                nets[key] = _build(weights, tensors, f'{e["skill"]}/{e["model"]}', n_in, network, float(e['d_max']))
        if not nets:
            raise ArtifactError(f'{meta_path}: lists no estimators')
        return cls(directory, meta, nets)

    def d_max(self, skill: str, model: str) -> float:
        self._check(model, skill)
        return self._nets[(skill, model)].d_max

    def d_max_for(self, model: str, skills: Sequence[str]) -> np.ndarray:
        return np.array([self.d_max(s, model) for s in skills])

    def _check(self, model: str, skill: str) -> None:
        if model not in self.models:
            raise MdeError(f'no MDE for model {model!r}: these artifacts serve {", ".join(self.models)}')
        if (skill, model) not in self._nets:
            have = sorted(s for s, m in self._nets if m == model)
            raise MdeError(f'no MDE for skill {skill!r} of model {model!r}: these artifacts serve {", ".join(have)}')

    def predict(self, model: str, states: Sequence[WorldState], calls: Sequence[SkillCall], task: Task | str) -> np.ndarray:
        """d_hat for each (states[i], calls[i]) under `model`, metres, clipped at 0."""
        if model not in self.models:
            self._check(model, '')
        for c in {c.skill for c in calls}:
            self._check(model, c)
        t0 = time.perf_counter()
        feats = features(states, calls, task)
        return self._run(feats, len(calls), model, time.perf_counter() - t0)

    def _run(self, feats: dict[str, tuple[np.ndarray, np.ndarray]], n: int, model: str, t_features: float) -> np.ndarray:
        torch = _torch()
        t0 = time.perf_counter()
        out = np.empty(n)
        # a 3-layer, 32-unit MLP runs faster on one thread than it takes to wake others (on a
        # loaded 2-core machine, 2 threads made a batch of 10,000 100 times slower)
        threads = torch.get_num_threads()
        if threads != self.threads:
            torch.set_num_threads(self.threads)
        try:
            with torch.inference_mode():
                for skill, (idx, x) in feats.items():
                    out[idx] = self._forward(self._nets[(skill, model)], x)
        finally:
            if threads != self.threads:
                torch.set_num_threads(threads)
        self.last_split = (t_features, time.perf_counter() - t0)
        return np.maximum(out, 0.0)

    def predict_batch(self, model: str, states: StateBatch, calls: CallBatch, task: Task | str) -> np.ndarray:
        """predict() on a packed batch (mde_core.batch), without a WorldState per entry."""
        if model not in self.models:
            self._check(model, '')
        for c in set(calls.skills):
            self._check(model, c)
        t0 = time.perf_counter()
        feats = features_batch(states, calls, task)
        return self._run(feats, len(calls), model, time.perf_counter() - t0)

    def deviations(self, model: str, states: Sequence[WorldState], calls: Sequence[SkillCall], task: Task | str) -> np.ndarray:
        """The same as `predict` (the name mde_planner's `Preconditions` protocol uses)."""
        return self.predict(model, states, calls, task)

    @staticmethod
    def _forward(n: _Loaded | _Ensemble, x: np.ndarray) -> np.ndarray:
        if isinstance(n, _Ensemble):
            ys = n.members_forward(x)
            return ys.mean(axis=0) + n.kappa * ys.std(axis=0)
        torch = _torch()
        xs = torch.from_numpy(((x - n.x_mean) / n.x_std).astype(np.float32))
        y = n.net(xs).squeeze(1).numpy().astype(np.float64)
        return y * n.y_std + n.y_mean


def _read_safetensors(path: pathlib.Path) -> dict[str, Any]:
    from safetensors import SafetensorError
    from safetensors.torch import load_file
    try:
        return load_file(str(path))
    except (SafetensorError, OSError, ValueError) as exc:
        raise ArtifactError(f'{path}: not a safetensors file ({exc}); weights are read only in that format, '
                            'never unpickled') from exc


def _build(path: pathlib.Path, tensors: dict, key: str, n_in: int, network: dict, d_max: float) -> _Loaded:
    torch = _torch()
    net = make_net(n_in, int(network.get('hidden', 32)), int(network.get('layers', 3)), 0.0)
    want = {f'{key}/net.{k}': v.shape for k, v in net.state_dict().items()}
    # dropout layers shift the Sequential's indices: map saved names onto this net's linear layers
    saved = sorted((k for k in tensors if k.startswith(f'{key}/net.')), key=lambda k: (int(k.split('.')[-2]), k))
    if len(saved) != len(want):
        raise ArtifactError(f'{path}: {key} holds {len(saved)} network tensors, metadata says {len(want)}')
    state = {}
    for (name, shape), k in zip(sorted(want.items(), key=lambda kv: (int(kv[0].split('.')[-2]), kv[0])), saved):
        t = tensors[k]
        if tuple(t.shape) != tuple(shape):
            raise ArtifactError(f'{path}: {k} has shape {tuple(t.shape)}, the network described in '
                                f'metadata.json needs {tuple(shape)}')
        state[name[len(key) + 5:]] = t.to(torch.float32)
    net.load_state_dict(state)
    net.eval()
    for part in ('x_mean', 'x_std', 'y'):
        if f'{key}/{part}' not in tensors:
            raise ArtifactError(f'{path}: {key}/{part} missing')
    x_mean = tensors[f'{key}/x_mean'].numpy()
    x_std = tensors[f'{key}/x_std'].numpy()
    y = tensors[f'{key}/y'].numpy()
    if x_mean.shape != (n_in,) or x_std.shape != (n_in,) or y.shape != (2,):
        raise ArtifactError(f'{path}: {key} scalers do not match its {n_in} features')
    return _Loaded(net, x_mean, x_std, float(y[0]), float(y[1]), d_max)
