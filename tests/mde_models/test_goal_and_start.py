"""The strict goal test (the rod's whole body in the container, below its rim), the start
distribution's clearance from the container, and the drop generator that places the held rod."""
import math

import numpy as np
import pytest
from helpers import holding, rod, scene
from mde_core.geometry import quat_from_yaw, quat_multiply, yaw_of
from mde_core.skills import SkillError, drop_calls, drop_region, generate_calls, pick_calls
from mde_core.tasks import PAPER_TASKS, TASK_NAMES, load_task, rod_corners
from mde_core.world import ObjectState

BOX = load_task('rod_in_box')
DRAWER = load_task('rod_in_drawer')
BAR = load_task('rod_under_bar')
OPEN = 0.16          # a drawer opening the first pull reaches


def tilted(task, name, centre, yaw, pitch):
    """A rod at `centre` with heading yaw, its axis pitched by `pitch` (positive: +x end up)."""
    q = quat_multiply(quat_from_yaw(yaw), [math.cos(-pitch / 2), 0.0, math.sin(-pitch / 2), 0.0])
    return ObjectState(name, 'rod', centre, q, task.rod(name).size)


def with_rod(task, r, opening=OPEN):
    return scene(task, [r, rod(task, 'rod_1' if r.name == 'rod_0' else 'rod_0', 0.45, 0.25, 0.0)],
                 opening=opening, ee=(0.3, 0.0, 0.4))


def inner(task, opening=OPEN):
    lo, hi, _ = task.container_inner(with_rod(task, rod(task, 'rod_0', 0.5, 0.2, 0.0), opening))
    return lo, hi


@pytest.mark.parametrize('task', [BOX, DRAWER], ids=PAPER_TASKS)   # the lean's numbers are for a 0.10 deep container
def test_goal_flat_inside_leaning_across_and_beside(task):
    lo, hi = inner(task)
    spec = task.rod('rod_1')           # the longer rod
    half_l, half_h = spec.size[0] / 2, spec.size[2] / 2
    # the open part of the drawer's tray: a rod dropped there lies there; one under the chest is in the tray too
    region_lo, region_hi, rim, _ = drop_region(with_rod(task, rod(task, 'rod_0', 0.5, 0.2, 0.0)), task)
    cx, cy = (region_lo + region_hi) / 2
    flat = rod(task, 'rod_1', cx, cy, 0.0, z=lo[2] + half_h)
    assert task.goal_problem(with_rod(task, flat), 'rod_1') == ''
    assert task.in_container(with_rod(task, flat), 'rod_1')
    # pressed against the -x inner wall (contact penetration of 1 mm) still counts
    wall = rod(task, 'rod_1', lo[0] + half_l - 0.001, cy, 0.0, z=lo[2] + half_h)
    assert task.in_container(with_rod(task, wall), 'rod_1')
    # the centre is inside, but the rod leans on the +x wall at 37 deg with its upper end above the rim
    pitch, half_0 = math.radians(37), task.rod('rod_0').size[0] / 2
    lean_c = [hi[0] - half_0 * math.cos(pitch) - 0.005, cy, lo[2] + half_0 * math.sin(pitch)]
    lean = tilted(task, 'rod_0', lean_c, 0.0, pitch)
    assert lean_c[2] < rim and lo[0] < lean_c[0] < hi[0]          # the old centre test would say "in"
    why = task.goal_problem(with_rod(task, lean), 'rod_0')
    assert 'above the' in why and 'rim' in why, why
    assert not task.in_container(with_rod(task, lean), 'rod_0')
    # across the rim: lying on the +x wall's top, half in, half out
    across = rod(task, 'rod_1', hi[0], cy, 0.0, z=rim + half_h)
    assert 'above the' in task.goal_problem(with_rod(task, across), 'rod_1')
    # beside the container on the table, along its +x side: low, but outside
    beside = rod(task, 'rod_1', hi[0] + 0.05 + half_l, cy, 0.0)
    why = task.goal_problem(with_rod(task, beside), 'rod_1')
    assert 'beyond' in why and '+x inner wall' in why, why
    # flat on the floor, but 2 cm of one end past the -y inner wall (turned across the container)
    turned = rod(task, 'rod_0', cx, lo[1] + 0.08, math.pi / 2, z=lo[2] + half_h)
    assert '-y inner wall' in task.goal_problem(with_rod(task, turned), 'rod_0')


