"""What RViz and Foxglove draw: markers for a world state, a plan and a search, and the frames.

Plain Python (numpy only): every function takes world states, skill calls or a search record and
returns `Marker`s, plain mirrors of visualization_msgs/Marker that viz_node.py turns into messages.

- `scene_markers`: the objects (rods, box, drawer) and the gripper of one world state, in the
  `perceived` namespaces, or as ghosts (`true/...`, faint) for the emulator's true state.
- `plan_markers`: the current plan: the end-effector way-points of each step (the skill's
  parameters) joined by a line, and each rod's predicted pose after each step, in the colour of the
  model that predicted the step.
- `search_markers`: from a goal's search record (mde_planner.record, with the graph its
  `search_graph` keeps), the search's nodes (where the target rod is in each) and its edges
  coloured by model, skipped actions as crosses at the parent node.
- `frames`: the transforms of /tf (grasp frame, rods, moving cameras) and /tf_static (fixed cameras).
"""
from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from mde_core.geometry import quat_to_matrix
from mde_core.world import ObjectState, SkillCall, WorldState
from mde_planner.record import RecordError, parse_call, state_from_dict
from numpy.typing import ArrayLike

WORLD = 'world'
GRASP_FRAME = 'panda_grasp'

# One colour per model, everywhere (markers, PNG, layout legend). RGBA, 0-1.
MODEL_COLOURS: dict[str, tuple[float, float, float, float]] = {
    'analytical_pick_place': (0.12, 0.47, 0.71, 1.0),   # blue
    'analytical_drawer': (1.00, 0.50, 0.05, 1.0),       # orange
    'simulator': (0.17, 0.63, 0.17, 1.0),               # green
}
UNKNOWN_MODEL = (0.5, 0.5, 0.5, 1.0)
# the rods' paint in the emulated scenes (tasks/*.yaml): rod_0 red, rod_1 blue
ROD_COLOURS = {'rod_0': (0.85, 0.1, 0.1, 1.0), 'rod_1': (0.1, 0.25, 0.85, 1.0)}
OTHER_ROD = (0.6, 0.6, 0.6, 1.0)
BOX_COLOUR = (0.55, 0.35, 0.2, 0.35)
DRAWER_COLOUR = (0.7, 0.55, 0.35, 0.35)
GRIPPER_COLOUR = (0.25, 0.25, 0.25, 1.0)
GHOST_ALPHA = 0.3
SKIPPED_COLOUR = (0.85, 0.0, 0.0, 1.0)
FINGER_SIZE = (0.02, 0.01, 0.05)   # a Panda fingertip, roughly (x, y across the closing axis, z)

CUBE, SPHERE, CYLINDER, ARROW, LINE_STRIP, LINE_LIST, SPHERE_LIST, TEXT = (
    'cube', 'sphere', 'cylinder', 'arrow', 'line_strip', 'line_list', 'sphere_list', 'text')


def model_colour(model: str | None) -> tuple[float, float, float, float]:
    return MODEL_COLOURS.get(model or '', UNKNOWN_MODEL)


@dataclass(init=False)   # takes array-likes (tuples, lists), keeps float arrays
class Marker:
    """One visualization_msgs/Marker, without ROS. Quaternions (w, x, y, z) as in mde_models."""
    ns: str
    id: int
    type: str
    position: np.ndarray
    quaternion: np.ndarray
    scale: np.ndarray
    colour: tuple[float, float, float, float]
    points: list[np.ndarray]
    colours: list[tuple[float, float, float, float]]   # per point
    text: str
    frame_id: str

    def __init__(self, ns: str, id: int, type: str, position: ArrayLike = (0.0, 0.0, 0.0),
                 quaternion: ArrayLike = (1.0, 0.0, 0.0, 0.0), scale: ArrayLike = (1.0, 1.0, 1.0),
                 colour: tuple[float, float, float, float] = (1.0, 1.0, 1.0, 1.0),
                 points: Iterable[ArrayLike] = (), colours: Iterable[tuple[float, float, float, float]] = (),
                 text: str = '', frame_id: str = WORLD) -> None:
        self.ns, self.id, self.type = ns, id, type
        self.position = np.asarray(position, dtype=float).reshape(3)
        self.quaternion = np.asarray(quaternion, dtype=float).reshape(4)
        self.scale = np.asarray(scale, dtype=float).reshape(3)
        self.colour = colour
        self.points = [np.asarray(p, dtype=float).reshape(3) for p in points]
        self.colours = list(colours)
        self.text, self.frame_id = text, frame_id


