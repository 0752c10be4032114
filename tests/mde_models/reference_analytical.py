"""The reference the vectorised analytical models are compared with: the scalar implementation
they replaced (mde_models/models/analytical_scalar.py, one state at a time) behind the scalar
input checks, with none of the batch machinery of models/base.py.
"""
from __future__ import annotations

import math

from mde_core.skills import SkillError, precondition, skill_cost, validate
from mde_core.tasks import Task
from mde_core.world import SkillCall, WorldState
from mde_models.models.analytical_scalar import ScalarDrawer, ScalarPickPlace

NOT_APPLICABLE_COST = math.inf


def reference_predict(model, states, calls, task: Task):
    """[(next_state, cost, applicable, reason)] as the scalar implementation gives them."""
    ref = (ScalarPickPlace if model.name == 'analytical_pick_place' else ScalarDrawer)(model.options)
    out = []
    for state, call in zip(states, calls):
        problem = _check(state, call, task)
        if problem:
            out.append((state.copy(), NOT_APPLICABLE_COST, False, problem))
            continue
        out.append((ref._predict_valid(state, call, task), skill_cost(state, call, task), True, ''))
    return out


def _check(state: WorldState, call: SkillCall, task: Task) -> str:
    try:
        state.check_finite()
    except ValueError as exc:
        return f'invalid world state: {exc}'
    try:
        validate(call, state, task)
    except SkillError as exc:
        return str(exc)
    holds, reason = precondition(call, state, task)
    return '' if holds else f'precondition of {call.skill} does not hold: {reason}'
