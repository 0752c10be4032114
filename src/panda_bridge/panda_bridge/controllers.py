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
from mde_core.world import gripper_down_quat as down_quat  # noqa: F401  (re-exported)


def quat_error(q_des: np.ndarray, q_cur: np.ndarray) -> np.ndarray:
    """Rotation vector (world frame) that turns q_cur into q_des."""
    conj = np.array([q_cur[0], -q_cur[1], -q_cur[2], -q_cur[3]])
    e = np.zeros(4)
    mujoco.mju_mulQuat(e, q_des, conj)
    if e[0] < 0:
        e = -e
    v = np.zeros(3)
    mujoco.mju_quat2Vel(v, e, 1.0)
    return v


def slerp(q0: np.ndarray, q1: np.ndarray, s: float) -> np.ndarray:
    d = float(np.dot(q0, q1))
    if d < 0:
        q1, d = -q1, -d
    if d > 0.9995:
        q = q0 + s * (q1 - q0)
        return q / np.linalg.norm(q)
    th = math.acos(min(1.0, d))
    return (math.sin((1 - s) * th) * q0 + math.sin(s * th) * q1) / math.sin(th)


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
        self._jp = np.zeros((3, model.nv))
        self._jr = np.zeros((3, model.nv))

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
        p, qc = self.fk(q)
        e = np.concatenate([pos - p, quat_error(quat, qc)])
        mujoco.mj_jacSite(self.m, self.d, self._jp, self._jr, self.site)
        J = np.vstack([self._jp[:, self.dadr], self._jr[:, self.dadr]])
        # One SVD J = U S V^T gives both terms (a third of the cost of a solve and a pinv; the
        # same numbers to 1e-14): the damped least-squares step J^T (J J^T + lambda^2 I)^-1 e =
        # V diag(s / (s^2 + lambda^2)) U^T e, and the null-space pull towards the rest posture,
        # which keeps the elbow up and the wrist away from limits, through the exact projector
        # I - pinv(J) J = I - V_r V_r^T (V_r: the directions with s > 1e-4 s_max, pinv's rcond).
        # Not the damped projector: it leaks the posture pull into the task and leaves a steady
        # pose error.
        u, sv, vt = np.linalg.svd(J, full_matrices=False)
        dq = vt.T @ ((sv / (sv * sv + damping * damping)) * (u.T @ e))
        g = null_gain * (q_rest - q)
        vr = vt[sv > 1e-4 * sv[0]]
        dq += g - vr.T @ (vr @ g)
        n = float(np.max(np.abs(dq)))
        if n > max_step:
            dq *= max_step / n
        q_new = np.clip(q + dq, self.lo + 1e-3, self.hi - 1e-3)
        return q_new, float(np.linalg.norm(e[:3])), float(np.linalg.norm(e[3:]))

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

    def at(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        s = min_jerk(t / self.duration)
        return self.p0 + s * (self.p1 - self.p0), slerp(self.q0, self.q1, s)