def _faded(colour: Sequence[float], alpha: float) -> tuple[float, float, float, float]:
    return (float(colour[0]), float(colour[1]), float(colour[2]), float(colour[3]) * alpha)


def object_colour(o: ObjectState) -> tuple[float, float, float, float]:
    if o.kind == 'rod':
        return ROD_COLOURS.get(o.name, OTHER_ROD)
    return BOX_COLOUR if o.kind == 'box' else DRAWER_COLOUR


# --- the scene ------------------------------------------------------------------------------------
def gripper_markers(state: WorldState, ns: str, alpha: float = 1.0, start_id: int = 0) -> list[Marker]:
    """Two fingertips either side of the grasp frame along its y axis (the closing axis), gripper_width
    apart (inner faces), and an arrow down the grasp frame's z (the approach direction)."""
    r = quat_to_matrix(state.ee_quaternion)
    half = 0.5 * float(state.gripper_width) + 0.5 * FINGER_SIZE[1]
    colour = _faded(GRIPPER_COLOUR, alpha)
    out = []
    for k, side in enumerate((1.0, -1.0)):
        out.append(Marker(ns, start_id + k, CUBE, state.ee_position + side * half * r[:, 1], state.ee_quaternion,
                          FINGER_SIZE, colour))
    tail = state.ee_position - 0.10 * r[:, 2]
    out.append(Marker(ns, start_id + 2, ARROW, scale=(0.008, 0.016, 0.02), colour=colour,
                      points=[tail, state.ee_position]))
    return out


def scene_markers(state: WorldState, *, ghost: bool = False) -> list[Marker]:
    """The objects and the gripper of a state. Object markers are cubes with the object's pose and size
    (a rod's axis is its x axis, so its size is its extent): `perceived/<kind>` namespaces, ids by
    object order; a ghost (the true state) goes to `true/<kind>`, faint. Labels carry the names."""
    prefix = 'true' if ghost else 'perceived'
    alpha = GHOST_ALPHA if ghost else 1.0
    out: list[Marker] = []
    for i, o in enumerate(state.objects):
        colour = _faded(object_colour(o), alpha)
        out.append(Marker(f'{prefix}/{o.kind}', i, CUBE, o.position, o.quaternion, o.size, colour))
        label = o.name + (f' open {o.joint_position:.3f}' if o.kind == 'drawer' else '')
        if not ghost:
            out.append(Marker(f'{prefix}/labels', i, TEXT, o.position + np.array([0.0, 0.0, 0.5 * o.size[2] + 0.03]),
                              scale=(0.0, 0.0, 0.025), colour=(1.0, 1.0, 1.0, 1.0), text=label))
    out += gripper_markers(state, f'{prefix}/gripper', alpha)
    return out


# --- the plan -------------------------------------------------------------------------------------
def waypoints(call: SkillCall) -> list[np.ndarray]:
    """Where the end effector goes in a skill: the grasp frame's [x, y, z] of pick and lift_and_drop;
    the start and end of the pull of open_drawer ([x, start_y, z, yaw, end_y])."""
    p = call.params
    if call.skill == 'open_drawer' and len(p) >= 5:
        return [np.array([p[0], p[1], p[2]]), np.array([p[0], p[4], p[2]])]
    return [np.array(p[:3], dtype=float)] if len(p) >= 3 else []


@dataclass
class PlanStep:
    call: SkillCall
    model: str
    predicted: WorldState | None   # the state the model predicted after the step


