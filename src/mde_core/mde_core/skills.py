"""Skill definitions shared by the emulated arm, the models and the planner.

A skill call names a skill, a target object and a parameter vector:
  pick           [x, y, z, yaw]               grasp frame at the rod; fingers close along the frame's y
  lift_and_drop  [x, y, z, yaw]               release pose above the container
  open_drawer    [x, start_y, z, yaw, end_y]  grasp the drawer handle at start_y, pull to end_y

Here live, in one place: the parameter layout, input validation (errors name what is wrong), each
skill's own precondition (when the skill is applicable at all, separate from any model's
precondition), the task-oriented parameter generators of the paper, the nominal
end-effector path a skill follows (its cost), and what an arm reports after running a skill
(SkillResult: the emulated arm and the real one alike).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .geometry import axis_of, pitch_of_axis, quat_from_yaw, quat_multiply, quat_to_matrix, rod_offset, wrap_half_turn, yaw_of
from .tasks import Task, grasp_blocked, rod_corners, task_for_state
from .world import BOX, DRAWER, ROD, ObjectState, SkillCall, WorldState, held_object

GRIPPER_OPEN = 0.08      # the Panda hand's full opening (m)
DROP_RELEASE_WIDTH = 0.035  # lift_and_drop opens the fingers to this width (paper)
PICK_LATERAL_TOL = 0.03     # a pick's grasp point must lie this close to the rod's axis (m)
# A rod pitched more than this stands (or leans steeply) on an end: the pick grasps a rod from
# above across its axis, and the hand coming down over a standing rod meets its top end with the
# palm before the fingers reach the grasp point. No pick is generated for it, and a pick call on it
# does not hold: a person lays it down (standing_problem says so).
STANDING_PITCH_DEG = 60.0


class SkillError(ValueError):
    """A skill call that cannot be executed or predicted, with a message saying why."""


@dataclass
class SkillResult:
    """What an arm reports after running a skill (the emulated world, the franka backend)."""
    success: bool           # the skill's controller ran all its phases (not: the world did what a model said)
    message: str
    final_state: WorldState
    duration_s: float       # emulation: simulated seconds; hardware: wall seconds
    canceled: bool = False
    # '' when nothing went wrong; 'missed': a pick's fingers closed on nothing; 'lost': the rod
    # that should stay held left the fingers (the message says when); 'fault': the arm stopped
    # itself (a real arm's reflex or another error it raised); 'unavailable': the arm took nothing
    # (unreachable, or refusing every skill until it is recovered from a fault). All come with
    # success False.
    outcome: str = ''


@dataclass(frozen=True)
class SkillSpec:
    name: str
    params: tuple[str, ...]
    target_kinds: tuple[str, ...]


SKILLS: dict[str, SkillSpec] = {
    'pick': SkillSpec('pick', ('x', 'y', 'z', 'yaw'), (ROD,)),
    'lift_and_drop': SkillSpec('lift_and_drop', ('x', 'y', 'z', 'yaw'), (BOX, DRAWER)),
    'open_drawer': SkillSpec('open_drawer', ('x', 'start_y', 'z', 'yaw', 'end_y'), (DRAWER,)),
}


def validate(call: SkillCall, state: WorldState, task: Task) -> None:
    """Raise SkillError if the call is malformed for this state and task."""
    spec = validate_params(call, task)
    target = state.get(call.target)
    if target is None:
        raise SkillError(f'unknown target {call.target!r} for {call.skill}: the world has {state.names()}')
    if target.kind not in spec.target_kinds:
        raise SkillError(f'{call.skill} cannot act on {call.target!r} (a {target.kind}); '
                         f'it takes a {" or ".join(spec.target_kinds)}')


def validate_params(call: SkillCall, task: Task) -> SkillSpec:
    """What can be checked without a world state: the skill, its parameter count, finite values,
    the workspace. Returns the skill's spec; raises SkillError naming the problem."""
    spec = SKILLS.get(call.skill)
    if spec is None:
        raise SkillError(f'unknown skill {call.skill!r}: expected one of {", ".join(SKILLS)}')
    if len(call.params) != len(spec.params):
        raise SkillError(f'{call.skill} takes {len(spec.params)} params {list(spec.params)}, got {len(call.params)}')
    if not np.all(np.isfinite(call.params)):
        bad = [spec.params[i] for i, v in enumerate(call.params) if not math.isfinite(v)]
        raise SkillError(f'{call.skill} params hold NaN or infinite values: {", ".join(bad)}')
    for xyz in _param_points(call):
        problem = task.in_workspace(xyz)
        if problem:
            raise SkillError(f'{call.skill}: {problem}')
    return spec


