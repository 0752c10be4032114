"""World states built by hand for the model tests."""
from __future__ import annotations

import numpy as np
from mde_core.geometry import quat_from_yaw
from mde_core.skills import GRIPPER_OPEN
from mde_core.tasks import Task
from mde_core.world import ObjectState, SkillCall, WorldState


def rod(task: Task, name: str, x: float, y: float, yaw: float, z: float | None = None) -> ObjectState:
    spec = task.rod(name)
    return ObjectState(name, 'rod', [x, y, spec.size[2] / 2.0 if z is None else z], quat_from_yaw(yaw), spec.size)


def scene(task: Task, rods: list[ObjectState], *, opening: float = 0.0, ee=(0.40, 0.0, 0.30),
          ee_yaw: float = 0.0, width: float = GRIPPER_OPEN) -> WorldState:
    objects = list(rods)
    if task.box is not None:
        objects.append(task.box_object())
    if task.drawer is not None:
        objects.append(task.drawer_object(opening))
    return WorldState(ee, quat_from_yaw(ee_yaw), width, objects)


def holding(task: Task, name: str, ee_xyz, *, offset: float = 0.0, yaw: float = 0.0, opening: float = 0.0,
            other=(0.45, 0.15, 0.0)) -> WorldState:
    """The gripper holding rod `name` level at `offset` from its centre along its axis, the grasp
    frame at ee_xyz with heading `yaw` (rod axis along the frame's x), the other rod on the table."""
    ee = np.asarray(ee_xyz, dtype=float)
    axis = np.array([np.cos(yaw), np.sin(yaw), 0.0])
    held = rod(task, name, *(ee[:2] - offset * axis[:2]), yaw, z=float(ee[2]))
    other_name = 'rod_1' if name == 'rod_0' else 'rod_0'
    rods = [held, rod(task, other_name, *other)]
    width = float(task.rod(name).size[1])
    return scene(task, rods, opening=opening, ee=ee, ee_yaw=yaw, width=width)


def call(skill: str, target: str, *params: float) -> SkillCall:
    return SkillCall(skill, target, list(params))
