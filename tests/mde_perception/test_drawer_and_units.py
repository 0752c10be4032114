"""Drawer opening sources, and the geometry pieces on their own."""
import math

import numpy as np
import pytest
from conftest import perceive
from mde_core.tasks import TaskError, load_task
from mde_perception.drawer import DrawerEstimator
from mde_perception.rodfit import axis_quaternion, fit_rod
from mde_perception.segment import color_mask
from miniscene import MiniScene

from mde_perception import CameraModel, PerceptionPipeline


def test_drawer_from_a_coloured_handle():
    task = load_task('rod_in_drawer')
    scene = MiniScene('rod_in_drawer', with_handle=True)
    scene.set_rod_flat('rod_0', 0.45, 0.12, 0.2)
    scene.set_rod_flat('rod_1', 0.55, 0.0, -0.5)
    scene.set_handle(task.drawer_handle_position(0.12))
    p = PerceptionPipeline(task, drawer_handle_color='green')
    r = p.update(scene.frame('overhead'), None, scene.ee_position, scene.ee_quaternion, 0.08)
    assert r.sources['drawer'] == 'overhead_handle'
    assert abs(r.state.object('drawer').joint_position - 0.12) < 0.002


def test_drawer_from_the_robot_state_then_last_estimate():
    task = load_task('rod_in_drawer')
    est = DrawerEstimator(task)
    est.reset(0.02)
    handle = task.drawer_handle_position(0.02)
    obj, src, problems = est.update(None, None, handle + [0, 0.10, 0], 0.014)     # too far: not held
    assert src == 'last_estimate' and obj.joint_position == 0.02 and problems == []
    for pulled in (0.03, 0.08, 0.15):                                           # gripper closed on it, pulling
        obj, src, _ = est.update(None, None, task.drawer_handle_position(pulled), 0.014)
        assert src == 'robot_state' and abs(obj.joint_position - pulled) < 1e-9
    obj, src, _ = est.update(None, None, handle + [0, 0.3, 0.2], 0.08)          # released: keeps the last
    assert src == 'last_estimate' and abs(obj.joint_position - 0.15) < 1e-9 and obj.confidence < 0.7


def test_drawer_pull_is_tracked(drawer_world):
    """open_drawer in the emulated world: the front panel is measured before and after."""
    from mde_core import skills
    task = load_task('rod_in_drawer')
    start = drawer_world.reset('rod_in_drawer', 1)
    p = PerceptionPipeline(task)
    perceive(p, drawer_world)
    drawer_world.execute(skills.drawer_calls(start, task)[0])
    r = perceive(p, drawer_world)
    truth = drawer_world.true_state().object('drawer').joint_position
    assert truth > 0.1
    assert r.sources['drawer'] == 'overhead_front_panel'
    assert abs(r.state.object('drawer').joint_position - truth) < 0.002


def test_camera_projection_round_trip():
    rot = np.array([[0, -1, 0], [-1, 0, 0], [0, 0, -1.0]])
    cam = CameraModel.from_fovy(640, 480, 45.0, [0.5, -0.1, 1.0], rot)
    assert cam.problems() == [] and cam.cx == 319.5
    pts = np.array([[0.4, 0.1, 0.02], [0.6, -0.3, 0.0], [0.5, -0.1, 0.3]])
    u, v, d = cam.project(pts)
    assert np.allclose(cam.back_project(u, v, d), pts)
    assert np.allclose(cam.intersect_plane_z(u, v, 0.02)[0], pts[0])
    assert u[2] == 319.5 and v[2] == 239.5       # straight below the camera: the principal point


def test_fit_rod_on_synthetic_surface_points():
    """Top face and one side face of a pitched bar, unevenly sampled: centre, yaw and pitch exact."""
    size = np.array([0.2, 0.02, 0.02])
    yaw, pitch, centre = 0.7, math.radians(5), np.array([0.5, 0.1, 0.04])
    axis = np.array([math.cos(yaw) * math.cos(pitch), math.sin(yaw) * math.cos(pitch), math.sin(pitch)])
    from mde_core.geometry import quat_to_matrix
    r = quat_to_matrix(axis_quaternion(axis))
    rng = np.random.default_rng(0)
    top = np.stack([rng.uniform(-0.1, 0.1, 4000), rng.uniform(-0.01, 0.01, 4000), np.full(4000, 0.01)], 1)
    side = np.stack([rng.uniform(-0.1, 0.1, 3000), np.full(3000, -0.01), rng.uniform(-0.01, 0.01, 3000)], 1)
    for corner in ([0.1, 0.01], [-0.1, -0.01], [0.1, -0.01], [-0.1, 0.01]):     # make the extents exact
        top = np.vstack([top, [[corner[0], corner[1], 0.01]] * 3])
    pts = np.vstack([top, side]) @ r.T + centre
    fit = fit_rod(pts, size)
    assert np.linalg.norm(fit.position - centre) < 2e-4
    assert abs(fit.yaw - yaw) < 1e-3 and abs(fit.pitch - pitch) < 1e-3
    assert abs(fit.length - 0.2) < 1e-3 and abs(fit.width - 0.02) < 1e-3


def test_colour_mask_joins_a_colours_ranges_and_names_bad_ones():
    hsv = np.array([[[2, 200, 200], [175, 200, 200], [110, 200, 200], [2, 10, 200]]], np.uint8)
    assert color_mask(hsv, 'red').tolist() == [[255, 255, 0, 0]]     # both ends of the hue circle; grey not
    with pytest.raises(KeyError, match='no HSV range'):
        color_mask(hsv, 'pink')
    with pytest.raises(ValueError, match='empty list'):
        color_mask(hsv, 'red', {'red': []})


def test_drawer_estimator_needs_a_task_with_a_drawer():
    with pytest.raises(TaskError, match='no drawer'):
        DrawerEstimator(load_task('rod_in_box'))
