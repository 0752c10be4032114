"""Markers against the states they draw: positions, sizes, colours by model (plain Python, no graph)."""
import numpy as np
import pytest
from mde_core.geometry import gripper_down_quat, quat_from_yaw
from mde_core.tasks import load_task
from mde_core.world import ObjectState, SkillCall, WorldState
from mde_planner.record import parse_call
from mde_viz.search_png import draw_search, picture_path

from mde_viz import markers as viz

from .helpers import record


def state():
    return WorldState(np.array([0.45, 0.05, 0.20]), gripper_down_quat(0.3), 0.06, [
        ObjectState('rod_0', 'rod', [0.47, 0.11, 0.01], quat_from_yaw(0.4), [0.20, 0.02, 0.02]),
        ObjectState('rod_1', 'rod', [0.55, 0.16, 0.009], quat_from_yaw(-1.0), [0.26, 0.018, 0.018]),
        ObjectState('drawer', 'drawer', [0.50, -0.30, 0.06], [1, 0, 0, 0], [0.36, 0.30, 0.12], joint_position=0.07),
    ])


def by_ns(markers, ns):
    return [m for m in markers if m.ns == ns]


def test_scene_markers_put_each_object_where_the_state_has_it_with_its_size():
    s = state()
    markers = viz.scene_markers(s)
    rods = by_ns(markers, 'perceived/rod')
    assert len(rods) == 2
    for m, o in zip(rods, s.rods()):
        assert m.type == viz.CUBE
        np.testing.assert_allclose(m.position, o.position)
        np.testing.assert_allclose(m.quaternion, o.quaternion)
        np.testing.assert_allclose(m.scale, o.size)
    assert rods[0].colour == viz.ROD_COLOURS['rod_0'] and rods[1].colour == viz.ROD_COLOURS['rod_1']
    drawer, = by_ns(markers, 'perceived/drawer')
    np.testing.assert_allclose(drawer.scale, [0.36, 0.30, 0.12])
    assert 'open 0.070' in [m.text for m in by_ns(markers, 'perceived/labels')][2]
    ids = [(m.ns, m.id) for m in markers]
    assert len(ids) == len(set(ids)), 'a (ns, id) pair twice: RViz would show only one of them'


def test_gripper_fingers_are_width_apart_across_the_closing_axis():
    s = state()
    left, right, arrow = by_ns(viz.scene_markers(s), 'perceived/gripper')
    gap = np.linalg.norm(left.position - right.position) - viz.FINGER_SIZE[1]
    assert gap == pytest.approx(s.gripper_width)
    closing = (left.position - right.position) / np.linalg.norm(left.position - right.position)
    # the grasp frame's y axis at yaw 0.3 (pointing down): fingers close along (-sin, cos, 0)
    np.testing.assert_allclose(abs(closing @ np.array([-np.sin(0.3), np.cos(0.3), 0.0])), 1.0, atol=1e-9)
    np.testing.assert_allclose(arrow.points[1], s.ee_position)
    assert arrow.points[0][2] > s.ee_position[2], 'the approach arrow comes from above'


def test_true_state_is_drawn_as_faint_ghosts_in_their_own_namespaces():
    ghosts = viz.scene_markers(state(), ghost=True)
    assert {m.ns.split('/')[0] for m in ghosts} == {'true'}
    assert all(m.colour[3] <= viz.GHOST_ALPHA + 1e-9 for m in ghosts)
    assert not by_ns(ghosts, 'true/labels')


def test_plan_markers_colour_every_step_by_its_model():
    s = state()
    pick = SkillCall('pick', 'rod_0', [0.47, 0.11, 0.01, 0.4])
    drop = SkillCall('lift_and_drop', 'drawer', [0.50, -0.2, 0.15, 0.0])
    opened = SkillCall('open_drawer', 'drawer', [0.50, -0.14, 0.09, 0.0, 0.01])
    after_pick = s.copy()
    after_pick.objects[0] = after_pick.objects[0].copy(position=np.array([0.47, 0.11, 0.20]))
    after_drop = s.copy()
    after_drop.objects[0] = after_drop.objects[0].copy(position=np.array([0.50, -0.2, 0.04]))
    steps = [viz.PlanStep(opened, 'analytical_drawer', s), viz.PlanStep(pick, 'simulator', after_pick),
             viz.PlanStep(drop, 'analytical_pick_place', after_drop)]
    markers = viz.plan_markers(s, steps)
    wps = by_ns(markers, 'plan/waypoints')
    # open_drawer has two way-points (start and end of the pull), the others one each
    assert [tuple(np.round(m.position, 3)) for m in wps] == [(0.5, -0.14, 0.09), (0.5, 0.01, 0.09),
                                                              (0.47, 0.11, 0.01), (0.5, -0.2, 0.15)]
    assert [m.colour for m in wps] == [viz.MODEL_COLOURS['analytical_drawer']] * 2 + [
        viz.MODEL_COLOURS['simulator'], viz.MODEL_COLOURS['analytical_pick_place']]
    path, = by_ns(markers, 'plan/path')
    np.testing.assert_allclose(path.points[0], s.ee_position)
    assert len(path.points) == len(path.colours) == 5
    predicted = by_ns(markers, 'plan/predicted')
    assert len(predicted) == 3 * 2   # two rods after each of three steps
    rod0_after_pick = predicted[2]
    np.testing.assert_allclose(rod0_after_pick.position, [0.47, 0.11, 0.20])
    np.testing.assert_allclose(rod0_after_pick.scale, [0.20, 0.02, 0.02])
    assert rod0_after_pick.colour[:3] == viz.MODEL_COLOURS['simulator'][:3] and rod0_after_pick.colour[3] == 0.5
    labels = [m.text for m in by_ns(markers, 'plan/labels')]
    assert labels == ['1. open_drawer (analytical_drawer)', '2. pick (simulator)', '3. lift_and_drop (analytical_pick_place)']


