"""The MDE features' fast path (features.py) gives exactly the numbers of the implementation it
replaced (reference_features.py), bit for bit, on many random states and calls of both tasks: the
planner's decisions (d_hat < d_max) cannot move because of it."""
import numpy as np
import pytest
import reference_features as ref
from mde_core.batch import CallBatch, StateBatch
from mde_core.geometry import quat_from_yaw
from mde_core.skills import generate_calls
from mde_core.tasks import load_task
from mde_core.world import SkillCall, WorldState
from mde_estimators.features import FEATURES, features, features_batch
from mde_models.models import make_model


def _jitter(state: WorldState, rng: np.random.Generator, *, tilt: bool) -> WorldState:
    """The state with every rod and the hand moved a little, rods turned (tilted too, with `tilt`),
    the gripper width and the drawer's opening changed: states the generators alone never make."""
    s = state.copy()
    s.ee_position = s.ee_position + rng.normal(0.0, 0.02, 3)
    s.ee_quaternion = quat_from_yaw(rng.uniform(-np.pi, np.pi)) if rng.random() < 0.5 else rng.normal(size=4)
    s.gripper_width = float(rng.uniform(0.0, 0.08))
    for o in s.objects:
        if o.kind == 'rod':
            o.position = o.position + rng.normal(0.0, 0.03, 3)
            o.quaternion = rng.normal(size=4) if tilt else quat_from_yaw(rng.uniform(-np.pi, np.pi))
        elif o.kind == 'drawer':
            o.joint_position = float(rng.uniform(0.0, 0.2))
    return s


def _random_call(state: WorldState, rng: np.random.Generator, task) -> SkillCall:
    skill = rng.choice(['pick', 'lift_and_drop'] + (['open_drawer'] if task.drawer is not None else []))
    if skill == 'pick':
        return SkillCall('pick', str(rng.choice(['rod_0', 'rod_1'])), rng.uniform(-0.5, 0.8, 4))
    if skill == 'lift_and_drop':
        return SkillCall('lift_and_drop', task.container, rng.uniform(-0.5, 0.8, 4))
    return SkillCall('open_drawer', 'drawer', rng.uniform(-0.5, 0.8, 5))


def _expansions(task_name: str, rng: np.random.Generator, n: int):
    """(states, calls) batches as the planner sends them (one state, its generated calls) and mixed
    ones (several states, random calls), from start states, states after a pick, after a pull,
    and jittered copies of them."""
    task = load_task(task_name)
    pick_place, drawer = make_model('analytical_pick_place'), make_model('analytical_drawer')
    for _ in range(n):
        s = task.start_state(rng)
        reached = [s]
        for c in generate_calls(s, task):
            model = drawer if c.skill == 'open_drawer' else pick_place
            p = model.predict([s], [c], task)[0]
            if p.applicable:
                reached.append(p.next_state)
        picked = [r for r in reached if r.gripper_width < 0.05]
        for r in picked[:2]:    # one step further: the drops from a held rod
            for c in generate_calls(r, task)[:3]:
                p = pick_place.predict([r], [c], task)[0]
                if p.applicable:
                    reached.append(p.next_state)
        for r in reached:
            calls = generate_calls(r, task)
            if calls:
                yield task, [r] * len(calls), calls
        mixed = [_jitter(r, rng, tilt=bool(rng.random() < 0.5)) for r in reached]
        states = [mixed[int(rng.integers(len(mixed)))] for _ in range(12)]
        yield task, states, [_random_call(st, rng, task) for st in states]
        one = mixed[0]
        yield task, [one] * 7, [_random_call(one, rng, task) for _ in range(7)]


@pytest.mark.parametrize('task_name', ['rod_in_box', 'rod_in_drawer'])
def test_the_fast_features_equal_the_reference_bit_for_bit(task_name):
    rng = np.random.default_rng(41 if task_name == 'rod_in_box' else 42)
    rows = 0
    seen = set()
    for task, states, calls in _expansions(task_name, rng, 16):
        want = ref.features(states, calls, task)
        got = features(states, calls, task)
        packed = features_batch(StateBatch.from_states(states), CallBatch.from_calls(calls), task)
        want_packed = ref.features_batch(StateBatch.from_states(states), CallBatch.from_calls(calls), task)
        assert got.keys() == want.keys() == packed.keys() == want_packed.keys()
        for skill, (idx, x) in want.items():
            np.testing.assert_array_equal(got[skill][0], idx)
            assert x.shape == got[skill][1].shape == (len(idx), len(FEATURES[skill]))
            # the same bits: equal as floats, NaN where the reference has NaN
            np.testing.assert_array_equal(got[skill][1], x, strict=True)
            np.testing.assert_array_equal(packed[skill][1], want_packed[skill][1], strict=True)
            rows += len(idx)
            seen.add(skill)
    assert rows > 1000
    assert seen == ({'pick', 'lift_and_drop', 'open_drawer'} if task_name == 'rod_in_drawer' else {'pick', 'lift_and_drop'})


def test_a_task_given_by_name_or_as_an_object_featurises_alike():
    task = load_task('rod_in_drawer')
    s = task.start_state(np.random.default_rng(3))
    calls = generate_calls(s, task)
    a, b = features([s] * len(calls), calls, 'rod_in_drawer'), features([s] * len(calls), calls, task)
    for skill in a:
        np.testing.assert_array_equal(a[skill][1], b[skill][1], strict=True)


@pytest.mark.parametrize('task_name', ['rod_in_box', 'rod_in_drawer'])
def test_a_feature_cache_gives_the_reference_rows_for_pairs_met_again(task_name):
    """Pairs asked again, alone or among new ones, in another order, through either front end: each
    row is the reference's; a state changed in place is featurised anew, not taken from the cache."""
    from mde_estimators.features import FeatureCache
    rng = np.random.default_rng(7)
    cache = FeatureCache()
    batches = list(_expansions(task_name, rng, 6))
    for task, states, calls in batches + batches[::-1]:
        order = rng.permutation(len(calls))
        if rng.random() < 0.5:   # a subset, shuffled
            order = order[:max(1, len(order) // 2)]
        st, cl = [states[i] for i in order], [calls[i] for i in order]
        want = ref.features(st, cl, task)
        got = cache.features(st, cl, task) if rng.random() < 0.5 else \
            cache.features_batch(StateBatch.from_states(st), CallBatch.from_calls(cl), task)
        assert got.keys() == want.keys()
        for skill, (idx, x) in want.items():
            np.testing.assert_array_equal(got[skill][0], idx)
            np.testing.assert_array_equal(got[skill][1], x, strict=True)
    assert cache.hits > 0 and cache.misses > 0
    task, states, calls = batches[0]
    s = states[0]
    before = cache.features([s], [calls[0]], task)
    s.ee_position[0] += 0.05          # the same object, other numbers
    after = cache.features([s], [calls[0]], task)
    want = ref.features([s], [calls[0]], task)
    skill = calls[0].skill
    np.testing.assert_array_equal(after[skill][1], want[skill][1], strict=True)
    assert not np.array_equal(after[skill][1], before[skill][1])
