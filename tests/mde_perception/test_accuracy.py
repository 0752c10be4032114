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


@pytest.fixture(scope='module')
def bar_world():
    from panda_emulation.emulator import EmulatedWorld
    return EmulatedWorld('rod_under_bar', sensor_model='none')


@pytest.mark.parametrize('seed', [0, 1, 2])
def test_rod_under_bar_layouts_with_the_bar_across_both_rods(bar_world, seed):
    """The bar hides each rod's middle from the overhead camera: each mask comes in two pieces,
    and the rod is still placed from its whole extent."""
    bar_world.reset('rod_under_bar', seed)
    r = perceive(PerceptionPipeline('rod_under_bar'), bar_world)
    assert sorted(r.problems) == sorted(f'overhead: {n} ({c}): mask split into 2 pieces (something lies across the '
                                        'rod: crossing rod, the arm or a fixed obstacle such as a bar over it); '
                                        'extent still complete' for n, c in (('rod_0', 'red'), ('rod_1', 'blue'))), r.problems
    for name, pos_err, yaw_err in _errors(r.state, bar_world.true_state()):
        assert pos_err < 0.002 and yaw_err < 1.0, (name, pos_err, yaw_err)
        assert r.sources[name] == 'overhead' and r.state.object(name).confidence >= 0.9


def test_rod_under_bar_under_the_d435_model():
    """The same through a D435-class sensor model and the emulated cell's calibration, as the
    graph's perception sees it."""
    from panda_emulation.emulator import EmulatedWorld

    from mdecli.perceived import PerceivedWorld
    eyes = PerceivedWorld(EmulatedWorld('rod_under_bar', sensor_model='d435'))
    for seed in (3, 4):
        state = eyes.reset('rod_under_bar', seed)
        for name, pos_err, yaw_err in _errors(state, eyes.world.true_state()):
            assert pos_err < 0.004 and yaw_err < 1.0, (seed, name, pos_err, yaw_err)
            assert state.object(name).confidence >= 0.9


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
