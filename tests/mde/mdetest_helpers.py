"""Hand-built states and calls for the MDE tests."""
from __future__ import annotations

import numpy as np
from mde_core.geometry import quat_from_yaw
from mde_core.skills import GRIPPER_OPEN
from mde_core.tasks import Task
from mde_core.world import ObjectState, SkillCall, WorldState


def rod(task: Task, name: str, x: float, y: float, yaw: float, z: float | None = None) -> ObjectState:
    spec = task.rod(name)
    return ObjectState(name, 'rod', [x, y, spec.size[2] / 2.0 if z is None else z], quat_from_yaw(yaw), spec.size)


def scene(task: Task, *, r0=(0.50, 0.10, 0.3), r1=(0.45, 0.18, -0.4), opening: float = 0.0,
          ee=(0.30, 0.0, 0.40), width: float = GRIPPER_OPEN) -> WorldState:
    objects = [rod(task, 'rod_0', *r0), rod(task, 'rod_1', *r1)]
    if task.box is not None:
        objects.append(task.box_object())
    if task.drawer is not None:
        objects.append(task.drawer_object(opening))
    return WorldState(ee, quat_from_yaw(0.0), width, objects)


def call(skill: str, target: str, *params: float) -> SkillCall:
    return SkillCall(skill, target, list(params))


def along(state: WorldState, rod_name: str, offset: float) -> np.ndarray:
    r = state.object(rod_name)
    return r.position[:2] + offset * r.axis[:2]
