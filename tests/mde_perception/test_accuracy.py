"""Overhead rod pose accuracy on seeded layouts of the emulated world, and on a tilted camera."""
import math

import numpy as np
import pytest
from conftest import perceive
from mde_core.geometry import wrap_half_turn
from mde_core.tasks import load_task, sample_rod_layout
from miniscene import MiniScene

from mde_perception import PerceptionPipeline


def _errors(perceived, truth):
    out = []
    for o in perceived.rods():
        t = truth.object(o.name)
        out.append((o.name, float(np.linalg.norm(o.position - t.position)),
                    abs(math.degrees(wrap_half_turn(o.yaw - t.yaw)))))
    return out


@pytest.mark.parametrize('seed', [0, 1, 2, 3, 4, 5])
def test_rod_in_box_layouts(box_world, seed):
    box_world.reset('rod_in_box', seed)
    p = PerceptionPipeline('rod_in_box')
    r = perceive(p, box_world)
    assert r.problems == []
    for name, pos_err, yaw_err in _errors(r.state, box_world.true_state()):
        assert pos_err < 0.002, (name, pos_err)
        assert yaw_err < 1.0, (name, yaw_err)
        o = r.state.object(name)
        assert r.sources[name] == 'overhead' and o.confidence >= 0.9 and not o.held
    box = r.state.object('box')
    assert np.allclose(box.position, load_task('rod_in_box').box_object().position) and r.sources['box'] == 'task'


@pytest.mark.parametrize('seed', [0, 1, 2])
def test_rod_in_drawer_layouts_and_opening(drawer_world, seed):
    drawer_world.reset('rod_in_drawer', seed)
    p = PerceptionPipeline('rod_in_drawer')
    r = perceive(p, drawer_world)
    truth = drawer_world.true_state()
    assert r.problems == []
    for name, pos_err, yaw_err in _errors(r.state, truth):
        assert pos_err < 0.002 and yaw_err < 1.0, (name, pos_err, yaw_err)
    d = r.state.object('drawer')
    assert r.sources['drawer'] == 'overhead_front_panel'
    assert abs(d.joint_position - truth.object('drawer').joint_position) < 0.002
    assert np.linalg.norm(d.position - truth.object('drawer').position) < 0.003


def test_tilted_camera_is_not_biased_by_perspective():
    """37 deg tilted overhead camera: pixel-space fits are off by centimetres here (NOTES.md)."""
    scene = MiniScene(tilted=True)
    p = PerceptionPipeline('rod_in_box')
    rng = np.random.default_rng(7)
    for _ in range(4):
        for spec, (x, y, yaw) in zip(scene.task.rods, sample_rod_layout(scene.task, rng)):
            scene.set_rod_flat(spec.name, x, y, yaw)
        r = p.update(scene.frame('overhead'), None, scene.ee_position, scene.ee_quaternion, 0.08)
        assert r.problems == []
        for name, pos_err, yaw_err in _errors(r.state, scene.true_state()):
            assert pos_err < 0.002 and yaw_err < 1.0, (name, pos_err, yaw_err)


def test_pitched_rod_height_and_pitch():
    """A rod leaning on something: the 3D fit recovers its pitch and centre height."""
    from mde_core.geometry import pitch_of_axis
    from mde_perception.rodfit import axis_quaternion
    scene = MiniScene()
    pitch = math.radians(8.0)
    axis = np.array([math.cos(0.4) * math.cos(pitch), math.sin(0.4) * math.cos(pitch), math.sin(pitch)])
    scene.set_rod('rod_0', [0.45, 0.1, 0.03], axis_quaternion(axis))
    scene.set_rod_flat('rod_1', 0.55, -0.1, 1.0)
    r = PerceptionPipeline('rod_in_box').update(scene.frame('overhead'), None, scene.ee_position,
                                                 scene.ee_quaternion, 0.08)
    o = r.state.object('rod_0')
    assert np.linalg.norm(o.position - [0.45, 0.1, 0.03]) < 0.002
    assert abs(math.degrees(pitch_of_axis(o.quaternion)) - 8.0) < 0.5
