"""Rods that end standing or steeply tilted after real drops (end grasps into the box, collected by
bench/standing_scenes.py from the perception_development seeds: tests/mde_perception/data/
standing_scenes.json), perceived through both cameras with the D435 model and the calibration's
camera poses, scored against the true poses beside each scene. And a flying pixel or two above a
standing rod's top face does not lift it (the top face's height is the highest level enough points
support)."""
from __future__ import annotations

import json
import pathlib

import numpy as np
import pytest

DATA = pathlib.Path(__file__).parent / 'data' / 'standing_scenes.json'


@pytest.fixture(scope='module')
def perceived():
    pytest.importorskip('mujoco')
    import importlib.util
    path = pathlib.Path(__file__).resolve().parents[2] / 'bench' / 'bench_standing.py'
    spec = importlib.util.spec_from_file_location('bench_standing', path)
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    scenes = json.loads(DATA.read_text())['scenes']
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
