"""mde_core.geometry: the array forms give the one-pose forms' numbers (the one-pose forms are the
source; the vectorised models and the MDE features use the array forms), on seeded poses, off-unit
quaternions among them."""
import math

import numpy as np
import pytest

from mde_core import geometry as G

N = 500


@pytest.fixture(scope='module')
def poses():
    rng = np.random.default_rng(4)
    q = rng.normal(size=(N, 4))
    q[: N // 2] /= np.linalg.norm(q[: N // 2], axis=1, keepdims=True)   # half unit, half not
    return rng.normal(size=(N, 3)), q, rng.normal(size=(N, 3)), rng.normal(size=(N, 4)), rng.uniform(-7.0, 7.0, N)


def close(batch, singles):
    np.testing.assert_allclose(batch, np.array(singles), rtol=0, atol=1e-12)


def test_rotations_axes_yaws_and_products(poses):
    _, q, _, q2, yaw = poses
    close(G.quats_to_matrices(q), [G.quat_to_matrix(x) for x in q])
    close(G.axes_of(q), [G.axis_of(x) for x in q])
    close(G.yaws_of(q), [G.yaw_of(x) for x in q])
    close(G.quats_from_yaw(yaw), [G.quat_from_yaw(y) for y in yaw])
    close(G.quat_products(q, q2), [G.quat_multiply(a, b) for a, b in zip(q, q2)])
    close(G.norms(q), np.linalg.norm(q, axis=1))


def test_relative_and_composed_poses_and_rod_offsets(poses):
    p, q, p2, q2, _ = poses
    for batch, one in ((G.relative_poses, G.relative_pose), (G.compose_poses, G.compose_pose)):
        pos, quat = batch(p, q, p2, q2)
        singles = [one(*args) for args in zip(p, q, p2, q2)]
        close(pos, [s[0] for s in singles])
        close(quat, [s[1] for s in singles])
    level = q.copy()
    level[:5] = G.quat_multiply([math.cos(math.pi / 4), 0.0, math.sin(math.pi / 4), 0.0], [1.0, 0.0, 0.0, 0.0])   # axis vertical
    for planar in (False, True):
        along, lateral = G.rod_offsets(p, level, p2, planar=planar)
        singles = [G.rod_offset(*args, planar=planar) for args in zip(p, level, p2)]
        close(along, [s[0] for s in singles])
        close(lateral, [s[1] for s in singles])


def test_wrap_half_turn_serves_floats_and_arrays_alike(poses):
    yaw = poses[4]
    wrapped = G.wrap_half_turn(yaw)
    assert np.array_equal(wrapped, [G.wrap_half_turn(float(y)) for y in yaw])
    assert np.all((-math.pi / 2 <= wrapped) & (wrapped < math.pi / 2))
    assert isinstance(G.wrap_half_turn(3.0), float)


def test_slerp_goes_the_short_way_from_end_to_end():
    q0, q1 = G.quat_from_yaw(0.0), G.quat_from_yaw(1.0)
    np.testing.assert_allclose(G.slerp(q0, q1, 0.0), q0, atol=1e-15)
    np.testing.assert_allclose(G.slerp(q0, q1, 1.0), q1, atol=1e-15)
    np.testing.assert_allclose(G.slerp(q0, -q1, 0.25), G.quat_from_yaw(0.25), atol=1e-15)   # -q1: the same turn
    np.testing.assert_allclose(G.slerp(q0, G.quat_from_yaw(1e-3), 0.5), G.quat_from_yaw(5e-4), atol=1e-12)   # linear, close ends
