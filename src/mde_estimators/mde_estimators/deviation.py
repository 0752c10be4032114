"""The distance between two world states that the model deviation estimators learn (the paper's d):

    d = |ee position error| + 0.5 * (|rod_0 error| + |rod_1 error|) + |drawer opening error|

positions in metres; orientations are not part of it. The rod weight 0.5 is the paper's.
"""
from __future__ import annotations

import numpy as np
from mde_core.world import DRAWER, WorldState

ROD_WEIGHT = 0.5


def deviation_terms(a: WorldState, b: WorldState) -> dict[str, float]:
    """The parts of d, by name: 'ee', each rod's name, and 'drawer' where both states have one.
    The states must hold the same rods (ValueError naming the missing one otherwise)."""
    terms = {'ee': float(np.linalg.norm(a.ee_position - b.ee_position))}
    names_a = {o.name for o in a.rods()}
    names_b = {o.name for o in b.rods()}
    if names_a != names_b:
        raise ValueError(f'the states hold different rods: {sorted(names_a)} vs {sorted(names_b)}')
    for name in sorted(names_a):
        terms[name] = float(np.linalg.norm(a.object(name).position - b.object(name).position))
    da, db = a.get(DRAWER), b.get(DRAWER)
    if (da is None) != (db is None):
        raise ValueError('only one of the states has a drawer')
    if da is not None and db is not None:
        terms[DRAWER] = abs(float(da.joint_position) - float(db.joint_position))
    return terms


def state_deviation(a: WorldState, b: WorldState) -> float:
    """The paper's deviation d between two world states (metres)."""
    terms = deviation_terms(a, b)
    return sum(v if k in ('ee', DRAWER) else ROD_WEIGHT * v for k, v in terms.items())
