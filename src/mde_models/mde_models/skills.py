"""Skill definitions shared by the emulated arm, the models and the planner.

A skill call names a skill, a target object and a parameter vector:
  pick           [x, y, z, yaw]               grasp frame at the rod; fingers close along the frame's y
  lift_and_drop  [x, y, z, yaw]               release pose above the container
  open_drawer    [x, start_y, z, yaw, end_y]  grasp the drawer handle at start_y, pull to end_y

Here live, in one place: the parameter layout, input validation (errors name what is wrong), each
skill's own precondition (when the skill is applicable at all, separate from any model's
precondition), the task-oriented parameter generators of the paper, and the nominal
end-effector path a skill follows (its cost).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .tasks import Task
from .world import BOX, DRAWER, ROD, SkillCall, WorldState, held_object, rod_offset, wrap_half_turn

GRIPPER_OPEN = 0.08      # the Panda hand's full opening (m)
DROP_RELEASE_WIDTH = 0.035  # lift_and_drop opens the fingers to this width (paper)
PICK_LATERAL_TOL = 0.03     # a pick's grasp point must lie this close to the rod's axis (m)


class SkillError(ValueError):
    """A skill call that cannot be executed or predicted, with a message saying why."""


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
    """The skill's own precondition: (holds, reason when it does not). Assumes a valid call."""
    held = held_object(state)
    p = call.params
    if call.skill == 'pick':
        if held is not None:
            return False, f'pick needs an empty gripper; {held.name} is held'
        rod = state.object(call.target)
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


def nominal_ee_path(state: WorldState, call: SkillCall, task: Task) -> list[np.ndarray]:
    """Way-points of the grasp frame as the skill's controller drives it (the paper's structure:
    rise to the transit height, move over, descend, act)."""
    h = task.transit_height
    start = state.ee_position.copy()
    p = call.params
    if call.skill == 'open_drawer':
        above = np.array([p[0], p[1], max(h, p[2])])
        grasp = np.array([p[0], p[1], p[2]])
        pulled = np.array([p[0], p[4], p[2]])
        return [start, np.array([start[0], start[1], max(h, start[2])]), above, grasp, pulled,
                np.array([p[0], p[4], max(h, p[2])])]
    target = np.array([p[0], p[1], p[2]])
    up = np.array([start[0], start[1], max(h, start[2])])
    above = np.array([p[0], p[1], max(h, p[2])])
    # pick lifts the rod back to the transit height; lift_and_drop releases at its target pose
    # and rises clear of the container
    return [start, up, above, target, above]


def path_length(points: list[np.ndarray]) -> float:
    return float(sum(np.linalg.norm(b - a) for a, b in zip(points[:-1], points[1:])))


def skill_cost(state: WorldState, call: SkillCall, task: Task) -> float:
    """The paper's cost: the end-effector path length of the skill."""
    return path_length(nominal_ee_path(state, call, task))


def nominal_ee_paths(start: np.ndarray, skills: np.ndarray, params: np.ndarray, task: Task) -> np.ndarray:
    """nominal_ee_path over a batch: start (N, 3) ee positions, skills (N,) True where the call is
    an open_drawer, params (N, 5) (NaN-padded). (N, 6, 3) way-points; a pick or lift_and_drop
    repeats its last one (a segment of length 0)."""
    h = task.transit_height
    n = start.shape[0]
    pts = np.empty((n, 6, 3))
    pts[:, 0] = start
    pts[:, 1, :2], pts[:, 1, 2] = start[:, :2], np.maximum(h, start[:, 2])
    lifted = np.maximum(h, params[:, 2])
    pts[:, 2, 0], pts[:, 2, 1], pts[:, 2, 2] = params[:, 0], params[:, 1], lifted
    pts[:, 3] = params[:, :3]
    drawer = np.asarray(skills, dtype=bool)
    end_y = np.where(drawer, params[:, 4], params[:, 1])
    pts[:, 4, 0], pts[:, 4, 1], pts[:, 4, 2] = params[:, 0], end_y, np.where(drawer, params[:, 2], lifted)
    pts[:, 5, 0], pts[:, 5, 1], pts[:, 5, 2] = params[:, 0], end_y, lifted
    return pts


def skill_costs(start: np.ndarray, skills: np.ndarray, params: np.ndarray, task: Task) -> np.ndarray:
    """skill_cost over a batch (arguments as nominal_ee_paths): (N,) path lengths."""
    pts = nominal_ee_paths(start, skills, params, task)
    return np.sum(np.linalg.norm(pts[:, 1:] - pts[:, :-1], axis=2), axis=1)


# --- task-oriented parameter generators -------------------------------------------------------

def pick_calls(state: WorldState, rod_name: str, *, n: int = 5) -> list[SkillCall]:
    """Grasps across the rod: at its centre, near each end, and (n=5) half way out."""
    rod = state.object(rod_name)
    half = rod.size[0] / 2.0
    offsets = [0.0, half - 0.01, -(half - 0.01), half / 2.0, -half / 2.0][:max(1, n)]
    yaw = wrap_half_turn(rod.yaw)
    axis = np.array([math.cos(rod.yaw), math.sin(rod.yaw)])
    calls = []
    for off in offsets:
        xy = rod.position[:2] + off * axis
        calls.append(SkillCall('pick', rod_name, [xy[0], xy[1], rod.position[2], yaw]))
    return calls


def drop_calls(state: WorldState, task: Task, *, n: int = 5, drop_height: float = 0.06) -> list[SkillCall]:
    """Release poses around the container centre, rod axis along the container's long side."""
    container = task.container_object(state)
    c = container.position
    if container.kind == BOX:
        centre = np.array([c[0], c[1]])
        z = task.box['size'][2] + drop_height
        yaw = 0.0
        spread = [(0.0, 0.0), (0.03, 0.0), (-0.03, 0.0), (0.0, 0.025), (0.0, -0.025)]
    else:
        lo, hi = task.drawer_exposed_y(container.joint_position)
        centre = np.array([c[0], (lo + hi) / 2.0])
        z = task.drawer['chest_size'][2] + drop_height
        yaw = 0.0
        spread = [(0.0, 0.0), (0.03, 0.0), (-0.03, 0.0), (0.0, 0.02), (0.0, -0.02)]
    return [SkillCall('lift_and_drop', container.name, [centre[0] + dx, centre[1] + dy, z, yaw])
            for dx, dy in spread[:max(1, n)]]


def drawer_calls(state: WorldState, task: Task, *, n: int = 3) -> list[SkillCall]:
    """Pulls of the drawer handle by 0.14 to 0.17 m (paper), at the handle's current place."""
    drawer = state.object(DRAWER)
    handle = task.drawer_handle_position(drawer.joint_position)
    pulls = [0.15, 0.14, 0.17, 0.16, 0.155][:max(1, n)]
    return [SkillCall('open_drawer', DRAWER, [handle[0], handle[1], handle[2], 0.0, handle[1] + d]) for d in pulls]


def generate_calls(state: WorldState, task: Task, *, n: int = 5) -> list[SkillCall]:
    """All candidate skill calls for a state: what a planner expands (every rod may need
    moving, so picks of every rod are offered)."""
    calls: list[SkillCall] = []
    held = held_object(state)
    if held is None:
        for rod in [r.name for r in state.rods()]:
            calls += pick_calls(state, rod, n=n)
        if 'open_drawer' in task.skills and state.get(DRAWER) is not None:
            calls += drawer_calls(state, task, n=min(n, 3))
    elif 'lift_and_drop' in task.skills:
        calls += drop_calls(state, task, n=n)
    return calls
