"""Task definitions: scene geometry, start distribution, goal test. Loaded from YAML files.

The YAML files in `mde_models/tasks/` are the single source of the scene's numbers: the emulated
world, the simulator model, the analytical models and the planner all read them from here.
"""
from __future__ import annotations

import importlib.resources
import math
import pathlib
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import yaml

from .world import BOX, DRAWER, ObjectState, WorldState, gripper_down_quat, quat_from_yaw

TASK_NAMES = ('rod_in_box', 'rod_in_drawer')


class TaskError(ValueError):
    """A task name or task file is wrong."""


@dataclass(frozen=True)
class Surface:
    """A horizontal, axis-aligned rectangle something can come to rest on (the top of a static
    part of the scene)."""
    name: str
    x: tuple[float, float]
    y: tuple[float, float]
    top: float

    def contains(self, x: float, y: float) -> bool:
        return self.x[0] <= x <= self.x[1] and self.y[0] <= y <= self.y[1]


@dataclass(frozen=True)
class RodSpec:
    name: str
    color: str
    size: tuple[float, float, float]
    mass: float


@dataclass
class Task:
    name: str
    raw: dict[str, Any]
    rods: list[RodSpec] = field(default_factory=list)

    @property
    def workspace(self) -> dict[str, tuple[float, float]]:
        return {k: tuple(v) for k, v in self.raw['workspace'].items()}

    @property
    def transit_height(self) -> float:
        return float(self.raw['transit_height'])

    @property
    def box(self) -> dict[str, Any] | None:
        return self.raw.get('box')

    @property
    def drawer(self) -> dict[str, Any] | None:
        return self.raw.get('drawer')

    @property
    def start(self) -> dict[str, Any]:
        return self.raw['start']

    @property
    def default_models(self) -> list[str]:
        return list(self.raw['models'])

    @property
    def skills(self) -> list[str]:
        return list(self.raw['skills'])

    @property
    def container(self) -> str:
        return BOX if self.box is not None else DRAWER

    def rod(self, name: str) -> RodSpec:
        for r in self.rods:
            if r.name == name:
                return r
        raise TaskError(f'task {self.name} has no rod {name!r} (have {[r.name for r in self.rods]})')

    # --- geometry derived from the task file -------------------------------------------------
    def drawer_tray_center(self, joint_position: float) -> np.ndarray:
        """Centre of the drawer tray's floor for a given opening."""
        d = self.drawer
        assert d is not None
        cx, cy = d['chest_center']
        # closed: the tray's front (+y) inner wall lies just behind the chest front face
        chest_front = cy + d['chest_size'][1] / 2.0
        tray_cy = chest_front - d['wall'] - d['inner_size'][1] / 2.0 + joint_position
        return np.array([cx, tray_cy, d['bottom_z']])

    def drawer_object(self, joint_position: float) -> ObjectState:
        d = self.drawer
        assert d is not None
        c = self.drawer_tray_center(joint_position)
        size = np.array([d['inner_size'][0], d['inner_size'][1], d['inner_size'][2]])
        return ObjectState(DRAWER, DRAWER, c, [1, 0, 0, 0], size, joint_position=joint_position)

    def drawer_handle_position(self, joint_position: float) -> np.ndarray:
        d = self.drawer
        assert d is not None
        c = self.drawer_tray_center(joint_position)
        front_y = c[1] + d['inner_size'][1] / 2.0 + d['wall'] + d['front_size'][1]
        return np.array([c[0], front_y + d['handle_offset'], d['handle_z']])

    def drawer_exposed_y(self, joint_position: float) -> tuple[float, float]:
        """The y range of the tray that lies outside the chest (open from above)."""
        d = self.drawer
        assert d is not None
        c = self.drawer_tray_center(joint_position)
        chest_front = d['chest_center'][1] + d['chest_size'][1] / 2.0
        tray_front = c[1] + d['inner_size'][1] / 2.0
        return chest_front, max(chest_front, tray_front)

    def box_object(self) -> ObjectState:
        b = self.box
        assert b is not None
        pos = [b['center'][0], b['center'][1], b['size'][2] / 2.0]
        return ObjectState(BOX, BOX, pos, [1, 0, 0, 0], b['size'])

    def container_object(self, state: WorldState | None = None) -> ObjectState:
        if state is not None and state.get(self.container) is not None:
            return state.object(self.container)
        return self.box_object() if self.box is not None else self.drawer_object(0.0)

    def in_container(self, state: WorldState, rod_name: str, *, margin: float = 0.0) -> bool:
        """Goal test: the rod's centre lies inside the container's inner footprint, below its rim."""
        rod = state.object(rod_name)
        p = rod.position
        if self.box is not None:
            b = self.box
            half_x = b['size'][0] / 2.0 - b['wall'] - margin
            half_y = b['size'][1] / 2.0 - b['wall'] - margin
            cx, cy = b['center']
            return abs(p[0] - cx) <= half_x and abs(p[1] - cy) <= half_y and p[2] < b['size'][2]
        d = self.drawer
        drawer = state.get(DRAWER)
        opening = drawer.joint_position if drawer is not None else 0.0
        c = self.drawer_tray_center(opening)
        half_x = d['inner_size'][0] / 2.0 - margin
        half_y = d['inner_size'][1] / 2.0 - margin
        top = d['bottom_z'] + d['inner_size'][2]
        return abs(p[0] - c[0]) <= half_x and abs(p[1] - c[1]) <= half_y and p[2] < top

    def box_floor_thickness(self) -> float:
        b = self.box
        assert b is not None
        return float(b.get('floor', b['wall']))

    def drawer_front_z(self) -> tuple[float, float]:
        """Bottom and top of the drawer's front panel: it starts at the tray's bottom plate."""
        d = self.drawer
        assert d is not None
        bottom = d['bottom_z'] - d['wall']
        return bottom, bottom + d['front_size'][2]

    def support_surfaces(self, drawer_opening: float = 0.0) -> list[Surface]:
        """The static surfaces of the scene (table, box floor and wall tops, chest top, drawer tray
        floor, rims and front panel) for a given drawer opening. Where two overlap, the higher one
        is the one reached first from above."""
        t = self.raw['table']
        tc, ts = t['center'], t['size']
        out = [Surface('table', (tc[0] - ts[0] / 2, tc[0] + ts[0] / 2), (tc[1] - ts[1] / 2, tc[1] + ts[1] / 2), 0.0)]
        if self.box is not None:
            b = self.box
            (cx, cy), (sx, sy, sz), w = b['center'], b['size'], b['wall']
            out.append(Surface('box_floor', (cx - sx / 2 + w, cx + sx / 2 - w), (cy - sy / 2 + w, cy + sy / 2 - w),
                               self.box_floor_thickness()))
            # the four walls: the outer footprint minus the inner one, as four strips
            for name, xr, yr in (('box_wall_-x', (cx - sx / 2, cx - sx / 2 + w), (cy - sy / 2, cy + sy / 2)),
                                 ('box_wall_+x', (cx + sx / 2 - w, cx + sx / 2), (cy - sy / 2, cy + sy / 2)),
                                 ('box_wall_-y', (cx - sx / 2, cx + sx / 2), (cy - sy / 2, cy - sy / 2 + w)),
                                 ('box_wall_+y', (cx - sx / 2, cx + sx / 2), (cy + sy / 2 - w, cy + sy / 2))):
                out.append(Surface(name, xr, yr, float(sz)))
        if self.drawer is not None:
            d = self.drawer
            (cx, cy), (sx, sy, sz) = d['chest_center'], d['chest_size']
            out.append(Surface('chest_top', (cx - sx / 2, cx + sx / 2), (cy - sy / 2, cy + sy / 2), float(sz)))
            tc = self.drawer_tray_center(drawer_opening)
            ix, w = d['inner_size'][0] / 2.0, d['wall']
            tray_front = tc[1] + d['inner_size'][1] / 2.0
            # the tray's front wall and the front panel before it, always outside the chest
            fx = d['front_size'][0] / 2.0
            out.append(Surface('drawer_front', (tc[0] - fx, tc[0] + fx),
                               (tray_front, tray_front + w + d['front_size'][1]), float(self.drawer_front_z()[1])))
            lo, hi = self.drawer_exposed_y(drawer_opening)
            if hi > lo:  # only the part of the tray outside the chest can be reached from above
                rim = d['bottom_z'] + d['inner_size'][2]
                out.append(Surface('drawer_floor', (tc[0] - ix, tc[0] + ix), (lo, hi), float(d['bottom_z'])))
                out.append(Surface('drawer_wall_-x', (tc[0] - ix - w, tc[0] - ix), (lo, hi), float(rim)))
                out.append(Surface('drawer_wall_+x', (tc[0] + ix, tc[0] + ix + w), (lo, hi), float(rim)))
        return out

    def support_below(self, x: float, y: float, z: float, drawer_opening: float = 0.0, *,
                      tolerance: float = 0.0) -> Surface:
        """The highest static surface under (x, y) whose top is at most `z` (+ tolerance): where a
        point falling straight down from height z comes to rest (the table's plane if none)."""
        best = Surface('table', (x, x), (y, y), 0.0)
        for s in self.support_surfaces(drawer_opening):
            if s.contains(x, y) and s.top <= z + tolerance and s.top >= best.top:
                best = s
        return best

    def start_state(self, rng: np.random.Generator) -> WorldState:
        """A world state drawn from the task's start distribution: rods lying level on the table
        (kept apart), the container, the drawer at a sampled opening, the gripper open at its
        start pose."""
        s = self.start
        objects = []
        for spec, (x, y, yaw) in zip(self.rods, sample_rod_layout(self, rng)):
            objects.append(ObjectState(spec.name, 'rod', [x, y, spec.size[2] / 2.0], quat_from_yaw(yaw), spec.size))
        if self.box is not None:
            objects.append(self.box_object())
        if self.drawer is not None:
            objects.append(self.drawer_object(float(rng.uniform(*s.get('drawer_opening', (0.0, 0.0))))))
        return WorldState(s['ee_position'], gripper_down_quat(0.0), s['gripper_width'], objects)

    def in_workspace(self, xyz: np.ndarray) -> str | None:
        """None when inside; otherwise a message naming the axis that is outside."""
        for axis, value in zip('xyz', xyz):
            lo, hi = self.workspace[axis]
            if not (lo <= value <= hi):
                return f'{axis}={value:.3f} is outside the workspace [{lo}, {hi}]'
        return None