def plan_markers(start: WorldState | None, steps: Sequence[PlanStep]) -> list[Marker]:
    """`plan/path`: one line strip through the start ee position and every way-point, each point in the
    colour of the model of its step; `plan/waypoints`: a sphere per way-point, model colour;
    `plan/labels`: `k. skill (model)` above the step's first way-point; `plan/predicted`: each rod's
    predicted pose after each step, a cube in the model's colour, half transparent."""
    out: list[Marker] = []
    path: list[np.ndarray] = [start.ee_position] if start is not None else []
    path_colours: list[tuple[float, float, float, float]] = [model_colour(steps[0].model)] if (start is not None and steps) else []
    wp_id = pred_id = 0
    for k, step in enumerate(steps, 1):
        colour = model_colour(step.model)
        wps = waypoints(step.call)
        for w in wps:
            out.append(Marker('plan/waypoints', wp_id, SPHERE, w, scale=(0.02, 0.02, 0.02), colour=colour))
            wp_id += 1
            path.append(w)
            path_colours.append(colour)
        if wps:
            out.append(Marker('plan/labels', k - 1, TEXT, wps[0] + np.array([0.0, 0.0, 0.04]), scale=(0.0, 0.0, 0.02),
                              colour=colour, text=f'{k}. {step.call.skill} ({step.model})'))
        if step.predicted is not None:
            for o in step.predicted.rods():
                out.append(Marker('plan/predicted', pred_id, CUBE, o.position, o.quaternion, o.size, _faded(colour, 0.5)))
                pred_id += 1
    if len(path) >= 2:
        out.append(Marker('plan/path', 0, LINE_STRIP, scale=(0.006, 0.0, 0.0), colour=path_colours[-1],
                          points=path, colours=path_colours))
    return out


# --- the search -----------------------------------------------------------------------------------
@dataclass
class SearchPicture:
    """A search record reduced to what is drawn: node points (the target rod's position in each node),
    edges (parent point, child point, model), skipped actions (parent point, where the action aimed),
    the plan's node ids, and the start state."""
    target: str
    points: dict[int, np.ndarray]
    edges: list[tuple[int, int, str]]
    skipped: list[tuple[int, np.ndarray, str]]
    plan_nodes: list[int]
    start: WorldState | None
    models: list[str]
    end: WorldState | None = None   # the plan's last node (None without a plan)


def search_picture(doc: dict[str, Any]) -> SearchPicture:
    graph = doc.get('graph')
    if not isinstance(graph, dict) or not isinstance(graph.get('nodes'), list) or not graph['nodes']:
        raise RecordError('the search record has no graph (written by a planner without search_graph?)')
    target = str(doc.get('goal', {}).get('target_rod') or '')
    nodes = {int(n['id']): n for n in graph['nodes']}
    points: dict[int, np.ndarray] = {}
    for i, n in nodes.items():
        objs = n['state'].get('objects', {})
        o = objs.get(target) or next((v for v in objs.values() if v.get('kind') == 'rod'), None)
        points[i] = np.asarray(o['p'] if o is not None else n['state']['ee'], dtype=float)
    edges = [(int(n['parent']), i, str(n.get('model') or '')) for i, n in nodes.items() if n.get('parent') is not None]
    # skipped: actions no model was trusted with at a node, in the end: left out by every queue that
    # looked (`skipped` by the anchor, `deferred` by a fast queue) and never evaluated there
    left: dict[tuple[int, str], str] = {}
    evaluated: set[tuple[int, str]] = set()
    for e in doc.get('expansions', []):
        parent = e.get('node')
        if parent not in points:
            continue
        for a in e.get('actions', []) or []:
            key = (int(parent), str(a.get('action', '')))
            if a.get('result') in ('skipped', 'deferred'):
                left[key] = str(a.get('reason', ''))
            elif a.get('model'):
                evaluated.add(key)
    skipped = []
    for (parent, text), reason in left.items():
        if (parent, text) in evaluated:
            continue
        call = parse_call(text)
        aims = waypoints(call) if call is not None else []
        skipped.append((parent, np.asarray(aims[0] if aims else points[parent], dtype=float), reason))
    plan_nodes: list[int] = []
    goal = next((e.get('node') for e in reversed(doc.get('expansions', [])) if e.get('goal')), None)
    while goal is not None and goal in nodes:
        plan_nodes.append(int(goal))
        goal = nodes[goal].get('parent')
    plan_nodes.reverse()
    start = state_from_dict(nodes[min(nodes)]['state'])
    end = state_from_dict(nodes[plan_nodes[-1]]['state']) if plan_nodes else None
    return SearchPicture(target, points, edges, skipped, plan_nodes, start, list(doc.get('models', [])), end)