@pytest.mark.parametrize('task', [BOX, DRAWER, BAR], ids=TASK_NAMES)
def test_a_rod_perceived_a_little_into_the_floor_is_in_and_one_under_it_is_not(task):
    lo, hi = inner(task)
    region_lo, region_hi, _, _ = drop_region(with_rod(task, rod(task, 'rod_0', 0.5, 0.2, 0.0)), task)
    cx, cy = (region_lo + region_hi) / 2
    half_h = task.rod('rod_1').size[2] / 2
    # on the floor as depth noise reports it: 4 mm low and pitched 1.5 deg (one end 6.5 mm into it);
    # in the evaluation of 2026-12-22 such states sent the closed loop picking at a rod in the box
    low = tilted(task, 'rod_1', [cx, cy, lo[2] + half_h - 0.004], 0.0, math.radians(1.5))
    assert float(np.min(rod_corners(low)[:, 2])) < lo[2] - 0.006
    assert task.goal_problem(with_rod(task, low), 'rod_1') == ''
    # its centre below the floor's top: not on the floor but under it
    under = rod(task, 'rod_1', cx, cy, 0.0, z=lo[2] - 0.006)
    why = task.goal_problem(with_rod(task, under), 'rod_1')
    assert 'under the' in why and 'floor' in why, why


def test_goal_in_the_drawer_follows_its_opening_and_a_held_rod_is_not_in():
    lo, hi = inner(DRAWER, OPEN)
    r = rod(DRAWER, 'rod_0', 0.5, (lo[1] + hi[1]) / 2, 0.0, z=lo[2] + 0.01)
    assert DRAWER.in_container(with_rod(DRAWER, r, OPEN), 'rod_0')
    # the same place with the drawer pushed shut by 0.15: the tray went with it
    assert 'beyond' in DRAWER.goal_problem(with_rod(DRAWER, r, OPEN - 0.15), 'rod_0')
    held = holding(BOX, 'rod_0', [0.5, -0.27, 0.05])
    assert 'held' in BOX.goal_problem(held, 'rod_0')


def test_rod_corners_follow_pose_and_size():
    r = tilted(BOX, 'rod_0', [0.5, 0.0, 0.1], math.pi / 2, math.radians(30))
    c = rod_corners(r)
    assert c.shape == (8, 3)
    np.testing.assert_allclose(c.mean(axis=0), r.position, atol=1e-12)
    L = r.size[0]
    assert np.ptp(c[:, 0]) == pytest.approx(r.size[1])                       # across: the rod's width
    assert np.ptp(c[:, 2]) == pytest.approx(L * math.sin(math.radians(30)) + r.size[2] * math.cos(math.radians(30)))


# --- the start distribution -------------------------------------------------------------------

def _inside_rect(pts, x, y, tol=1e-9):
    return (pts[:, 0] > x[0] + tol) & (pts[:, 0] < x[1] - tol) & (pts[:, 1] > y[0] + tol) & (pts[:, 1] < y[1] - tol)


@pytest.mark.parametrize('task_name', TASK_NAMES)
def test_1000_start_states_keep_clear_of_the_container_at_full_opening(task_name):
    """Checked independently of the sampler's own test: a grid of points over each rod's body
    widened by the hand's footprint must miss every keep-out rectangle."""
    task = load_task(task_name)
    along, across = task.start['hand_footprint']
    keep = task.keep_out()
    if task.drawer is not None:
        # the keep-out reaches what the drawer occupies at its slide's end: its handle bar there
        full = task.drawer['slide'][1]
        handle_y = task.drawer_handle_position(full)[1] + task.drawer['handle_size'][1] / 2
        assert max(y1 for _, _, (_, y1) in keep) == pytest.approx(handle_y)
        # the transit height clears the tallest part of the drawer with a level rod in the hand
        tallest = max(task.drawer['chest_size'][2], task.drawer_front_z()[1])
        assert task.transit_height - max(r.size[2] for r in task.rods) / 2 > tallest
    rng = np.random.default_rng(2026)
    m = task.start['view_margin']
    nearest = math.inf
    for _ in range(1000):
        s = task.start_state(rng)
        for r in s.rods():
            u, v = r.axis[:2] / np.linalg.norm(r.axis[:2]), np.array([-r.axis[1], r.axis[0]]) / np.linalg.norm(r.axis[:2])
            a = np.linspace(-(r.size[0] + along) / 2, (r.size[0] + along) / 2, 15)
            b = np.linspace(-across / 2, across / 2, 9)
            pts = r.position[:2] + a[:, None, None] * u + b[None, :, None] * v
            pts = pts.reshape(-1, 2)
            for name, x, y in keep:
                assert not _inside_rect(pts, x, y).any(), (task_name, r.name, r.position, r.yaw, name)
                dx = np.maximum(np.maximum(x[0] - pts[:, 0], pts[:, 0] - x[1]), 0)
                dy = np.maximum(np.maximum(y[0] - pts[:, 1], pts[:, 1] - y[1]), 0)
                nearest = min(nearest, float(np.min(np.hypot(dx, dy))))
            view_x, view_y = task.overhead_view(r.size[2])      # the rod's top face in full view
            ends = r.position[:2] + np.outer([-r.size[0] / 2, r.size[0] / 2], u)
            assert (ends[:, 0] >= view_x[0] + m).all() and (ends[:, 0] <= view_x[1] - m).all()
            assert (ends[:, 1] >= view_y[0] + m).all() and (ends[:, 1] <= view_y[1] - m).all()
    # and the check had something to bite on: the sampler puts rods (with the hand's footprint)
    # right up to the keep-out, not only far from it (seen: within 0.05 mm in both tasks)
    # (rod_under_bar's rods lie under its bar, never that close to the box: there the check is the one above)
    if task_name in PAPER_TASKS:
        assert nearest < 0.005, f'no start state came within {nearest * 1e3:.1f} mm of a keep-out rectangle'


