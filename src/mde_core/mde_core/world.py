"""World state, skill call and transition: the vocabulary every package shares.

Plain Python (numpy only). Frame `world`: origin at the robot base on the table top, x away from
the robot, z up. Lengths in metres, angles in radians. Quaternions are stored (w, x, y, z), as
MuJoCo does; the ROS adapters convert to geometry_msgs' (x, y, z, w).
"""
from __future__ import annotations

import builtins
import dataclasses
import math
from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from .geometry import axis_of, rod_offset, yaw_of  # the geometry of poses: geometry.py

ROD, BOX, DRAWER = 'rod', 'box', 'drawer'
KINDS = (ROD, BOX, DRAWER)


# The vocabulary's constructors are written out (init=False): they take any array-like (a list, a
# tuple) and store float arrays of the right shape, which a generated __init__ cannot say.

@dataclass(eq=False, init=False)   # numpy fields: the generated __eq__ would raise
class ObjectState:
    name: str
    kind: str
    position: np.ndarray
    quaternion: np.ndarray
    size: np.ndarray
    joint_position: float = 0.0
    confidence: float = 1.0
    held: bool = False

    def __init__(self, name: str, kind: str, position: ArrayLike, quaternion: ArrayLike, size: ArrayLike,
                 joint_position: float = 0.0, confidence: float = 1.0, held: bool = False) -> None:
        self.name = name
        self.kind = kind
        self.position = np.asarray(position, dtype=float).reshape(3)
        self.quaternion = np.asarray(quaternion, dtype=float).reshape(4)
        self.size = np.asarray(size, dtype=float).reshape(3)
        self.joint_position = joint_position
        self.confidence = confidence
        self.held = held

    @property
    def yaw(self) -> float:
        return yaw_of(self.quaternion)

    @property
    def axis(self) -> np.ndarray:
        return axis_of(self.quaternion)

    def copy(self, **changes: Any) -> ObjectState:
        base: dict[str, Any] = dict(position=self.position.copy(), quaternion=self.quaternion.copy(), size=self.size.copy())
        base.update(changes)
        return dataclasses.replace(self, **base)


@dataclass(eq=False, init=False)   # compare with `states_close` (a tolerance) or `==` (exact, below)
class WorldState:
    ee_position: np.ndarray
    ee_quaternion: np.ndarray
    gripper_width: float
    objects: list[ObjectState] = field(default_factory=list)
    # ROS time (s) of the observation, 0 where unknown; ros_convert carries it as header.stamp
    # (the system clock, time.time(), where a backend has no ROS clock at hand)
    stamp: float = 0.0
    # the emulator's simulated time (s) at the observation; 0 elsewhere; not sent over ROS
    sim_time: float = 0.0

    def __init__(self, ee_position: ArrayLike, ee_quaternion: ArrayLike, gripper_width: float,
                 objects: Iterable[ObjectState] = (), stamp: float = 0.0, sim_time: float = 0.0) -> None:
        self.ee_position = np.asarray(ee_position, dtype=float).reshape(3)
        self.ee_quaternion = np.asarray(ee_quaternion, dtype=float).reshape(4)
        self.gripper_width = float(gripper_width)
        self.objects = list(objects)
        self.stamp = stamp
        self.sim_time = sim_time

    @property
    def ee_yaw(self) -> float:
        return yaw_of(self.ee_quaternion)

    def names(self) -> list[str]:
        return [o.name for o in self.objects]

    def get(self, name: str) -> ObjectState | None:
        for o in self.objects:
            if o.name == name:
                return o
        return None

    def object(self, name: str) -> ObjectState:
        o = self.get(name)
        if o is None:
            raise KeyError(f'no object named {name!r} in the world state (have {self.names()})')
        return o

    def of_kind(self, kind: str) -> list[ObjectState]:
        return [o for o in self.objects if o.kind == kind]

    def rods(self) -> list[ObjectState]:
        return self.of_kind(ROD)

    # `builtins.object`: in this class, `object` is the method above
    def __eq__(self, other: builtins.object) -> bool:
        """Exactly the same world: the same objects with the same numbers (the stamps aside). For
        "the same within a tolerance", as the planner's duplicate detection needs, use
        `states_close` or `state_key`. Defining __eq__ leaves the class without a __hash__ (Python
        sets it to None): a state is mutable, hash `state_key(state, tolerance)` instead."""
        if not isinstance(other, WorldState):
            return NotImplemented
        return (state_signature(self) == state_signature(other)
                and bool(np.array_equal(state_vector(self), state_vector(other), equal_nan=True)))

    def copy(self) -> WorldState:
        return WorldState(self.ee_position.copy(), self.ee_quaternion.copy(), self.gripper_width,
                          [o.copy() for o in self.objects], self.stamp, self.sim_time)

    def check_finite(self) -> None:
        """Raise ValueError naming the first non-finite number."""
        if not np.all(np.isfinite(self.ee_position)) or not np.all(np.isfinite(self.ee_quaternion)):
            raise ValueError('ee_pose holds a NaN or infinite value')
        if not math.isfinite(self.gripper_width):
            raise ValueError('gripper_width is NaN or infinite')
        for o in self.objects:
            vals = np.concatenate([o.position, o.quaternion, o.size, [o.joint_position]])
            if not np.all(np.isfinite(vals)):
                raise ValueError(f'object {o.name!r} holds a NaN or infinite value')
            if np.linalg.norm(o.quaternion) < 1e-9:
                raise ValueError(f'object {o.name!r} has a zero quaternion')


