"""The Simulator model: MuJoCo physics of the scene with a floating gripper."""
import math

import numpy as np
import pytest
from helpers import call, holding, rod, scene
from mde_core.geometry import pitch_of_axis
from mde_core.tasks import load_task
from mde_core.world import held_object
from mde_models.models import make_model

BOX = load_task('rod_in_box')
DRAWER = load_task('rod_in_drawer')


@pytest.fixture(scope='module')
def sim():
    return make_model('simulator')  # built once: one compiled model per task, reused


def test_a_centre_held_rod_drops_into_the_box(sim):
    for name in ('rod_0', 'rod_1'):
        s = holding(BOX, name, [0.45, 0.10, BOX.transit_height], yaw=0.4)
        c = BOX.box['center']
        p = sim.predict_one(s, call('lift_and_drop', 'box', c[0], c[1], BOX.box['size'][2] + 0.06, 0.0), BOX)
        assert p.applicable, p.reason
        n = p.next_state
        assert BOX.in_container(n, name), n.object(name).position
        r = n.object(name)
        assert pitch_of_axis(r.quaternion) < math.radians(5)  # lies flat on the floor
        assert r.position[2] == pytest.approx(BOX.box_floor_thickness() + r.size[2] / 2, abs=0.005)
        np.testing.assert_allclose(n.ee_position, [c[0], c[1], BOX.box['size'][2] + 0.06], atol=0.01)
        assert held_object(n) is None
        other = 'rod_1' if name == 'rod_0' else 'rod_0'
        np.testing.assert_allclose(n.object(other).position, s.object(other).position, atol=0.003)


def test_pick_at_the_centre_lifts_the_rod_level_and_then_drops_it_into_the_box(sim):
    s = scene(BOX, [rod(BOX, 'rod_0', 0.50, 0.10, 0.3), rod(BOX, 'rod_1', 0.42, 0.22, 0.0)])
    r = s.object('rod_0')
    p = sim.predict_one(s, call('pick', 'rod_0', r.position[0], r.position[1], r.position[2], 0.3), BOX)
    assert p.applicable, p.reason
    n = p.next_state
    lifted = n.object('rod_0')
    assert lifted.position[2] == pytest.approx(BOX.transit_height, abs=0.01)
    assert pitch_of_axis(lifted.quaternion) < math.radians(2)
    assert held_object(n).name == 'rod_0'
    assert n.gripper_width == pytest.approx(r.size[1], abs=0.003)
    c = BOX.box['center']
    d = sim.predict_one(n, call('lift_and_drop', 'box', c[0], c[1], 0.16, 0.0), BOX)
    assert BOX.in_container(d.next_state, 'rod_0')


def test_an_end_grasp_pivots_where_a_centre_grasp_holds(sim):
    """The grasp's physics set (grip force 20 N per finger, pyramidal cone, condim 3, default
    friction) lets a rod held near its end swing down; held at its centre it stays level."""
    s = scene(BOX, [rod(BOX, 'rod_0', 0.50, 0.10, 0.0), rod(BOX, 'rod_1', 0.42, 0.25, 0.0)])
    r = s.object('rod_0')
    end = r.size[0] / 2 - 0.01
    p = sim.predict_one(s, call('pick', 'rod_0', 0.50 + end, 0.10, r.position[2], 0.0), BOX)
    assert pitch_of_axis(p.next_state.object('rod_0').quaternion) > math.radians(20)


def test_pulling_at_the_handle_opens_the_drawer(sim):
    s = scene(DRAWER, [rod(DRAWER, 'rod_0', 0.50, 0.12, 0.0), rod(DRAWER, 'rod_1', 0.42, 0.22, 0.0)], opening=0.02)
    h = DRAWER.drawer_handle_position(0.02)
    p = sim.predict_one(s, call('open_drawer', 'drawer', h[0], h[1], h[2], 0.0, h[1] + 0.15), DRAWER)
    assert p.applicable, p.reason
    d = p.next_state.object('drawer')
    assert d.joint_position == pytest.approx(0.17, abs=0.015)
    assert d.position[1] == pytest.approx(DRAWER.drawer_tray_center(d.joint_position)[1], abs=1e-6)
    assert p.next_state.ee_position[2] == pytest.approx(DRAWER.transit_height, abs=0.01)


def test_pulling_away_from_the_handle_leaves_the_drawer(sim):
    s = scene(DRAWER, [rod(DRAWER, 'rod_0', 0.50, 0.12, 0.0), rod(DRAWER, 'rod_1', 0.42, 0.22, 0.0)], opening=0.02)
    h = DRAWER.drawer_handle_position(0.02)
    p = sim.predict_one(s, call('open_drawer', 'drawer', h[0], h[1] + 0.08, h[2], 0.0, h[1] + 0.20), DRAWER)
    assert p.applicable, p.reason
    assert p.next_state.object('drawer').joint_position == pytest.approx(0.02, abs=0.003)


def test_a_rod_in_the_drawer_moves_with_it(sim):
    """What the analytical drawer model leaves out, the simulator has."""
    tray = DRAWER.drawer_tray_center(0.08)
    inside = rod(DRAWER, 'rod_0', tray[0], tray[1] + 0.05, 0.0, z=tray[2] + 0.01)
    s = scene(DRAWER, [inside, rod(DRAWER, 'rod_1', 0.42, 0.22, 0.0)], opening=0.08)
    h = DRAWER.drawer_handle_position(0.08)
    p = sim.predict_one(s, call('open_drawer', 'drawer', h[0], h[1], h[2], 0.0, h[1] + 0.10), DRAWER)
    moved = p.next_state.object('drawer').joint_position - 0.08
    assert moved > 0.08
    assert p.next_state.object('rod_0').position[1] - inside.position[1] == pytest.approx(moved, abs=0.02)


