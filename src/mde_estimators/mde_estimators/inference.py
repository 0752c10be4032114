"""`DeviationEstimator`: the MDEs of one artifact directory answering batches, in process (the
planner) or behind the MDE service. A model's precondition holds where d_hat(s, a) < d_max(skill,
model).

    from mde_estimators.inference import DeviationEstimator
    mde = DeviationEstimator.load()                      # the shipped defaults (or a directory)
    d_hat = mde.predict('simulator', states, calls, 'rod_in_box')   # np.ndarray, metres
    holds = d_hat < mde.d_max_for('simulator', [c.skill for c in calls])
    mde.d_max('lift_and_drop', 'simulator')              # from metadata.json
    mde.deviations(model, states, calls, task)           # = predict: mde_planner's Preconditions protocol

An artifact with task-specific MDEs inside it (`tasks/<task>/`, artifacts.task_artifact_dirs)
answers a request of that task from them and every other task from its own: `for_task(task)` is
the estimator that answers.

`predict` raises `MdeError` for an unknown model or skill (its message lists what the artifacts
serve) and for lists of different lengths. Plain Python (numpy, torch): no ROS imports.
"""
from __future__ import annotations

import hashlib
import pathlib
import time
from collections.abc import Sequence

import numpy as np
from mde_core.batch import CallBatch, StateBatch
from mde_core.tasks import Task
from mde_core.world import SkillCall, WorldState

from .artifacts import calibration_offsets, load_artifacts, task_artifact_dirs
from .ensemble import Ensemble
from .errors import MdeError
from .features import FeatureCache
from .network import LoadedNet


