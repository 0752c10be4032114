"""phi(s, a): the local features of each skill say what the models' errors depend on."""
import math

import numpy as np
import pytest
from mde_core.tasks import load_task
from mde_estimators.errors import MdeError
from mde_estimators.features import FEATURES, features
from mdetest_helpers import along, call, scene

from mde_core import skills


def test_pick_features_say_where_along_the_rod_a_grasp_is():
    task = load_task('rod_in_box')
    s = scene(task)
    calls = skills.pick_calls(s, 'rod_0')          # centre, near one end, near the other, half way x2
    idx, x = features([s] * len(calls), calls, task)['pick']
    assert list(idx) == list(range(len(calls)))
    col = FEATURES['pick'].index('grasp_along_frac')
    frac = x[:, col]
    assert frac[0] == pytest.approx(0.0, abs=1e-9)
    assert frac[1] == pytest.approx(frac[2]) == pytest.approx(0.09 / 0.10)
    assert frac[3] == pytest.approx(0.5)
    end = FEATURES['pick'].index('grasp_from_end')
    assert x[1, end] == pytest.approx(0.01)


def test_target_rod_decides_which_rod_is_near_and_which_other():
    task = load_task('rod_in_box')
    s = scene(task)
    c0 = skills.pick_calls(s, 'rod_0', n=1)[0]
    c1 = skills.pick_calls(s, 'rod_1', n=1)[0]
    _, x = features([s, s], [c0, c1], task)['pick']
    length = FEATURES['pick'].index('rod_length')
    assert x[0, length] == pytest.approx(0.20) and x[1, length] == pytest.approx(0.26)
    # grasp to the other rod: rod_0 -> rod_1's centre and back are the same distance
    col = FEATURES['pick'].index('xy_grasp_other')
    assert x[0, col] == pytest.approx(x[1, col])


def test_a_shared_state_object_gives_the_same_features_as_copies():
    task = load_task('rod_in_drawer')
    s = scene(task, opening=0.03)
    calls = skills.generate_calls(s, task)
    shared = features([s] * len(calls), calls, task)
    copies = features([s.copy() for _ in calls], calls, task)
    assert set(shared) == {'pick', 'open_drawer'}
    for k in shared:
        assert np.array_equal(shared[k][0], copies[k][0])
        assert np.allclose(shared[k][1], copies[k][1])


def test_lift_and_drop_features_find_the_held_rod_and_the_drop_offset():
    task = load_task('rod_in_box')
    s = scene(task, r0=(0.40, 0.00, 0.2), ee=(0.40 + 0.09 * math.cos(0.2), 0.09 * math.sin(0.2), 0.01),
              width=0.02)
    s.objects[0].position[2] = 0.01
    box = task.box
    drop = call('lift_and_drop', 'box', box['center'][0] + 0.05, box['center'][1], 0.16, 0.0)
    _, x = features([s], [drop], task)['lift_and_drop']
    f = dict(zip(FEATURES['lift_and_drop'], x[0]))
    assert f['held_along_frac'] == pytest.approx(0.9, abs=1e-6)   # rod_0 held 9 cm off its centre
    assert f['drop_dx'] == pytest.approx(0.05) and f['drop_dy'] == pytest.approx(0.0)
    assert f['drop_dz'] == pytest.approx(0.16 - box['size'][2])


def test_open_drawer_features_are_relative_to_the_handle():
    task = load_task('rod_in_drawer')
    s = scene(task, opening=0.02)
    pull = skills.drawer_calls(s, task, n=1)[0]
    miss = call('open_drawer', 'drawer', pull.params[0] + 0.12, pull.params[1], pull.params[2] - 0.03, 0.0,
                pull.params[4])
    _, x = features([s, s], [pull, miss], task)['open_drawer']
    f = [dict(zip(FEATURES['open_drawer'], row)) for row in x]
    assert f[0]['pull_dx'] == pytest.approx(0) and f[0]['pull_dz'] == pytest.approx(0)
    assert f[1]['pull_dx'] == pytest.approx(0.12) and f[1]['pull_dz'] == pytest.approx(-0.03)
    assert f[0]['drawer_opening'] == pytest.approx(0.02)
    assert f[0]['pull_length'] == pytest.approx(0.15)


def test_unknown_skill_and_unequal_lists_are_refused():
    task = load_task('rod_in_box')
    s = scene(task)
    with pytest.raises(MdeError, match="unknown skill 'push'"):
        features([s], [call('push', 'rod_0', 0, 0, 0, 0)], task)
    with pytest.raises(MdeError, match='same length'):
        features([s, s], [call('pick', 'rod_0', *along(s, 'rod_0', 0.0), 0.01, 0.3)], task)


@pytest.mark.parametrize('task_name', ['rod_in_box', 'rod_in_drawer'])
def test_the_packed_batch_gives_the_same_features_and_estimates_as_world_states(task_name):
    """What the MDE service reads from a planner's request (arrays, mde_core.batch) gives exactly
    the rows and d_hat of the WorldState path, for every skill a planner's expansion sends."""
    from mde_core.batch import CallBatch, StateBatch
    from mde_estimators.artifacts import default_artifact_dir
    from mde_estimators.features import features_batch
    from mde_estimators.inference import DeviationEstimator
    from mde_models.models import make_model
    task = load_task(task_name)
    model = make_model('analytical_pick_place')
    rng = np.random.default_rng(7)
    states, calls = [], []
    for _ in range(4):
        s = task.start_state(rng)
        if task.drawer is not None:   # opened first, so that drops into it are offered too
            opening = next(c for c in skills.generate_calls(s, task) if c.skill == 'open_drawer')
            s = make_model('analytical_drawer').predict([s], [opening], task)[0].next_state
        picks = [c for c in skills.generate_calls(s, task) if c.skill == 'pick']
        held = model.predict([s], [picks[0]], task)[0].next_state   # an expansion from a held rod
        for state in (s, held):
            for c in skills.generate_calls(state, task):
                states.append(state)
                calls.append(c)
    want = {'pick', 'lift_and_drop'} | ({'open_drawer'} if task.drawer is not None else set())
    assert {c.skill for c in calls} == want
    batch, call_batch = StateBatch.from_states(states), CallBatch.from_calls(calls)
    a, b = features(states, calls, task), features_batch(batch, call_batch, task)
    assert a.keys() == b.keys()
    for skill in a:
        np.testing.assert_array_equal(a[skill][0], b[skill][0])
        np.testing.assert_allclose(a[skill][1], b[skill][1], rtol=0, atol=1e-12)
    est = DeviationEstimator.load(default_artifact_dir())
    for model in est.models:
        served = {c.skill for c in calls} <= {s for s, m in est._nets if m == model}
        if served:
            np.testing.assert_allclose(est.predict(model, states, calls, task),
                                       est.predict_batch(model, batch, call_batch, task), rtol=0, atol=1e-9)
