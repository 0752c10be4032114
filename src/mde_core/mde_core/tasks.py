"""Task definitions: scene geometry, start distribution, goal test. Loaded from YAML files.

The YAML files in `mde_core/tasks/` are the single source of the task's numbers (geometry,
start distribution, goal, models, skills, generators, planner): the emulated world, the simulator
model, the analytical models and the planner all read them from here. What both tasks share is
written once in `tasks/common.yaml`, which each task file includes. The emulated world's physics
and cameras are in mde_core/config/world.yaml, read through world_config().
"""
from __future__ import annotations

import importlib.resources
import math
import pathlib
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import yaml

from .geometry import gripper_down_quat, pitch_of_axis, quat_from_yaw, quat_to_matrix
from .world import BOX, DRAWER, ObjectState, WorldState, held_object

# The paper's two tasks. The stack's tasks are every task file in tasks/ but common.yaml (a new
# task is a new file there), the paper's first, then the others by name: today a third,
# rod_under_bar, in which the fast models are not enough.
PAPER_TASKS = ('rod_in_box', 'rod_in_drawer')


def _shipped_task_names() -> tuple[str, ...]:
    here = importlib.resources.files('mde_core') / 'tasks'
    names = sorted(p.name.removesuffix('.yaml') for p in here.iterdir()
                   if p.name.endswith('.yaml') and p.name != 'common.yaml')
    return tuple([n for n in PAPER_TASKS if n in names] + [n for n in names if n not in PAPER_TASKS])


TASK_NAMES = _shipped_task_names()
# A rod resting against a wall or on the floor overlaps it by up to a few millimetres (soft
# contacts); the goal test forgives that much.
GOAL_CONTACT_TOL = 0.003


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
class Obstacle:
    """A fixed box of the scene (a task file's `obstacles:` entry): centre and full size (m),
    turned by yaw about z."""
    name: str
    center: tuple[float, ...]
    size: tuple[float, ...]
    yaw: float = 0.0

    @property
    def bottom(self) -> float:
        return self.center[2] - self.size[2] / 2.0

    def corners_xy(self) -> np.ndarray:
        """Its footprint on the table plane, 4 x 2."""
        return _rectangle(self.center[0], self.center[1], self.size[0], self.size[1], self.yaw)


