"""Can the arm reach where a task needs it? Inverse kinematics of the Panda (the emulated arm's
model, the same as the real one's link frames) for the grasp frame pointing down at a few headings
over the task's workspace: the corners of the rods' start region at grasp and transit height, and
the container. Plain Python, no ROS; kinematics only (nothing is simulated)."""
from __future__ import annotations

import math

import numpy as np
from mde_core.geometry import gripper_down_quat as down_quat
from mde_core.tasks import Task

from .arm import load_arm_config
from .emulator import _Scene


def task_points(task: Task) -> list[tuple[str, np.ndarray]]:
    """(what, xyz) the task's skills go to."""
    start = task.raw.get('start', {})
    h, pts = task.transit_height, []
    xs, ys = start.get('rod_x'), start.get('rod_y')
    if xs and ys:
        for x in xs:
            for y in ys:
                pts.append((f'start region corner ({x:.2f}, {y:.2f}) at grasp height', np.array([x, y, 0.01])))
                pts.append((f'start region corner ({x:.2f}, {y:.2f}) at transit height', np.array([x, y, h])))
    if task.box is not None:
        c = task.box_object().position
        pts.append(('above the box', np.array([c[0], c[1], h])))
    if task.drawer is not None:
        d = task.drawer_object(0.0).position
        pts.append(('at the drawer', np.array([d[0], d[1], h])))
    return pts


def unreachable(task: Task, *, yaws=(0.0, math.pi / 2, -math.pi / 2), tol_m: float = 1e-3) -> tuple[int, list[str]]:
    """(poses tried, a line for each pose the arm cannot reach)."""
    scene = _Scene(task, load_arm_config(), 64, 48)
    tried, bad = 0, []
    for what, xyz in task_points(task):
        for yaw in yaws:
            tried += 1
            q, ok = scene.kin.solve(scene.q_home, xyz, down_quat(yaw), q_rest=scene.q_home)
            p, _ = scene.kin.fk(q)
            if not ok and float(np.linalg.norm(p - xyz)) > tol_m:
                bad.append(f'{what}, heading {math.degrees(yaw):.0f} deg: closest {float(np.linalg.norm(p - xyz)) * 1e3:.0f} mm off')
    return tried, bad
