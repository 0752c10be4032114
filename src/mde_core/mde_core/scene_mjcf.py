"""MJCF of a task's scene: table, rods, box or chest with drawer, overhead camera, lights.

The static and object part of the world, without any robot: the emulated Panda (panda_emulation)
adds its arm, the simulator model can add a floating gripper instead. All numbers come from the
task YAML (its geometry sections) and the emulated world's physics set and overhead camera
(mde_core/config/world.yaml, through Task.physics / Task.cameras); `options` overrides
physics entries.

Names other code relies on: bodies and geoms `rod_0`, `rod_1` (free joints `rod_0`, `rod_1`),
body `box`, body `drawer` (the tray) on slide joint `drawer_slide`, static body `chest`,
camera `overhead_camera`, site `drawer_handle`, static geoms `obstacle_<name>` (a task file's
`obstacles:`, _obstacles).

Collision groups: scene geoms (static parts and objects) have contype 1 and conaffinity 3; a
robot's geoms should use contype 2, conaffinity 1 (ROBOT_CONTYPE / ROBOT_CONAFFINITY), so they
touch the scene but not each other.
"""
from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any

from .tasks import Task, obstacles_of

SCENE_CONTYPE, SCENE_CONAFFINITY = 1, 3
ROBOT_CONTYPE, ROBOT_CONAFFINITY = 2, 1

COLORS = {
    'red': (0.80, 0.08, 0.08, 1.0), 'blue': (0.08, 0.20, 0.85, 1.0), 'green': (0.10, 0.65, 0.15, 1.0),
    'yellow': (0.90, 0.80, 0.10, 1.0), 'orange': (0.95, 0.50, 0.05, 1.0), 'magenta': (0.80, 0.10, 0.70, 1.0),
}
TABLE_RGBA = (0.55, 0.55, 0.52, 1.0)   # grey: far in hue from the rod colours, for segmentation
BOX_RGBA = (0.62, 0.47, 0.30, 1.0)
CHEST_RGBA = (0.45, 0.33, 0.22, 1.0)
DRAWER_RGBA = (0.70, 0.55, 0.36, 1.0)
HANDLE_RGBA = (0.2, 0.2, 0.2, 1.0)
OBSTACLE_RGBA = (0.30, 0.30, 0.32, 1.0)   # dark grey: apart from the rods' hues and the table's

@dataclass
class MjcfParts:
    """Fragments another builder adds to the scene (a robot, a floating gripper)."""
    asset: str = ''
    default: str = ''
    worldbody: str = ''
    actuator: str = ''
    contact: str = ''
    equality: str = ''
    tendon: str = ''
    sensor: str = ''
    extra: list[str] = field(default_factory=list)  # whole top-level elements, e.g. <keyframe>


def physics_options(task: Task, options: dict | None = None) -> dict[str, Any]:
    """The emulated world's physics set (mde_core's world.yaml), `options` on top."""
    out = task.physics
    out.update(options or {})
    return out


def _v(values: Iterable[float]) -> str:
    return ' '.join(f'{float(v):.6g}' for v in values)


def _box(name: str, pos, half, rgba, *, friction, extra: str = '') -> str:
    return (f'<geom name="{name}" type="box" pos="{_v(pos)}" size="{_v(half)}" rgba="{_v(rgba)}" '
            f'friction="{_v(friction)}" priority="1" condim="3" contype="{SCENE_CONTYPE}" '
            f'conaffinity="{SCENE_CONAFFINITY}" {extra}/>')


def _table(task: Task, phys: dict) -> str:
    t = task.raw['table']
    sx, sy, sz = t['size']
    cx, cy = t['center']
    return _box('table', (cx, cy, -sz / 2.0), (sx / 2, sy / 2, sz / 2), TABLE_RGBA, friction=phys['surface_friction'])