def _rectangle(x: float, y: float, length: float, width: float, yaw: float) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    u, v = np.array([c, s]) * length / 2.0, np.array([-s, c]) * width / 2.0
    centre = np.array([x, y])
    return np.array([centre + u + v, centre - u + v, centre - u - v, centre + u - v])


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
    def physics(self) -> dict[str, Any]:
        """The emulated world's physics set (mde_core's world.yaml: one set for every task)."""
        return dict(world_config()['physics'])

    @property
    def cameras(self) -> dict[str, Any]:
        """The emulated world's fixed cameras (mde_core's world.yaml)."""
        return dict(world_config()['cameras'])

    @property
    def start(self) -> dict[str, Any]:
        return self.raw['start']

    @property
    def default_models(self) -> list[str]:
        return list(self.raw['models'])

    def model_options(self, model: str) -> dict[str, Any]:
        """The options this task gives one model over its defaults (models.yaml): the task file's
        `model_options.<model>`, {} where it has none. A contact-rich step may need a finer
        simulation in one task only; the other tasks' predictions stay as they are."""
        section = self.raw.get('model_options') or {}
        if not isinstance(section, dict):
            raise TaskError(f'task {self.name}: model_options must map a model name to its options, got {section!r}')
        opts = section.get(model) or {}
        if not isinstance(opts, dict):
            raise TaskError(f'task {self.name}: model_options.{model} must map option names to values, got {opts!r}')
        return dict(opts)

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

    # --- the goal test ---------------------------------------------------------------------
    def container_inner(self, state: WorldState | None = None) -> tuple[np.ndarray, np.ndarray, str]:
        """The container's inner volume as an axis-aligned box (low corner, high corner; the high
        z is the rim) and the container's name, for the drawer at the state's opening."""
        if self.box is not None:
            b = self.box
            cx, cy = b['center']
            hx, hy = b['size'][0] / 2.0 - b['wall'], b['size'][1] / 2.0 - b['wall']
            return (np.array([cx - hx, cy - hy, self.box_floor_thickness()]),
                    np.array([cx + hx, cy + hy, float(b['size'][2])]), BOX)
        d = self.drawer
        assert d is not None   # load_task: a task without a box has a drawer
        drawer = state.get(DRAWER) if state is not None else None
        c = self.drawer_tray_center(drawer.joint_position if drawer is not None else 0.0)
        hx, hy = d['inner_size'][0] / 2.0, d['inner_size'][1] / 2.0
        return (np.array([c[0] - hx, c[1] - hy, float(d['bottom_z'])]),
                np.array([c[0] + hx, c[1] + hy, float(d['bottom_z'] + d['inner_size'][2])]), DRAWER)

    def goal_problem(self, state: WorldState, rod_name: str, *, margin: float = 0.0) -> str:
        """Why the rod does not lie in the container ('' when it does): every corner of the rod's
        body (from its pose and size, tilt included) must lie within the container's inner walls and
        below its rim, its centre above the floor, and the rod must not be held. `margin` shrinks the
        inner volume's sides; GOAL_CONTACT_TOL allows for a rod pressed against a wall or the floor (contact penetration)."""
        rod = state.object(rod_name)
        held = held_object(state)
        if rod.held or (held is not None and held.name == rod_name):
            return f'{rod_name} is held by the gripper'
        lo, hi, name = self.container_inner(state)
        corners = rod_corners(rod)
        tol = GOAL_CONTACT_TOL - margin
        above = float(np.max(corners[:, 2]) - hi[2])
        if above > 0.0 and self.goal_below_rim:
            return f'{rod_name} reaches {above:.3f} m above the {name} rim (pitch {math.degrees(pitch_of_axis(rod.quaternion)):.0f} deg)'
        for axis, label in ((0, 'x'), (1, 'y')):
            out_lo = float(lo[axis] - np.min(corners[:, axis])) - tol
            out_hi = float(np.max(corners[:, axis]) - hi[axis]) - tol
            if out_lo > 0.0 or out_hi > 0.0:
                side, by = ('-', out_lo) if out_lo >= out_hi else ('+', out_hi)
                return f'{rod_name} reaches {by:.3f} m beyond the {name}\'s {side}{label} inner wall'
        # No rod lies in the floor: a lowest corner a few millimetres into it is a pose perceived a
        # little low or tilted (depth noise; a closed loop would otherwise try to pick a rod out of
        # the box it lies in). Under the floor (on the table beneath an open drawer's tray) is a
        # rod whose centre line is below the floor's top.
        under = float(lo[2] - rod.position[2])
        if under > GOAL_CONTACT_TOL:
            return f'{rod_name} lies {under:.3f} m under the {name} floor'
        return ''

    @property
    def goal_below_rim(self) -> bool:
        """The task file's goal.below_rim: the whole rod below the container's rim (default), or
        inside its walls only, its top free to reach above the rim (a rod standing in a box)."""
        return bool((self.raw.get('goal') or {}).get('below_rim', True))

    def in_container(self, state: WorldState, rod_name: str, *, margin: float = 0.0) -> bool:
        """Goal test: the rod lies in the container, its whole body inside the inner volume and
        below the rim (goal_problem says why not)."""
        return self.goal_problem(state, rod_name, margin=margin) == ''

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

    # --- where rods may start ----------------------------------------------------------------
    def keep_out(self) -> list[tuple[str, tuple[float, float], tuple[float, float]]]:
        """Table-plane rectangles (name, x range, y range) that no start rod, nor the hand that
        picks it, may overlap: the box; or the chest and the drawer's tray, front panel and handle
        at the slide's full opening (the drawer sweeps all of it while it opens, and the lifted rod
        rises straight up from where it lay)."""
        if self.box is not None:
            b = self.box
            (cx, cy), (sx, sy, _) = b['center'], b['size']
            return [('box', (cx - sx / 2, cx + sx / 2), (cy - sy / 2, cy + sy / 2))]
        d = self.drawer
        assert d is not None   # load_task: a task without a box has a drawer
        (cx, cy), (sx, sy, _) = d['chest_center'], d['chest_size']
        full = float(d['slide'][1])
        tc = self.drawer_tray_center(full)
        ix, iy, w = d['inner_size'][0] / 2.0, d['inner_size'][1] / 2.0, d['wall']
        tray_front = tc[1] + iy + w
        panel_front = tray_front + d['front_size'][1]
        handle = self.drawer_handle_position(full)
        return [('chest', (cx - sx / 2, cx + sx / 2), (cy - sy / 2, cy + sy / 2)),
                ('drawer_tray', (tc[0] - ix - w, tc[0] + ix + w), (tc[1] - iy - w, tray_front)),
                ('drawer_front', (tc[0] - d['front_size'][0] / 2, tc[0] + d['front_size'][0] / 2), (tray_front, panel_front)),
                ('drawer_handle', (tc[0] - d['handle_size'][0] / 2, tc[0] + d['handle_size'][0] / 2),
                 (panel_front, float(handle[1] + d['handle_size'][1] / 2)))]

    def pick_footprint(self, x: float, y: float, yaw: float, spec: RodSpec) -> np.ndarray:
        """Corners (4, 2) of what a pick of a rod lying at (x, y, yaw) covers in the table plane:
        the hand (start.hand_footprint: its extent along and across the rod) at any grasp point
        along the rod, and the rod itself."""
        along, across = (float(v) for v in self.start['hand_footprint'])
        return _rectangle(x, y, spec.size[0] + along, max(across, spec.size[1]), yaw)

    def overhead_view(self, z: float) -> tuple[tuple[float, float], tuple[float, float]]:
        """The x and y range of the plane at height z that the overhead camera sees (it looks
        straight down, image right = world -y, so its wide image axis runs along y)."""
        cam = self.cameras['overhead']
        (px, py, pz), t = cam['pos'], math.tan(math.radians(float(cam['fovy'])) / 2.0)
        hx = (pz - z) * t
        hy = hx * float(cam.get('aspect', 4.0 / 3.0))
        return (px - hx, px + hx), (py - hy, py + hy)

    def start_problem(self, x: float, y: float, yaw: float, spec: RodSpec) -> str:
        """'' when a rod may start at (x, y, yaw); otherwise why not: its pick footprint overlaps
        a keep-out rectangle, or the rod is not fully in the overhead camera's view (less
        start.view_margin)."""
        fp = self.pick_footprint(x, y, yaw, spec)
        for near, (x0, x1), (y0, y1) in self.keep_out():
            if _polygons_overlap(fp, np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]])):
                return f'{spec.name}: a pick at ({x:.3f}, {y:.3f}, yaw {yaw:.2f}) would overlap the {near}'
        (x0, x1), (y0, y1) = self.overhead_view(float(spec.size[2]))
        m = float(self.start.get('view_margin', 0.0))
        ends = np.array([[x, y]]) + np.outer([-1.0, 1.0], [math.cos(yaw), math.sin(yaw)]) * spec.size[0] / 2.0
        if ends[:, 0].min() < x0 + m or ends[:, 0].max() > x1 - m or ends[:, 1].min() < y0 + m or ends[:, 1].max() > y1 - m:
            return f'{spec.name}: an end of the rod at ({x:.3f}, {y:.3f}, yaw {yaw:.2f}) is out of the overhead view'
        return ''

    def start_clearance(self, x: float, y: float, yaw: float, spec: RodSpec) -> tuple[float, str]:
        """The smallest gap (m; negative: they overlap) between a rod's pick footprint and the
        keep-out rectangles, and the rectangle it is nearest to."""
        fp = self.pick_footprint(x, y, yaw, spec)
        best, name = math.inf, ''
        for n, (x0, x1), (y0, y1) in self.keep_out():
            gap = _polygon_gap(fp, np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]]))
            if gap < best:
                best, name = gap, n
        return best, name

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
    return pathlib.Path(str(importlib.resources.files('mde_core') / 'tasks'))


