"""Perception under the emulated D435-class sensor model (noise growing with range, holes and flying
pixels at depth edges, colour noise, cameras a few mm off their design poses), told the camera poses
`./mde calibrate` estimated (config/calibration/emulated.yaml), never the emulator's true ones: a rod
dropped into the box, a held rod, a rod standing on end, rods lying flat. Bounds are issue 23's
targets with some margin (bench/results/perception_sensor_model.md has the figures over 100+ states)."""
import math
import pathlib

import mujoco
import numpy as np
import pytest
from mde_core.camera import CameraModel
from mde_core.geometry import pitch_of_axis, wrap_half_turn
from mde_core.tasks import load_task
from mde_perception.calibration import Calibration

from mde_core import skills
from mde_perception import Frame, PerceptionPipeline

OVERHEAD, HAND = 'overhead_camera', 'hand_camera'
CALIBRATION = pathlib.Path(__file__).resolve().parents[2] / 'config' / 'calibration' / 'emulated.yaml'
SEED = 200002          # held out: neither a training nor an evaluation seed


@pytest.fixture(scope='module')
def d435_world():
    from panda_emulation.emulator import EmulatedWorld
    w = EmulatedWorld('rod_in_box', sensor_model='d435', cell_seed=0)
    yield w
    w.close_renderers()


@pytest.fixture(scope='module')
def calibration():
    return Calibration.load(CALIBRATION)


def perceive(pipeline, world, calibration):
    """One update from the world's modelled images, the cameras placed where the calibration says."""
    state, frames = world.capture([OVERHEAD, HAND])
    fr = {}
    for cam, (rgb, depth, model) in frames.items():
        pos, rot = calibration.mount(cam).pose(state.ee_position, state.ee_quaternion)
        told = CameraModel(model.width, model.height, model.fx, model.fy, model.cx, model.cy, pos, rot)
        assert not np.array_equal(told.position, model.position)   # the calibration's, not the true pose
        fr[cam] = Frame(rgb, depth, told, state.stamp)
    r = pipeline.update(fr[OVERHEAD], fr[HAND], state.ee_position, state.ee_quaternion, state.gripper_width)
    return r, world.true_state()


def _run(world, call, pipeline, calibration):
    last = [None]

    def feedback(phase, progress):
        if phase != last[0]:
            last[0] = phase
            perceive(pipeline, world, calibration)
    out = world.execute(call, feedback=feedback)
    assert out.success, out.message
    return perceive(pipeline, world, calibration)


def _error_mm(o, t) -> float:
    return float(np.linalg.norm(o.position - t.position)) * 1e3


def test_flat_rods_then_held_then_dropped_into_the_box(d435_world, calibration):
    task = load_task('rod_in_box')
    start = d435_world.reset('rod_in_box', SEED)
    p = PerceptionPipeline(task)
    r, truth = perceive(p, d435_world, calibration)
    for t in truth.rods():
        o = r.state.object(t.name)
        assert _error_mm(o, t) < 3.0 and o.confidence >= 0.8, (t.name, _error_mm(o, t), o.confidence)
        assert abs(math.degrees(wrap_half_turn(o.yaw - t.yaw))) < 1.0
    r, truth = _run(d435_world, skills.pick_calls(start, 'rod_0')[0], p, calibration)
    o, t = r.state.object('rod_0'), truth.object('rod_0')
    assert t.held and o.held
    assert _error_mm(o, t) < 8.0, _error_mm(o, t)
    assert not r.state.object('rod_1').held
    r, truth = _run(d435_world, skills.drop_calls(truth, task)[0], p, calibration)
    o, t = r.state.object('rod_0'), truth.object('rod_0')
    assert not t.held and not o.held and task.in_container(truth, 'rod_0')
    assert task.in_container(r.state, 'rod_0')              # perceived in the box, as it truly is
    assert _error_mm(o, t) < 3.0 and o.confidence >= 0.8, (_error_mm(o, t), o.confidence, r.problems)