def test_unknown_model_is_grey_not_an_error():
    assert viz.model_colour('mystery') == viz.UNKNOWN_MODEL


def test_parse_call_reads_back_the_record_text():
    call = SkillCall('open_drawer', 'drawer', [0.5, -0.14, 0.09, 1.571, 0.01])
    back = parse_call(str(call))
    assert back.skill == 'open_drawer' and back.target == 'drawer'
    np.testing.assert_allclose(back.params, [0.5, -0.14, 0.09, 1.571, 0.01])
    assert parse_call('garbage') is None


@pytest.fixture(scope='module')
def drawer_record():
    return record('rod_in_drawer', seed=3)


def test_search_markers_match_the_search_graph(drawer_record):
    doc, found, start = drawer_record
    assert found.plan_found
    nodes = doc['graph']['nodes']
    markers = viz.search_markers(doc)
    pts, = by_ns(markers, 'search/nodes')
    assert len(pts.points) == len(nodes)
    target = doc['goal']['target_rod']
    np.testing.assert_allclose(pts.points[0], start.object(target).position)
    edges = by_ns(markers, 'search/edges')
    assert sum(len(m.points) for m in edges) == 2 * (len(nodes) - 1)   # every node but the start has its edge
    for m in edges:
        assert m.colour == viz.model_colour(m.text)
    plan, = by_ns(markers, 'search/plan')
    assert len(plan.points) == len(found.steps) + 1
    # the plan's last node is the goal: the target rod where that node has it, in the drawer (a node
    # reached again by a cheaper path keeps its first state, up to duplicate_tolerance from the
    # step's own prediction)
    end = viz.search_picture(doc).end
    np.testing.assert_allclose(plan.points[-1], end.object(target).position)
    assert load_task('rod_in_drawer').in_container(end, target)
    assert np.linalg.norm(plan.points[-1] - found.steps[-1].predicted.object(target).position) <= 0.05 * 3 ** 0.5


def test_plan_from_record_gives_the_planned_steps_with_their_models(drawer_record):
    doc, found, _ = drawer_record
    start, steps = viz.plan_from_record(doc)
    assert [(s.call.skill, s.model) for s in steps] == [(s.action.skill, s.model) for s in found.steps]
    nodes = {n['id']: n for n in doc['graph']['nodes']}
    plan_nodes = viz.search_picture(doc).plan_nodes[1:]
    for mine, theirs, node in zip(steps, found.steps, plan_nodes):
        np.testing.assert_allclose(mine.call.params, np.round(theirs.action.params, 3), atol=1e-9)
        # drawn where the plan's node is (the graph's state of it)
        np.testing.assert_allclose(mine.predicted.ee_position, nodes[node]['state']['ee'])


def test_a_record_without_graph_is_a_clear_error():
    with pytest.raises(viz.RecordError, match='no graph'):
        viz.search_markers({'goal': {}, 'expansions': []})


def test_search_png_is_written_beside_the_record(drawer_record, tmp_path):
    doc, _, _ = drawer_record
    out = draw_search(doc, picture_path(tmp_path / 'goal.json'))
    assert out == tmp_path / 'goal.png'
    data = out.read_bytes()
    assert data[:8] == b'\x89PNG\r\n\x1a\n' and len(data) > 10_000


def test_plan_explain_names_the_picture_and_draws_it_when_missing(drawer_record, tmp_path):
    import json

    from mdecli.plan import _search_picture
    doc, _, _ = drawer_record
    record = tmp_path / 'goal.json'
    record.write_text(json.dumps(doc))
    assert _search_picture(str(record), doc) == str(tmp_path / 'goal.png')
    assert (tmp_path / 'goal.png').read_bytes()[:4] == b'\x89PNG'
    old = tmp_path / 'old.json'
    assert _search_picture(str(old), {'goal': {}, 'expansions': []}).startswith('none (the search record has no graph')
