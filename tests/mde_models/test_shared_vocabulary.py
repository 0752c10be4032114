"""The shared skills.py / tasks.py functions the models rely on."""
import numpy as np
import pytest
from helpers import holding
from mde_core.geometry import quat_from_matrix, quat_from_yaw, quat_to_matrix
from mde_core.skills import drawer_calls, drop_calls, generate_calls, pick_calls, precondition, validate
from mde_core.tasks import TASK_NAMES, _segment_gap, load_task, sample_rod_layout
from mde_core.world import held_object


@pytest.mark.parametrize('task_name', TASK_NAMES)
def test_generated_calls_are_valid_and_their_precondition_holds(task_name):
    task = load_task(task_name)
    rng = np.random.default_rng(3)
    for _ in range(20):
        s = task.start_state(rng)
        calls = generate_calls(s, task)
        assert {c.skill for c in calls} == ({'pick', 'open_drawer'} if task.drawer else {'pick'})
        for c in calls:
            validate(c, s, task)
            assert precondition(c, s, task) == (True, '')
    held = holding(task, 'rod_0', [0.45, 0.05, 0.18], opening=0.15)
    assert held_object(held).name == 'rod_0'
    drops = generate_calls(held, task)
    assert drops and all(c.skill == 'lift_and_drop' for c in drops)
    for c in drops:
        validate(c, held, task)
        assert precondition(c, held, task) == (True, '')


@pytest.mark.parametrize('task_name', TASK_NAMES)
def test_layout_sampling_keeps_rods_apart_and_in_range(task_name):
    task = load_task(task_name)
    rng = np.random.default_rng(0)
    s = task.start
    for _ in range(50):
        poses = sample_rod_layout(task, rng)
        assert len(poses) == len(task.rods)
        for x, y, _yaw in poses:
            assert s['rod_x'][0] <= x <= s['rod_x'][1] and s['rod_y'][0] <= y <= s['rod_y'][1]
        gap = _segment_gap(poses[0], task.rods[0].size[0], poses[1], task.rods[1].size[0])
        assert gap >= s['min_rod_gap']


def test_start_state_rests_rods_on_the_table():
    task = load_task('rod_in_drawer')
    s = task.start_state(np.random.default_rng(1))
    for r in s.rods():
        assert r.position[2] == pytest.approx(r.size[2] / 2)
    lo, hi = task.start['drawer_opening']
    assert lo <= s.object('drawer').joint_position <= hi
    assert held_object(s) is None


def test_generators_by_skill():
    task = load_task('rod_in_drawer')
    s = task.start_state(np.random.default_rng(2))
    picks = pick_calls(s, 'rod_1', n=3)
    r = s.object('rod_1')
    offsets = sorted(float(np.dot(c.params[:2] - r.position[:2], r.axis[:2])) for c in picks)
    assert offsets == pytest.approx(sorted([0.0, r.size[0] / 2 - 0.01, -(r.size[0] / 2 - 0.01)]))
    pulls = drawer_calls(s, task)
    h = task.drawer_handle_position(s.object('drawer').joint_position)
    for c in pulls:
        assert c.params[:3] == pytest.approx(h) and 0.14 <= c.params[4] - c.params[1] <= 0.17
    held = holding(task, 'rod_0', [0.45, 0.05, 0.18], opening=0.2)
    lo, hi = task.drawer_exposed_y(0.2)
    for c in drop_calls(held, task):
        assert lo - 0.03 <= c.params[1] <= hi + 0.03


def test_support_surfaces():
    box = load_task('rod_in_box')
    assert box.support_below(0.50, -0.27, 1.0).name == 'box_floor'
    assert box.support_below(0.50, -0.27, 0.0).name == 'table'  # below the floor's top: nothing but the table
    assert box.support_below(0.345, -0.27, 1.0).name == 'box_wall_-x'
    drawer = load_task('rod_in_drawer')
    assert drawer.support_below(0.50, -0.36, 1.0, 0.0).name == 'chest_top'
    lo, hi = drawer.drawer_exposed_y(0.2)
    assert drawer.support_below(0.50, (lo + hi) / 2, 1.0, 0.2).name == 'drawer_floor'
    assert drawer.support_below(0.50, (lo + hi) / 2, 1.0, 0.0).name == 'table'  # closed: nothing there


def test_quaternion_round_trip():
    for yaw in np.linspace(-3, 3, 7):
        q = quat_from_yaw(yaw)
        np.testing.assert_allclose(quat_from_matrix(quat_to_matrix(q)), q * np.sign(q[0]), atol=1e-12)