def test_simulator_bad_input_and_batch(sim):
    s = holding(BOX, 'rod_0', [0.45, 0.10, 0.18])
    calls = [call('lift_and_drop', 'box', 0.5, -0.27, 0.16, 0.0), call('lift_and_drop', 'box', 0.5, math.nan, 0.16, 0.0),
             call('pick', 'rod_1', 0.45, 0.15, 0.009, 0.0)]
    preds = sim.predict([s, s, s], calls, BOX)
    assert [p.applicable for p in preds] == [True, False, False]
    assert 'NaN' in preds[1].reason and 'empty gripper' in preds[2].reason
    with pytest.raises(ValueError):
        sim.predict([s], calls, BOX)


def test_a_batch_spread_over_worker_processes_equals_serial(sim):
    """workers=3: this process and two workers, each with its own MuJoCo scenes; the results are
    those of one process for the same inputs, in the input's order; a single prediction never
    starts a worker."""
    s = scene(BOX, [rod(BOX, 'rod_0', 0.50, 0.10, 0.3), rod(BOX, 'rod_1', 0.42, 0.22, 0.0)])
    r = s.object('rod_0')
    held = holding(BOX, 'rod_1', [0.45, 0.10, BOX.transit_height], yaw=0.4)
    c = BOX.box['center']
    states = [s, s, held, s, held, s, s]
    calls = [call('pick', 'rod_0', r.position[0], r.position[1], r.position[2], 0.3),
             call('pick', 'rod_0', 0.5 + 0.09 * math.cos(0.3), 0.1 + 0.09 * math.sin(0.3), r.position[2], 0.3),
             call('lift_and_drop', 'box', c[0], c[1], 0.16, 0.0),
             call('pick', 'rod_0', 0.5, math.nan, 0.01, 0.0),
             call('lift_and_drop', 'box', c[0] + 0.05, c[1], 0.16, 0.5),
             call('pick', 'rod_1', 0.42, 0.22, 0.009, 0.0),
             call('lift_and_drop', 'box', c[0], c[1], 0.16, 0.0)]
    pooled = make_model('simulator', workers=3)
    try:
        one = pooled.predict_one(s, calls[0], BOX)
        assert pooled._pool is None
        got = pooled.predict(states, calls, BOX)
        assert pooled._pool is not None
    finally:
        pooled.close()
    serial = make_model('simulator', workers=1).predict(states, calls, BOX)
    assert len(got) == len(serial) == len(calls)
    assert [p.applicable for p in got] == [p.applicable for p in serial] == [True, True, True, False, True, True, False]
    for a, b in zip(got, serial):
        assert (a.reason, a.model_error, a.cost) == (b.reason, b.model_error, b.cost)
        np.testing.assert_array_equal(a.next_state.ee_position, b.next_state.ee_position)
        for oa, ob in zip(a.next_state.objects, b.next_state.objects):
            np.testing.assert_array_equal(oa.position, ob.position)
            np.testing.assert_array_equal(oa.quaternion, ob.quaternion)
    np.testing.assert_array_equal(one.next_state.object('rod_0').position, serial[0].next_state.object('rod_0').position)
    assert got[0].next_state.object('rod_0').position[2] > 0.1     # the picks lifted the rod


def test_a_worker_that_dies_costs_its_share_not_the_batch():
    import os
    import signal
    s = holding(BOX, 'rod_0', [0.45, 0.10, BOX.transit_height])
    c = BOX.box['center']
    calls = [call('lift_and_drop', 'box', c[0] + dx, c[1], 0.16, 0.0) for dx in (0.0, 0.02, -0.02, 0.04)]
    model = make_model('simulator', workers=2)
    try:
        first = model.predict([s] * 4, calls, BOX)
        for pid in model._pool.pids:
            os.kill(pid, signal.SIGKILL)
        again = model.predict([s] * 4, calls, BOX)     # the dead worker's share ran here
        assert [p.applicable for p in again] == [True] * 4
        for a, b in zip(first, again):
            np.testing.assert_array_equal(a.next_state.object('rod_0').position, b.next_state.object('rod_0').position)
        assert model._pool is None                      # a fresh pool for the next batch
        assert all(p.applicable for p in model.predict([s] * 4, calls, BOX))
    finally:
        model.close()


def test_a_stalled_worker_does_not_hold_the_batch_up_and_its_late_answers_are_dropped():
    """A worker that stops answering (SIGSTOP: as if the machine gave it no time) costs this
    process its chunks, not a wait; once it runs again, the answers it owed are not mistaken for
    the next batch's."""
    import os
    import signal
    s = holding(BOX, 'rod_0', [0.45, 0.10, BOX.transit_height])
    c = BOX.box['center']
    calls = [call('lift_and_drop', 'box', c[0] + dx, c[1], 0.16, 0.0) for dx in (0.0, 0.02, -0.02, 0.04, 0.01, -0.01)]
    serial = make_model('simulator', workers=1).predict([s] * 6, calls, BOX)
    model = make_model('simulator', workers=2)
    try:
        model.start_workers([BOX])
        (pid,) = model._pool.pids
        os.kill(pid, signal.SIGSTOP)
        try:
            stalled = model.predict([s] * 6, calls, BOX)
        finally:
            os.kill(pid, signal.SIGCONT)
        assert len(model._pool.flight[0]) == 2   # answers the stalled worker still owes
        later = model.predict([s] * 6, list(reversed(calls)), BOX)
        assert model._pool is not None and model._pool.pids == [pid]    # the same worker, not restarted
    finally:
        model.close()
    for got in (stalled, list(reversed(later))):
        for a, b in zip(got, serial):
            np.testing.assert_array_equal(a.next_state.object('rod_0').position, b.next_state.object('rod_0').position)
