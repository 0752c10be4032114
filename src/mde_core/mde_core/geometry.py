"""Quaternions, poses and angles: the one home of the formulas every package uses.

Plain Python (numpy only). Quaternions are (w, x, y, z), as MuJoCo stores them; angles in
radians; a yaw is the heading of a body's x axis in the table plane (frame `world`, z up).

Each helper comes in the form its callers need, side by side:

- one pose (floats, (3,) and (4,) arrays): `quat_from_yaw`, `gripper_down_quat`, `quat_to_matrix`,
  `quat_from_matrix`, `quat_multiply`, `relative_pose`, `compose_pose`, `yaw_of`, `axis_of`,
  `pitch_of_axis`, `rod_offset`, `slerp`. The world state, the skills, the emulator, perception
  and the scalar models use these, often in inner loops.
- arrays of poses, the quaternion or point on the last axis: the plural names `quats_from_yaw`,
  `quats_to_matrices`, `quat_products`, `relative_poses`, `compose_poses`, `yaws_of`, `axes_of`,
  `rod_offsets`, `norms`. The vectorised models and the MDE features use these.
- `wrap_half_turn` serves both (Python's % and numpy's take the divisor's sign alike).

Two forms rather than one because an array form costs 2 to 3 times the one-pose form on a single
pose (quat_to_matrix 18 us against 7 us, 2 cores). The array forms compute the same expressions
element by element; they agree with the one-pose forms to 1e-12 (tests/mde_models/test_geometry.py;
to the bit but where a matrix product sums in another order).
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from typing import overload

import numpy as np
from numpy.typing import ArrayLike

# --- one pose -----------------------------------------------------------------------------------


def quat_from_yaw(yaw: float) -> np.ndarray:
    return np.array([math.cos(yaw / 2.0), 0.0, 0.0, math.sin(yaw / 2.0)])


def gripper_down_quat(yaw: float) -> np.ndarray:
    """The grasp frame pointing straight down (its z = world -z) with its x axis at heading
    `yaw`, fingers closing along its y: Rz(yaw) * Rx(pi). The emulated and the real Panda report
    ee poses in this form."""
    return np.array([0.0, math.cos(yaw / 2.0), math.sin(yaw / 2.0), 0.0])


def quat_to_matrix(q: ArrayLike) -> np.ndarray:
    w, x, y, z = np.asarray(q, dtype=float) / max(np.linalg.norm(q), 1e-12)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def quat_from_matrix(r: np.ndarray) -> np.ndarray:
    r = np.asarray(r, dtype=float)
    t = np.trace(r)
    if t > 0:
        s = 2.0 * math.sqrt(t + 1.0)
        q: list[float] = [0.25 * s, (r[2, 1] - r[1, 2]) / s, (r[0, 2] - r[2, 0]) / s, (r[1, 0] - r[0, 1]) / s]
    else:
        i = int(np.argmax(np.diag(r)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * math.sqrt(max(1.0 + r[i, i] - r[j, j] - r[k, k], 1e-12))
        q = [0.0, 0.0, 0.0, 0.0]
        q[0] = (r[k, j] - r[j, k]) / s
        q[1 + i] = 0.25 * s
        q[1 + j] = (r[j, i] + r[i, j]) / s
        q[1 + k] = (r[k, i] + r[i, k]) / s
    out = np.array(q)
    return out if out[0] >= 0 else -out


def quat_multiply(a: Sequence[float] | np.ndarray, b: Sequence[float] | np.ndarray) -> np.ndarray:
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return np.array([
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    ])


def relative_pose(frame_pos: np.ndarray, frame_quat: np.ndarray, pos: np.ndarray, quat: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Pose (pos, quat) expressed in the frame (frame_pos, frame_quat)."""
    r = quat_to_matrix(frame_quat)
    inv = np.array([frame_quat[0], -frame_quat[1], -frame_quat[2], -frame_quat[3]]) / np.dot(frame_quat, frame_quat)
    return r.T @ (pos - frame_pos), quat_multiply(inv, quat)