class DeviationEstimator:
    """The MDEs of one artifact directory. `predict(model, states, calls, task)` -> d_hat (m)."""

    def __init__(self, directory: pathlib.Path, meta: dict, nets: dict[tuple[str, str], LoadedNet | Ensemble]):
        self.directory = directory
        self.metadata = meta
        self._nets = nets
        self.hash = meta['weights_sha256']
        self.models = sorted({m for _, m in nets})
        self.skills = sorted({s for s, _ in nets})
        self.threads = 1     # torch intra-op threads during predict
        # the last predict's (featurisation, networks) seconds: the MDE service reports them
        self.last_split = (0.0, 0.0)
        # a pair featurised once: a planner asks several models (queues) about the same actions
        self.feature_cache = FeatureCache()
        # a precondition with a stated risk (mde_estimators.conformal, `./mde conformal`): per pair,
        # d_hat' = max(d_hat, 0) + offset, so that d_hat' < d_max where the raw d_hat is below the
        # calibrated threshold. Empty: the networks' own estimates (uncalibrated artifacts, or
        # calibrating them)
        self.offsets = calibration_offsets(meta)
        # a task's own MDEs (tasks/<task>/ inside the artifact), by task name
        self.by_task: dict[str, DeviationEstimator] = {}

    @classmethod
    def load(cls, directory: str | pathlib.Path | None = None) -> DeviationEstimator:
        """Load and check artifacts (artifacts.load_artifacts: ArtifactError naming the file on any
        mismatch; safetensors only, no file is ever unpickled); the shipped defaults without a
        directory."""
        a = load_artifacts(directory)
        est = cls(a.directory, a.metadata, a.nets)
        for name, sub in task_artifact_dirs(a.directory).items():
            own = load_artifacts(sub)
            est.by_task[name] = cls(own.directory, own.metadata, own.nets)
        if est.by_task:
            # one hash for everything the estimator serves: a change in any part changes it
            parts = [est.metadata['weights_sha256']] + [f'{n}:{e.hash}' for n, e in sorted(est.by_task.items())]
            est.hash = hashlib.sha256('\n'.join(parts).encode()).hexdigest()
            est.models = sorted(set(est.models).union(*(e.models for e in est.by_task.values())))
            est.skills = sorted(set(est.skills).union(*(e.skills for e in est.by_task.values())))
        return est

    def for_task(self, task: Task | str | None) -> DeviationEstimator:
        """The estimator that answers for `task`: its own MDEs where the artifact holds them, these
        otherwise."""
        if not self.by_task or task is None:
            return self
        return self.by_task.get(task if isinstance(task, str) else task.name, self)

    def d_max(self, skill: str, model: str) -> float:
        self._check(model, skill)
        return self._nets[(skill, model)].d_max

    def d_max_for(self, model: str, skills: Sequence[str]) -> np.ndarray:
        return np.array([self.d_max(s, model) for s in skills])

    def _check(self, model: str, skill: str) -> None:
        if model not in self.models:
            raise MdeError(f'no MDE for model {model!r}: these artifacts serve {", ".join(self.models)}')
        if (skill, model) not in self._nets:
            have = sorted(s for s, m in self._nets if m == model)
            raise MdeError(f'no MDE for skill {skill!r} of model {model!r}: these artifacts serve {", ".join(have)}')

    def predict(self, model: str, states: Sequence[WorldState], calls: Sequence[SkillCall], task: Task | str) -> np.ndarray:
        """d_hat for each (states[i], calls[i]) under `model`, metres, clipped at 0."""
        own = self.for_task(task)
        if own is not self:
            out = own.predict(model, states, calls, task)
            self.last_split = own.last_split
            return out
        if model not in self.models:
            self._check(model, '')
        for c in {c.skill for c in calls}:
            self._check(model, c)
        t0 = time.perf_counter()
        feats = self.feature_cache.features(states, calls, task)
        return self._run(feats, len(calls), model, time.perf_counter() - t0)

    def _run(self, feats: dict[str, tuple[np.ndarray, np.ndarray]], n: int, model: str, t_features: float) -> np.ndarray:
        import torch
        t0 = time.perf_counter()
        out = np.empty(n)
        # a 3-layer, 32-unit MLP runs faster on one thread than it takes to wake others (on a
        # loaded 2-core machine, 2 threads made a batch of 10,000 100 times slower)
        threads = torch.get_num_threads()
        if threads != self.threads:
            torch.set_num_threads(self.threads)
        try:
            with torch.inference_mode():
                for skill, (idx, x) in feats.items():
                    out[idx] = self._nets[(skill, model)].forward(x)
                    offset = self.offsets.get((skill, model))
                    if offset is not None:
                        out[idx] = np.maximum(out[idx], 0.0) + offset
        finally:
            if threads != self.threads:
                torch.set_num_threads(threads)
        self.last_split = (t_features, time.perf_counter() - t0)
        return np.maximum(out, 0.0)

    def predict_batch(self, model: str, states: StateBatch, calls: CallBatch, task: Task | str) -> np.ndarray:
        """predict() on a packed batch (mde_core.batch), without a WorldState per entry."""
        own = self.for_task(task)
        if own is not self:
            out = own.predict_batch(model, states, calls, task)
            self.last_split = own.last_split
            return out
        if model not in self.models:
            self._check(model, '')
        for c in set(calls.skills):
            self._check(model, c)
        t0 = time.perf_counter()
        feats = self.feature_cache.features_batch(states, calls, task)
        return self._run(feats, len(calls), model, time.perf_counter() - t0)

    def calibration(self, skill: str, model: str, task: Task | str | None = None) -> dict | None:
        """The pair's calibrated precondition as the artifact records it (alpha, confidence,
        threshold, calibration rows...), None where it has none; `task`: that task's own MDEs'
        where the artifact holds them."""
        own = self.for_task(task)
        if own is not self:
            return own.calibration(skill, model)
        self._check(model, skill)
        entry: dict = next((e for e in self.metadata.get('estimators', []) if (e['skill'], e['model']) == (skill, model)), {})
        return entry.get('precondition')

    def deviations(self, model: str, states: Sequence[WorldState], calls: Sequence[SkillCall], task: Task | str) -> np.ndarray:
        """The same as `predict` (the name mde_planner's `Preconditions` protocol uses)."""
        return self.predict(model, states, calls, task)
