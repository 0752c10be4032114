"""The transition-model interface: a model maps (world state, skill call) to a predicted next world
state, the transition's cost and whether the skill applies at all.

Every model shares the input handling here, so that each one only writes its physics:
- lists of different lengths are a malformed request: ValueError (the service answers
  success false);
- a malformed call (unknown skill or target, wrong parameter count, NaN, outside the workspace) or
  a non-finite state gives `applicable=False` with the reason, never an exception;
- a valid call whose skill precondition fails (skills.precondition) gives `applicable=False` too;
- the model itself failing on an entry (an exception, a non-finite result) gives
  `applicable=False` with `model_error` set: the planner can tell a model's bug from a skill
  that does not apply;
- `predict` returns exactly one Prediction per input, in the input's order.
Models compute on batches of arrays (batch.StateBatch, batch.CallBatch): `predict_batch` is what the
service node calls with a packed request; `predict` converts WorldState lists to it and back.
Plain Python: no ROS imports (the service node is a thin adapter over them).
"""
from __future__ import annotations

import math
import pathlib
from collections.abc import Sequence
from typing import Any, cast

import numpy as np
import yaml
from mde_core.batch import CallBatch, StateBatch
from mde_core.geometry import quat_from_yaw, quat_multiply, yaw_of
from mde_core.prediction import BatchPrediction, Prediction
from mde_core.skills import DROP_RELEASE_WIDTH, GRIPPER_OPEN, SkillError, nominal_ee_path, precondition, skill_cost, skill_costs, validate
from mde_core.tasks import Task, load_task
from mde_core.world import ObjectState, SkillCall, WorldState

from . import vector

# A not-applicable transition has no successor: its cost is infinite so that a caller that forgets
# to look at `applicable` cannot pick it as a cheap edge.
NOT_APPLICABLE_COST = math.inf


def _all_finite(s: WorldState) -> bool:
    # a NaN or an infinity anywhere makes the sum non-finite: one check instead of one per array
    total = float(s.ee_position.sum() + s.ee_quaternion.sum()) + s.gripper_width
    for o in s.objects:
        total += float(o.position.sum() + o.quaternion.sum()) + o.joint_position
    return math.isfinite(total)


def model_options(name: str) -> dict[str, Any]:
    """The defaults of one model's options, from models.yaml (the numbers live there)."""
    path = pathlib.Path(__file__).with_name('models.yaml')
    raw = yaml.safe_load(path.read_text()) or {}
    return dict(raw.get(name) or {})


