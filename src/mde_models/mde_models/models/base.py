"""The transition-model interface: a model maps (world state, skill call) to a predicted next world
state, the transition's cost and whether the skill applies at all.

Every model shares the input handling here, so that each one only writes its physics:
- lists of different lengths are a malformed request: ValueError (the service answers
  success false);
- a malformed call (unknown skill or target, wrong parameter count, NaN, outside the workspace) or
  a non-finite state gives `applicable=False` with the reason, never an exception;
- a valid call whose skill precondition fails (skills.precondition) gives `applicable=False` too.
Plain Python: no ROS imports (the service node is a thin adapter over `predict`).
"""
from __future__ import annotations

import math
import pathlib
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np
import yaml

from ..skills import DROP_RELEASE_WIDTH, GRIPPER_OPEN, SkillError, nominal_ee_path, precondition, skill_cost, validate
from ..tasks import Task, load_task
from ..world import ObjectState, SkillCall, WorldState, quat_from_yaw, quat_multiply, yaw_of

# A not-applicable transition has no successor: its cost is infinite so that a caller that forgets
# to look at `applicable` cannot pick it as a cheap edge.
NOT_APPLICABLE_COST = math.inf


@dataclass
class Prediction:
    """One predicted transition. `next_state` is a copy of the input state when not applicable."""
    next_state: WorldState
    cost: float
    applicable: bool
    reason: str = ''


def model_options(name: str) -> dict[str, Any]:
    """The defaults of one model's options, from models.yaml (the numbers live there)."""
    path = pathlib.Path(__file__).with_name('models.yaml')
    raw = yaml.safe_load(path.read_text()) or {}
    return dict(raw.get(name) or {})


class TransitionModel:
    """Base class. Subclasses set `name` and implement `_predict_valid` (and may override
    `_predict_batch` to share work across a batch)."""

    name: str = ''

    def __init__(self, **options: Any) -> None:
        defaults = model_options(self.name)
        unknown = sorted(set(options) - set(defaults))
        if unknown:
            raise ValueError(f'{self.name}: unknown option(s) {unknown}; known: {sorted(defaults)}')
        defaults.update(options)
        self.options = defaults

    # --- public API ----------------------------------------------------------------------------
    def predict(self, states: Sequence[WorldState], calls: Sequence[SkillCall], task: Task | str) -> list[Prediction]:
        """Predict one transition per (state, call) pair."""
        if len(states) != len(calls):
            raise ValueError(f'{len(states)} states but {len(calls)} skill calls: the lists must have the same length')
        task = load_task(task) if isinstance(task, str) else task
        out: list[Prediction | None] = [None] * len(states)
        todo: list[int] = []
        for i, (state, call) in enumerate(zip(states, calls)):
            problem = self._check(state, call, task)
            if problem:
                out[i] = Prediction(state.copy(), NOT_APPLICABLE_COST, False, problem)
            else:
                todo.append(i)
        if todo:
            results = self._predict_batch([states[i] for i in todo], [calls[i] for i in todo], task)
            for i, (next_state, error) in zip(todo, results):
                if error:
                    out[i] = Prediction(states[i].copy(), NOT_APPLICABLE_COST, False, error)
                else:
                    out[i] = Prediction(next_state, skill_cost(states[i], calls[i], task), True, '')
        return [p for p in out if p is not None]

    def predict_one(self, state: WorldState, call: SkillCall, task: Task | str) -> Prediction:
        return self.predict([state], [call], task)[0]

    # --- for subclasses -------------------------------------------------------------------------
    def _predict_batch(self, states: list[WorldState], calls: list[SkillCall], task: Task) -> list[tuple[WorldState, str]]:
        """(next state, '') per valid, applicable call; (anything, message) where the model itself
        failed (its message says so)."""
        results = []
        for state, call in zip(states, calls):
            try:
                results.append((self._predict_valid(state, call, task), ''))
            except Exception as exc:  # a model bug or a physics blow-up must not take the service down
                results.append((state, f'{self.name} failed on {call}: {type(exc).__name__}: {exc}'))
        return results

    def _predict_valid(self, state: WorldState, call: SkillCall, task: Task) -> WorldState:
        raise NotImplementedError

    @staticmethod
    def _check(state: WorldState, call: SkillCall, task: Task) -> str:
        """'' when the call is valid and its skill's precondition holds; the reason otherwise."""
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

    def __repr__(self) -> str:
        return f'{type(self).__name__}({self.options})'


# --- rigid-body helpers shared by the models ---------------------------------------------------

def heading_frame(position: np.ndarray, quaternion: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The grasp frame reduced to its heading (z up, x along the frame's x projected on the table).
    Carrying objects in this frame keeps the models independent of whether a caller's grasp frame
    points its z axis up or down."""
    return np.asarray(position, dtype=float), quat_from_yaw(yaw_of(quaternion))


def turned_to(quaternion: np.ndarray, yaw: float) -> np.ndarray:
    """The grasp frame's orientation turned about the world z axis until its heading is `yaw`
    (the skills only ever turn the hand about the vertical)."""
    q = quat_multiply(quat_from_yaw(yaw - yaw_of(quaternion)), quaternion)
    return q / np.linalg.norm(q)


def commanded_end(state: WorldState, call: SkillCall, task: Task) -> tuple[np.ndarray, np.ndarray, float]:
    """Where the skill's controller leaves the grasp frame and the fingers, whatever happens to
    the objects: the last way-point of the nominal path, the skill's yaw, and the commanded
    gripper width (pick: closed on the target rod; lift_and_drop: opened to the release width;
    open_drawer: released, fully open)."""
    pos = nominal_ee_path(state, call, task)[-1]
    quat = turned_to(state.ee_quaternion, float(call.params[3]))
    if call.skill == 'pick':
        rod = state.object(call.target)
        width = float(min(rod.size[1], rod.size[2]))
    elif call.skill == 'lift_and_drop':
        width = DROP_RELEASE_WIDTH
    else:
        width = GRIPPER_OPEN
    return pos, quat, width


def released(objects: list[ObjectState]) -> list[ObjectState]:
    """The objects with any perception 'held' flag cleared (the fingers have opened)."""
    return [o.copy(held=False) if o.held else o for o in objects]
