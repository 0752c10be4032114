"""A model's answer for one transition (Prediction) and for a batch of them (BatchPrediction): the
vocabulary the transition models, their service, its message conversion and the planner share."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .batch import StateBatch
from .world import WorldState


@dataclass
class Prediction:
    """One predicted transition. `next_state` is a copy of the input state when not applicable.
    `model_error` is '' unless the model itself failed on this entry (then `applicable` is False
    and `reason` holds the same message)."""
    next_state: WorldState
    cost: float
    applicable: bool
    reason: str = ''
    model_error: str = ''


@dataclass
class BatchPrediction:
    """The predictions of one batch as arrays: `next` holds the input row where there is none."""
    next: StateBatch
    cost: np.ndarray
    applicable: np.ndarray
    reasons: list[str]
    model_failed: np.ndarray

    def __len__(self) -> int:
        return len(self.reasons)

    def prediction(self, i: int) -> Prediction:
        reason = self.reasons[i]
        return Prediction(self.next.state(i), float(self.cost[i]), bool(self.applicable[i]), reason,
                          reason if self.model_failed[i] else '')

    def predictions(self) -> list[Prediction]:
        states = self.next.states()
        cost, ok, failed = self.cost.tolist(), self.applicable.tolist(), self.model_failed.tolist()
        return [Prediction(s, c, a, r, r if f else '') for s, c, a, r, f in zip(states, cost, ok, self.reasons, failed)]
