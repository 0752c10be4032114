"""The rules of the two analytical models, pinned one by one."""
import math

import numpy as np
import pytest
from helpers import call, holding, rod, scene
from mde_core.geometry import pitch_of_axis, wrap_half_turn
from mde_core.skills import DROP_RELEASE_WIDTH, nominal_ee_path, skill_cost
from mde_core.tasks import load_task
from mde_core.world import held_object
from mde_models.models import NOT_APPLICABLE_COST, make_model

BOX = load_task('rod_in_box')
DRAWER = load_task('rod_in_drawer')
PP = make_model('analytical_pick_place')
DR = make_model('analytical_drawer')


def test_pick_attaches_the_rod_at_the_grasp_and_lifts_it_to_transit_height():
    s = scene(BOX, [rod(BOX, 'rod_0', 0.50, 0.10, 0.3), rod(BOX, 'rod_1', 0.45, 0.20, 0.0)])
    r = s.object('rod_0')
    offset = 0.06  # grasp 6 cm off the centre, along the rod
    gx, gy = r.position[:2] + offset * r.axis[:2]
    p = PP.predict_one(s, call('pick', 'rod_0', gx, gy, r.position[2], 0.3), BOX)
    assert p.applicable, p.reason
    n = p.next_state
    np.testing.assert_allclose(n.ee_position, [gx, gy, BOX.transit_height], atol=1e-9)
    moved = n.object('rod_0')
    # rigid: the rod keeps its pose relative to the grasp frame (offset along its axis, level)
    np.testing.assert_allclose(moved.position, r.position + [0, 0, BOX.transit_height - r.position[2]], atol=1e-9)
    assert pitch_of_axis(moved.quaternion) < 1e-9
    assert abs(wrap_half_turn(moved.yaw - r.yaw)) < 1e-9
    assert n.gripper_width == pytest.approx(r.size[1])
    assert held_object(n).name == 'rod_0'  # the next state reads as holding the rod
    np.testing.assert_allclose(n.object('rod_1').position, s.object('rod_1').position)


def test_pick_centres_the_rod_between_the_closing_fingers():
    s = scene(BOX, [rod(BOX, 'rod_0', 0.50, 0.10, 0.0), rod(BOX, 'rod_1', 0.45, 0.25, 0.0)])
    # grasp 2 cm beside the rod's axis (fingers close along world y at yaw 0)
    p = PP.predict_one(s, call('pick', 'rod_0', 0.52, 0.12, 0.01, 0.0), BOX)
    assert p.applicable, p.reason
    np.testing.assert_allclose(p.next_state.object('rod_0').position, [0.50, 0.12, BOX.transit_height], atol=1e-9)


def test_pick_precondition_failures_are_not_applicable():
    s = scene(BOX, [rod(BOX, 'rod_0', 0.50, 0.10, 0.0), rod(BOX, 'rod_1', 0.45, 0.25, 0.0)])
    far = PP.predict_one(s, call('pick', 'rod_0', 0.50, 0.20, 0.01, 0.0), BOX)
    assert not far.applicable and 'not on rod_0' in far.reason and far.cost == NOT_APPLICABLE_COST
    along = PP.predict_one(s, call('pick', 'rod_0', 0.50, 0.10, 0.01, math.pi / 2), BOX)
    assert not along.applicable and 'yaw' in along.reason
    held = holding(BOX, 'rod_0', [0.5, 0.0, 0.18])
    full = PP.predict_one(held, call('pick', 'rod_1', 0.45, 0.15, 0.009, 0.0), BOX)
    assert not full.applicable and 'empty gripper' in full.reason
    # a not-applicable prediction returns an independent copy of the input state
    assert far.next_state is not s
    np.testing.assert_allclose(far.next_state.object('rod_0').position, s.object('rod_0').position)


@pytest.mark.parametrize('xy, expect_top, what', [
    ((0.50, -0.27), None, 'box floor'),                 # centre of the box
    ((0.50, 0.10), 0.0, 'table'),                       # beside the box
    ((0.345, -0.27), 0.10, 'box wall top'),             # over the -x wall (outer x 0.34..0.352)
    ((0.50, -0.154), 0.10, 'box wall top'),             # over the +y wall
])
def test_lift_and_drop_falls_onto_what_is_below_the_rod_centre(xy, expect_top, what):
    s = holding(BOX, 'rod_0', [0.45, 0.05, 0.18], yaw=0.2)
    top = BOX.box_floor_thickness() if expect_top is None else expect_top
    p = PP.predict_one(s, call('lift_and_drop', 'box', xy[0], xy[1], 0.16, 0.0), BOX)
    assert p.applicable, p.reason
    r = p.next_state.object('rod_0')
    half = r.size[2] / 2.0
    assert r.position[2] == pytest.approx(top + half), what
    np.testing.assert_allclose(r.position[:2], xy, atol=1e-9)
    assert pitch_of_axis(r.quaternion) < 1e-9 and abs(wrap_half_turn(r.yaw)) < 1e-9
    n = p.next_state
    np.testing.assert_allclose(n.ee_position, [xy[0], xy[1], BOX.transit_height])  # rises after the release
    assert n.gripper_width == DROP_RELEASE_WIDTH and held_object(n) is None


