"""MDE artifacts: `weights.safetensors` (every MDE's weights and scalers; no pickle anywhere) and
`metadata.json` (features, network shape, d_max per skill and model, the weights file's sha256,
the training data's hash, versions), checked against each other at load. An ensemble's members are
stored under `<skill>/<model>#<j>`.

A task may have MDEs of its own: an artifact directory `tasks/<task name>/` inside another, trained
on that task's bags (`task_artifact_dirs`; `inference.DeviationEstimator.load` serves it for that
task and the outer artifact for every other task).
"""
from __future__ import annotations

import hashlib
import json
import math
import pathlib
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from mde_core.tasks import d_max_by_skill

from .ensemble import Ensemble
from .errors import ArtifactError, MdeError
from .features import FEATURES, SKILL_NAMES
from .labels import LABEL_CUTOFF
from .network import LoadedNet, TrainConfig, TrainedNet, make_net

FORMAT_VERSION = 1
WEIGHTS_FILE = 'weights.safetensors'
METADATA_FILE = 'metadata.json'
TASKS_DIR = 'tasks'
# d_max lives in the task files (mde_core.tasks.d_max_by_skill: the authors' 0.03 m for pick, 0.08 for
# lift_and_drop, 0.06 for open_drawer); an artifact keeps a copy, checked against them on load


def default_artifact_dir() -> pathlib.Path:
    """The shipped defaults, inside the package (trained by `./mde train`, see docs/results.md)."""
    return pathlib.Path(__file__).resolve().with_name('mde_default')


@dataclass
class Artifacts:
    """An artifact directory as loaded and checked: its metadata and its MDEs by (skill, model)."""
    directory: pathlib.Path
    metadata: dict
    nets: dict[tuple[str, str], LoadedNet | Ensemble]

    @property
    def hash(self) -> str:
        return self.metadata['weights_sha256']


def task_artifact_dirs(directory: str | pathlib.Path) -> dict[str, pathlib.Path]:
    """The task-specific artifact directories inside an artifact (`tasks/<task name>/`), by task
    name: ArtifactError for a folder that names no task."""
    from mde_core.tasks import TASK_NAMES
    root = pathlib.Path(directory) / TASKS_DIR
    if not root.is_dir():
        return {}
    out = {}
    for d in sorted(root.iterdir()):
        if not d.is_dir():
            continue
        if d.name not in TASK_NAMES:
            raise ArtifactError(f'{d}: no task is named {d.name!r} (tasks: {", ".join(TASK_NAMES)}); a task\'s own '
                                f'MDEs sit in {TASKS_DIR}/<task name>/')
        out[d.name] = d
    return out


def member_key(skill: str, model: str, j: int) -> str:
    """An ensemble member's tensor prefix in weights.safetensors."""
    return f'{skill}/{model}#{j}'