def _param_points(call: SkillCall) -> list[np.ndarray]:
    p = call.params
    if call.skill == 'open_drawer':
        return [np.array([p[0], p[1], p[2]]), np.array([p[0], p[4], p[2]])]
    return [np.array(p[:3])]


def precondition(call: SkillCall, state: WorldState, task: Task) -> tuple[bool, str]:
    """The skill's own precondition: (holds, reason when it does not). Assumes a valid call.

    The one place that decides whether a skill can run from a state. Everyone else defers to it:
    the planner's search (through the models, models/base.py) and its plan execution before each
    step (mde_planner.execution), the bridge (backends.py, on the state its client sent) and the
    emulator (on its true state), which ask again only to refuse a bad call from any client."""
    held = held_object(state)
    p = call.params
    if call.skill == 'pick':
        if held is not None:
            return False, f'pick needs an empty gripper; {held.name} is held'
        rod = state.object(call.target)
        standing = standing_problem(rod)
        if standing:
            return False, standing
        along, lateral = rod_offset(rod.position, rod.quaternion, [p[0], p[1], 0.0], planar=True)
        if abs(along) > rod.size[0] / 2.0 or lateral > PICK_LATERAL_TOL:
            return False, f'pick grasp point is not on {rod.name} (along {along:.3f}, lateral {lateral:.3f})'
        if abs(wrap_half_turn(p[3] - rod.yaw)) > math.radians(30):
            return False, f'pick yaw is not across {rod.name}'
        return True, ''
    if call.skill == 'lift_and_drop':
        if held is None:
            return False, 'lift_and_drop needs a rod between the fingers'
        return True, ''
    if call.skill == 'open_drawer':
        if held is not None:
            return False, f'open_drawer needs an empty gripper; {held.name} is held'
        if p[4] <= p[1]:
            return False, 'open_drawer must pull towards +y (end_y > start_y)'
        return True, ''
    return False, f'unknown skill {call.skill!r}'


# --- the skills' phases, defined once ------------------------------------------------------------
# Every executor of a skill (the emulated arm's controllers, the franka-interface backend, the
# simulator model) and its cost (the nominal path) read these phases; none writes its own.
# A move's target names, per axis, a parameter of the call (or 'ee.x' / 'ee.y' / 'ee.z': where the
# grasp frame was when the skill began); `lifted` raises it to at least the task's transit height.
# A move's speed names the executor's speed setting (transit, approach, lift, pull); a grip's
# width names a width (open: GRIPPER_OPEN, pregrasp: the executor's drawer pre-grasp width,
# release: DROP_RELEASE_WIDTH, closed: squeeze). `rise` moves only when the hand starts more than
# RISE_SLACK below the transit height (the path's corner is there either way).

RISE_SLACK = 0.005


@dataclass(frozen=True)
class Phase:
    name: str                      # the phase as feedback names it
    action: str                    # 'move' | 'grip'
    to: tuple[str, str, str] | tuple[()] = ()  # move: the target's x, y, z sources (a grip: none)
    lifted: bool = False           # move: z at least the transit height
    speed: str = ''                # move: which speed setting
    yaw: str = 'yaw'               # move: 'yaw' (the call's) or 'current' (keep the hand's heading)
    rise: bool = False             # move: only when starting below the transit height
    width: str = ''                # grip: which width
    grasp: bool = False            # grip: squeeze (the target must be held from here on)
    release: bool = False          # grip: the hand lets go of what it holds or pulls