def test_lift_and_drop_keeps_an_off_centre_grasp_and_the_yaw():
    # held 8 cm off centre: the rod's centre lands 8 cm from the release point along the new yaw
    s = holding(BOX, 'rod_1', [0.45, 0.05, 0.18], offset=0.08, yaw=0.0)
    p = PP.predict_one(s, call('lift_and_drop', 'box', 0.50, -0.27, 0.16, math.pi / 2), BOX)
    r = p.next_state.object('rod_1')
    np.testing.assert_allclose(r.position[:2], [0.50, -0.27 - 0.08], atol=1e-9)
    assert abs(wrap_half_turn(r.yaw - math.pi / 2)) < 1e-9
    assert r.position[2] == pytest.approx(BOX.box_floor_thickness() + r.size[2] / 2)


def test_lift_and_drop_onto_the_chest_top_and_into_an_open_drawer():
    opening = 0.20
    lo, hi = DRAWER.drawer_exposed_y(opening)
    into = holding(DRAWER, 'rod_0', [0.45, 0.05, 0.18], opening=opening)
    p = PP.predict_one(into, call('lift_and_drop', 'drawer', 0.50, (lo + hi) / 2, 0.20, 0.0), DRAWER)
    r = p.next_state.object('rod_0')
    assert r.position[2] == pytest.approx(DRAWER.drawer['bottom_z'] + r.size[2] / 2)
    assert DRAWER.in_container(p.next_state, 'rod_0')
    chest_y = DRAWER.drawer['chest_center'][1]
    p = PP.predict_one(into, call('lift_and_drop', 'drawer', 0.50, chest_y, 0.20, 0.0), DRAWER)
    r = p.next_state.object('rod_0')
    assert r.position[2] == pytest.approx(DRAWER.drawer['chest_size'][2] + r.size[2] / 2)
    assert not DRAWER.in_container(p.next_state, 'rod_0')


def test_lift_and_drop_onto_the_other_rod():
    s = holding(BOX, 'rod_0', [0.45, 0.05, 0.18], other=(0.50, -0.27, 0.0))
    # rod_1 lies in the box? no: `other` puts it on the table plane; lift it onto the box floor
    s.object('rod_1').position[2] = BOX.box_floor_thickness() + s.object('rod_1').size[2] / 2
    p = PP.predict_one(s, call('lift_and_drop', 'box', 0.50, -0.27, 0.16, 1.0), BOX)
    r0, r1 = p.next_state.object('rod_0'), p.next_state.object('rod_1')
    assert r0.position[2] == pytest.approx(r1.position[2] + r1.size[2] / 2 + r0.size[2] / 2)


def test_lift_and_drop_needs_a_held_rod():
    s = scene(BOX, [rod(BOX, 'rod_0', 0.50, 0.10, 0.0), rod(BOX, 'rod_1', 0.45, 0.25, 0.0)])
    p = PP.predict_one(s, call('lift_and_drop', 'box', 0.50, -0.27, 0.16, 0.0), BOX)
    assert not p.applicable and 'rod between the fingers' in p.reason


def test_pick_place_model_does_not_model_the_drawer():
    s = scene(DRAWER, [rod(DRAWER, 'rod_0', 0.50, 0.10, 0.0), rod(DRAWER, 'rod_1', 0.45, 0.25, 0.0)], opening=0.02)
    h = DRAWER.drawer_handle_position(0.02)
    c = call('open_drawer', 'drawer', h[0], h[1], h[2], 0.0, h[1] + 0.15)
    p = PP.predict_one(s, c, DRAWER)
    assert p.applicable
    assert p.next_state.object('drawer').joint_position == 0.02
    np.testing.assert_allclose(p.next_state.ee_position, nominal_ee_path(s, c, DRAWER)[-1])


# --- Analytical (Drawer) -----------------------------------------------------------------------

def _drawer_scene(opening=0.02, rods=None):
    rods = rods or [rod(DRAWER, 'rod_0', 0.50, 0.10, 0.0), rod(DRAWER, 'rod_1', 0.45, 0.25, 0.0)]
    return scene(DRAWER, rods, opening=opening)


def test_drawer_opens_by_the_pull_when_the_fingers_are_at_the_handle():
    s = _drawer_scene(0.02)
    h = DRAWER.drawer_handle_position(0.02)
    p = DR.predict_one(s, call('open_drawer', 'drawer', h[0] + 0.05, h[1] + 0.01, h[2] - 0.01, math.pi, h[1] + 0.15), DRAWER)
    assert p.applicable, p.reason
    d = p.next_state.object('drawer')
    assert d.joint_position == pytest.approx(0.02 + 0.14)
    np.testing.assert_allclose(d.position, DRAWER.drawer_tray_center(0.16), atol=1e-12)


