import numpy as np
import pytest
from helpers import rod, scene
from mde_core.tasks import load_task
from mde_estimators.deviation import deviation_terms, state_deviation

DRAWER = load_task('rod_in_drawer')


def _pair():
    a = scene(DRAWER, [rod(DRAWER, 'rod_0', 0.50, 0.10, 0.0), rod(DRAWER, 'rod_1', 0.45, 0.25, 0.0)], opening=0.05)
    return a, a.copy()


def test_identical_states_have_zero_deviation():
    a, b = _pair()
    assert state_deviation(a, b) == 0.0


def test_deviation_is_the_papers_weighted_sum():
    a, b = _pair()
    b.ee_position = b.ee_position + [0.03, 0.04, 0.0]          # 0.05
    b.object('rod_0').position[2] += 0.10                      # 0.5 * 0.10
    b.object('rod_1').position[:2] += [0.06, -0.08]            # 0.5 * 0.10
    b.object('drawer').joint_position += 0.02                  # 0.02
    b.object('rod_0').quaternion = np.array([0.0, 0.0, 0.0, 1.0])  # orientation is not part of d
    assert state_deviation(a, b) == pytest.approx(0.05 + 0.05 + 0.05 + 0.02)
    assert state_deviation(b, a) == pytest.approx(state_deviation(a, b))
    assert deviation_terms(a, b) == pytest.approx({'ee': 0.05, 'rod_0': 0.10, 'rod_1': 0.10, 'drawer': 0.02})


def test_deviation_needs_the_same_rods():
    a, b = _pair()
    b.objects = [o for o in b.objects if o.name != 'rod_1']
    with pytest.raises(ValueError, match='different rods'):
        state_deviation(a, b)