_RISE = ('ee.x', 'ee.y', 'ee.z')
PHASES: dict[str, tuple[Phase, ...]] = {
    'pick': (
        Phase('open', 'grip', width='open'),
        Phase('transit', 'move', _RISE, lifted=True, speed='lift', yaw='current', rise=True),
        Phase('transit', 'move', ('x', 'y', 'z'), lifted=True, speed='transit'),
        Phase('descend', 'move', ('x', 'y', 'z'), speed='approach'),
        Phase('grasp', 'grip', width='closed', grasp=True),
        Phase('lift', 'move', ('x', 'y', 'z'), lifted=True, speed='lift'),
    ),
    # starts holding a rod; no half turn of the yaw: the held rod turns with the hand
    'lift_and_drop': (
        Phase('lift', 'move', _RISE, lifted=True, speed='lift', yaw='current', rise=True),
        Phase('transit', 'move', ('x', 'y', 'z'), lifted=True, speed='transit'),
        Phase('descend', 'move', ('x', 'y', 'z'), speed='approach'),
        Phase('release', 'grip', width='release', release=True),
        Phase('rise', 'move', ('x', 'y', 'z'), lifted=True, speed='lift'),
    ),
    'open_drawer': (
        Phase('open', 'grip', width='pregrasp'),
        Phase('transit', 'move', _RISE, lifted=True, speed='lift', yaw='current', rise=True),
        Phase('transit', 'move', ('x', 'start_y', 'z'), lifted=True, speed='transit'),
        Phase('descend', 'move', ('x', 'start_y', 'z'), speed='approach'),
        Phase('grasp', 'grip', width='closed', grasp=True),
        Phase('pull', 'move', ('x', 'end_y', 'z'), speed='pull'),
        Phase('release', 'grip', width='pregrasp', release=True),
        Phase('rise', 'move', ('x', 'end_y', 'z'), lifted=True, speed='lift'),
        Phase('open', 'grip', width='open'),
    ),
}
STARTS_HOLDING = frozenset({'lift_and_drop'})   # skills that begin with a rod between the fingers
HALF_TURN_GRASP = frozenset({'pick', 'open_drawer'})  # yaw and yaw + pi grasp alike
WIDTHS = {'open': GRIPPER_OPEN, 'release': DROP_RELEASE_WIDTH, 'closed': 0.0}


@dataclass(frozen=True)
class Step:
    """One phase of one call, resolved: a move's target point (world, grasp frame) or a grip."""
    phase: Phase
    point: np.ndarray | None = None
    yaw: float | None = None          # None: keep the hand's current heading

    @property
    def name(self) -> str:
        return self.phase.name


def steps(call: SkillCall, start: np.ndarray, task: Task) -> list[Step]:
    """The call's phases with their targets resolved, from the grasp frame's start position."""
    spec = SKILLS[call.skill]
    values = dict(zip(spec.params, (float(v) for v in call.params)))
    values.update({'ee.x': float(start[0]), 'ee.y': float(start[1]), 'ee.z': float(start[2])})
    h = task.transit_height
    out = []
    for ph in PHASES[call.skill]:
        if ph.action != 'move':
            out.append(Step(ph))
            continue
        x, y, z = (values[k] for k in ph.to)
        out.append(Step(ph, np.array([x, y, max(h, z) if ph.lifted else z]),
                        None if ph.yaw == 'current' else values['yaw']))
    return out


def executed(call: SkillCall, start: np.ndarray, task: Task) -> list[Step]:
    """The steps an executor runs: all of them but a rise that is not needed."""
    h = task.transit_height
    return [s for s in steps(call, start, task) if not (s.phase.rise and start[2] >= h - RISE_SLACK)]


def width_of(phase: Phase, pregrasp: float) -> float:
    return pregrasp if phase.width == 'pregrasp' else WIDTHS[phase.width]


def nominal_ee_path(state: WorldState, call: SkillCall, task: Task) -> list[np.ndarray]:
    """Way-points of the grasp frame as the skill's controller drives it (the paper's structure:
    rise to the transit height, move over, descend, act): the start and every move's target,
    as skills.steps resolves them."""
    return [state.ee_position.copy()] + [np.array(p) for p in _path_points(state.ee_position, call, task)[1:]]


def _path_points(start, call: SkillCall, task: Task) -> list[tuple[float, float, float]]:
    """The start and the move targets as plain floats: this is the planner's cost, called per
    edge, where numpy's per-call overhead on 3-vectors would dominate."""
    src = [float(v) for v in call.params] + [0.0] * (5 - len(call.params)) + [float(v) for v in start]
    h = task.transit_height
    pts = [(src[5], src[6], src[7])]
    for ix, iy, iz, lifted in _path_rows(call.skill):
        z = src[iz]
        pts.append((src[ix], src[iy], max(h, z) if lifted else z))
    return pts