def sha256(path: pathlib.Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def load_artifacts(directory: str | pathlib.Path | None = None) -> Artifacts:
    """Load and check an artifact directory (the shipped defaults without one): ArtifactError
    naming the file on any mismatch. Weights are read with safetensors only: no file is ever
    unpickled."""
    directory = pathlib.Path(directory) if directory else default_artifact_dir()
    meta_path = directory / METADATA_FILE
    if not meta_path.is_file():
        raise ArtifactError(f'{meta_path}: no such file (an MDE artifact directory holds {METADATA_FILE} '
                            f'and {WEIGHTS_FILE}; train one with ./mde train)')
    try:
        meta = json.loads(meta_path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ArtifactError(f'{meta_path}: not valid JSON: {exc}') from exc
    if not isinstance(meta, dict) or meta.get('format_version') != FORMAT_VERSION:
        raise ArtifactError(f'{meta_path}: format_version {meta.get("format_version") if isinstance(meta, dict) else None!r}, '
                            f'expected {FORMAT_VERSION}')
    weights = directory / str(meta.get('weights_file', WEIGHTS_FILE))
    if weights.name != WEIGHTS_FILE or not weights.is_file():
        raise ArtifactError(f'{weights}: missing (metadata names {meta.get("weights_file")!r})')
    digest = sha256(weights)
    if digest != meta.get('weights_sha256'):
        raise ArtifactError(f'{weights}: sha256 {digest[:12]}... does not match metadata.json '
                            f'({str(meta.get("weights_sha256"))[:12]}...): not the file the metadata describes')
    tensors = read_safetensors(weights)
    for skill, names in meta.get('features', {}).items():
        if skill in FEATURES and list(names) != list(FEATURES[skill]):
            raise ArtifactError(f'{meta_path}: the features of {skill} differ from this code '
                                f'({names} vs {list(FEATURES[skill])}): retrain')
    nets: dict[tuple[str, str], LoadedNet | Ensemble] = {}
    d_max = d_max_by_skill()
    for e in meta.get('estimators', []):
        key = (e['skill'], e['model'])
        if e['skill'] in d_max and abs(float(e['d_max']) - d_max[e['skill']]) > 1e-9:
            raise ArtifactError(f'{meta_path}: d_max {float(e["d_max"]):g} m for {e["skill"]}/{e["model"]} differs from '
                                f'the task files\' {d_max[e["skill"]]:g} m (planner.d_max in mde_core/tasks): '
                                'trained for other thresholds; retrain, or set the task files back')
        n_in, network = len(FEATURES[e['skill']]), meta.get('network', {})
        members = int(e.get('members', 0) or 0)
        if members:
            kappa = float(e.get('kappa', 0.0))
            if members < 2 or not (math.isfinite(kappa) and kappa >= 0.0):
                raise ArtifactError(f'{meta_path}: {e["skill"]}/{e["model"]}: an ensemble needs 2 or more members '
                                    f'and a kappa >= 0, got {members} and {e.get("kappa")!r}')
            nets[key] = Ensemble([build_net(weights, tensors, member_key(e['skill'], e['model'], j), n_in, network,
                                             float(e['d_max'])) for j in range(members)], kappa, float(e['d_max']))
        else:
            nets[key] = build_net(weights, tensors, f'{e["skill"]}/{e["model"]}', n_in, network, float(e['d_max']))
    if not nets:
        raise ArtifactError(f'{meta_path}: lists no estimators')
    try:
        calibration_offsets(meta)
    except ArtifactError as exc:
        raise ArtifactError(f'{directory}/{exc}') from None
    return Artifacts(directory, meta, nets)


def calibration_offsets(meta: dict) -> dict[tuple[str, str], float]:
    """Each calibrated pair's offset on d_hat (metadata.json's estimators[].precondition.offset,
    written by `./mde conformal`): ArtifactError where one is not a finite number."""
    out = {}
    for e in meta.get('estimators', []):
        pre = e.get('precondition')
        if pre is None:
            continue
        offset = pre.get('offset') if isinstance(pre, dict) else None
        if not isinstance(offset, (int, float)) or not math.isfinite(offset):
            raise ArtifactError(f'{METADATA_FILE}: {e.get("skill")}/{e.get("model")}: precondition.offset must be a '
                                f'finite number of metres, got {offset!r}')
        out[(e['skill'], e['model'])] = float(offset)
    return out


def save_artifacts(out: str | pathlib.Path, nets: Sequence[TrainedNet], cfg: TrainConfig, *,
                   data: dict | None = None) -> pathlib.Path:
    """Write weights.safetensors (weights and scalers) and metadata.json into `out`; each MDE's
    d_max is copied from the task files (mde_core.tasks.d_max_by_skill)."""
    import platform

    import torch
    from safetensors.torch import save_file
    out = pathlib.Path(out)
    out.mkdir(parents=True, exist_ok=True)
    tensors: dict[str, Any] = {}
    entries = []
    for tn in nets:
        key = f'{tn.skill}/{tn.model}'
        for name, v in tn.net.state_dict().items():
            tensors[f'{key}/net.{name}'] = v.detach().to(torch.float32).contiguous()
        tensors[f'{key}/x_mean'] = torch.tensor(tn.x_mean, dtype=torch.float64)
        tensors[f'{key}/x_std'] = torch.tensor(tn.x_std, dtype=torch.float64)
        tensors[f'{key}/y'] = torch.tensor([tn.y_mean, tn.y_std], dtype=torch.float64)
        entries.append({'skill': tn.skill, 'model': tn.model, 'n_train': tn.n_train, 'n_val': tn.n_val,
                        'epochs': tn.epochs, 'val_loss': tn.val_loss,
                        'd_max': d_max_by_skill()[tn.skill]})
    weights = out / WEIGHTS_FILE
    save_file(tensors, str(weights))
    meta = {
        'format_version': FORMAT_VERSION,
        'weights_file': WEIGHTS_FILE,
        'weights_sha256': sha256(weights),
        'features': {s: list(FEATURES[s]) for s in SKILL_NAMES},
        'network': {'hidden': cfg.hidden, 'layers': cfg.layers, 'dropout': cfg.dropout, 'activation': 'relu'},
        'loss': {'c1': cfg.c1, 'c2': cfg.c2},
        'train_config': dict(cfg.__dict__),
        'label': 'd = |ee error| + 0.5 (|rod_0 error| + |rod_1 error|) + |drawer opening error| (m); '
                 f'samples with d >= {LABEL_CUTOFF} dropped',
        'estimators': entries,
        'training_data': data or {},
        'versions': {'python': platform.python_version(), 'torch': torch.__version__, 'numpy': np.__version__},
    }
    (out / METADATA_FILE).write_text(json.dumps(meta, indent=1) + '\n')
    return out


def save_ensemble(out: str | pathlib.Path, members: Sequence[str | pathlib.Path], kappas: dict[tuple[str, str], float], *,
                  chosen_on: dict | None = None) -> pathlib.Path:
    """Write an ensemble artifact into `out` from member artifact directories trained on the same
    bags with different seeds (`./mde train --seed`): every member's networks and scalers under
    `<skill>/<model>#<j>`, each estimator's `members` and `kappa` (from `kappas`, 0 where absent)
    in metadata.json, and where the members and the kappas came from (`chosen_on`)."""
    from safetensors.torch import save_file
    if len(members) < 2:
        raise MdeError(f'an ensemble needs at least 2 member artifact directories, got {len(members)}')
    loaded = [load_artifacts(m) for m in members]
    first = loaded[0].metadata
    for est in loaded[1:]:
        for part in ('features', 'network'):
            if est.metadata.get(part) != first.get(part):
                raise MdeError(f'{est.directory}: its {part} differ from {loaded[0].directory}\'s: members must be '
                               'trained by the same code and settings')
        if set(est.nets) != set(loaded[0].nets):
            raise MdeError(f'{est.directory}: serves other (skill, model) pairs than {loaded[0].directory}')
        if est.metadata.get('training_data', {}).get('bags_sha256') != first.get('training_data', {}).get('bags_sha256'):
            raise MdeError(f'{est.directory}: trained on other bags than {loaded[0].directory} (bags_sha256 differs)')
    out = pathlib.Path(out)
    out.mkdir(parents=True, exist_ok=True)
    tensors: dict[str, Any] = {}
    for j, est in enumerate(loaded):
        src = read_safetensors(est.directory / WEIGHTS_FILE)
        for skill, model in est.nets:
            if isinstance(est.nets[(skill, model)], Ensemble):
                raise MdeError(f'{est.directory}: {skill}/{model} is an ensemble already: give single MDEs')
            prefix = f'{skill}/{model}/'
            for k, v in src.items():
                if k.startswith(prefix):
                    tensors[member_key(skill, model, j) + '/' + k[len(prefix):]] = v.contiguous()
    weights = out / WEIGHTS_FILE
    save_file(tensors, str(weights))
    entries = []
    for e in first.get('estimators', []):
        key = (e['skill'], e['model'])
        rows = [next(x for x in est.metadata['estimators'] if (x['skill'], x['model']) == key) for est in loaded]
        entries.append({**e, 'members': len(loaded), 'kappa': float(kappas.get(key, 0.0)),
                        'member_epochs': [r.get('epochs') for r in rows], 'member_val_loss': [r.get('val_loss') for r in rows]})
    meta = {**first, 'weights_sha256': sha256(weights), 'estimators': entries,
            'ensemble': {'members': [{'directory': est.directory.name, 'weights_sha256': est.hash,
                                      'seed': est.metadata.get('train_config', {}).get('seed')} for est in loaded],
                         'rule': 'd_hat = mean + kappa * std over the members', **(chosen_on or {})}}
    (out / METADATA_FILE).write_text(json.dumps(meta, indent=1) + '\n')
    return out


def read_safetensors(path: pathlib.Path) -> dict[str, Any]:
    from safetensors import SafetensorError
    from safetensors.torch import load_file
    try:
        return load_file(str(path))
    except (SafetensorError, OSError, ValueError) as exc:
        raise ArtifactError(f'{path}: not a safetensors file ({exc}); weights are read only in that format, '
                            'never unpickled') from exc


def build_net(path: pathlib.Path, tensors: dict, key: str, n_in: int, network: dict, d_max: float) -> LoadedNet:
    """The MDE stored under `key` in a weights file's tensors, checked against the network the
    metadata describes."""
    import torch
    net = make_net(n_in, int(network.get('hidden', 32)), int(network.get('layers', 3)), 0.0)
    want = {f'{key}/net.{k}': v.shape for k, v in net.state_dict().items()}
    # dropout layers shift the Sequential's indices: map saved names onto this net's linear layers
    saved = sorted((k for k in tensors if k.startswith(f'{key}/net.')), key=lambda k: (int(k.split('.')[-2]), k))
    if len(saved) != len(want):
        raise ArtifactError(f'{path}: {key} holds {len(saved)} network tensors, metadata says {len(want)}')
    state = {}
    for (name, shape), k in zip(sorted(want.items(), key=lambda kv: (int(kv[0].split('.')[-2]), kv[0])), saved):
        t = tensors[k]
        if tuple(t.shape) != tuple(shape):
            raise ArtifactError(f'{path}: {k} has shape {tuple(t.shape)}, the network described in '
                                f'metadata.json needs {tuple(shape)}')
        state[name[len(key) + 5:]] = t.to(torch.float32)
    net.load_state_dict(state)
    net.eval()
    for part in ('x_mean', 'x_std', 'y'):
        if f'{key}/{part}' not in tensors:
            raise ArtifactError(f'{path}: {key}/{part} missing')
    x_mean = tensors[f'{key}/x_mean'].numpy()
    x_std = tensors[f'{key}/x_std'].numpy()
    y = tensors[f'{key}/y'].numpy()
    if x_mean.shape != (n_in,) or x_std.shape != (n_in,) or y.shape != (2,):
        raise ArtifactError(f'{path}: {key} scalers do not match its {n_in} features')
    return LoadedNet(net, x_mean, x_std, float(y[0]), float(y[1]), d_max)

