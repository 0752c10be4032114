"""Arm kinematics and the low-level controllers the skills are made of.

- PandaKinematics: forward kinematics and damped-least-squares IK of the grasp site on a scratch
  MjData (kinematics only, so it never disturbs the simulated world).
- CartesianTrajectory: a straight line with a minimum-jerk time law, orientation by slerp.
The emulator sends the IK's joint reference to the arm's position servos with velocity
feed-forward that cancels the lag the joints' viscous damping would cause (servo force kp (u - q)
equals damping * qdot in steady motion, so u = q_ref + damping / kp * qdot_ref tracks without lag).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

try:
    # numpy.linalg.svd's own kernel (LAPACK gesdd), called without the wrapper's checks: the IK
    # runs it 500 times a simulated second, and the wrapper is 40 % of its cost. The same numbers
    # bit for bit (tests/panda_emulation/test_emulator.py); any numpy without it takes the wrapper.
    from numpy.linalg import _umath_linalg

    def _svd(a: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        u, sv, vt = _umath_linalg.svd_s(a, signature='d->ddd')
        if not np.isfinite(sv[0]):
            return np.linalg.svd(a, full_matrices=False)   # raises LinAlgError as numpy would
        return u, sv, vt
except (ImportError, AttributeError):  # pragma: no cover - another numpy
    def _svd(a: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return np.linalg.svd(a, full_matrices=False)


def _norm(v: np.ndarray) -> float:
    """np.linalg.norm of a vector (it is sqrt(v . v)), without the wrapper."""
    return math.sqrt(v.dot(v))


def quat_error(q_des: np.ndarray, q_cur: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
    """Rotation vector (world frame) that turns q_cur into q_des (into `out`, 3 floats, if given)."""
    conj = np.array([q_cur[0], -q_cur[1], -q_cur[2], -q_cur[3]])
    e = np.zeros(4)
    mujoco.mju_mulQuat(e, q_des, conj)
    if e[0] < 0:
        e = -e
    v = np.zeros(3) if out is None else out
    mujoco.mju_quat2Vel(v, e, 1.0)
    return v


class _Slerp:
    """mde_core.geometry.slerp(q0, q1, s) for fixed ends: what does not depend on s worked out once, the same numbers."""

    def __init__(self, q0: np.ndarray, q1: np.ndarray) -> None:
        d = float(np.dot(q0, q1))
        if d < 0:
            q1, d = -q1, -d
        self.q0, self.q1, self.dq = q0, q1, q1 - q0
        self.linear = d > 0.9995
        self.th = math.acos(min(1.0, d))
        self.sin_th = math.sin(self.th)

    def __call__(self, s: float) -> np.ndarray:
        if self.linear:
            q = self.q0 + s * self.dq
            return q / _norm(q)
        return (math.sin((1 - s) * self.th) * self.q0 + math.sin(s * self.th) * self.q1) / self.sin_th


def min_jerk(s: float) -> float:
    s = min(1.0, max(0.0, s))
    return s * s * s * (10 - 15 * s + 6 * s * s)


class PandaKinematics:
    def __init__(self, model: mujoco.MjModel, site: str, joints: list[str]):
        self.m = model
        self.d = mujoco.MjData(model)
        self.site = model.site(site).id
        self.qadr = np.array([model.joint(j).qposadr[0] for j in joints])
        self.dadr = np.array([model.joint(j).dofadr[0] for j in joints])
        self.lo = np.array([model.joint(j).range[0] for j in joints])
        self.hi = np.array([model.joint(j).range[1] for j in joints])
        # the grasp site's Jacobian, translation rows over rotation rows, filled in place
        self._jac = np.zeros((6, model.nv))
        self._jp, self._jr = self._jac[:3], self._jac[3:]
        self._e = np.zeros(6)
        self._quat = np.zeros(4)
        self._lo_in, self._hi_in = self.lo + 1e-3, self.hi - 1e-3

    def _update(self, q: np.ndarray) -> None:
        self.d.qpos[self.qadr] = q
        mujoco.mj_kinematics(self.m, self.d)
        mujoco.mj_comPos(self.m, self.d)

    def fk(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        self._update(q)
        quat = np.zeros(4)
        mujoco.mju_mat2Quat(quat, self.d.site_xmat[self.site])
        return self.d.site_xpos[self.site].copy(), quat

    def ik_step(self, q: np.ndarray, pos: np.ndarray, quat: np.ndarray, *, q_rest: np.ndarray,
                damping: float = 0.03, null_gain: float = 0.05, max_step: float = 0.02) -> tuple[np.ndarray, float, float]:
        """One damped-least-squares step towards the pose; returns (q, position error, angle error)
        measured before the step."""
        self._update(q)
        d, e = self.d, self._e
        mujoco.mju_mat2Quat(self._quat, d.site_xmat[self.site])
        np.subtract(pos, d.site_xpos[self.site], out=e[:3])
        quat_error(quat, self._quat, out=e[3:])
        mujoco.mj_jacSite(self.m, d, self._jp, self._jr, self.site)
        J = self._jac[:, self.dadr]
        # One SVD J = U S V^T gives both terms (a third of the cost of a solve and a pinv; the
        # same numbers to 1e-14): the damped least-squares step J^T (J J^T + lambda^2 I)^-1 e =
        # V diag(s / (s^2 + lambda^2)) U^T e, and the null-space pull towards the rest posture,
        # which keeps the elbow up and the wrist away from limits, through the exact projector
        # I - pinv(J) J = I - V_r V_r^T (V_r: the directions with s > 1e-4 s_max, pinv's rcond).
        # Not the damped projector: it leaks the posture pull into the task and leaves a steady
        # pose error.
        u, sv, vt = _svd(J)
        dq = vt.T @ ((sv / (sv * sv + damping * damping)) * (u.T @ e))
        g = null_gain * (q_rest - q)
        vr = vt[sv > 1e-4 * sv[0]]
        dq += g - vr.T @ (vr @ g)
        n = float(np.abs(dq).max())
        if n > max_step:
            dq *= max_step / n
        # np.clip's bounds for finite numbers, without its wrapper
        q_new = np.minimum(np.maximum(q + dq, self._lo_in), self._hi_in)
        return q_new, _norm(e[:3]), _norm(e[3:])

    def solve(self, q0: np.ndarray, pos: np.ndarray, quat: np.ndarray, *, q_rest: np.ndarray | None = None,
              iters: int = 500, tol: float = 1e-5) -> tuple[np.ndarray, bool]:
        q = np.array(q0, dtype=float)
        rest = q.copy() if q_rest is None else q_rest
        for _ in range(iters):
            q, ep, er = self.ik_step(q, pos, quat, q_rest=rest, max_step=0.1)
            if ep < tol and er < 10 * tol:
                return q, True
        return q, False


@dataclass
class CartesianTrajectory:
    p0: np.ndarray
    q0: np.ndarray
    p1: np.ndarray
    q1: np.ndarray
    duration: float

    @classmethod
    def plan(cls, p0, q0, p1, q1, *, speed: float, angular_speed: float, min_duration: float = 0.2) -> CartesianTrajectory:
        dist = float(np.linalg.norm(np.asarray(p1) - np.asarray(p0)))
        ang = float(np.linalg.norm(quat_error(np.asarray(q1), np.asarray(q0))))
        # min-jerk peaks at 1.875x the mean speed: size the duration so the peak stays at `speed`.
        t = max(1.875 * dist / speed, 1.875 * ang / angular_speed, min_duration)
        return cls(np.asarray(p0, float), np.asarray(q0, float), np.asarray(p1, float), np.asarray(q1, float), t)

    def __post_init__(self) -> None:
        self.p0, self.q0 = np.asarray(self.p0, float), np.asarray(self.q0, float)
        self.p1, self.q1 = np.asarray(self.p1, float), np.asarray(self.q1, float)
        self._dp = self.p1 - self.p0
        self._slerp = _Slerp(self.q0, self.q1)

    def at(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        s = min_jerk(t / self.duration)
        return self.p0 + s * self._dp, self._slerp(s)