def path_length(points: list[np.ndarray]) -> float:
    return float(sum(np.linalg.norm(b - a) for a, b in zip(points[:-1], points[1:])))


def skill_cost(state: WorldState, call: SkillCall, task: Task) -> float:
    """The paper's cost: the end-effector path length of the skill."""
    pts = _path_points(state.ee_position, call, task)
    return sum(math.dist(a, b) for a, b in zip(pts[:-1], pts[1:]))


def _path_rows(skill: str) -> list[tuple[int, int, int, bool]]:
    idx, lifted = _path_table(skill)
    hit = _ROWS.get(skill)
    if hit is not None and hit[0] is idx:
        return hit[1]
    rows = [(int(a), int(b), int(c), bool(f)) for (a, b, c), f in zip(idx, lifted)]
    _ROWS[skill] = (idx, rows)
    return rows


_ROWS: dict[str, tuple] = {}
_TABLES: dict[str, tuple] = {}


def _path_table(skill: str) -> tuple[np.ndarray, np.ndarray]:
    """A skill's move targets as gather indices: (moves, 3) column indices into [params (5
    columns), start (3 columns)] and (moves,) lifted flags. Built from PHASES, rebuilt if the
    skill's phases are replaced."""
    phases = PHASES[skill]
    hit = _TABLES.get(skill)
    if hit is not None and hit[0] is phases:
        return hit[1]
    cols = {name: i for i, name in enumerate(SKILLS[skill].params)}
    cols.update({'ee.x': 5, 'ee.y': 6, 'ee.z': 7})
    ms = [ph for ph in phases if ph.action == 'move']
    table = (np.array([[cols[k] for k in ph.to] for ph in ms]), np.array([ph.lifted for ph in ms]))
    _TABLES[skill] = (phases, table)
    return table


_BATCH_POINTS = 6   # the most way-points of any skill (open_drawer: start + 5 moves)


def _padded(skill: str) -> tuple[np.ndarray, np.ndarray]:
    """The batch form's table: a shorter path repeats its last way-point."""
    table = _path_table(skill)
    hit = _PADDED.get(skill)
    if hit is not None and hit[0] is table:
        return hit[1]
    idx, lifted = table
    pad = _BATCH_POINTS - 1 - len(idx)
    padded = np.vstack([idx, np.repeat(idx[-1:], pad, 0)]), np.concatenate([lifted, np.repeat(lifted[-1:], pad)])
    _PADDED[skill] = (table, padded)
    return padded


_PADDED: dict[str, tuple] = {}


def nominal_ee_paths(start: np.ndarray, skills: np.ndarray, params: np.ndarray, task: Task) -> np.ndarray:
    """nominal_ee_path over a batch: start (N, 3) ee positions, skills (N,) True where the call is
    an open_drawer, params (N, 5) (NaN-padded). (N, 6, 3) way-points; a pick or lift_and_drop
    repeats its last one (a segment of length 0). pick and lift_and_drop share their path (one
    table serves both; test_skill_phases checks it), open_drawer has its own."""
    h = task.transit_height
    n = start.shape[0]
    src = np.empty((n, 8))
    src[:, :5], src[:, 5:] = params[:, :5], start
    drawer = np.asarray(skills, dtype=bool)
    pts = np.empty((n, _BATCH_POINTS, 3))
    pts[:, 0] = start
    n_drawer = int(np.count_nonzero(drawer))
    if n_drawer in (0, n):            # a batch of one path shape (the usual case): one gather
        idx, lifted = _padded('open_drawer' if n_drawer else 'pick')
        moves = src[:, idx]                              # (N, 5, 3)
        moves[:, lifted, 2] = np.maximum(h, moves[:, lifted, 2])
    else:                             # mixed: the pick table, then the cells where open_drawer's differs
        (pi, pl), (di, dl) = _padded('pick'), _padded('open_drawer')
        moves = src[:, pi]
        for k, j in zip(*np.nonzero(pi != di)):
            moves[:, k, j] = np.where(drawer, src[:, di[k, j]], moves[:, k, j])
        lifted = np.where(drawer[:, None], dl, pl) if (pl != dl).any() else pl
        z = moves[:, :, 2]
        moves[:, :, 2] = np.where(lifted, np.maximum(h, z), z)
    pts[:, 1:] = moves
    return pts