def compose_pose(frame_pos: np.ndarray, frame_quat: np.ndarray, rel_pos: np.ndarray, rel_quat: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """World pose of a pose given relative to the frame."""
    q = quat_multiply(frame_quat, rel_quat)
    return frame_pos + quat_to_matrix(frame_quat) @ rel_pos, q / np.linalg.norm(q)


def yaw_of(q: ArrayLike) -> float:
    """Heading of the body's x axis projected onto the table plane."""
    r = quat_to_matrix(q)
    return math.atan2(r[1, 0], r[0, 0])


def axis_of(q: ArrayLike) -> np.ndarray:
    """The body's x axis in the world frame (a rod's axis)."""
    return quat_to_matrix(q)[:, 0]


def pitch_of_axis(q: ArrayLike) -> float:
    """Angle between the body's x axis and the table plane (0: level)."""
    a = axis_of(q)
    return math.asin(min(1.0, abs(float(a[2]))))


def rod_offset(position: ArrayLike, quaternion: ArrayLike, point: ArrayLike, *,
               planar: bool = False) -> tuple[float, float]:
    """Where a point lies relative to a rod's axis: (along, lateral), the signed distance along the
    axis from the rod's centre and the distance from the axis; in the table plane when `planar`."""
    axis = axis_of(quaternion)
    rel = np.asarray(point, dtype=float)[:3] - np.asarray(position, dtype=float)[:3]
    if planar:
        axis, rel = axis[:2], rel[:2]
        n = float(np.linalg.norm(axis))
        axis = axis / n if n > 1e-9 else np.array([1.0, 0.0])
    along = float(np.dot(rel, axis))
    return along, float(np.linalg.norm(rel - along * axis))


def slerp(q0: ArrayLike, q1: ArrayLike, s: float) -> np.ndarray:
    """The unit quaternion between unit quaternions q0 (s = 0) and q1 (s = 1), the short way
    round; linear (and renormalised) where they are within about 1.8 degrees. The ends are taken as
    given: normalise them first where they may be off unit length."""
    q0, q1 = np.asarray(q0, dtype=float), np.asarray(q1, dtype=float)
    d = float(np.dot(q0, q1))
    if d < 0:
        q1, d = -q1, -d
    if d > 0.9995:
        q = q0 + s * (q1 - q0)
        return q / np.linalg.norm(q)
    th = math.acos(min(1.0, d))
    return (math.sin((1 - s) * th) * q0 + math.sin(s * th) * q1) / math.sin(th)


# --- both -------------------------------------------------------------------------------------

@overload
def wrap_half_turn(angle: float) -> float: ...
@overload
def wrap_half_turn(angle: np.ndarray) -> np.ndarray: ...
def wrap_half_turn(angle):
    """Wrap to [-pi/2, pi/2): a rod and a parallel gripper look the same after half a turn."""
    return (angle + math.pi / 2.0) % math.pi - math.pi / 2.0


# --- arrays of poses (..., 4) and points (..., 3) ----------------------------------------------

def norms(v: np.ndarray) -> np.ndarray:
    """Euclidean norms over the last axis."""
    return np.sqrt(np.add.reduce(v * v, axis=-1))


def _normalised(q: np.ndarray) -> np.ndarray:
    return q / np.maximum(norms(q), 1e-12)[..., None]


def quats_to_matrices(q: np.ndarray) -> np.ndarray:
    """quat_to_matrix over (..., 4) -> (..., 3, 3)."""
    q = _normalised(q)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    r = np.empty(q.shape[:-1] + (3, 3))
    r[..., 0, 0] = 1 - 2 * (y * y + z * z)
    r[..., 0, 1] = 2 * (x * y - z * w)
    r[..., 0, 2] = 2 * (x * z + y * w)
    r[..., 1, 0] = 2 * (x * y + z * w)
    r[..., 1, 1] = 1 - 2 * (x * x + z * z)
    r[..., 1, 2] = 2 * (y * z - x * w)
    r[..., 2, 0] = 2 * (x * z - y * w)
    r[..., 2, 1] = 2 * (y * z + x * w)
    r[..., 2, 2] = 1 - 2 * (x * x + y * y)
    return r


def axes_of(q: np.ndarray) -> np.ndarray:
    """axis_of: the bodies' x axes, (..., 3) (the first column of quats_to_matrices, alone)."""
    q = _normalised(q)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    a = np.empty(q.shape[:-1] + (3,))
    a[..., 0] = 1 - 2 * (y * y + z * z)
    a[..., 1] = 2 * (x * y + z * w)
    a[..., 2] = 2 * (x * z - y * w)
    return a


def yaws_of(q: np.ndarray) -> np.ndarray:
    """yaw_of over (..., 4) -> (...)."""
    q = _normalised(q)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    return np.arctan2(2 * (x * y + z * w), 1 - 2 * (y * y + z * z))


def quats_from_yaw(yaw: ArrayLike) -> np.ndarray:
    """quat_from_yaw over (...) -> (..., 4)."""
    yaw = np.asarray(yaw, dtype=float)
    q = np.zeros(yaw.shape + (4,))
    q[..., 0] = np.cos(yaw / 2.0)
    q[..., 3] = np.sin(yaw / 2.0)
    return q


def quat_products(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """quat_multiply over (..., 4) arrays (broadcast)."""
    aw, ax, ay, az = a[..., 0], a[..., 1], a[..., 2], a[..., 3]
    bw, bx, by, bz = b[..., 0], b[..., 1], b[..., 2], b[..., 3]
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    out[..., 0] = aw * bw - ax * bx - ay * by - az * bz
    out[..., 1] = aw * bx + ax * bw + ay * bz - az * by
    out[..., 2] = aw * by - ax * bz + ay * bw + az * bx
    out[..., 3] = aw * bz + ax * by - ay * bx + az * bw
    return out


_CONJ = np.array([1.0, -1.0, -1.0, -1.0])


def relative_poses(frame_pos: np.ndarray, frame_quat: np.ndarray, pos: np.ndarray, quat: np.ndarray
                   ) -> tuple[np.ndarray, np.ndarray]:
    """relative_pose over (N, 3) positions and (N, 4) quaternions."""
    r = quats_to_matrices(frame_quat)
    inv = frame_quat * _CONJ / np.add.reduce(frame_quat * frame_quat, axis=-1)[..., None]
    return np.einsum('nji,nj->ni', r, pos - frame_pos), quat_products(inv, quat)


def compose_poses(frame_pos: np.ndarray, frame_quat: np.ndarray, rel_pos: np.ndarray, rel_quat: np.ndarray
                  ) -> tuple[np.ndarray, np.ndarray]:
    """compose_pose over (N, 3) positions and (N, 4) quaternions."""
    q = quat_products(frame_quat, rel_quat)
    return frame_pos + np.einsum('nij,nj->ni', quats_to_matrices(frame_quat), rel_pos), q / norms(q)[..., None]


def rod_offsets(position: np.ndarray, quaternion: np.ndarray, point: np.ndarray, *, planar: bool = False
                ) -> tuple[np.ndarray, np.ndarray]:
    """rod_offset: (along, lateral) of points relative to rod axes, each (N,)."""
    axis = axes_of(quaternion)
    rel = point[..., :3] - position[..., :3]
    if planar:
        axis, rel = axis[..., :2], rel[..., :2]
        n = norms(axis)
        flat = n <= 1e-9
        axis = axis / np.where(flat, 1.0, n)[..., None]
        if flat.any():
            axis[flat] = (1.0, 0.0)
    along = np.add.reduce(rel * axis, axis=-1)
    return along, norms(rel - along[..., None] * axis)
