"""The vectorised analytical models give what the scalar implementation they replaced gave
(reference_analytical.py), on seeded transitions of every skill of both tasks: the same
applicability and reasons, next states within 1e-9 m (and 1e-9 in quaternions, widths, costs)."""
import math

import numpy as np
import pytest
from mde_core.skills import drawer_calls, drop_calls, pick_calls
from mde_core.tasks import TASK_NAMES, load_task
from mde_core.world import SkillCall
from mde_models.models import make_model
from reference_analytical import reference_predict

TOL = 1e-9


def seeded_transitions(task, seed: int, n_states: int = 12):
    """Picks of both rods at every generated grasp (some jittered off the rod), drops from the
    held states they lead to (generated release poses and random ones over the whole scene, onto
    walls, rims and the other rod), drawer pulls at and away from the handle, and bad calls."""
    rng = np.random.default_rng(seed)
    grasp = make_model('analytical_pick_place')
    states, calls = [], []

    def add(s, cs):
        states.extend([s] * len(cs))
        calls.extend(cs)

    for _ in range(n_states):
        s = task.start_state(rng)
        picks = pick_calls(s, 'rod_0') + pick_calls(s, 'rod_1')
        jittered = [SkillCall('pick', c.target, c.params + np.r_[rng.normal(0, 0.02, 2), 0.0, rng.normal(0, 0.3)])
                    for c in picks]
        add(s, picks + jittered)
        for c in picks[:3] + picks[5:8]:
            held = grasp.predict_one(s, c, task).next_state
            drops = drop_calls(held, task)
            anywhere = [SkillCall('lift_and_drop', task.container, [rng.uniform(0.3, 0.7), rng.uniform(-0.45, 0.25),
                                                                    rng.uniform(0.0, 0.3), rng.uniform(-3, 3)])
                        for _ in range(6)]
            # right above the other rod: it lands on top of it
            other = held.object('rod_1' if c.target == 'rod_0' else 'rod_0')
            onto = [SkillCall('lift_and_drop', task.container, [*(other.position[:2] + rng.normal(0, 0.01, 2)),
                                                                other.position[2] + rng.uniform(0.02, 0.06), 0.0])]
            add(held, drops + anywhere + onto + picks[:1])   # the pick: gripper not empty
        if task.drawer is not None:
            pulls = drawer_calls(s, task, n=5)
            off = [SkillCall('open_drawer', 'drawer', c.params + np.r_[rng.normal(0, 0.02, 3), rng.normal(0, 0.4), 0.0])
                   for c in pulls]
            add(s, pulls + off + [SkillCall('open_drawer', 'drawer', pulls[0].params[[0, 4, 2, 3, 1]])])
        add(s, [SkillCall('push', 'rod_0', [0.5, 0.1, 0.0, 0.0]), SkillCall('pick', 'rod_9', [0.5, 0.1, 0.0, 0.0]),
                SkillCall('pick', 'rod_0', [0.5, 0.1, 0.0]), SkillCall('pick', 'rod_0', [0.5, math.nan, 0.0, 0.0]),
                SkillCall('pick', 'rod_0', [1.5, 0.1, 0.0, 0.0]), SkillCall('lift_and_drop', 'rod_1', [0.5, 0.1, 0.1, 0.0])])
    return states, calls


def differences(p, want, tol=TOL) -> list[str]:
    """What differs between a Prediction and a reference (next_state, cost, applicable, reason)."""
    w_state, w_cost, w_ok, w_reason = want
    out = []
    if (p.applicable, p.reason) != (w_ok, w_reason):
        out.append(f'applicable/reason {p.applicable, p.reason} vs {w_ok, w_reason}')
    if p.model_error:
        out.append(f'model error {p.model_error}')
    if not (abs(p.cost - w_cost) <= tol if w_ok else p.cost == math.inf):
        out.append(f'cost {p.cost} vs {w_cost}')
    n = p.next_state
    pairs = [('ee position', n.ee_position, w_state.ee_position), ('ee quaternion', n.ee_quaternion, w_state.ee_quaternion),
             ('width', n.gripper_width, w_state.gripper_width)]
    if n.names() != w_state.names():
        return out + [f'objects {n.names()} vs {w_state.names()}']
    for o, e in zip(n.objects, w_state.objects):
        pairs += [(f'{o.name} position', o.position, e.position), (f'{o.name} quaternion', o.quaternion, e.quaternion),
                  (f'{o.name} joint', o.joint_position, e.joint_position)]
        if (o.held, o.kind) != (e.held, e.kind):
            out.append(f'{o.name} held/kind')
    for what, a, b in pairs:
        if np.max(np.abs(np.asarray(a) - np.asarray(b))) > tol:
            out.append(f'{what} {a} vs {b}')
    return out