_CACHE: dict[str, Task] = {}
_WORLD: dict[str, Any] = {}


def world_config() -> dict[str, Any]:
    """The emulated world's physics and cameras: mde_core/config/world.yaml, their one home (read by
    the task geometry, the simulator model and the emulated arm alike)."""
    if not _WORLD:
        try:
            text = (importlib.resources.files('mde_core') / 'config' / 'world.yaml').read_text()
        except (ModuleNotFoundError, FileNotFoundError) as exc:
            raise TaskError(f'the emulated world\'s physics and cameras (mde_core/config/world.yaml) '
                            f'cannot be read: {exc}') from None
        _WORLD.update(yaml.safe_load(text))
    return _WORLD


def _merged(base: dict, over: dict) -> dict:
    """`over` on top of `base`: mappings merge key by key, anything else is replaced whole."""
    out = dict(base)
    for k, v in over.items():
        out[k] = _merged(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out


def _read_task_file(path: pathlib.Path, seen: tuple = ()) -> dict[str, Any]:
    """A task file with the files it includes (`include:`, relative to it) merged under it."""
    if path in seen:
        raise TaskError(f'task file {path.name} includes itself')
    raw = yaml.safe_load(path.read_text()) or {}
    includes = raw.pop('include', None) or []
    base: dict[str, Any] = {}
    for inc in [includes] if isinstance(includes, str) else includes:
        inc_path = path.parent / inc
        if not inc_path.is_file():
            raise TaskError(f'task file {path.name} includes {inc!r}, which does not exist')
        base = _merged(base, _read_task_file(inc_path, seen + (path,)))
    return _merged(base, raw)


def obstacles_of(task: Task) -> list[Obstacle]:
    """The task file's fixed obstacles (`obstacles:`, static boxes; scene_mjcf builds them), each
    with its name, centre, full size and yaw; [] for a task without any."""
    out = []
    for i, ob in enumerate(task.raw.get('obstacles') or []):
        name = str(ob.get('name', i))
        try:
            center = tuple(float(v) for v in ob['center'])
            size = tuple(float(v) for v in ob['size'])
        except (KeyError, TypeError, ValueError):
            raise TaskError(f'task {task.name}: obstacle {name!r} needs a center and a size of 3 numbers each') from None
        if len(center) != 3 or len(size) != 3 or min(size) <= 0.0:
            raise TaskError(f'task {task.name}: obstacle {name!r} needs a center and a positive size of 3 numbers each')
        out.append(Obstacle(name, center, size, float(ob.get('yaw', 0.0))))
    return out


def grasp_blocked(task: Task, x: float, y: float, z: float, yaw: float) -> str:
    """'' when the hand can come down to a grasp at (x, y, z) with heading yaw; otherwise the fixed
    obstacle in its way: one whose footprint meets the hand's (start.hand_footprint, along and
    across the grasped rod) and that lies between the grasp's height and the transit height, which
    the hand descends through."""
    along, across = (float(v) for v in task.start['hand_footprint'])
    hand = _rectangle(x, y, along, across, yaw)
    for ob in obstacles_of(task):
        if ob.bottom < task.transit_height and ob.center[2] + ob.size[2] / 2.0 > z \
                and _polygons_overlap(hand, ob.corners_xy()):
            return f'the hand coming down to ({x:.3f}, {y:.3f}) meets the fixed obstacle {ob.name!r}'
    return ''


def d_max_by_skill() -> dict[str, float]:
    """Each skill's d_max (m): a model's precondition for a skill call holds where the predicted
    deviation is below it. Its one home is the task files (`planner.d_max`, in tasks/common.yaml);
    a skill two tasks share must have one d_max (an MDE artifact holds one per skill and model)."""
    out: dict[str, float] = {}
    where: dict[str, str] = {}
    for name in TASK_NAMES:
        for skill, value in (load_task(name).raw.get('planner', {}).get('d_max') or {}).items():
            v = float(value)
            if not (math.isfinite(v) and v > 0):
                raise TaskError(f'{name}: planner.d_max.{skill} must be a positive number of metres, got {value!r}')
            if skill in out and out[skill] != v:
                raise TaskError(f'planner.d_max.{skill} is {out[skill]} in {where[skill]} but {v} in {name}: '
                                'a skill has one d_max')
            out[skill], where[skill] = v, name
    return out


def load_task(name: str) -> Task:
    """Load a task by name (TASK_NAMES: `rod_in_box`, `rod_in_drawer`, `rod_under_bar`) or from a YAML path."""
    if name in _CACHE:
        return _CACHE[name]
    path = pathlib.Path(name) if name.endswith('.yaml') else task_dir() / f'{name}.yaml'
    if not path.is_file():
        raise TaskError(f'unknown task {name!r}: expected one of {", ".join(TASK_NAMES)}')
    raw = _read_task_file(path)
    if raw.get('box') is None and raw.get('drawer') is None:
        raise TaskError(f'task file {path.name} has neither a box nor a drawer section')
    task = Task(raw['name'], raw, [_rod_spec(r, path) for r in raw['rods']])
    _CACHE[name] = task
    return task


def _rod_spec(r: dict[str, Any], path: pathlib.Path) -> RodSpec:
    size = tuple(float(v) for v in r['size'])
    if len(size) != 3:
        raise TaskError(f'task file {path.name}: rod {r["name"]!r} has a size of {len(size)} numbers, not 3 (x y z)')
    return RodSpec(r['name'], r['color'], size, float(r['mass']))


def sample_rod_layout(task: Task, rng: np.random.Generator, *, max_tries: int = 1000) -> list[tuple[float, float, float]]:
    """Sample (x, y, yaw) for every rod from the task's start distribution: uniform in the ranges,
    rods kept apart, and rejected where a rod or the hand picking it would overlap the container
    (Task.keep_out) or a rod is not fully in the overhead view (Task.start_problem)."""
    s = task.start

    def one(spec: RodSpec) -> tuple[float, float, float]:
        # each rod's own constraints do not depend on the other rod: rejecting them one rod at a
        # time gives the same distribution as rejecting whole layouts, far faster
        for _ in range(max_tries):
            pose = (rng.uniform(*s['rod_x']), rng.uniform(*s['rod_y']), rng.uniform(*s['rod_yaw']))
            if not task.start_problem(*pose, spec):
                return pose
        raise TaskError(f'no start pose of {spec.name} in {task.name} keeps clear of the container and in view '
                        f'in {max_tries} tries: {task.start_problem(*pose, spec)}')
    for _ in range(max_tries):
        poses = [one(spec) for spec in task.rods]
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


def rod_corners(rod: ObjectState) -> np.ndarray:
    """The 8 corners of a rod's body (a box of its size at its pose), world frame, shape (8, 3)."""
    half = rod.size / 2.0
    signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], dtype=float)
    return rod.position + (signs * half) @ quat_to_matrix(rod.quaternion).T