def test_start_problem_names_the_part_in_the_way():
    spec = DRAWER.rod('rod_1')
    # lying along x just in front of the fully opened drawer's handle: the hand would hit it
    why = DRAWER.start_problem(0.5, 0.15, 0.0, spec)
    assert 'drawer_handle' in why, why
    gap, near = DRAWER.start_clearance(0.5, 0.15, 0.0, spec)
    assert gap < 0 and near == 'drawer_handle'
    gap, near = DRAWER.start_clearance(0.5, 0.20, 0.0, spec)   # the hand's edge 0.017 past the handle bar
    assert near == 'drawer_handle' and gap == pytest.approx(0.20 - 0.104 - 0.079, abs=1e-6)
    assert DRAWER.start_problem(0.5, 0.20, 0.0, spec) == ''
    assert 'out of the overhead view' in DRAWER.start_problem(0.5, 0.40, math.pi / 2, spec)


# --- drops that place the rod -------------------------------------------------------------------

def _placed(state, call):
    """Where the held rod's centre and heading go for a drop call, if it keeps its pose in the hand."""
    held = next(r for r in state.rods() if r.name == 'rod_0')
    d = call.params[3] - state.ee_yaw
    c, s = math.cos(d), math.sin(d)
    rel = held.position - state.ee_position
    pos = np.array(call.params[:3]) + np.array([c * rel[0] - s * rel[1], s * rel[0] + c * rel[1], rel[2]])
    q = quat_multiply(quat_from_yaw(d), held.quaternion)
    return pos, q


@pytest.mark.parametrize('task', [BOX, DRAWER], ids=PAPER_TASKS)   # containers long along x
@pytest.mark.parametrize('offset,ee_yaw', [(0.0, 0.0), (0.09, 0.4), (-0.09, -1.2), (0.05, 2.8)])
def test_drops_put_the_held_rods_centre_at_and_around_the_container_centre(task, offset, ee_yaw):
    state = holding(task, 'rod_0', [0.45, 0.10, 0.18], offset=offset, yaw=ee_yaw, opening=OPEN)
    cfg = task.raw['generators']['drop']
    calls = drop_calls(state, task)
    assert len(calls) == cfg['count']
    lo, hi, rim, container = drop_region(state, task)
    centre = (lo + hi) / 2
    # a level rod: offsets along +x and +y of the region; those that would put the rod (or the
    # fingers) over a wall are left out
    half = state.object('rod_0').size[0] / 2 + 0.005
    expect = [(centre + off, h) for h in cfg['heights'] for off in np.array(cfg['offsets'])
              if lo[0] <= centre[0] + off[0] - half and centre[0] + off[0] + half <= hi[0]][:cfg['count']]
    assert len(expect) == cfg['count'] and len(expect) < len(cfg['heights']) * len(cfg['offsets'])
    for call, (xy, h) in zip(calls, expect):
        assert call.target == container
        pos, q = _placed(state, call)
        np.testing.assert_allclose(pos[:2], xy, atol=1e-9)
        assert abs(math.remainder(yaw_of(q), math.pi)) < 1e-9          # along the long side (x)
        assert abs(math.remainder(call.params[3] - ee_yaw, 2 * math.pi)) <= math.pi / 2 + 1e-9
        body = rod_corners(state.object('rod_0').copy(position=pos, quaternion=q))
        assert body[:, 2].min() == pytest.approx(rim + h)               # just above the rim
        assert (body[:, :2] >= lo).all() and (body[:, :2] <= hi).all()  # its footprint inside the region
    # all five differ: the planner gets five actions
    assert len({tuple(np.round(c.params, 6)) for c in calls}) == len(calls)