def test_rod_standing_on_end_in_the_box(d435_world, calibration):
    """A rod that landed upright: from above a small square patch a rod length up. Reported near its
    true pose, standing, at a confidence the planner can act on where its top face is seen whole."""
    task = load_task('rod_in_box')
    d435_world.reset('rod_in_box', SEED + 1)
    spec, box = task.rods[1], task.box_object()
    m, d = d435_world.model, d435_world.data
    for lean_deg in (3.0, 0.0):
        lean = math.radians(lean_deg)
        adr = m.joint(spec.name).qposadr[0]
        half = spec.size[0] / 2.0
        d.qpos[adr:adr + 3] = [box.position[0] + 0.02, box.position[1],
                               task.box_floor_thickness() + half * math.cos(lean) + spec.size[2] / 2.0 * math.sin(lean)]
        turn = -(math.pi / 2.0 - lean)                      # the rod's x axis turned up about y
        d.qpos[adr + 3:adr + 7] = [math.cos(turn / 2.0), 0.0, math.sin(turn / 2.0), 0.0]
        mujoco.mj_forward(m, d)
        r, truth = perceive(PerceptionPipeline(task), d435_world, calibration)
        o, t = r.state.object(spec.name), truth.object(spec.name)
        assert _error_mm(o, t) < 8.0, (lean_deg, _error_mm(o, t), r.problems)
        assert math.degrees(pitch_of_axis(o.quaternion)) > 80.0
        assert o.confidence >= 0.3 and not o.held
        assert any('standing on end' in s for s in r.problems)


def test_drawer_pulled_and_a_rod_dropped_into_it():
    from panda_emulation.emulator import EmulatedWorld
    task = load_task('rod_in_drawer')
    world = EmulatedWorld('rod_in_drawer', sensor_model='d435', cell_seed=0)
    calibration = Calibration.load(CALIBRATION)
    try:
        start = world.reset('rod_in_drawer', SEED)
        p = PerceptionPipeline(task)
        perceive(p, world, calibration)
        r, truth = _run(world, skills.drawer_calls(start, task)[0], p, calibration)
        opening = truth.object('drawer').joint_position
        assert opening > 0.05
        assert abs(r.state.object('drawer').joint_position - opening) < 0.003
        r, truth = _run(world, skills.pick_calls(truth, 'rod_0')[0], p, calibration)
        assert r.state.object('rod_0').held and not r.state.object('rod_1').held
        drops = skills.drop_calls(truth, task)
        assert drops, 'the drawer is open far enough for the rod'
        r, truth = _run(world, drops[0], p, calibration)
        o, t = r.state.object('rod_0'), truth.object('rod_0')
        assert task.in_container(truth, 'rod_0') and task.in_container(r.state, 'rod_0')
        assert not o.held and _error_mm(o, t) < 3.0, (_error_mm(o, t), o.confidence, r.problems)
        # the target (3 mm) is on the mean; one state after a drop, the arm over the panel, may sit near it
        assert abs(r.state.object('drawer').joint_position - truth.object('drawer').joint_position) < 0.004
    finally:
        world.close_renderers()


def test_a_nearly_closed_drawer_is_read_within_3_mm_under_the_model(calibration):
    """The drawer 2.4 mm open (held-out seed 200000) and others: flying pixels beyond the front
    panel's outer edge once made the 2.4 mm one read 7.6 mm open; the edge is now the median over
    strips of the panel."""
    from panda_emulation.emulator import EmulatedWorld
    w = EmulatedWorld('rod_in_drawer', sensor_model='d435', cell_seed=0)
    try:
        errors = {}
        for seed in (200000, 200007, 200011, 200002):
            w.reset('rod_in_drawer', seed)
            r, truth = perceive(PerceptionPipeline('rod_in_drawer'), w, calibration)
            errors[seed] = (truth.object('drawer').joint_position, r.state.object('drawer').joint_position)
    finally:
        w.close_renderers()
    assert errors[200000][0] < 0.004, 'the first seed is meant to be a nearly closed drawer'
    for seed, (true, seen) in errors.items():
        assert abs(seen - true) < 0.003, f'seed {seed}: opening {seen * 1e3:.1f} mm, true {true * 1e3:.1f} mm'
