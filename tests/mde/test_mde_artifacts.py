"""Artifacts that are not what their metadata says are refused with the file's name, and no code
from a file ever runs (a crafted pickle that would leave a trace leaves none)."""
import json
import pickle
import shutil
import subprocess
import sys

import pytest
from mde_models.mde import ArtifactError, DeviationEstimator, _sha256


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
    meta['weights_sha256'] = _sha256(w)      # an attacker who rewrites the metadata too
    (copy / 'metadata.json').write_text(json.dumps(meta))
    with pytest.raises(ArtifactError, match=r'weights\.safetensors: not a safetensors file'):
        DeviationEstimator.load(copy)
    assert not trace.exists()


def test_metadata_naming_a_pickle_file_is_refused(copy, tmp_path):
    trace = tmp_path / 'trace'
    _write_payload(copy / 'weights.pt', trace)
    meta = json.loads((copy / 'metadata.json').read_text())
    meta['weights_file'] = 'weights.pt'
    meta['weights_sha256'] = _sha256(copy / 'weights.pt')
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
