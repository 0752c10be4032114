"""`./mde props --task T`: the build sheet of a task's props, read from its task file, for the lab
that builds them: the rods (cross-section, length, mass, colour), the box or the chest and its
drawer (outer and inner sizes, walls, the handle, the slide), any fixed obstacle (a bar), where each stands in the `world`
frame (the robot base on the table top, x away from the robot, z up), and the region the rods
start in. What the models, the MDEs and perception assume is what the file says: props built
otherwise make every prediction wrong in the same way.
"""
from __future__ import annotations

import math
import sys
from typing import Any


def _mm(v: float) -> str:
    return f'{1000.0 * float(v):.0f} mm'


def _dims(values: Any) -> str:
    return ' x '.join(f'{1000.0 * float(v):.0f}' for v in values) + ' mm'


def build_sheet(task_name: str) -> list[str]:
    """The sheet's lines (plain text)."""
    from mde_core.tasks import load_task
    task = load_task(task_name)
    raw = task.raw
    lines = [f'{task.name}: {raw.get("description", "")}',
             'frame: world = the robot base on the table top; x away from the robot, y to its left, z up', '']
    table = raw['table']
    lines += ['table', f'  top at z = 0; extents {_dims(table["size"][:2])}, centred at '
                       f'({_mm(table["center"][0])}, {_mm(table["center"][1])})', '']
    lines.append('rods (square bars, steel)')
    for rod in task.rods:
        length, a, b = rod.size
        lines.append(f'  {rod.name} ({rod.color}): {_mm(length)} long, {_dims([a, b])} cross-section, '
                     f'{1000.0 * rod.mass:.0f} g')
    start = task.start
    if 'rod_x' in start and 'rod_y' in start:
        lines.append(f'  start region of the rods\' centres: x {_mm(start["rod_x"][0])} to {_mm(start["rod_x"][1])}, '
                     f'y {_mm(start["rod_y"][0])} to {_mm(start["rod_y"][1])}, at least '
                     f'{_mm(start.get("min_rod_gap", 0.0))} apart')
    lines.append('')
    box = task.box
    if box is not None:
        size = box['size']
        wall = float(box['wall'])
        lines += ['box (open top)', f'  outer {_dims(size)} (x, y, height), walls {_mm(wall)}; inside '
                                   f'{_dims([size[0] - 2 * wall, size[1] - 2 * wall])}',
                  f'  centre at ({_mm(box["center"][0])}, {_mm(box["center"][1])}), standing on the table', '']
    drawer = task.drawer
    if drawer is not None:
        lines += ['chest of one drawer',
                  f'  chest {_dims(drawer["chest_size"])} (x, y, height), centre at ({_mm(drawer["chest_center"][0])}, '
                  f'{_mm(drawer["chest_center"][1])}); the drawer slides out along +y (towards the robot\'s centre line)',
                  f'  tray inside {_dims(drawer["inner_size"])} (x, y, depth), floor at z = {_mm(drawer["bottom_z"])}, '
                  f'walls {_mm(drawer["wall"])}',
                  f'  front panel {_dims(drawer["front_size"])}; handle bar {_dims(drawer["handle_size"])} along x, '
                  f'{_mm(drawer["handle_offset"])} in front of the panel, its axis at z = {_mm(drawer["handle_z"])}',
                  f'  slide travel {_mm(drawer["slide"][0])} to {_mm(drawer["slide"][1])}; friction about '
                  f'{float(drawer.get("friction", 0.0)):.0f} N', '']
    for ob in task.raw.get('obstacles') or []:
        c, size = ob['center'], ob['size']
        turned = f', turned {math.degrees(float(ob["yaw"])):.0f} deg about z' if ob.get('yaw') else ''
        lines += [f'fixed obstacle {ob.get("name", "")} (a box, fixed to the table or a frame)'.replace('  ', ' '),
                  f'  {_dims(size)} (x, y, height){turned}; centre at ({_mm(c[0])}, {_mm(c[1])}, {_mm(c[2])}): '
                  f'underside {_mm(c[2] - size[2] / 2)} above the table', '']
    lines.append(f'the grasp frame may go: x {_mm(task.workspace["x"][0])} to {_mm(task.workspace["x"][1])}, '
                 f'y {_mm(task.workspace["y"][0])} to {_mm(task.workspace["y"][1])}; transit at z = '
                 f'{_mm(task.transit_height)}')
    return lines


def main(args: Any) -> int:
    from mde_core.tasks import TaskError
    try:
        lines = build_sheet(args.task)
    except (TaskError, FileNotFoundError) as exc:
        print(f'mde props: {exc}', file=sys.stderr)
        return 2
    print('\n'.join(lines))
    return 0
