"""Artifacts that are not what their metadata says are refused with the file's name, and no code
from a file ever runs (a crafted pickle that would leave a trace leaves none)."""
import json
import pickle
import shutil
import subprocess
import sys

import pytest
from mde_estimators.artifacts import sha256
from mde_estimators.errors import ArtifactError
from mde_estimators.inference import DeviationEstimator


@pytest.fixture
def copy(trained, tmp_path):
    d = tmp_path / 'art'
    shutil.copytree(trained, d)
    return d


class _Payload:
    def __init__(self, trace):
        self.trace = str(trace)

    def __reduce__(self):
        return (exec, (f'open({self.trace!r}, "w").write("ran")',))


def _write_payload(path, trace):
    path.write_bytes(pickle.dumps({'pick/simulator/net.0.weight': _Payload(trace)}, protocol=2))


def test_the_payload_would_leave_a_trace(tmp_path):
    """Control: unpickled, the payload does run (in a child process)."""
    trace = tmp_path / 'control_trace'
    p = tmp_path / 'payload.pkl'
    _write_payload(p, trace)
    subprocess.run([sys.executable, '-c', f'import pickle; pickle.load(open({str(p)!r}, "rb"))'], check=True)
    assert trace.read_text() == 'ran'


def test_a_crafted_pickle_as_weights_is_refused_without_running(copy, tmp_path):
    trace = tmp_path / 'trace'
    w = copy / 'weights.safetensors'
    _write_payload(w, trace)
    meta = json.loads((copy / 'metadata.json').read_text())
    meta['weights_sha256'] = sha256(w)      # an attacker who rewrites the metadata too
    (copy / 'metadata.json').write_text(json.dumps(meta))
    with pytest.raises(ArtifactError, match=r'weights\.safetensors: not a safetensors file'):
        DeviationEstimator.load(copy)
    assert not trace.exists()


def test_metadata_naming_a_pickle_file_is_refused(copy, tmp_path):
    trace = tmp_path / 'trace'
    _write_payload(copy / 'weights.pt', trace)
    meta = json.loads((copy / 'metadata.json').read_text())
    meta['weights_file'] = 'weights.pt'
    meta['weights_sha256'] = sha256(copy / 'weights.pt')
    (copy / 'metadata.json').write_text(json.dumps(meta))
    with pytest.raises(ArtifactError, match=r'weights\.pt'):
        DeviationEstimator.load(copy)
    assert not trace.exists()


def test_weights_that_are_not_the_file_the_metadata_describes(copy, trained):
    w = copy / 'weights.safetensors'
    data = bytearray(w.read_bytes())
    data[-5] ^= 0xFF
    w.write_bytes(bytes(data))
    with pytest.raises(ArtifactError, match=r'weights\.safetensors: sha256 .* does not match metadata\.json'):
        DeviationEstimator.load(copy)


def test_a_network_shape_that_differs_from_the_metadata(copy):
    meta = json.loads((copy / 'metadata.json').read_text())
    meta['network']['hidden'] = 64
    (copy / 'metadata.json').write_text(json.dumps(meta))
    with pytest.raises(ArtifactError, match=r'weights\.safetensors: .* has shape .* needs'):
        DeviationEstimator.load(copy)


def test_features_that_differ_from_the_code(copy):
    meta = json.loads((copy / 'metadata.json').read_text())
    meta['features']['pick'] = meta['features']['pick'][::-1]
    (copy / 'metadata.json').write_text(json.dumps(meta))
    with pytest.raises(ArtifactError, match=r'metadata\.json: the features of pick differ'):
        DeviationEstimator.load(copy)


def test_missing_or_broken_metadata(copy, tmp_path):
    with pytest.raises(ArtifactError, match=r'metadata\.json: no such file'):
        DeviationEstimator.load(tmp_path / 'nothing')
    (copy / 'metadata.json').write_text('{not json')
    with pytest.raises(ArtifactError, match=r'metadata\.json: not valid JSON'):
        DeviationEstimator.load(copy)


def test_d_max_has_one_home_the_task_files_and_an_artifact_that_disagrees_is_refused(tmp_path):
    """The task files hold d_max (planner.d_max); training copies it into an artifact's metadata and
    loading checks the copy: an artifact trained for other thresholds is refused, with both values."""
    import numpy as np
    from mde_core.tasks import d_max_by_skill, load_task
    from mde_estimators.artifacts import default_artifact_dir
    from mde_planner.problem import RodTaskProblem
    table = d_max_by_skill()
    assert table == {'pick': 0.03, 'lift_and_drop': 0.08, 'open_drawer': 0.06}   # the paper's
    shipped = DeviationEstimator.load(default_artifact_dir())
    for entry in shipped.metadata['estimators']:
        assert shipped.d_max(entry['skill'], entry['model']) == table[entry['skill']]
    task = load_task('rod_in_drawer')
    assert RodTaskProblem(task, task.start_state(np.random.default_rng(0)), 'rod_0').d_max_by_skill == table
    copy = tmp_path / 'mde'
    shutil.copytree(default_artifact_dir(), copy)
    meta = json.loads((copy / 'metadata.json').read_text())
    meta['estimators'][0]['d_max'] = 0.5
    (copy / 'metadata.json').write_text(json.dumps(meta))
    with pytest.raises(ArtifactError, match=r'd_max 0\.5 m for .* differs from the task files'):
        DeviationEstimator.load(copy)