@pytest.mark.parametrize('task_name', TASK_NAMES)
@pytest.mark.parametrize('name', ['analytical_pick_place', 'analytical_drawer'])
def test_vectorised_models_equal_the_scalar_implementation(name, task_name):
    task = load_task(task_name)
    model = make_model(name)
    states, calls = seeded_transitions(task, seed=7)
    got = model.predict(states, calls, task)
    want = reference_predict(model, states, calls, task)
    assert len(got) == len(want) == len(states)
    assert {c.skill for c, w in zip(calls, want) if w[2]} == set(task.skills)   # every skill predicted somewhere
    assert sum(w[2] for w in want) > len(states) // 3
    moved = sum(np.linalg.norm(o.position - b.position) > 1e-3
                for p, s in zip(got, states) for o, b in zip(p.next_state.objects, s.objects))
    # the comparison covers predictions that move objects (the drawer model moves only the
    # drawer), not only copies
    assert moved > 0 or (name == 'analytical_drawer' and task.drawer is None)
    ties = 0
    for i, (p, w) in enumerate(zip(got, want)):
        diff = differences(p, w)
        if not diff:
            continue
        # Only at a tie: a point exactly on a surface's edge (a drop at x = 0.53 with a rod held
        # 0.12 off centre lands at 0.65, the drawer wall's edge), where one rounding step of
        # difference between the two implementations picks the other side. The reference itself
        # must then jump there: nudged by 1e-11 in some parameter it gives the vectorised answer.
        c = calls[i]
        nudged = []
        for k in range(len(c.params)):
            for e in (1e-11, -1e-11):
                q = c.params.copy()
                q[k] += e
                nudged.append(reference_predict(model, [states[i]], [SkillCall(c.skill, c.target, q)], task)[0])
        assert any(not differences(p, nw) for nw in nudged), (i, str(c), diff)
        ties += 1
    assert ties <= len(states) // 100, ties


def test_a_batch_is_its_rows_and_small_batches_go_the_scalar_way():
    """A batch's rows do not influence each other (the whole batch equals it cut in pieces), and a
    batch below scalar_below is predicted by the scalar implementation itself."""
    task = load_task('rod_in_drawer')
    states, calls = seeded_transitions(task, seed=3, n_states=3)
    for name in ('analytical_pick_place', 'analytical_drawer'):
        model = make_model(name)
        assert model.options['scalar_below'] > 1
        batch = model.predict(states, calls, task)
        step = model.options['scalar_below'] + 3
        pieces = [p for i in range(0, len(states) - step, step) for p in model.predict(states[i:i + step], calls[i:i + step], task)]
        for a, b in zip(pieces, batch):
            assert (a.applicable, a.reason, a.cost) == (b.applicable, b.reason, b.cost)
            for oa, ob in zip(a.next_state.objects, b.next_state.objects):
                np.testing.assert_array_equal(oa.position, ob.position)
        for i in range(0, len(states), 5):
            one = model.predict_one(states[i], calls[i], task)
            ref = reference_predict(model, [states[i]], [calls[i]], task)[0]
            assert (one.applicable, one.reason, one.cost) == (ref[2], ref[3], ref[1])
            for oa, ob in zip(one.next_state.objects, ref[0].objects):
                np.testing.assert_array_equal(oa.position, ob.position)
            assert not differences(one, ref)
