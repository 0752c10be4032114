"""Rods where the skills leave them: in the box under the arm, pivoted in the gripper after an end
grasp, leaning on the box wall; the drawer after a pull. Each state comes from the emulated arm
really executing the skill; the pipeline perceives at every phase change, as the node does."""
import math

import numpy as np
from conftest import perceive
from mde_core.geometry import pitch_of_axis
from mde_core.tasks import load_task
from miniscene import MiniScene

from mde_core import skills
from mde_perception import PerceptionConfig, PerceptionPipeline


def _run(world, call, pipeline):
    last = [None]

    def feedback(phase, progress):
        if phase != last[0]:
            last[0] = phase
            perceive(pipeline, world)
    out = world.execute(call, feedback=feedback)
    assert out.success, out.message
    return perceive(pipeline, world), world.true_state()


def _tilt(o) -> float:
    return math.degrees(pitch_of_axis(o.quaternion))


def test_rod_dropped_into_the_box_is_seen_past_the_arm(box_world):
    """After the drop the arm stands over the box and hides most of the rod from the overhead
    camera; the in-hand camera sees it whole."""
    task = load_task('rod_in_box')
    start = box_world.reset('rod_in_box', 0)
    fused, alone = PerceptionPipeline(task), PerceptionPipeline(task, config=PerceptionConfig(fuse_hand_view=False))
    for p in (fused, alone):
        perceive(p, box_world)
    _run(box_world, skills.pick_calls(start, 'rod_0')[0], fused)
    call = skills.drop_calls(box_world.true_state(), task)[0]
    r, truth = _run(box_world, call, fused)
    rod, t = r.state.object('rod_0'), truth.object('rod_0')
    assert not t.held and task.in_container(truth, 'rod_0')
    assert np.linalg.norm(rod.position - t.position) < 0.002
    assert not rod.held and rod.confidence >= 0.8 and r.sources['rod_0'] == 'overhead'
    # the overhead camera alone sees only part of it, and says so
    alone.reset(truth)
    only = perceive(alone, box_world).state.object('rod_0')
    assert only.confidence < 0.8


def test_end_grasp_pivots_and_the_tilted_rod_keeps_a_full_pose(box_world):
    """A rod grasped near its end pivots in the fingers (about 40 deg) and lands leaning on the box
    wall: its tilt and centre are perceived while held and after the drop, and the held flag follows
    the fingers."""
    task = load_task('rod_in_box')
    start = box_world.reset('rod_in_box', 1)
    p = PerceptionPipeline(task)
    perceive(p, box_world)
    r, truth = _run(box_world, skills.pick_calls(start, 'rod_1')[1], p)
    rod, t = r.state.object('rod_1'), truth.object('rod_1')
    assert t.held and _tilt(t) > 30.0, 'the emulated rod did not pivot'
    assert rod.held and not r.state.object('rod_0').held
    assert np.linalg.norm(rod.position - t.position) < 0.01
    assert abs(_tilt(rod) - _tilt(t)) < 5.0

    r, truth = _run(box_world, skills.drop_calls(box_world.true_state(), task)[0], p)
    rod, t = r.state.object('rod_1'), truth.object('rod_1')
    assert not t.held and not rod.held
    assert np.linalg.norm(rod.position - t.position) < 0.01
    assert abs(_tilt(rod) - _tilt(t)) < 5.0


def test_a_rod_picked_between_two_frames_is_held_without_the_hand_camera(box_world):
    """The first frame after a pick comes after the lift (no frame during the skill), and no
    in-hand frame pairs with it (a late one under load): the gripper, closed to the rod's width
    where the overhead camera now sees the rod, holds it, and the rod is placed in the fingers,
    not where it lay. A CI run showed the rod judged free."""
    task = load_task('rod_in_box')
    start = box_world.reset('rod_in_box', 6)
    p = PerceptionPipeline(task)
    perceive(p, box_world)
    out = box_world.execute(skills.pick_calls(start, 'rod_1', n=1)[0])
    assert out.success, out.message
    truth = box_world.true_state()
    t = truth.object('rod_1')
    assert t.held and t.position[2] > 0.1, 'the emulated pick did not lift the rod'
    r = perceive(p, box_world, hand=False)
    rod = r.state.object('rod_1')
    assert rod.held and not r.state.object('rod_0').held
    assert np.linalg.norm(rod.position - t.position) < 0.01
    # the gripper moving on with it keeps it in the fingers
    assert perceive(p, box_world, hand=False).state.object('rod_1').held


def test_drawer_opening_after_a_pull(drawer_world):
    task = load_task('rod_in_drawer')
    start = drawer_world.reset('rod_in_drawer', 0)
    p = PerceptionPipeline(task)
    perceive(p, drawer_world)
    r, truth = _run(drawer_world, skills.drawer_calls(start, task)[0], p)
    opening, true_opening = r.state.object('drawer').joint_position, truth.object('drawer').joint_position
    assert true_opening > 0.1, 'the emulated pull did not open the drawer'
    assert abs(opening - true_opening) < 0.005 and r.sources['drawer'].startswith('overhead')
    assert set(r.state.names()) == {'rod_0', 'rod_1', 'drawer'}
    # the arm over the panel hides it from above: the in-hand view measures it then
    from conftest import HAND, frame
    alone = PerceptionPipeline(task)
    r = alone.update(None, frame(drawer_world, HAND), truth.ee_position, truth.ee_quaternion, truth.gripper_width)
    assert r.sources['drawer'] == 'hand_front_panel'
    assert abs(r.state.object('drawer').joint_position - true_opening) < 0.005


def test_cameras_that_disagree_lower_the_confidence():
    """Depth agreement between the views is part of the evidence: an in-hand frame showing the rod
    2 cm away from where the overhead frame shows it must not give a confident pose."""
    from mde_perception.camera import check_frame
    scene = MiniScene()
    scene.set_rod_flat('rod_0', 0.5, 0.3, 0.0)
    scene.set_rod_flat('rod_1', 0.45, -0.2, 0.5)
    scene.set_hand([0.5, 0.3, 0.15], math.pi / 2, 0.08)
    detector = PerceptionPipeline('rod_in_box').detector
    top, hand = check_frame(scene.frame('overhead'), 'overhead')[0], check_frame(scene.frame('hand'), 'hand')[0]
    agree = detector.detect_views([('overhead', top), ('hand', hand)], always_fuse=True)['rod_0']
    assert agree.views == ('overhead', 'hand') and agree.confidence >= 0.9
    assert np.linalg.norm(agree.position - [0.5, 0.3, 0.01]) < 0.002
    scene.set_rod_flat('rod_0', 0.5, 0.32, 0.0)
    moved = check_frame(scene.frame('hand'), 'hand')[0]
    ob = detector.detect_views([('overhead', top), ('hand', moved)], always_fuse=True)['rod_0']
    assert ob.confidence < 0.8
    assert any('disagree' in s or 'poorly' in s for s in ob.problems), ob.problems