def _rods(task: Task, phys: dict) -> str:
    """Square steel bars, lying side by side on the table until reset places them."""
    out = []
    for i, rod in enumerate(task.rods):
        half = [s / 2.0 for s in rod.size]
        rgba = COLORS.get(rod.color, (0.5, 0.5, 0.5, 1.0))
        # Parked out of the way; reset() puts every rod where the start distribution says.
        pos = (0.5, 0.45 - 0.05 * i, half[2])
        out.append(
            f'<body name="{rod.name}" pos="{_v(pos)}">'
            f'<freejoint name="{rod.name}"/>'
            f'<geom name="{rod.name}" type="box" size="{_v(half)}" mass="{rod.mass}" rgba="{_v(rgba)}" '
            f'condim="6" friction="{_v(phys["rod_friction"])}" contype="{SCENE_CONTYPE}" '
            f'conaffinity="{SCENE_CONAFFINITY}"/>'
            '</body>')
    return '\n'.join(out)


def _open_box(task: Task, phys: dict) -> str:
    """Floor and four walls; static (a heavy box on the table)."""
    b = task.box
    assert b is not None   # build_scene_xml adds a box only for a task that has one
    sx, sy, sz = b['size']
    w = b['wall']
    fl = task.box_floor_thickness()
    f = phys['surface_friction']
    geoms = [
        _box('box_floor', (0, 0, fl / 2), (sx / 2 - w, sy / 2 - w, fl / 2), BOX_RGBA, friction=f),
        _box('box_wall_-x', (-sx / 2 + w / 2, 0, sz / 2), (w / 2, sy / 2, sz / 2), BOX_RGBA, friction=f),
        _box('box_wall_+x', (sx / 2 - w / 2, 0, sz / 2), (w / 2, sy / 2, sz / 2), BOX_RGBA, friction=f),
        _box('box_wall_-y', (0, -sy / 2 + w / 2, sz / 2), (sx / 2 - w, w / 2, sz / 2), BOX_RGBA, friction=f),
        _box('box_wall_+y', (0, sy / 2 - w / 2, sz / 2), (sx / 2 - w, w / 2, sz / 2), BOX_RGBA, friction=f),
    ]
    cx, cy = b['center']
    return f'<body name="box" pos="{_v((cx, cy, 0))}">' + ''.join(geoms) + '</body>'


