"""A task's own MDEs inside an artifact (`tasks/<task>/`): requests of that task are answered by them,
every other task's by the outer artifact, through the service's path (predict_batch) as in process;
the hash names both; a folder that names no task is refused with its path."""
import shutil

import numpy as np
import pytest
from mde_core.batch import CallBatch, StateBatch
from mde_estimators.artifacts import default_artifact_dir
from mde_estimators.bags import read_transitions
from mde_estimators.errors import ArtifactError
from mde_estimators.inference import DeviationEstimator

pytest.importorskip('torch')


@pytest.fixture
def nested(trained, tmp_path):
    """The small-bag artifact outside, the shipped defaults' outer MDEs as rod_under_bar's own."""
    outer = tmp_path / 'art'
    shutil.copytree(trained, outer)
    inner = outer / 'tasks' / 'rod_under_bar'
    inner.parent.mkdir()
    shutil.copytree(default_artifact_dir(), inner, ignore=shutil.ignore_patterns('tasks'))
    return outer, inner


def _rows(small_bags):
    ts = [r.transition for r in read_transitions([small_bags[1]])[:12]]
    return [t.state for t in ts], [t.skill for t in ts]


def test_a_task_is_answered_by_its_own_mdes_and_every_other_task_by_the_outer(nested, trained, small_bags):
    outer_dir, inner_dir = nested
    est = DeviationEstimator.load(outer_dir)
    outer, inner = DeviationEstimator.load(trained), DeviationEstimator.load(inner_dir)
    states, calls = _rows(small_bags)
    for model in ('analytical_pick_place', 'simulator'):
        bar = est.predict(model, states, calls, 'rod_under_bar')
        box = est.predict(model, states, calls, 'rod_in_box')
        np.testing.assert_array_equal(bar, inner.predict(model, states, calls, 'rod_under_bar'))
        np.testing.assert_array_equal(box, outer.predict(model, states, calls, 'rod_in_box'))
        assert not np.allclose(bar, box), 'the two artifacts must differ for the routing to show'
        # the packed form the MDE service answers the planner with
        packed = est.predict_batch(model, StateBatch.from_states(states), CallBatch.from_calls(calls), 'rod_under_bar')
        np.testing.assert_allclose(packed, bar, rtol=1e-6, atol=1e-9)
    assert est.for_task('rod_under_bar').directory == inner_dir
    assert est.for_task('rod_in_drawer') is est
    assert est.calibration('pick', 'simulator', 'rod_under_bar') == inner.calibration('pick', 'simulator')


def test_the_hash_names_the_task_artifacts_too(nested, trained):
    outer_dir, inner_dir = nested
    plain = DeviationEstimator.load(trained).hash
    with_bar = DeviationEstimator.load(outer_dir).hash
    assert with_bar != plain
    shutil.rmtree(inner_dir)
    shutil.copytree(trained, inner_dir)
    assert DeviationEstimator.load(outer_dir).hash not in (plain, with_bar)


def test_a_folder_that_names_no_task_is_refused(nested):
    outer_dir, inner_dir = nested
    inner_dir.rename(inner_dir.with_name('rod_under_shelf'))
    with pytest.raises(ArtifactError, match=r"tasks/rod_under_shelf: no task is named 'rod_under_shelf'"):
        DeviationEstimator.load(outer_dir)


def test_a_broken_task_artifact_is_refused_with_its_file(nested):
    outer_dir, inner_dir = nested
    (inner_dir / 'weights.safetensors').write_bytes(b'not weights')
    with pytest.raises(ArtifactError, match=r'tasks/rod_under_bar/weights\.safetensors'):
        DeviationEstimator.load(outer_dir)
