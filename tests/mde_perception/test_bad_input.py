"""Cases that must not be silently wrong: each gets a problem string and a lower confidence on the
affected object, never an exception, and the next good frame is perceived normally."""
import math

import numpy as np
import pytest
from conftest import HAND, OVERHEAD, frame, perceive
from mde_perception.segment import COLOR_RANGES
from miniscene import MiniScene

from mde_perception import Frame, PerceptionPipeline


@pytest.fixture()
def world(box_world):
    box_world.reset('rod_in_box', 3)
    return box_world


def _update(p, world, overhead, hand=None):
    s = world.true_state()
    return p.update(overhead, hand, s.ee_position, s.ee_quaternion, s.gripper_width)


def _assert_recovers(p, world):
    r = perceive(p, world)
    assert r.problems == [], r.problems
    truth = world.true_state()
    for o in r.state.rods():
        assert o.confidence >= 0.9
        assert np.linalg.norm(o.position - truth.object(o.name).position) < 0.002


def _good(world):
    return frame(world, OVERHEAD)


BAD_FRAMES = {
    'gray image': (lambda f: Frame(f.rgb[..., 0], f.depth, f.camera), 'expected (H, W, 3)'),
    'float image': (lambda f: Frame(f.rgb.astype(np.float32) / 255, f.depth, f.camera), 'dtype float32'),
    'all black': (lambda f: Frame(np.zeros_like(f.rgb), f.depth, f.camera), 'all black'),
    'no image': (lambda f: Frame(None, f.depth, f.camera), 'no colour image'),
    'no camera_info': (lambda f: Frame(f.rgb, f.depth, None), 'no camera model'),
    'camera size mismatch': (lambda f: Frame(f.rgb[:240], f.depth[:240], f.camera), 'camera model is 640x480'),
    'NaN intrinsics': (lambda f: Frame(f.rgb, f.depth, _with(f.camera, fx=float('nan'))), 'NaN'),
}


def _with(cam, **changes):
    from mde_perception import CameraModel
    c = CameraModel.from_any(cam)
    for k, v in changes.items():
        setattr(c, k, v)
    return c


@pytest.mark.parametrize('case', sorted(BAD_FRAMES))
def test_unusable_overhead_frame(world, case):
    make, expected = BAD_FRAMES[case]
    p = PerceptionPipeline('rod_in_box')
    before = perceive(p, world).state
    r = _update(p, world, make(_good(world)))
    assert any(expected in s and s.startswith('overhead:') for s in r.problems), r.problems
    for o in r.state.rods():           # last pose kept, at low confidence
        assert np.allclose(o.position, before.object(o.name).position)
        assert o.confidence <= 0.5
    _assert_recovers(p, world)


@pytest.mark.parametrize('case, expected', [('none', 'no depth image'), ('wrong shape', 'depth image has shape'),
                                            ('all NaN', 'no valid value'), ('int32', 'dtype int32')])
def test_bad_depth_falls_back_to_the_table_plane(world, case, expected):
    f = _good(world)
    depth = {'none': None, 'wrong shape': f.depth[:100], 'all NaN': np.full_like(f.depth, np.nan),
             'int32': f.depth.astype(np.int32)}[case]
    p = PerceptionPipeline('rod_in_box')
    r = _update(p, world, Frame(f.rgb, depth, f.camera))
    assert any(expected in s and 'table plane' in s for s in r.problems), r.problems
    truth = world.true_state()
    for o in r.state.rods():
        assert o.confidence < 0.9
        assert np.linalg.norm(o.position[:2] - truth.object(o.name).position[:2]) < 0.005
    _assert_recovers(p, world)


def test_uint16_depth_in_millimetres_is_accepted(world):
    f = _good(world)
    r = _update(PerceptionPipeline('rod_in_box'), world, Frame(f.rgb, (f.depth * 1000).astype(np.uint16), f.camera))
    assert r.problems == []


def test_missing_frame_and_bad_robot_state(world):
    p = PerceptionPipeline('rod_in_box')
    perceive(p, world)
    r = p.update(None, None, [np.nan, 0, 0], [1, 0, 0, 0], 0.08)
    assert any('no image' in s for s in r.problems)
    assert any('robot state' in s for s in r.problems)
    assert np.all(np.isfinite(r.state.ee_position))
    _assert_recovers(p, world)


def test_bad_hand_frame_falls_back_to_gripper_geometry(world):
    p = PerceptionPipeline('rod_in_box')
    f = frame(world, HAND)
    r = _update(p, world, _good(world), Frame(f.rgb.astype(np.float64), f.depth, f.camera))
    assert any(s.startswith('hand:') and 'dtype float64' in s for s in r.problems)
    r = _update(p, world, _good(world), Frame(f.rgb, None, f.camera))
    assert any(s.startswith('hand:') and 'gripper geometry' in s for s in r.problems)
    _assert_recovers(p, world)