def test_drops_of_a_pivoted_rod_keep_its_lower_end_above_the_rim():
    state = holding(BOX, 'rod_0', [0.45, 0.10, 0.18], offset=0.09)
    r = state.object('rod_0')
    pivot = math.radians(40)       # hanging from a grasp near its +x end: the -x end down
    q = quat_multiply(quat_from_yaw(0.0), [math.cos(pivot / 2), 0.0, -math.sin(pivot / 2), 0.0])
    state.objects[0] = r.copy(position=state.ee_position - 0.09 * np.array([math.cos(pivot), 0, math.sin(pivot)]),
                              quaternion=q)
    lo, hi, rim, _ = drop_region(state, BOX)
    calls = drop_calls(state, BOX)
    centre = (lo + hi) / 2
    for call in calls:
        pos, q2 = _placed(state, call)
        body = rod_corners(state.object('rod_0').copy(position=pos, quaternion=q2))
        assert body[:, 2].min() >= rim + 0.01
        assert call.params[2] > pos[2] + 0.05           # the hand is well above the rod's centre
    # the second candidate moves the rod 5 cm towards its lower end (it topples towards the raised
    # one): shorter when pivoted, it fits where a level rod would not
    pos, q2 = _placed(state, calls[1])
    raised = rod_corners(state.object('rod_0').copy(position=pos, quaternion=q2))
    high_end_x = raised[np.argmax(raised[:, 2]), 0]
    assert np.linalg.norm(pos[:2] - centre) == pytest.approx(0.05) and (high_end_x - pos[0]) * (pos[0] - centre[0]) < 0


def test_drawer_drops_stay_in_the_exposed_tray_and_a_closed_drawer_gets_none():
    for opening in (0.11, OPEN, 0.21):
        state = holding(DRAWER, 'rod_1', [0.45, 0.10, 0.18], opening=opening)
        y0, y1 = DRAWER.drawer_exposed_y(opening)
        reach = DRAWER.raw['generators']['drop']['finger_reach']
        calls = drop_calls(state, DRAWER, n=10)
        assert calls
        for c in calls:
            assert y0 + reach <= c.params[1] <= y1 - reach       # the fingers too stay over the open tray
    closed = holding(DRAWER, 'rod_1', [0.45, 0.10, 0.18], opening=0.0)
    assert drop_calls(closed, DRAWER) == []
    with pytest.raises(SkillError, match='needs a rod between the fingers'):
        drop_calls(with_rod(DRAWER, rod(DRAWER, 'rod_0', 0.5, 0.2, 0.0)), DRAWER)


def test_generator_counts_come_from_the_task_file():
    s = DRAWER.start_state(np.random.default_rng(4))
    g = DRAWER.raw['generators']
    calls = generate_calls(s, DRAWER)
    assert len(calls) == 2 * g['pick']['count'] + g['open_drawer']['count']
    assert len(generate_calls(s, DRAWER, n=1)) == 3
    assert len(pick_calls(s, 'rod_0', task=DRAWER)) == g['pick']['count']
    held = holding(BOX, 'rod_0', [0.45, 0.10, 0.18])
    assert len(generate_calls(held, BOX)) == BOX.raw['generators']['drop']['count']


def test_a_rod_standing_in_the_box_is_judged_as_the_task_file_says_and_never_picked():
    """rod_in_box's task file: goal.below_rim true, so a rod standing on the box floor (its top
    above the rim) is not in the box; a task file saying false counts it, but still not a rod
    lying across the rim. No pick is generated for a standing rod, and a pick call on it does not
    hold: the reason says to lay it down."""
    import copy

    from mde_core.skills import precondition
    from mde_core.tasks import Task
    from mde_core.world import SkillCall
    lo, hi = inner(BOX)
    spec = BOX.rod('rod_0')
    cx, cy = (lo[:2] + hi[:2]) / 2
    standing = tilted(BOX, 'rod_0', [cx, cy, lo[2] + spec.size[0] / 2], 0.0, math.radians(89.0))
    state = with_rod(BOX, standing)
    assert BOX.goal_below_rim
    why = BOX.goal_problem(state, 'rod_0')
    assert 'above the box rim' in why and 'pitch 89 deg' in why, why
    lenient = Task(BOX.name, copy.deepcopy(BOX.raw), BOX.rods)
    lenient.raw['goal'] = {'below_rim': False}
    assert lenient.goal_problem(state, 'rod_0') == ''
    across = rod(BOX, 'rod_1', hi[0], cy, 0.0, z=hi[2] + BOX.rod('rod_1').size[2] / 2)
    assert 'inner wall' in lenient.goal_problem(with_rod(BOX, across), 'rod_1')
    # the pick: nothing generated, a call refused with what to do
    assert pick_calls(state, 'rod_0') == []
    ok, why = precondition(SkillCall('pick', 'rod_0', [cx, cy, 0.05, 0.0]), state, BOX)
    assert not ok and 'stands on an end (pitched 89 deg' in why and 'lay it down by hand' in why, why
    leaning = with_rod(BOX, tilted(BOX, 'rod_0', [cx, cy, 0.06], 0.0, math.radians(45.0)))
    assert len(pick_calls(leaning, 'rod_0')) == 5     # a rod leaning at 45 deg is picked as before
