"""The rod tasks as search problems, and what the search calls to evaluate them.

- `RodTaskProblem`: a task of mde_models (geometry, goal test, skill generators) as a `Problem`
  for `search.MultiModelSearch`: actions are skill calls from `skills.generate_calls`, the goal
  is `Task.in_container` for the target rod, the heuristic the paper's.
- `Preconditions`: where predicted deviations come from (one batch per model). `RuleOracle` is a
  hand-written stand-in for tests and benchmarks; the MDE (mde_models) and the MDE service give the
  learned ones.
- `InProcessEvaluator`: transition models and preconditions called in this process.
- `PlanRequest` and `plan_request`: a goal checked against the task's configuration (the
  `planner:` section of the task file) and turned into a search configuration.
Plain Python: the node (node.py) swaps the evaluator for one that calls the services.
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
from mde_core.geometry import rod_offset
from mde_core.skills import generate_calls, standing_problem
from mde_core.tasks import TASK_NAMES, Task, TaskError, load_task
from mde_core.world import DRAWER, SkillCall, WorldState, held_object, state_signature, state_vector
from mde_estimators.deviation import ROD_WEIGHT, deviation_terms

from .search import METHODS, Outcome, PlannerError, SearchConfig

# Two perceptions of one scene under the D435-class camera model differ by up to about 6 mm of d
# (each rod's position 2.9 mm at the 95th percentile, bench/results/perception_sensor_model.md,
# weighted 0.5 in d, plus the drawer's opening, 1.5-2.9 mm); two skill calls generated from them by
# about 3 mm and 0.2 deg. These tolerances say "the same call from the same state" with margin over
# that, and still tell a rod moved by a couple of centimetres from where it was.
SAME_STATE_M = 0.01
SAME_CALL_M = 0.01
SAME_CALL_RAD = 0.05


def similar_calls(a: SkillCall, b: SkillCall, *, position_m: float = SAME_CALL_M, angle_rad: float = SAME_CALL_RAD) -> bool:
    """The same skill on the same object with parameters that differ by no more than perception's
    noise would make them: positions within `position_m`, the heading (parameter 3) within
    `angle_rad`, modulo a half turn (a parallel gripper's yaw)."""
    if a.skill != b.skill or a.target != b.target or len(a.params) != len(b.params):
        return False
    pa, pb = np.asarray(a.params, dtype=float), np.asarray(b.params, dtype=float)
    for k, (x, y) in enumerate(zip(pa, pb)):
        if k == 3:
            diff = (x - y + math.pi / 2.0) % math.pi - math.pi / 2.0
            if abs(diff) > angle_rad:
                return False
        elif abs(x - y) > position_m:
            return False
    return True


def similar_states(a: WorldState, b: WorldState, tolerance_m: float = SAME_STATE_M) -> bool:
    """The same scene for a skill call: the same rod held (or none), and d(a, b) without its
    end-effector term within `tolerance_m` (the arm's own pose before a call does not change what
    the call does to the scene: a failed grasp leaves the arm elsewhere than it was before it).
    False for states that hold different objects."""
    ha, hb = held_object(a), held_object(b)
    if (ha is None) != (hb is None) or (ha is not None and hb is not None and ha.name != hb.name):
        return False
    try:
        terms = deviation_terms(a, b)
    except (ValueError, KeyError):
        return False
    scene = sum(v if k == DRAWER else ROD_WEIGHT * v for k, v in terms.items() if k != 'ee')
    return bool(scene <= tolerance_m)


def same_situation(call: SkillCall, a: WorldState, b: WorldState, tolerance_m: float = SAME_STATE_M) -> bool:
    """Whether `call` meets the same situation in `a` and in `b`: what decides its outcome is where
    it acts. A pick: the same rod held (none), its target rod within `tolerance_m`; a pull of the
    drawer: nothing held, the drawer's opening within it; a drop: the whole scene
    (similar_states). A failed grasp that nudged the other rod, or the drawer, leaves the grasp's
    own situation as it was."""
    if call.skill == 'lift_and_drop':
        return similar_states(a, b, tolerance_m)
    if (held_object(a) is None) != (held_object(b) is None):
        return False
    oa, ob = a.get(call.target), b.get(call.target)
    if oa is None or ob is None:
        return False
    if call.skill == 'open_drawer':
        return abs(float(oa.joint_position) - float(ob.joint_position)) <= tolerance_m
    return bool(np.linalg.norm(oa.position - ob.position) <= tolerance_m)


class RodTaskProblem:
    """`avoid`: (skill call, the state it was sent from) pairs that went wrong on the arm (closed
    loop): the same call is not offered again from a state similar to the one it failed from.
    `distrust`: (skill, model) pairs whose precondition held for a step that then went wrong on the
    arm (closed loop): their precondition holds nowhere in this search (d_max 0)."""

    def __init__(self, task: Task, start: WorldState, target_rod: str, *,
                 avoid: Sequence[tuple[SkillCall, WorldState]] = (), same_state_m: float = SAME_STATE_M,
                 distrust: Sequence[tuple[str, str]] = ()) -> None:
        if start.get(target_rod) is None:
            raise PlannerError(f'unknown target rod {target_rod!r}: the start state has {[r.name for r in start.rods()]}')
        # a target standing on an end and not in the container: no skill takes it (the pick grasps
        # rods lying down), so there is nothing to search; the reason says what to do
        standing = standing_problem(start.object(target_rod))
        if standing and not (held_object(start) is None and task.in_container(start, target_rod)):
            raise PlannerError(f'{target_rod} cannot be reached: {standing}')
        self.task = task
        self.start = start
        self.target = target_rod
        cfg = task.raw.get('planner', {})
        self.d_max_by_skill = {k: float(v) for k, v in cfg.get('d_max', {}).items()}
        self.open_target = float(cfg.get('drawer_open_target', 0.0))
        self.avoid = [(call, where) for call, where in avoid]
        self.same_state_m = float(same_state_m)
        self.avoided = 0     # calls left out because of `avoid`, over the search
        self.distrust = {(str(skill), str(model)) for skill, model in distrust}

    def actions(self, state: WorldState) -> list[SkillCall]:
        calls = generate_calls(state, self.task)
        if not self.avoid:
            return calls
        here = [call for call, where in self.avoid if same_situation(call, where, state, self.same_state_m)]
        if not here:
            return calls
        kept = [c for c in calls if not any(similar_calls(c, bad) for bad in here)]
        self.avoided += len(calls) - len(kept)
        return kept

    def is_goal(self, state: WorldState) -> bool:
        return held_object(state) is None and self.task.in_container(state, self.target)

    def heuristic(self, state: WorldState) -> float:
        """RodInBox: how far the target rod is from the box centre. RodInDrawer: from the tray's
        centre, plus how far the drawer still is from open (the paper's heuristics)."""
        rod = state.object(self.target).position
        container = self.task.container_object(state)
        h = float(np.linalg.norm(rod - container.position))
        if container.kind == DRAWER:
            h += max(0.0, self.open_target - float(container.joint_position))
        return h

    def signature(self, state: WorldState) -> tuple:
        return state_signature(state)

    def vector(self, state: WorldState) -> np.ndarray:
        return state_vector(state)

    def skill_of(self, call: SkillCall) -> str:
        return call.skill

    def d_max(self, model: str, call: SkillCall) -> float:
        if (call.skill, model) in self.distrust:
            return 0.0      # d_hat >= 0: never below it
        return self.d_max_by_skill.get(call.skill, 0.0)

    def describe(self, call: SkillCall) -> str:
        return str(call)


class Preconditions(Protocol):
    """Predicted deviations d_hat of one model for (state, call) pairs of one task."""

    def deviations(self, model: str, states: Sequence[WorldState], calls: Sequence[SkillCall], task: str) -> np.ndarray: ...


class RuleOracle:
    """A hand-written precondition oracle for tests and benchmarks, standing in for the learned MDEs.
    Its rules are what bench/results/model_accuracy.md measured against the emulated world:
    - the simulator is trusted everywhere (d_hat 0.01);
    - Analytical (Pick & Place) is right for grasps away from a rod's end (a heavy rod held near
      its end pivots in the fingers: its pick, and the drop that follows, go wrong) and knows
      nothing of the drawer;
    - Analytical (Drawer) is right for open_drawer only (it never moves a rod).
    `end_fraction`: a grasp further from the centre than this fraction of the rod's length counts
    as near the end (the generators' end grasps sit at L/2 - 0.01, their half-way ones at L/4)."""

    def __init__(self, *, end_fraction: float = 0.35) -> None:
        self.end_fraction = end_fraction
        self.calls = 0

    def deviations(self, model: str, states: Sequence[WorldState], calls: Sequence[SkillCall], task: str) -> np.ndarray:
        self.calls += 1
        return np.array([self._one(model, s, c) for s, c in zip(states, calls)], dtype=float)

    def _end_grasp(self, state: WorldState, rod_name: str, point: np.ndarray) -> bool:
        rod = state.object(rod_name)
        along, _ = rod_offset(rod.position, rod.quaternion, point, planar=True)
        return abs(along) > self.end_fraction * float(rod.size[0])

    def _one(self, model: str, state: WorldState, call: SkillCall) -> float:
        if model == 'simulator':
            return 0.01
        if model == 'analytical_drawer':
            return 0.001 if call.skill == 'open_drawer' else 0.2
        if model == 'analytical_pick_place':
            if call.skill == 'open_drawer':
                return 0.15
            if call.skill == 'pick':
                return 0.05 if self._end_grasp(state, call.target, call.params[:3]) else 0.002
            held = held_object(state)
            if held is None:
                return 0.2
            return 0.15 if self._end_grasp(state, held.name, state.ee_position) else 0.02
        raise PlannerError(f'the rule oracle knows no model {model!r}')


class InProcessEvaluator:
    """Models and preconditions in this process (tests, benchmarks)."""

    def __init__(self, models: dict[str, Any], task: str, preconditions: Preconditions | None = None) -> None:
        self.models = models
        self.task = task
        self.preconditions = preconditions

    def predict(self, batches: dict[str, tuple[list[WorldState], list[SkillCall]]]) -> dict[str, list[Outcome]]:
        out = {}
        for name, (states, calls) in batches.items():
            preds = self.models[name].predict(states, calls, self.task)
            out[name] = [outcome_of(p) for p in preds]
        return out

    def deviations(self, batches: dict[str, tuple[list[WorldState], list[SkillCall]]]) -> dict[str, np.ndarray]:
        if self.preconditions is None:
            raise PlannerError('this method needs model preconditions, and no deviation estimator is configured')
        return {name: self.preconditions.deviations(name, states, calls, self.task) for name, (states, calls) in batches.items()}


def outcome_of(prediction: Any) -> Outcome:
    """A transition model's Prediction as the search's Outcome (a model's own failure kept apart from
    a skill that does not apply)."""
    error = getattr(prediction, 'model_error', '') or ''
    return Outcome(prediction.next_state, float(prediction.cost), bool(prediction.applicable) and not error,
                   error or prediction.reason, failed=bool(error))


@dataclass
class PlanRequest:
    task: Task
    target_rod: str
    config: SearchConfig
    needs_preconditions: bool


def plan_request(*, task: str, method: str = '', models: Sequence[str] = (), timeout_s: float = 0.0,
                 target_rod: str = '', seed: int = 0, rods: Sequence[str] = (),
                 available_models: Sequence[str] | None = None, objects: Sequence[str] | None = None) -> PlanRequest:
    """Check a goal against the task's configuration and, given the perceived scene's `rods` and
    `objects` (names), against the scene; PlannerError names what is wrong. The one place a goal
    is validated: the node, the benchmarks and the evaluation all come through here."""
    if task not in TASK_NAMES:
        raise PlannerError(f'unknown task {task!r}: expected one of {", ".join(TASK_NAMES)}')
    try:
        t = load_task(task)
    except TaskError as exc:
        raise PlannerError(str(exc)) from exc
    cfg = t.raw.get('planner', {})
    method = method or 'multi_queue'
    if method not in METHODS:
        raise PlannerError(f'unknown method {method!r}: expected one of {", ".join(METHODS)}')
    task_models = t.default_models
    chosen = list(models) if models else list(task_models)
    known = list(available_models) if available_models is not None else task_models
    for m in chosen:
        if m not in known:
            raise PlannerError(f'unknown model {m!r} for {task}: expected one of {", ".join(known)}')
    if method == 'single_model' and len(chosen) != 1:
        raise PlannerError(f'single_model takes exactly one model, got {len(chosen)}: {chosen}')
    # keep the task's order (slowest to fastest) and its weights for the models chosen
    order = [m for m in task_models if m in chosen] + [m for m in chosen if m not in task_models]
    all_weights = [float(w) for w in cfg.get('weights', [1.0] * len(task_models))]
    weights = tuple(all_weights[task_models.index(m)] if m in task_models else 1.0 for m in order)
    if not math.isfinite(timeout_s) or timeout_s < 0:
        raise PlannerError(f'timeout_s must be 0 (the default, {cfg.get("timeout_s", 300.0):g} s) or positive, got {timeout_s}')
    if objects is not None and t.container not in objects:
        raise PlannerError(f'{task} needs a {t.container}, and the perceived world has {list(objects)}: '
                           f'reset the scene to {task} first')
    if rods:
        rods = sorted(rods)
        if target_rod and target_rod not in rods:
            raise PlannerError(f'unknown target rod {target_rod!r}: the scene has {", ".join(rods)}')
        target_rod = target_rod or rods[seed % len(rods)]
    config = SearchConfig(method=method, models=tuple(order), weights=weights, eps=float(cfg.get('eps', 1.0)),
                          time_limit_s=float(timeout_s or cfg.get('timeout_s', 300.0)),
                          max_expansions=int(cfg.get('max_expansions', 10000)),
                          duplicate_tolerance=float(cfg.get('duplicate_tolerance', 0.05)), seed=int(seed))
    config.check()
    return PlanRequest(t, target_rod, config, method in ('multi_queue', 'one_queue'))