def skill_costs(start: np.ndarray, skills: np.ndarray, params: np.ndarray, task: Task) -> np.ndarray:
    """skill_cost over a batch (arguments as nominal_ee_paths): (N,) path lengths."""
    pts = nominal_ee_paths(start, skills, params, task)
    return np.sum(np.linalg.norm(pts[:, 1:] - pts[:, :-1], axis=2), axis=1)


# --- task-oriented parameter generators -------------------------------------------------------
# Their counts and offsets live in the task file's `generators:` section (they set the planner's
# branching); `n` overrides a count.

def _generator(task: Task, skill: str) -> dict:
    try:
        return task.raw['generators'][skill]
    except KeyError:
        raise SkillError(f'task {task.name} has no generators.{skill} section in its task file') from None


def _count(cfg: dict, n: int | None, available: int) -> int:
    return max(1, min(available, int(cfg['count']) if n is None else int(n)))


def standing_problem(rod: ObjectState) -> str:
    """Why the pick cannot take this rod ('' when it can): it stands or leans steeply on an end."""
    pitch = math.degrees(pitch_of_axis(rod.quaternion))
    if rod.kind != 'rod' or rod.held or pitch <= STANDING_PITCH_DEG:
        return ''
    axis = axis_of(rod.quaternion)
    top = rod.position + axis * (rod.size[0] / 2.0) * (1.0 if axis[2] >= 0 else -1.0)
    return (f'{rod.name} stands on an end (pitched {pitch:.0f} deg, its top at {top[0]:.3f}, {top[1]:.3f}, '
            f'{top[2]:.3f} m): the pick grasps a rod lying down, from above across its axis; lay it down by hand, '
            'then plan again')


def pick_calls(state: WorldState, rod_name: str, *, n: int | None = None, task: Task | None = None,
               keep_blocked: bool = False) -> list[SkillCall]:
    """Grasps across the rod: at its centre, near each end, and half way out each side; none for
    a rod standing on an end (standing_problem). A grasp the hand cannot come down to, a fixed
    obstacle of the task in its way (tasks.grasp_blocked: a bar over the rod), is left out unless
    `keep_blocked` (a bench that measures every grasp)."""
    task = task or task_for_state(state)
    cfg = _generator(task, 'pick')
    rod = state.object(rod_name)
    if standing_problem(rod):
        return []
    half = rod.size[0] / 2.0
    end = half - float(cfg['end_inset'])
    offsets = [0.0, end, -end, half / 2.0, -half / 2.0]
    offsets = offsets[:_count(cfg, n, len(offsets))]
    yaw = wrap_half_turn(rod.yaw)
    axis = np.array([math.cos(rod.yaw), math.sin(rod.yaw)])
    calls = []
    for off in offsets:
        xy = rod.position[:2] + off * axis
        if not keep_blocked and grasp_blocked(task, float(xy[0]), float(xy[1]), float(rod.position[2]), yaw):
            continue
        calls.append(SkillCall('pick', rod_name, [xy[0], xy[1], rod.position[2], yaw]))
    return calls


def drop_region(state: WorldState, task: Task) -> tuple[np.ndarray, np.ndarray, float, str]:
    """Where a dropped rod should come down: the container's open region in the table plane (low
    and high xy corners; for the drawer the part of the tray outside the chest), its rim height
    and the container's name."""
    lo, hi, name = task.container_inner(state)
    lo, hi = lo.copy(), hi.copy()
    if name == DRAWER:
        ylo, yhi = task.drawer_exposed_y(state.object(DRAWER).joint_position)
        lo[1], hi[1] = max(lo[1], ylo), min(hi[1], yhi)
    return lo[:2], hi[:2], float(hi[2]), name


