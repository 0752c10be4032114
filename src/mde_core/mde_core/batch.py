"""A batch of world states and skill calls as numpy arrays: what the vectorised models compute on
and what the packed wire format carries (ros_convert), so that a packed request reaches a model
without building a Python object per state.

Layout of one state row (PACKED_LAYOUT; float64, K objects, all rows of a batch hold the same
objects in the same order, their names and kinds kept once beside the rows):

    0        stamp (s, ROS time of the observation)
    1:4      ee position x y z
    4:8      ee quaternion w x y z
    8        gripper width
    9 + 13k  object k: position x y z (+0:3), quaternion w x y z (+3:7), size x y z (+7:10),
             joint_position (+10), confidence (+11), held 0/1 (+12)

A call row: the parameter count n, then params[0..n-1], NaN-padded to MAX_PARAMS; the skill
names and targets are kept as lists of strings beside the rows.
Plain Python (numpy only).
"""
from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from .world import ObjectState, SkillCall, WorldState

HEAD = 9            # stamp, ee position, ee quaternion, gripper width
OBJ = 13            # position, quaternion, size, joint_position, confidence, held
MAX_PARAMS = 5      # open_drawer's [x, start_y, z, yaw, end_y]
CALL = 1 + MAX_PARAMS
PACKED_LAYOUT = ('stamp, ee position xyz, ee quaternion wxyz, gripper_width, then per object: position xyz, '
                 'quaternion wxyz, size xyz, joint_position, confidence, held')


def state_stride(n_objects: int) -> int:
    return HEAD + OBJ * n_objects


class LayoutError(ValueError):
    """A packed batch whose arrays do not fit the layout (the message says which)."""


@dataclass
class StateBatch:
    """N world states as one (N, 9 + 13 K) array; the properties are views into it."""
    rows: np.ndarray
    names: tuple[str, ...]
    kinds: tuple[str, ...]

    def __len__(self) -> int:
        return int(self.rows.shape[0])

    @property
    def stamp(self) -> np.ndarray:
        return self.rows[:, 0]

    @property
    def ee_pos(self) -> np.ndarray:
        return self.rows[:, 1:4]

    @property
    def ee_quat(self) -> np.ndarray:
        return self.rows[:, 4:8]

    @property
    def width(self) -> np.ndarray:
        return self.rows[:, 8]

    @property
    def objects(self) -> np.ndarray:
        """(N, K, 13) view of the objects' columns."""
        return self.rows[:, HEAD:].reshape(len(self), len(self.names), OBJ)

    def pos(self, k: int) -> np.ndarray:
        return self.rows[:, HEAD + OBJ * k:HEAD + OBJ * k + 3]

    def quat(self, k: int) -> np.ndarray:
        return self.rows[:, HEAD + OBJ * k + 3:HEAD + OBJ * k + 7]

    def size(self, k: int) -> np.ndarray:
        return self.rows[:, HEAD + OBJ * k + 7:HEAD + OBJ * k + 10]

    def joint(self, k: int) -> np.ndarray:
        return self.rows[:, HEAD + OBJ * k + 10]

    def held(self, k: int) -> np.ndarray:
        return self.rows[:, HEAD + OBJ * k + 12] != 0.0

    def index(self, name: str) -> int:
        """The column block of an object, -1 when the batch has none of that name."""
        try:
            return self.names.index(name)
        except ValueError:
            return -1

    def copy(self) -> StateBatch:
        return StateBatch(self.rows.copy(), self.names, self.kinds)

    def take(self, idx: np.ndarray | Sequence[int]) -> StateBatch:
        return StateBatch(self.rows[np.asarray(idx, dtype=int)], self.names, self.kinds)

    # --- to and from the Python vocabulary ------------------------------------------------------
    @classmethod
    def from_states(cls, states: Sequence[WorldState]) -> StateBatch:
        """States that all hold the same objects in the same order (ValueError otherwise). A
        state given several times (a planner expanding one state with many calls) is read once."""
        n = len(states)
        first = states[0].objects if n else []
        names = tuple(o.name for o in first)
        kinds = tuple(o.kind for o in first)
        k = len(names)
        name_list = list(names)
        seen: dict[int, int] = {}
        flat: list[float] = []
        which = []
        for s in states:
            j = seen.get(id(s))
            if j is None:
                j = seen[id(s)] = len(seen)
                if [o.name for o in s.objects] != name_list:
                    raise ValueError(f'a batch needs the same objects in every state: {list(names)} vs {s.names()}')
                flat.append(s.stamp)
                flat += s.ee_position.tolist()
                flat += s.ee_quaternion.tolist()
                flat.append(s.gripper_width)
                for o in s.objects:
                    flat += o.position.tolist()
                    flat += o.quaternion.tolist()
                    flat += o.size.tolist()
                    flat += (o.joint_position, o.confidence, 1.0 if o.held else 0.0)
            which.append(j)
        unique = np.array(flat, dtype=float).reshape(len(seen), state_stride(k))
        rows = unique if len(seen) == n else unique[which]
        return cls(rows, names, kinds)

    @classmethod
    def from_packed(cls, packed: Sequence[float] | np.ndarray, names: Sequence[str], kinds: Sequence[str],
                    n: int) -> StateBatch:
        """n states from a flat float64 array in the layout above (no copy where it can)."""
        names, kinds = tuple(names), tuple(kinds)
        if len(kinds) != len(names):
            raise LayoutError(f'{len(names)} object names but {len(kinds)} object kinds')
        flat = np.asarray(packed, dtype=float)
        stride = state_stride(len(names))
        if flat.size != n * stride:
            raise LayoutError(f'packed states hold {flat.size} numbers; {n} states of {len(names)} objects '
                              f'need {n * stride} ({stride} a state: {PACKED_LAYOUT})')
        return cls(flat.reshape(n, stride), names, kinds)

    def state(self, i: int) -> WorldState:
        """Row i as a WorldState (its arrays are copies: changing one leaves the batch alone)."""
        return self.take([i]).states()[0]

    def states(self) -> list[WorldState]:
        """Every row as a WorldState (copies). The batch's hot path on the way out: one copy of
        the rows, then views into it, made in bulk (iterating an array yields its rows as views)."""
        rows = self.rows.copy()
        n, k = len(self), len(self.names)
        obj = rows[:, HEAD:].reshape(n * k, OBJ)
        pos, quat, size = list(obj[:, 0:3]), list(obj[:, 3:7]), list(obj[:, 7:10])
        joint, conf, held = obj[:, 10].tolist(), obj[:, 11].tolist(), (obj[:, 12] != 0.0).tolist()
        ee_pos, ee_quat = list(rows[:, 1:4]), list(rows[:, 4:8])
        stamp, width = rows[:, 0].tolist(), rows[:, 8].tolist()
        named = list(zip(self.names, self.kinds))
        out = []
        j = 0
        for i in range(n):
            objects = []
            for name, kind in named:
                objects.append(_object(name, kind, pos[j], quat[j], size[j], joint[j], conf[j], held[j]))
                j += 1
            out.append(_world(ee_pos[i], ee_quat[i], width[i], objects, stamp[i]))
        return out