def test_rod_not_found_keeps_last_pose():
    scene = MiniScene()
    scene.set_rod_flat('rod_0', 0.45, 0.12, 0.2)
    scene.set_rod_flat('rod_1', 0.55, -0.1, -0.5)
    p = PerceptionPipeline('rod_in_box')
    first = p.update(scene.frame('overhead'), None, scene.ee_position, scene.ee_quaternion, 0.08)
    scene.set_rod('rod_1', [3.0, 3.0, -1.0], [1, 0, 0, 0])          # gone from the view
    r = p.update(scene.frame('overhead'), None, scene.ee_position, scene.ee_quaternion, 0.08)
    assert any('rod_1 (blue): not found' in s for s in r.problems), r.problems
    o = r.state.object('rod_1')
    assert np.allclose(o.position, first.state.object('rod_1').position) and 0 < o.confidence <= 0.3
    assert r.sources['rod_1'] == 'last_seen' and r.state.object('rod_0').confidence >= 0.9
    scene.set_rod_flat('rod_1', 0.6, -0.05, 0.3)
    r = p.update(scene.frame('overhead'), None, scene.ee_position, scene.ee_quaternion, 0.08)
    assert r.problems == [] and np.linalg.norm(r.state.object('rod_1').position[:2] - [0.6, -0.05]) < 0.002


def test_never_seen_rod_is_a_placeholder_at_zero_confidence():
    scene = MiniScene()
    scene.set_rod('rod_1', [3.0, 3.0, -1.0], [1, 0, 0, 0])
    r = PerceptionPipeline('rod_in_box').update(scene.frame('overhead'), None, scene.ee_position,
                                                 scene.ee_quaternion, 0.08)
    assert r.sources['rod_1'] == 'never_seen' and r.state.object('rod_1').confidence == 0.0
    r.state.check_finite()


def test_rod_partly_out_of_view():
    scene = MiniScene()
    # the image spans y in about [-0.41, 0.41] at the table: put a rod across its edge
    scene.set_rod_flat('rod_0', 0.5, 0.40, math.pi / 2 - 0.1)
    scene.set_rod_flat('rod_1', 0.55, -0.1, -0.5)
    p = PerceptionPipeline('rod_in_box')
    r = p.update(scene.frame('overhead'), None, scene.ee_position, scene.ee_quaternion, 0.08)
    assert any('rod_0 (red): mask touches the image border' in s for s in r.problems), r.problems
    assert r.state.object('rod_0').confidence <= 0.4 and r.state.object('rod_1').confidence >= 0.9
    scene.set_rod_flat('rod_0', 0.45, 0.12, 0.2)
    r = p.update(scene.frame('overhead'), None, scene.ee_position, scene.ee_quaternion, 0.08)
    assert r.problems == [] and r.state.object('rod_0').confidence >= 0.9


def test_crossing_rods():
    scene = MiniScene()
    scene.set_rod_flat('rod_1', 0.5, 0.05, 0.0)
    # rod_0 lies across rod_1, resting on it
    scene.set_rod('rod_0', [0.5, 0.05, 0.018 + 0.01], [math.cos(0.7), 0, 0, math.sin(0.7)])
    p = PerceptionPipeline('rod_in_box')
    r = p.update(scene.frame('overhead'), None, scene.ee_position, scene.ee_quaternion, 0.08)
    assert any('rod_1 (blue): mask split into 2 pieces' in s for s in r.problems), r.problems
    assert any('rod_0 and rod_1 cross' in s for s in r.problems), r.problems
    for o in r.state.rods():
        assert o.confidence <= 0.7
    assert abs(r.state.object('rod_0').position[2] - 0.028) < 0.002   # seen raised


def test_merged_masks_of_one_colour():
    """Two touching objects that segment as one colour: the mask is wider and longer than the rod."""
    scene = MiniScene()
    scene.set_rod_flat('rod_0', 0.5, 0.05, 0.0)
    scene.set_rod_flat('rod_1', 0.5, 0.05 + 0.019, 0.0)            # side by side, touching
    both = {**COLOR_RANGES, 'red': COLOR_RANGES['red'] + COLOR_RANGES['blue']}
    p = PerceptionPipeline('rod_in_box', color_ranges=both)
    r = p.update(scene.frame('overhead'), None, scene.ee_position, scene.ee_quaternion, 0.08)
    assert any('rod_0 (red): mask is' in s and 'merged' in s for s in r.problems), r.problems
    assert r.state.object('rod_0').confidence <= 0.3


def test_partly_hidden_rod_is_placed_from_its_visible_end():
    scene = MiniScene()
    scene.set_rod_flat('rod_0', 0.45, 0.12, 0.0)
    scene.set_rod_flat('rod_1', 0.55, -0.2, 0.5)
    scene.set_hand([0.50, 0.12, 0.06], math.pi / 2, 0.08)         # the palm over the rod's +x end
    p = PerceptionPipeline('rod_in_box')
    r = p.update(scene.frame('overhead'), None, scene.ee_position, scene.ee_quaternion, 0.08)
    assert any('rod_0 (red): only' in s and 'visible end' in s for s in r.problems), r.problems
    o = r.state.object('rod_0')
    assert r.sources['rod_0'] == 'overhead_partial' and o.confidence <= 0.5
    assert np.linalg.norm(o.position[:2] - [0.45, 0.12]) < 0.003


def test_internal_error_is_reported_not_raised(world, monkeypatch):
    p = PerceptionPipeline('rod_in_box')
    perceive(p, world)
    monkeypatch.setattr(p.detector, 'detect_views', lambda *a, **k: 1 / 0)
    r = perceive(p, world)
    assert any('perception failed' in s and 'ZeroDivisionError' in s for s in r.problems)
    monkeypatch.undo()
    _assert_recovers(p, world)
