"""The MDEs' training labels: for each recorded transition and model, the model's prediction from
the transition's state and its deviation d(s', M(s, a)) from what really happened (deviation.py).
"""
from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from mde_core.tasks import load_task
from mde_core.world import Transition

from .deviation import state_deviation

LABEL_CUTOFF = 0.5   # the authors drop samples with d >= 0.5 m (failed executions, not model error)


@dataclass
class LabeledSet:
    """Per (skill, model): feature rows, labels d, and where each came from."""
    x: dict[tuple[str, str], np.ndarray] = field(default_factory=dict)
    d: dict[tuple[str, str], np.ndarray] = field(default_factory=dict)
    source: dict[tuple[str, str], np.ndarray] = field(default_factory=dict)   # index into the transitions
    not_applicable: dict[tuple[str, str], int] = field(default_factory=dict)
    dropped: dict[tuple[str, str], int] = field(default_factory=dict)         # d >= LABEL_CUTOFF


def label_transitions(transitions: Iterable[Transition], models: Sequence[str] | None = None, *,
                      built: dict[str, Any] | None = None, progress=None) -> list[dict]:
    """For every transition and model: the model's prediction from the transition's state (batched
    through `predict`, in process, one batch per task) and the label d(s', M(s, a)).
    Returns one dict per (transition, model): index, skill, model, task, applicable, d (NaN where
    the model had no prediction). Transitions without a task name are rod_in_box."""
    from mde_models.models import MODEL_NAMES, make_model
    transitions = list(transitions)
    models = list(models or MODEL_NAMES)
    built = built if built is not None else {}
    for m in models:
        if m not in built:
            built[m] = make_model(m)
    by_task: dict[str, list[int]] = {}
    for i, t in enumerate(transitions):
        by_task.setdefault(t.task or 'rod_in_box', []).append(i)
    out = []
    for task_name, idx in by_task.items():
        task = load_task(task_name)
        for m in models:
            preds = built[m].predict([transitions[i].state for i in idx], [transitions[i].skill for i in idx], task)
            for i, p in zip(idx, preds):
                tr = transitions[i]
                d = state_deviation(p.next_state, tr.next_state) if p.applicable else float('nan')
                out.append({'index': i, 'skill': tr.skill.skill, 'model': m, 'task': task_name,
                            'applicable': bool(p.applicable), 'd': d})
            if progress:
                progress(len(idx))
    return out