def search_markers(doc: dict[str, Any]) -> list[Marker]:
    """`search/nodes`: a sphere list, one point per node at the target rod's position in it (the plan's
    nodes larger, in `search/plan`); `search/edges`: a line list per model in the model's colour;
    `search/skipped`: red crosses (line list) where the skipped actions aimed, joined to their node."""
    pic = search_picture(doc)
    out: list[Marker] = []
    ids = sorted(pic.points)
    out.append(Marker('search/nodes', 0, SPHERE_LIST, scale=(0.008, 0.008, 0.008), colour=(0.9, 0.9, 0.9, 1.0),
                      points=[pic.points[i] for i in ids]))
    by_model: dict[str, list[np.ndarray]] = {}
    for parent, child, model in pic.edges:
        by_model.setdefault(model, []).extend([pic.points[parent], pic.points[child]])
    for k, model in enumerate(sorted(by_model)):
        out.append(Marker('search/edges', k, LINE_LIST, scale=(0.003, 0.0, 0.0), colour=model_colour(model),
                          points=by_model[model], text=model))
    if pic.plan_nodes:
        out.append(Marker('search/plan', 0, SPHERE_LIST, scale=(0.018, 0.018, 0.018), colour=(1.0, 0.85, 0.0, 1.0),
                          points=[pic.points[i] for i in pic.plan_nodes]))
    if pic.skipped:
        pts: list[np.ndarray] = []
        s = 0.01
        for _, aim, _ in pic.skipped:
            pts += [aim + [-s, -s, 0.0], aim + [s, s, 0.0], aim + [-s, s, 0.0], aim + [s, -s, 0.0]]
        out.append(Marker('search/skipped', 0, LINE_LIST, scale=(0.002, 0.0, 0.0), colour=SKIPPED_COLOUR, points=pts))
    return out


def plan_from_record(doc: dict[str, Any]) -> tuple[WorldState | None, list[PlanStep]]:
    """The start state and the plan with its predicted states, from a record with a graph."""
    pic = search_picture(doc)
    nodes = {int(n['id']): n for n in doc['graph']['nodes']}
    steps = []
    for i in pic.plan_nodes[1:]:
        n = nodes[i]
        call = parse_call(n.get('action') or '')
        if call is not None:
            steps.append(PlanStep(call, str(n.get('model') or ''), state_from_dict(n['state'])))
    return pic.start, steps


# --- frames ---------------------------------------------------------------------------------------
@dataclass
class Frame:
    parent: str
    child: str
    position: np.ndarray
    quaternion: np.ndarray   # (w, x, y, z)


def state_frames(state: WorldState) -> list[Frame]:
    """/tf of a world state: the grasp frame and each object, children of `world`."""
    out = [Frame(WORLD, GRASP_FRAME, np.asarray(state.ee_position, float), np.asarray(state.ee_quaternion, float))]
    out += [Frame(WORLD, o.name, o.position, o.quaternion) for o in state.objects]
    return out


def camera_frame(camera: str, position: Iterable[float], quaternion: Iterable[float]) -> Frame:
    """A camera's optical frame in `world` (the frame_id its images carry: `<camera>_optical_frame`)."""
    return Frame(WORLD, f'{camera}_optical_frame', np.asarray(list(position), float), np.asarray(list(quaternion), float))


__all__ = ['Marker', 'PlanStep', 'Frame', 'SearchPicture', 'RecordError', 'MODEL_COLOURS', 'model_colour',
           'scene_markers', 'gripper_markers', 'plan_markers', 'waypoints', 'search_picture',
           'search_markers', 'plan_from_record', 'state_frames', 'camera_frame']