def task_for_state(state: WorldState) -> Task:
    """The task a world state belongs to: a state with a drawer is RodInDrawer."""
    return load_task('rod_in_drawer' if state.get(DRAWER) is not None else 'rod_in_box')


def task_dir() -> pathlib.Path:
    return pathlib.Path(str(importlib.resources.files('mde_models') / 'tasks'))


_CACHE: dict[str, Task] = {}


def load_task(name: str) -> Task:
    """Load a task by name (`rod_in_box`, `rod_in_drawer`) or from a YAML path."""
    if name in _CACHE:
        return _CACHE[name]
    path = pathlib.Path(name) if name.endswith('.yaml') else task_dir() / f'{name}.yaml'
    if not path.is_file():
        raise TaskError(f'unknown task {name!r}: expected one of {", ".join(TASK_NAMES)}')
    raw = yaml.safe_load(path.read_text())
    rods = [RodSpec(r['name'], r['color'], tuple(float(v) for v in r['size']), float(r['mass']))
            for r in raw['rods']]
    task = Task(raw['name'], raw, rods)
    _CACHE[name] = task
    return task


def sample_rod_layout(task: Task, rng: np.random.Generator, *, max_tries: int = 1000) -> list[tuple[float, float, float]]:
    """Sample (x, y, yaw) for every rod from the task's start distribution, rods kept apart."""
    s = task.start
    for _ in range(max_tries):
        poses = [(rng.uniform(*s['rod_x']), rng.uniform(*s['rod_y']), rng.uniform(*s['rod_yaw']))
                 for _ in task.rods]
        if all(_segment_gap(poses[i], task.rods[i].size[0], poses[j], task.rods[j].size[0]) >= s['min_rod_gap']
               for i in range(len(poses)) for j in range(i + 1, len(poses))):
            return poses
    raise TaskError(f'could not place the rods of {task.name} apart in {max_tries} tries')


def _segment_gap(a, la, b, lb, samples: int = 21) -> float:
    """Closest distance between two rod axes (sampled; exact enough for a layout check)."""
    ta = np.linspace(-la / 2, la / 2, samples)
    tb = np.linspace(-lb / 2, lb / 2, samples)
    pa = np.stack([a[0] + ta * math.cos(a[2]), a[1] + ta * math.sin(a[2])], axis=1)
    pb = np.stack([b[0] + tb * math.cos(b[2]), b[1] + tb * math.sin(b[2])], axis=1)
    return float(np.min(np.linalg.norm(pa[:, None, :] - pb[None, :, :], axis=2)))