def _polygons_overlap(a: np.ndarray, b: np.ndarray) -> bool:
    """Whether two convex polygons (corners in order, shape (n, 2)) overlap: no edge normal of
    either separates them (separating-axis test)."""
    edges = np.vstack([a[list(range(1, len(a))) + [0]] - a, b[list(range(1, len(b))) + [0]] - b])
    normals = np.stack([-edges[:, 1], edges[:, 0]], axis=1)
    pa, pb = a @ normals.T, b @ normals.T
    return not bool(np.any((pa.max(axis=0) < pb.min(axis=0)) | (pb.max(axis=0) < pa.min(axis=0))))


def _polygon_gap(a: np.ndarray, b: np.ndarray) -> float:
    """Distance between two convex polygons (corners in order, shape (n, 2)); -1 when they overlap."""
    if _polygons_overlap(a, b):
        return -1.0

    def point_segment(p, q0, q1):
        d = q1 - q0
        t = float(np.clip(np.dot(p - q0, d) / max(float(np.dot(d, d)), 1e-18), 0.0, 1.0))
        return float(np.linalg.norm(p - (q0 + t * d)))
    return min(point_segment(p, poly[i], poly[(i + 1) % len(poly)])
               for src, poly in ((a, b), (b, a)) for p in src for i in range(len(poly)))
