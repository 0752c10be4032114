"""Transition models: Analytical (Pick & Place), Analytical (Drawer) and the Simulator.

    model = make_model('analytical_pick_place')
    predictions = model.predict(states, calls, task)   # one Prediction per (state, call)

Models are built once and reused (the simulator keeps one compiled MuJoCo model per task).
"""
from __future__ import annotations

from typing import Any

from .base import NOT_APPLICABLE_COST, Prediction, TransitionModel, model_options

MODEL_NAMES = ('analytical_pick_place', 'analytical_drawer', 'simulator')


def model_class(name: str) -> type[TransitionModel]:
    # imported lazily: the simulator pulls in MuJoCo, which the analytical models do not need
    if name == 'analytical_pick_place':
        from .analytical_pick_place import AnalyticalPickPlace
        return AnalyticalPickPlace
    if name == 'analytical_drawer':
        from .analytical_drawer import AnalyticalDrawer
        return AnalyticalDrawer
    if name == 'simulator':
        from .simulator import SimulatorModel
        return SimulatorModel
    raise ValueError(f'unknown model {name!r}: expected one of {", ".join(MODEL_NAMES)}')


def make_model(name: str, **options: Any) -> TransitionModel:
    """A new model by name, its options (models.yaml) overridden by `options`."""
    return model_class(name)(**options)


__all__ = ['MODEL_NAMES', 'NOT_APPLICABLE_COST', 'Prediction', 'TransitionModel', 'make_model', 'model_class',
           'model_options']