@dataclass(init=False)
class SkillCall:
    skill: str
    target: str
    params: np.ndarray

    def __init__(self, skill: str, target: str, params: ArrayLike) -> None:
        self.skill = skill
        self.target = target
        self.params = np.asarray(params, dtype=float).reshape(-1)

    def __str__(self) -> str:
        return f'{self.skill}({self.target}, [{", ".join(f"{p:.3f}" for p in self.params)}])'


@dataclass
class Transition:
    state: WorldState
    skill: SkillCall
    next_state: WorldState
    model: str = ''
    predicted_next_state: WorldState | None = None
    skill_succeeded: bool = True
    task: str = ''
    episode_id: str = ''
    step: int = 0


def held_object(state: WorldState, *, lateral_tol: float = 0.025, width_margin: float = 0.012) -> ObjectState | None:
    """The rod between the fingers, if any.

    A rod is held when the gripper is closed to about the rod's width and the grasp point lies on
    the rod: within `lateral_tol` of its axis and within its length. Perception may also set
    `held` explicitly (rod occluded in the hand); that flag wins.
    """
    for o in state.rods():
        if o.held:
            return o
    for o in state.rods():
        width = float(min(o.size[1], o.size[2]))
        if state.gripper_width > width + width_margin:
            continue
        along, lateral = rod_offset(o.position, o.quaternion, state.ee_position)
        if abs(along) <= o.size[0] / 2.0 and lateral <= lateral_tol:
            return o
    return None


def rod_names(names: Iterable[str]) -> list[str]:
    return sorted(n for n in names if n.startswith('rod_'))


# --- comparing world states ------------------------------------------------------------------

def state_signature(state: WorldState) -> tuple:
    """What must match exactly for two states to be the same: the objects' names and which rod
    the fingers hold ('' for none)."""
    held = held_object(state)
    return tuple(sorted(state.names())), held.name if held is not None else ''


def state_vector(state: WorldState) -> np.ndarray:
    """The numbers that place everything, in blocks of three compared with one tolerance: the ee
    position, the gripper width, and per object (by name) its position, its axis (turned to point
    to +x: a rod, a box and a drawer look the same after half a turn about their axis' normal) and
    for a drawer its opening."""
    parts = [state.ee_position, [state.gripper_width, 0.0, 0.0]]
    for o in sorted(state.objects, key=lambda o: o.name):
        parts.append(o.position)
        axis = o.axis
        if axis[0] < 0 or (axis[0] == 0 and axis[1] < 0):
            axis = -axis
        parts.append(axis)
        if o.kind == DRAWER:
            parts.append([o.joint_position, 0.0, 0.0])
    return np.concatenate([np.asarray(p, dtype=float) for p in parts])


def vector_distance(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The largest norm over the blocks of three of a - b (rows of b for a matrix b)."""
    diff = np.atleast_2d(np.asarray(b, dtype=float) - np.asarray(a, dtype=float))
    return np.linalg.norm(diff.reshape(len(diff), -1, 3), axis=2).max(axis=1)


def states_close(a: WorldState, b: WorldState, tolerance: float) -> bool:
    """The same state within `tolerance`: the same signature, and every position (m), axis and
    opening within `tolerance` of the other's (the planner's duplicate test; the paper's 0.05)."""
    return (state_signature(a) == state_signature(b)
            and float(vector_distance(state_vector(a), state_vector(b))[0]) <= tolerance)


def state_key(state: WorldState, tolerance: float) -> tuple:
    """A hashable key: the signature and the state vector quantised to cells of `tolerance`. Equal
    keys mean states_close within about tolerance * sqrt(3); close states on either side of a
    cell's edge get different keys, so a search that must merge every close pair also compares
    neighbours (mde_planner's index does)."""
    cells = np.floor(state_vector(state) / tolerance).astype(np.int64)
    return state_signature(state), tuple(int(c) for c in cells)