def _chest_and_drawer(task: Task, phys: dict) -> str:
    """A static chest open at its +y face, and the tray on a prismatic slide with Coulomb
    friction and damping. The tray's body frame is the centre of its floor's top face (the
    ObjectState position of `drawer`), at joint position 0 when closed."""
    d = task.drawer
    assert d is not None   # build_scene_xml adds a drawer only for a task that has one
    f = phys['surface_friction']
    cx, cy = d['chest_center']
    sx, sy, sz = d['chest_size']
    w = d['wall']
    ix, iy, iz = d['inner_size']
    bottom = d['bottom_z']
    floor_lo = bottom - w                      # the tray's bottom plate starts here
    chest = [
        # bottom slab up to the tray's bottom plate, top plate, two sides, back
        _box('chest_bottom', (0, 0, floor_lo / 2), (sx / 2, sy / 2, floor_lo / 2), CHEST_RGBA, friction=f),
        _box('chest_top', (0, 0, sz - w / 2), (sx / 2, sy / 2, w / 2), CHEST_RGBA, friction=f),
        _box('chest_side_-x', (-sx / 2 + w / 2, 0, sz / 2), (w / 2, sy / 2, sz / 2), CHEST_RGBA, friction=f),
        _box('chest_side_+x', (sx / 2 - w / 2, 0, sz / 2), (w / 2, sy / 2, sz / 2), CHEST_RGBA, friction=f),
        _box('chest_back', (0, -sy / 2 + w / 2, sz / 2), (sx / 2 - w, w / 2, sz / 2), CHEST_RGBA, friction=f),
    ]
    if ix + 2 * w > sx - 2 * w or iy + 2 * w > sy - w or bottom + iz > sz - w:
        raise ValueError(f'task {task.name}: the drawer tray does not fit inside its chest')
    tray_c = task.drawer_tray_center(0.0)
    fx, fy, fz = d['front_size']
    hx, hy, hz = d['handle_size']
    front_lo, _ = task.drawer_front_z()
    wall_h = iz + w                            # tray walls rise from the bottom plate to the rim
    dens = phys['wood_density']
    front_y = iy / 2 + w + fy / 2              # panel centre, tray frame
    handle_y = iy / 2 + w + fy + d['handle_offset']
    handle_z = d['handle_z'] - bottom
    post_len = d['handle_offset'] - hy / 2
    tray = [
        _box('drawer_floor', (0, 0, -w / 2), (ix / 2 + w, iy / 2 + w, w / 2), DRAWER_RGBA, friction=f,
             extra=f'density="{dens}"'),
        _box('drawer_wall_-x', (-ix / 2 - w / 2, 0, wall_h / 2 - w), (w / 2, iy / 2 + w, wall_h / 2), DRAWER_RGBA,
             friction=f, extra=f'density="{dens}"'),
        _box('drawer_wall_+x', (ix / 2 + w / 2, 0, wall_h / 2 - w), (w / 2, iy / 2 + w, wall_h / 2), DRAWER_RGBA,
             friction=f, extra=f'density="{dens}"'),
        _box('drawer_wall_-y', (0, -iy / 2 - w / 2, wall_h / 2 - w), (ix / 2, w / 2, wall_h / 2), DRAWER_RGBA,
             friction=f, extra=f'density="{dens}"'),
        _box('drawer_wall_+y', (0, iy / 2 + w / 2, wall_h / 2 - w), (ix / 2, w / 2, wall_h / 2), DRAWER_RGBA,
             friction=f, extra=f'density="{dens}"'),
        _box('drawer_front', (0, front_y, front_lo - bottom + fz / 2), (fx / 2, fy / 2, fz / 2), DRAWER_RGBA,
             friction=f, extra=f'density="{dens}"'),
        # The handle: a square steel bar along x on two posts. The fingers pull it with their
        # faces (normal force along y), so condim 3 is enough; its priority overrides the pads'
        # condim 6, whose noslip cost made the pull about 15x slower than the rest of the skill.
        f'<geom name="drawer_handle" type="box" pos="{_v((0, handle_y, handle_z))}" '
        f'size="{_v((hx / 2, hy / 2, hz / 2))}" priority="3" '
        f'rgba="{_v(HANDLE_RGBA)}" condim="3" friction="{_v(phys["rod_friction"])}" density="7850" '
        f'contype="{SCENE_CONTYPE}" conaffinity="{SCENE_CONAFFINITY}"/>',
    ]
    for sgn in (-1, 1):
        tray.append(_box(f'drawer_handle_post_{"+" if sgn > 0 else "-"}x',
                         (sgn * (hx / 2 - hy / 2), iy / 2 + w + fy + post_len / 2, handle_z),
                         (hy / 2, post_len / 2, hz / 2), HANDLE_RGBA, friction=f))
    lo, hi = d['slide']
    return (f'<body name="chest" pos="{_v((cx, cy, 0))}">' + ''.join(chest) + '</body>'
            f'<body name="drawer" pos="{_v(tray_c)}">'
            f'<joint name="drawer_slide" type="slide" axis="0 1 0" range="{lo} {hi}" limited="true" '
            f'frictionloss="{d["friction"]}" damping="{d["damping"]}" armature="0.05"/>'
            + ''.join(tray)
            + f'<site name="drawer_handle" pos="{_v((0, handle_y, handle_z))}" size="0.005" rgba="1 1 0 0"/>'
            '</body>')