def drop_calls(state: WorldState, task: Task, *, n: int | None = None) -> list[SkillCall]:
    """Release poses that place the held rod, not the gripper: from the rod's pose relative to
    the grasp frame in this state, each candidate puts the rod's centre at or around the centre of
    the container's open region (offsets along and across the rod), its axis along the region's
    long side, its lowest point just above the rim (generators.drop: offsets, heights), so that
    the transit at that height carries it over the rim. Candidates whose rod or fingers would not
    fit inside the region are left out (a closed drawer gets none)."""
    cfg = _generator(task, 'drop')
    held = held_object(state)
    if held is None:
        raise SkillError('drop_calls needs a rod between the fingers')
    lo, hi, rim, container = drop_region(state, task)
    margin, reach = float(cfg['edge_margin']), float(cfg['finger_reach'])
    if np.any(hi - lo <= 2 * margin):
        return []
    # The held rod in the gripper's heading frame (z up, x along the grasp frame's x): valid for
    # any gripper pointing down, whichever quaternion convention the state's source uses.
    ee_yaw = state.ee_yaw
    rel_pos = _rot_z(-ee_yaw) @ (held.position - state.ee_position)
    rel_quat = quat_multiply(quat_from_yaw(-ee_yaw), held.quaternion)
    long_yaw = 0.0 if hi[0] - lo[0] >= hi[1] - lo[1] else math.pi / 2.0
    # Of the headings that lay the rod along the long side, the one nearest the gripper's own.
    base = long_yaw - yaw_of(rel_quat)
    yaw = base + math.pi * round((ee_yaw - base) / math.pi)
    yaw = math.atan2(math.sin(yaw), math.cos(yaw))
    rot = _rot_z(yaw)
    rod_quat = quat_multiply(quat_from_yaw(yaw), rel_quat)
    body = rod_corners(held.copy(position=np.zeros(3), quaternion=rod_quat))
    fingers = np.array([rot @ [0.0, reach, 0.0], rot @ [0.0, -reach, 0.0]])[:, :2]
    centre = (lo + hi) / 2.0
    # Offsets are along the rod (towards its raised end, where a rod pivoted in an end grasp
    # topples to; +x of the region for a level rod) and across it.
    axis = quat_to_matrix(rod_quat)[:, 0]
    along = axis[:2] / max(float(np.linalg.norm(axis[:2])), 1e-9)
    if axis[2] < -LEVEL_SIN or (abs(axis[2]) <= LEVEL_SIN and along[0] < 0.0):
        along = -along
    across = np.array([-along[1], along[0]])
    calls = []
    for h in cfg['heights']:
        rod_z = rim + float(h) - float(body[:, 2].min())
        for da, dc in cfg['offsets']:
            xy = centre + float(da) * along + float(dc) * across
            rod_pos = np.array([xy[0], xy[1], rod_z])
            ee = rod_pos - rot @ rel_pos
            pts = np.vstack([body[:, :2] + rod_pos[:2], fingers + ee[:2]])
            if np.any(pts < lo + margin) or np.any(pts > hi - margin) or task.in_workspace(ee):
                continue
            calls.append(SkillCall('lift_and_drop', container, [ee[0], ee[1], ee[2], yaw]))
    return calls[:_count(cfg, n, len(calls))] if calls else []


LEVEL_SIN = math.sin(math.radians(2.0))   # a rod pitched less than this counts as level


def _rot_z(yaw: float) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def drawer_calls(state: WorldState, task: Task, *, n: int | None = None) -> list[SkillCall]:
    """Pulls of the drawer handle (generators.open_drawer.pulls), at the handle's current place."""
    cfg = _generator(task, 'open_drawer')
    drawer = state.object(DRAWER)
    handle = task.drawer_handle_position(drawer.joint_position)
    pulls = [float(d) for d in cfg['pulls']]
    pulls = pulls[:_count(cfg, n, len(pulls))]
    return [SkillCall('open_drawer', DRAWER, [handle[0], handle[1], handle[2], 0.0, handle[1] + d]) for d in pulls]


def generate_calls(state: WorldState, task: Task, *, n: int | None = None) -> list[SkillCall]:
    """All candidate skill calls for a state: what a planner expands (every rod may need
    moving, so picks of every rod are offered). `n` overrides every generator's count."""
    calls: list[SkillCall] = []
    held = held_object(state)
    if held is None:
        for rod in [r.name for r in state.rods()]:
            calls += pick_calls(state, rod, n=n, task=task)
        if 'open_drawer' in task.skills and state.get(DRAWER) is not None:
            calls += drawer_calls(state, task, n=n)
    elif 'lift_and_drop' in task.skills:
        calls += drop_calls(state, task, n=n)
    return calls