class TransitionModel:
    """Base class. Subclasses set `name` and implement either `_predict_valid` (one state at a
    time) or `_predict_rows` (a whole batch of valid, applicable rows as arrays)."""

    name: str = ''

    def __init__(self, **options: Any) -> None:
        defaults = model_options(self.name)
        unknown = sorted(set(options) - set(defaults))
        if unknown:
            raise ValueError(f'{self.name}: unknown option(s) {unknown}; known: {sorted(defaults)}')
        defaults.update(options)
        self.options = defaults

    def options_for(self, task: Task) -> dict[str, Any]:
        """This model's options in one task: its own (defaults and constructor) with the task
        file's model_options for it on top; a name the model does not know is refused."""
        extra = task.model_options(self.name)
        unknown = sorted(set(extra) - set(self.options))
        if unknown:
            raise ValueError(f'task {task.name}: model_options.{self.name} has unknown option(s) {unknown}; '
                             f'known: {sorted(self.options)}')
        return {**self.options, **extra}

    # --- public API ----------------------------------------------------------------------------
    def predict(self, states: Sequence[WorldState], calls: Sequence[SkillCall], task: Task | str) -> list[Prediction]:
        """Predict one transition per (state, call) pair: exactly one Prediction per input."""
        if len(states) != len(calls):
            raise ValueError(f'{len(states)} states but {len(calls)} skill calls: the lists must have the same length')
        task = load_task(task) if isinstance(task, str) else task
        if len(states) < self._scalar_below():
            return [self._predict_scalar(s, c, task) for s, c in zip(states, calls)]
        # a batch's arrays need the same objects in every state: group by the objects' names
        groups: dict[tuple[str, ...], list[int]] = {}
        keys: dict[int, tuple[str, ...]] = {}
        for i, s in enumerate(states):
            key = keys.get(id(s))
            if key is None:
                key = keys[id(s)] = tuple([o.name for o in s.objects])
            groups.setdefault(key, []).append(i)
        out: list[Prediction | None] = [None] * len(states)
        for idx in groups.values():
            if len(groups) == 1:
                sub_states, sub_calls = states, calls
            else:
                sub_states, sub_calls = [states[i] for i in idx], [calls[i] for i in idx]
            result = self.predict_batch(StateBatch.from_states(sub_states), CallBatch.from_calls(sub_calls), task)
            for i, p in zip(idx, result.predictions()):
                out[i] = p
        assert all(p is not None for p in out)
        return cast(list[Prediction], out)   # every entry was filled: the groups cover all inputs

    def predict_one(self, state: WorldState, call: SkillCall, task: Task | str) -> Prediction:
        return self.predict([state], [call], task)[0]

    def predict_batch(self, states: StateBatch, calls: CallBatch, task: Task | str) -> BatchPrediction:
        """Predict a batch given as arrays (one row per entry, rows in the input's order)."""
        if len(states) != len(calls):
            raise ValueError(f'{len(states)} states but {len(calls)} skill calls: the lists must have the same length')
        task = load_task(task) if isinstance(task, str) else task
        n = len(states)
        if 0 < n < self._scalar_below():
            preds = [self._predict_scalar(states.state(i), calls.call(i), task) for i in range(n)]
            return BatchPrediction(StateBatch.from_states([p.next_state for p in preds]),
                                   np.array([p.cost for p in preds]), np.array([p.applicable for p in preds]),
                                   [p.reason for p in preds], np.array([bool(p.model_error) for p in preds]))
        ok, reasons = self._check_batch(states, calls, task)
        nxt = states.copy()
        cost = np.full(n, NOT_APPLICABLE_COST)
        failed = np.zeros(n, dtype=bool)
        idx = np.flatnonzero(ok)
        if idx.size:
            sub_states, sub_calls = (states, calls) if idx.size == n else (vector.take(states, idx), calls.take(idx))
            rows, errors = self._predict_rows_guarded(sub_states, sub_calls, task)
            good = np.array([not e for e in errors], dtype=bool)
            nxt.rows[idx[good]] = rows[good]
            drawer = np.array([s == 'open_drawer' for s in sub_calls.skills], dtype=bool)
            costs = skill_costs(sub_states.ee_pos, drawer, sub_calls.params, task)
            cost[idx[good]] = costs[good]
            for j in np.flatnonzero(~good):
                reasons[idx[j]] = errors[j]
                failed[idx[j]] = True
            ok[idx[~good]] = False
        return BatchPrediction(nxt, cost, ok, reasons, failed)

    # --- for subclasses -------------------------------------------------------------------------
    def _predict_rows(self, states: StateBatch, calls: CallBatch, task: Task) -> np.ndarray:
        """The next-state rows of a batch of valid, applicable entries, for a vectorised model.
        An exception fails the batch; `_predict_rows_guarded` then finds the entries that caused it.
        A model that predicts one state at a time implements `_predict_valid` instead."""
        raise NotImplementedError

    def _predict_valid(self, state: WorldState, call: SkillCall, task: Task) -> WorldState:
        raise NotImplementedError

    def _scalar_below(self) -> int:
        """Batches smaller than this go one state at a time (`_predict_valid`): the array path's
        fixed cost outweighs its gain there (option scalar_below of a vectorised model)."""
        return int(self.options.get('scalar_below', 0)) if self._vectorised() else 0

    def _predict_scalar(self, state: WorldState, call: SkillCall, task: Task) -> Prediction:
        problem = self._check(state, call, task)
        if problem:
            return Prediction(state.copy(), NOT_APPLICABLE_COST, False, problem)
        try:
            nxt = self._predict_valid(state, call, task)
            error = ''
            if [o.name for o in nxt.objects] != [o.name for o in state.objects]:
                error = f'{self.name} failed on {call}: the predicted state holds {nxt.names()}, the input {state.names()}'
            elif not _all_finite(nxt):
                error = f'{self.name} failed on {call}: its prediction holds NaN or infinite values'
        except Exception as exc:
            error = f'{self.name} failed on {call}: {type(exc).__name__}: {exc}'
        if error:
            return Prediction(state.copy(), NOT_APPLICABLE_COST, False, error, error)
        return Prediction(nxt, skill_cost(state, call, task), True, '')

    def _vectorised(self) -> bool:
        return type(self)._predict_rows is not TransitionModel._predict_rows

    def _predict_each(self, states: StateBatch, calls: CallBatch, task: Task) -> tuple[np.ndarray, list[str]]:
        """`_predict_valid` one entry at a time: (rows, errors)."""
        rows, errors = np.array(states.rows), []
        for i in range(len(states)):
            try:
                rows[i] = self._row_of(self._predict_valid(states.state(i), calls.call(i), task), states)
                errors.append('')
            except Exception as exc:
                errors.append(f'{self.name} failed on {calls.call(i)}: {type(exc).__name__}: {exc}')
        return rows, errors

    def _predict_rows_guarded(self, states: StateBatch, calls: CallBatch, task: Task) -> tuple[np.ndarray, list[str]]:
        """(rows, errors): errors[i] is '' or what went wrong inside the model on entry i (a model
        bug or a physics blow-up must not take the service down, nor hide among the
        not-applicable entries)."""
        if not self._vectorised():
            rows, errors = self._predict_each(states, calls, task)
        else:
            try:
                rows = self._predict_rows(states, calls, task)
                errors = [''] * len(states)
            except Exception:
                rows, errors = np.array(states.rows), []
                for i in range(len(states)):   # one at a time: which entries fail
                    try:
                        rows[i] = self._predict_rows(states.take([i]), calls.take([i]), task)[0]
                        errors.append('')
                    except Exception as exc:
                        errors.append(f'{self.name} failed on {calls.call(i)}: {type(exc).__name__}: {exc}')
        bad = ~np.all(np.isfinite(rows[:, 1:]), axis=1)
        for i in np.flatnonzero(bad).tolist():
            if not errors[i]:
                errors[i] = f'{self.name} failed on {calls.call(i)}: its prediction holds NaN or infinite values'
        return rows, errors

    def close(self) -> None:
        """Release what the model holds beyond memory (worker processes); it may be used again."""

    @staticmethod
    def _row_of(state: WorldState, like: StateBatch) -> np.ndarray:
        one = StateBatch.from_states([state])
        if one.names != like.names:
            raise ValueError(f'the predicted state holds {list(one.names)}, the input {list(like.names)}')
        return one.rows[0]

    def _check_batch(self, states: StateBatch, calls: CallBatch, task: Task) -> tuple[np.ndarray, list[str]]:
        """(ok, reasons): ok where the call is valid and its precondition holds; the reason
        otherwise, from the scalar `_check` (which decides where the two disagree at a boundary)."""
        ok = vector.check_mask(states, calls, task)
        reasons = [''] * len(states)
        for i in np.flatnonzero(~ok).tolist():
            reasons[i] = self._check(states.state(i), calls.call(i), task)
            ok[i] = not reasons[i]
        return ok, reasons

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
