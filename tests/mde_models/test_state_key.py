"""World states compared: exact equality, closeness within a tolerance, a hashable key."""
import numpy as np
import pytest
from mde_core.tasks import load_task
from mde_core.world import state_key, state_signature, state_vector, states_close


def start(task='rod_in_drawer', seed=0):
    return load_task(task).start_state(np.random.default_rng(seed))


def test_equality_is_exact_and_states_are_not_hashable():
    a = start()
    b = a.copy()
    assert a == b and not (a != b)
    b.object('rod_0').position[0] += 1e-9
    assert a != b
    b = a.copy()
    b.stamp, b.sim_time = 123.0, 4.0          # when it was seen is not what it is
    assert a == b
    with pytest.raises(TypeError):
        hash(a)
    assert (a == 'a state') is False


def test_close_within_the_tolerance_in_every_position_axis_and_opening():
    a = start()
    for change, moved in [(lambda s: s.object('rod_0').position.__setitem__(0, s.object('rod_0').position[0] + 0.04), 0.04),
                          (lambda s: s.ee_position.__setitem__(2, s.ee_position[2] - 0.049), 0.049),
                          (lambda s: setattr(s.object('drawer'), 'joint_position', s.object('drawer').joint_position + 0.06), 0.06)]:
        b = a.copy()
        change(b)
        assert states_close(a, b, 0.05) == (moved <= 0.05)
        assert states_close(a, b, 0.1)
    b = a.copy()
    b.objects = [o for o in b.objects if o.name != 'rod_1']
    assert not states_close(a, b, 1.0)        # different objects: never the same
    assert state_signature(a) != state_signature(b)


def test_a_rod_turned_half_a_turn_is_the_same_rod():
    a = start('rod_in_box', 3)
    b = a.copy()
    r = b.object('rod_0')
    w, x, y, z = r.quaternion
    r.quaternion = np.array([-z, 0.0, 0.0, w])   # yaw + pi
    assert np.allclose(state_vector(a), state_vector(b), atol=1e-9)
    assert states_close(a, b, 1e-6)


def test_key_is_hashable_and_equal_for_identical_states_and_close_ones_in_one_cell():
    a = start()
    b = a.copy()
    assert state_key(a, 0.05) == state_key(b, 0.05)
    assert len({state_key(a, 0.05), state_key(b, 0.05)}) == 1
    b.object('rod_0').position[1] += 0.3
    assert state_key(a, 0.05) != state_key(b, 0.05)