def _obstacles(task: Task, phys: dict) -> str:
    """Static boxes the task file declares under `obstacles:` (a bar over the rods, a shelf), as
    geoms of the world body, so the emulated world and the simulator model (both build their scene
    here) collide with them alike. Each entry: `center` [x, y, z] and `size` [x, y, z] (full
    extents, m), optional `name` (the geom is `obstacle_<name>`; default its index), `yaw` (rad,
    about z) and `color` (a name of COLORS or an rgba list). No entry, no geom: a task without the
    key gets the XML it had before. The analytical models do not see obstacles (Task's geometry
    does not include them): what a fast model ignores is what its MDE learns."""
    out = []
    raw = task.raw.get('obstacles') or []
    for ob, spec in zip(obstacles_of(task), raw):   # obstacles_of checks each entry's centre and size
        color = spec.get('color', OBSTACLE_RGBA)
        rgba = COLORS[color] if isinstance(color, str) and color in COLORS else color
        if isinstance(rgba, str) or len(rgba) != 4:
            raise ValueError(f'task {task.name}: obstacle {ob.name!r} has color {color!r}: a name of {sorted(COLORS)} or 4 numbers')
        out.append(_box(f'obstacle_{ob.name}', list(ob.center), [v / 2.0 for v in ob.size], rgba,
                        friction=phys['surface_friction'],
                        extra=f'euler="0 0 {ob.yaw:.6g}"' if ob.yaw else ''))
    return ''.join(out)


def _overhead_camera(task: Task) -> str:
    cam = task.cameras['overhead']
    # Straight down; image right = world -y, image up = world +x (away from the robot).
    return (f'<camera name="overhead_camera" mode="fixed" pos="{_v(cam["pos"])}" '
            f'xyaxes="0 -1 0 1 0 0" fovy="{cam["fovy"]}"/>')


def build_scene_xml(task: Task, *, gripper_xml: str = '', parts: Sequence[MjcfParts] = (),
                    options: dict | None = None) -> str:
    """The MJCF text of the task's scene.

    gripper_xml: bodies to put into the worldbody as they are (e.g. a floating gripper).
    parts: fragments (assets, defaults, bodies, actuators, ...) of a robot, merged in.
    options: physics entries overriding the emulated world's set (mde_core/config/world.yaml).
    """
    phys = physics_options(task, options)
    parts = list(parts) + ([MjcfParts(worldbody=gripper_xml)] if gripper_xml else [])
    objects = _rods(task, phys)
    if task.box is not None:
        objects += _open_box(task, phys)
    if task.drawer is not None:
        objects += _chest_and_drawer(task, phys)
    objects += _obstacles(task, phys)

    def joined(attr: str) -> str:
        return '\n'.join(getattr(p, attr) for p in parts if getattr(p, attr))

    def section(tag: str, body: str) -> str:
        return f'<{tag}>\n{body}\n</{tag}>' if body.strip() else ''

    contact = joined('contact')
    if task.drawer is not None:
        # The tray rides on its slide joint; contacts with the chest would only add friction
        # that the joint's own frictionloss already models.
        contact = '<exclude body1="chest" body2="drawer"/>\n' + contact
    # angle="radian": the Panda's MJCF (gymnasium-robotics) is written in radians.
    return f'''<mujoco model="{task.name}">
<compiler angle="radian" autolimits="true"/>
<option timestep="{phys['timestep']}" integrator="{phys['integrator']}" cone="{phys['cone']}"
        impratio="{phys['impratio']}" noslip_iterations="{phys['noslip_iterations']}"/>
<visual>
  <global offwidth="{phys['offscreen_width']}" offheight="{phys['offscreen_height']}"/>
  <quality offsamples="0" shadowsize="0"/>
  <headlight ambient="0.25 0.25 0.25" diffuse="0.3 0.3 0.3" specular="0.05 0.05 0.05"/>
  <map znear="0.01" zfar="10"/>
</visual>
<asset>
{joined('asset')}
</asset>
<default>
{joined('default')}
</default>
<worldbody>
  <light name="top" pos="0.5 0 2.0" dir="0 0 -1" directional="true" castshadow="false" diffuse="0.4 0.4 0.4"/>
  <light name="front" pos="1.5 0 1.5" dir="-1 0 -1" directional="true" castshadow="false" diffuse="0.15 0.15 0.15"/>
  {_overhead_camera(task)}
  {_table(task, phys)}
  {objects}
  {joined('worldbody')}
</worldbody>
{section('tendon', joined('tendon'))}
{section('equality', joined('equality'))}
{section('actuator', joined('actuator'))}
{section('contact', contact)}
{section('sensor', joined('sensor'))}
{chr(10).join(e for p in parts for e in p.extra)}
</mujoco>
'''

