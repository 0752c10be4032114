"""Rods that end standing or steeply tilted after real drops (end grasps into the box, collected by
bench/standing_scenes.py from the perception_development seeds: tests/mde_perception/data/
standing_scenes.json from the true state, standing_scenes_perceived.json from the perceived one),
perceived through both cameras with the D435 model and the calibration's
camera poses, scored against the true poses beside each scene. And a flying pixel or two above a
standing rod's top face does not lift it (the top face's height is the highest level enough points
support)."""
from __future__ import annotations

import json
import pathlib

import numpy as np
import pytest

DATA = pathlib.Path(__file__).parent / 'data' / 'standing_scenes.json'
# ... and drops as the cell makes them: each pick and drop built from the D435 cameras' perceived
# state (bench/standing_scenes.py --perceive, perception_development seeds 401000-401199)
PERCEIVED = pathlib.Path(__file__).parent / 'data' / 'standing_scenes_perceived.json'


@pytest.fixture(scope='module')
def perceived():
    pytest.importorskip('mujoco')
    import importlib.util
    path = pathlib.Path(__file__).resolve().parents[2] / 'bench' / 'bench_standing.py'
    spec = importlib.util.spec_from_file_location('bench_standing', path)
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    scenes = json.loads(DATA.read_text())['scenes'] + json.loads(PERCEIVED.read_text())['scenes']
    return bench.run(scenes, frames=3, echo=lambda *a, **k: None), scenes


def test_the_scenes_come_from_real_drops_and_hold_rods_left_standing(perceived):
    rows, scenes = perceived
    from mde_core import seeds
    assert all(seeds.purpose(sc['seed']) == 'perception_development' for sc in scenes)
    steep = [r for r in rows if r['tilt_deg'] >= 60.0]
    assert len(steep) >= 3 and any(r['tilt_deg'] >= 85.0 for r in steep), [r['tilt_deg'] for r in steep]


def test_steep_and_standing_rods_are_placed_within_10_mm_and_5_deg_and_none_is_lost(perceived):
    rows, _ = perceived
    assert all(r['reported'] for r in rows), [r for r in rows if not r['reported']]
    steep = [r for r in rows if r['tilt_deg'] >= 60.0]
    pos = [r['pos_mm'] for r in steep]
    axis = [r['axis_deg'] for r in steep]
    assert np.mean(pos) <= 10.0 and np.mean(axis) <= 5.0, list(zip(pos, axis))


def test_a_rod_reported_confident_is_where_it_is(perceived):
    rows, _ = perceived
    high = [r for r in rows if r['confidence'] >= 0.8]
    bad = [r for r in high if r['pos_mm'] > 5.0]
    assert high and len(bad) <= 0.05 * len(high), bad


def test_the_top_face_is_the_highest_level_enough_points_support():
    from mde_perception.overhead import top_face_height
    rng = np.random.default_rng(0)
    face = 0.212 + rng.normal(0.0, 0.001, 40)
    side = rng.uniform(0.02, 0.2, 60)
    flying = np.array([0.27, 0.283])
    z = np.concatenate([face, side, flying])
    assert abs(top_face_height(z, 0.006, 5) - 0.212) < 0.002
    assert float(np.quantile(z, 0.99)) > 0.25          # what a quantile would have taken
    assert top_face_height(np.array([0.1]), 0.006, 5) == pytest.approx(0.1)


def _standing_rod_points(axis, rng, *, length=0.2, width=0.025, seen_from=0.5, noise=0.001):
    """A rod's top face (on its axis) and the upper part of one side face (half a width off it,
    towards the camera), as a camera above and to one side of it sees them."""
    a = np.asarray(axis, float) / np.linalg.norm(axis)
    n = np.cross([0.0, 1.0, 0.0], a)
    n /= np.linalg.norm(n)                    # the face's normal, towards +x
    u = np.cross(a, n)
    top_c = length * a
    s = rng.uniform(-width / 2, width / 2, (400, 2))
    top = top_c + s[:, :1] * n + s[:, 1:] * u
    t = rng.uniform(seen_from * length, 0.97 * length, 200)
    side = t[:, None] * a + n * width / 2 + rng.uniform(-width / 2, width / 2, (200, 1)) * u
    pts = np.concatenate([top, side]) + rng.normal(0.0, noise, (600, 3))
    return pts, np.zeros(len(pts), int), top_c[2]


def test_a_standing_rods_lean_comes_from_its_side_faces_not_the_whole_column():
    from mde_perception.overhead import side_face_axis
    rng = np.random.default_rng(3)
    for tilt in (90.0, 80.0, 70.0):
        t = np.radians(tilt)
        true = np.array([np.cos(t), 0.0, np.sin(t)])
        pts, views, z_top = _standing_rod_points(true, rng)
        # the whole column's principal direction leans towards the face the camera sees
        c = pts - pts.mean(axis=0)
        pca = np.linalg.svd(c, full_matrices=False)[2][0]
        pca_err = np.degrees(np.arccos(min(1.0, abs(float(pca @ true)))))
        got = side_face_axis(pts, views, z_top - 0.006, 0.2)
        assert got is not None
        axis, sigma = got
        err = np.degrees(np.arccos(min(1.0, float(axis @ true))))
        assert err < 1.0 and pca_err > 3.0, (tilt, err, pca_err)
        assert 0.0 < sigma < np.radians(2.0)      # the face's own width scatters its points across the slope
    # too little of a side face seen: no estimate
    pts, views, z_top = _standing_rod_points([0.0, 0.0, 1.0], rng, seen_from=0.9)
    assert side_face_axis(pts, views, z_top - 0.006, 0.2) is None


def test_a_few_stray_points_far_down_do_not_tilt_a_standing_rod():
    """Mixed depths of the top face's edge, seen from nearly above, lie far down the view ray and
    off the rod: a least-squares slope follows them for their leverage (an upright rod on a
    development scene was placed 39 mm off so); the side-face fit keeps the upright line."""
    from mde_perception.overhead import side_face_axis
    rng = np.random.default_rng(5)
    pts, views, z_top = _standing_rod_points([0.0, 0.0, 1.0], rng, seen_from=0.55)
    stray = np.column_stack([np.full(12, 0.004), np.full(12, -0.039), np.linspace(0.025, 0.14, 12)])
    pts = np.concatenate([pts, stray])
    views = np.zeros(len(pts), int)
    side = pts[pts[:, 2] < z_top - 0.006]
    zc = side[:, 2] - side[:, 2].mean()
    ls = (zc @ (side[:, :2] - side[:, :2].mean(axis=0))) / (zc @ zc)
    assert np.degrees(np.arctan(np.linalg.norm(ls))) > 5.0          # what least squares would lean
    axis, sigma = side_face_axis(pts, views, z_top - 0.006, 0.2)
    # within the slope's own noise (the face's width scatters its points across it)
    assert np.arccos(min(1.0, float(axis[2]))) < max(np.radians(1.0), 3.0 * sigma)