@pytest.mark.parametrize('dx, dy, dz, yaw', [
    (0.08, 0.0, 0.0, 0.0),     # beyond the handle's end (half length 0.07)
    (0.0, 0.03, 0.0, 0.0),     # in front of the handle
    (0.0, -0.03, 0.0, 0.0),    # into the front panel
    (0.0, 0.0, 0.03, 0.0),     # above it
    (0.0, 0.0, 0.0, math.pi / 2),  # fingers closing along the bar
])
def test_drawer_stays_when_the_fingers_miss_the_handle(dx, dy, dz, yaw):
    s = _drawer_scene(0.02)
    h = DRAWER.drawer_handle_position(0.02)
    c = call('open_drawer', 'drawer', h[0] + dx, h[1] + dy, h[2] + dz, yaw, h[1] + dy + 0.15)
    p = DR.predict_one(s, c, DRAWER)
    assert p.applicable, p.reason
    assert p.next_state.object('drawer').joint_position == 0.02
    np.testing.assert_allclose(p.next_state.ee_position, nominal_ee_path(s, c, DRAWER)[-1])


def test_drawer_opening_is_clamped_to_the_slide_range():
    lo, hi = DRAWER.drawer['slide']
    s = _drawer_scene(0.15)
    h = DRAWER.drawer_handle_position(0.15)
    p = DR.predict_one(s, call('open_drawer', 'drawer', h[0], h[1], h[2], 0.0, h[1] + 0.17), DRAWER)
    assert p.next_state.object('drawer').joint_position == pytest.approx(hi)
    np.testing.assert_allclose(p.next_state.object('drawer').position, DRAWER.drawer_tray_center(hi), atol=1e-12)


def test_drawer_model_never_moves_rods():
    opening = 0.05
    tray = DRAWER.drawer_tray_center(opening)
    inside = rod(DRAWER, 'rod_0', tray[0], tray[1], 0.0, z=tray[2] + 0.01)  # a rod lying in the drawer
    s = _drawer_scene(opening, [inside, rod(DRAWER, 'rod_1', 0.45, 0.20, 0.0)])
    h = DRAWER.drawer_handle_position(opening)
    calls = [call('open_drawer', 'drawer', h[0], h[1], h[2], 0.0, h[1] + 0.15),
             call('pick', 'rod_1', 0.45, 0.20, 0.009, 0.0)]
    for p in DR.predict([s, s], calls, DRAWER):
        assert p.applicable, p.reason
        for name in ('rod_0', 'rod_1'):
            np.testing.assert_array_equal(p.next_state.object(name).position, s.object(name).position)
    held = holding(DRAWER, 'rod_0', [0.45, 0.05, 0.18], opening=0.2)
    p = DR.predict_one(held, call('lift_and_drop', 'drawer', 0.5, -0.1, 0.2, 0.0), DRAWER)
    np.testing.assert_array_equal(p.next_state.object('rod_0').position, held.object('rod_0').position)
    np.testing.assert_allclose(p.next_state.ee_position, [0.5, -0.1, 0.2])


@pytest.mark.parametrize('model', [PP, DR], ids=lambda m: m.name)
def test_cost_is_the_end_effector_path_length(model):
    s = _drawer_scene(0.02)  # the grasp frame starts at (0.40, 0, 0.30), above the transit height
    h = DRAWER.drawer_handle_position(0.02)
    T = DRAWER.transit_height
    c = call('open_drawer', 'drawer', h[0], h[1], h[2], 0.0, h[1] + 0.15)
    p = model.predict_one(s, c, DRAWER)
    # over to above the handle (descending from 0.30 to the transit height), down, pull, up
    expect = np.linalg.norm([h[0] - 0.40, h[1], T - 0.30]) + (T - h[2]) + 0.15 + (T - h[2])
    assert p.cost == pytest.approx(expect)
    pk = call('pick', 'rod_0', 0.50, 0.10, 0.01, 0.0)
    p = model.predict_one(s, pk, DRAWER)
    expect = np.linalg.norm([0.10, 0.10, T - 0.30]) + 2 * (T - 0.01)
    assert p.cost == pytest.approx(expect) == pytest.approx(skill_cost(s, pk, DRAWER))


def test_a_grasp_frame_with_z_down_gives_the_same_prediction():
    """The emulated arm's grasp frame points z along the approach (down); the models only use
    its heading, so both conventions predict the same rod poses, and the output keeps the
    caller's convention."""
    up = holding(BOX, 'rod_0', [0.45, 0.05, 0.18], offset=0.05, yaw=0.3)
    down = up.copy()
    flip = np.array([0.0, 1.0, 0.0, 0.0])  # half a turn about x: z down, x unchanged
    from mde_core.geometry import quat_multiply, quat_to_matrix
    down.ee_quaternion = quat_multiply(up.ee_quaternion, flip)
    c = call('lift_and_drop', 'box', 0.5, -0.27, 0.16, -0.7)
    a, b = PP.predict_one(up, c, BOX), PP.predict_one(down, c, BOX)
    np.testing.assert_allclose(a.next_state.object('rod_0').position, b.next_state.object('rod_0').position, atol=1e-12)
    assert quat_to_matrix(b.next_state.ee_quaternion)[2, 2] == pytest.approx(-1.0)
    assert b.next_state.ee_yaw == pytest.approx(-0.7)