@dataclass
class CallBatch:
    """N skill calls: names and targets as lists, parameters as an (N, 6) array (count, params)."""
    skills: list[str]
    targets: list[str]
    rows: np.ndarray

    def __len__(self) -> int:
        return len(self.skills)

    @property
    def n_params(self) -> np.ndarray:
        return self.rows[:, 0]

    @property
    def params(self) -> np.ndarray:
        """(N, 5), NaN beyond each call's own count."""
        return self.rows[:, 1:]

    @classmethod
    def from_calls(cls, calls: Sequence[SkillCall]) -> CallBatch:
        rows = np.full((len(calls), CALL), np.nan)
        counts = [len(c.params) for c in calls]
        rows[:, 0] = counts
        # one assignment per parameter count (4 or 5), not one per call; more parameters than any
        # skill takes: the count stays (validation names it), the rest is dropped
        by_count: dict[int, list[int]] = {}
        for i, n in enumerate(counts):
            by_count.setdefault(min(n, MAX_PARAMS), []).append(i)
        for m, idx in by_count.items():
            if m:
                rows[idx, 1:1 + m] = [calls[i].params[:m] for i in idx]
        return cls([c.skill for c in calls], [c.target for c in calls], rows)

    @classmethod
    def from_packed(cls, skills: Sequence[str], targets: Sequence[str], packed: Sequence[float] | np.ndarray) -> CallBatch:
        n = len(skills)
        if len(targets) != n:
            raise LayoutError(f'{n} skill names but {len(targets)} skill targets')
        flat = np.asarray(packed, dtype=float)
        if flat.size != n * CALL:
            raise LayoutError(f'packed params hold {flat.size} numbers; {n} calls need {n * CALL} '
                              f'({CALL} a call: the parameter count, then up to {MAX_PARAMS} params, NaN-padded)')
        rows = flat.reshape(n, CALL)
        counts = rows[:, 0]
        if n and (not np.all(np.isfinite(counts)) or np.any(counts < 0) or np.any(counts != np.round(counts))):
            raise LayoutError('packed params: the first number of each call must be its parameter count')
        return cls(list(skills), list(targets), rows)

    def call(self, i: int) -> SkillCall:
        n = int(self.rows[i, 0])
        return SkillCall(self.skills[i], self.targets[i], self.rows[i, 1:1 + min(n, MAX_PARAMS)].copy())

    def take(self, idx: np.ndarray | Sequence[int]) -> CallBatch:
        idx = np.asarray(idx, dtype=int)
        return CallBatch([self.skills[i] for i in idx], [self.targets[i] for i in idx], self.rows[idx])


def _object(name, kind, position, quaternion, size, joint_position, confidence, held) -> ObjectState:
    # the arrays are already float64 of the right shapes: skip the constructor's conversions
    # (building objects is most of a batch's cost otherwise)
    o = _new(ObjectState)
    o.__dict__ = {'name': name, 'kind': kind, 'position': position, 'quaternion': quaternion, 'size': size,
                  'joint_position': joint_position, 'confidence': confidence, 'held': held}
    return o


def _world(ee_position, ee_quaternion, gripper_width, objects, stamp) -> WorldState:
    s = _new(WorldState)
    d = {'ee_position': ee_position, 'ee_quaternion': ee_quaternion, 'gripper_width': gripper_width,
         'objects': objects, 'stamp': stamp}
    for name, default, factory in _WORLD_EXTRA:   # WorldState's other fields (sim_time, ...): defaults
        d[name] = factory() if factory is not None else default
    s.__dict__ = d
    return s


_new = object.__new__


def _world_extra() -> list[tuple[str, Any, Callable[[], Any] | None]]:
    import dataclasses
    out: list[tuple[str, Any, Callable[[], Any] | None]] = []
    for f in dataclasses.fields(WorldState):
        if f.name in ('ee_position', 'ee_quaternion', 'gripper_width', 'objects', 'stamp'):
            continue
        factory = None if f.default_factory is dataclasses.MISSING else f.default_factory
        out.append((f.name, None if f.default is dataclasses.MISSING else f.default, factory))
    return out


_WORLD_EXTRA = _world_extra()
