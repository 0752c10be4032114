"""Pose of a square bar from its back-projected surface points.

Why 3D and not the image: a rod's mask in the image is distorted by perspective (the near end
looks wider, the side faces show on one side only), so a rectangle or PCA fitted to pixels is
biased by up to centimetres on a tilted camera. Every back-projected surface point lies inside
the rod's true cuboid, whatever the viewpoint, so in the world frame:
  - the axis is the principal direction of the points (PCA, on the table plane for yaw),
  - the centre is the midpoint of the points' extent along the axis (and across it): the visible
    faces are unevenly sampled, so a mean would be pulled towards the side the camera sees,
  - the height comes from the top face, which every overhead view sees.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from mde_models.world import quat_from_matrix, wrap_half_turn


@dataclass
class RodFit:
    position: np.ndarray       # centre of the rod (3,)
    axis: np.ndarray           # unit axis (3,), pointing to yaw in [-pi/2, pi/2)
    yaw: float
    pitch: float               # axis elevation above the table plane (rad, signed along `axis`)
    length: float              # measured extent along the axis
    width: float               # measured extent across the axis, on the table plane
    ends: tuple[np.ndarray, np.ndarray]   # the two measured end points on the axis (low, high)
    n_points: int
    spread: float = 0.0        # rms distance of the points from the axis line across it
    notes: list[str] = field(default_factory=list)

    @property
    def quaternion(self) -> np.ndarray:
        return axis_quaternion(self.axis)


def axis_quaternion(axis: np.ndarray) -> np.ndarray:
    """Orientation whose x axis is `axis` and whose y axis stays horizontal (no roll)."""
    x = np.asarray(axis, float) / np.linalg.norm(axis)
    y = np.cross([0.0, 0.0, 1.0], x)
    if np.linalg.norm(y) < 1e-9:           # standing upright: any horizontal y will do
        y = np.array([0.0, 1.0, 0.0])
    y /= np.linalg.norm(y)
    z = np.cross(x, y)
    return quat_from_matrix(np.stack([x, y, z], axis=1))


def fit_rod(points: np.ndarray, size: np.ndarray) -> RodFit | None:
    """Fit a rod of known cross-section to surface points (N, 3). None if too few points."""
    pts = points[np.all(np.isfinite(points), axis=1)]
    if len(pts) < 10:
        return None
    height = float(size[2])

    # Yaw: PCA of the points on the table plane. A rod seen from above is long and thin, so the
    # first principal direction is its axis; side faces only add points inside the footprint.
    c0 = pts[:, :2].mean(axis=0)
    xy = pts[:, :2] - c0
    _, _, vt = np.linalg.svd(xy, full_matrices=False)
    u2 = vt[0]
    yaw = wrap_half_turn(math.atan2(u2[1], u2[0]))
    u2 = np.array([math.cos(yaw), math.sin(yaw)])
    n2 = np.array([-u2[1], u2[0]])
    s = xy @ u2
    t = xy @ n2
    z = pts[:, 2]

    # Top face: the highest points along the rod, binned so that a visible end face or side face
    # (lower points) does not tilt the line. Its slope is the pitch.
    a, b = _top_line(s, z)
    pitch = math.atan(b)
    cp, sp = math.cos(pitch), math.sin(pitch)

    # Drop points at or below the rod's bottom: pixels of the support seen through the anti-
    # aliased silhouette would otherwise stretch the extent outward along their rays.
    bottom = a + b * s - height / cp
    keep = z > bottom + 0.15 * height
    if keep.sum() >= 10:
        s, t, z = s[keep], t[keep], z[keep]

    # Extent along the 3D axis (through the top line) and across it; midpoints give the centre.
    sigma = s * cp + (z - a) * sp
    lo, hi = _robust_extent(sigma)
    t_lo, t_hi = _robust_extent(t)
    mid = 0.5 * (lo + hi)
    s_c = mid * cp + (height / 2.0) * sp       # the top line point at `mid`, moved down by h/2
    z_c = a + mid * sp - (height / 2.0) * cp   # along the body's z axis (-sin p, cos p)
    t_c = 0.5 * (t_lo + t_hi)
    centre_xy = c0 + u2 * s_c + n2 * t_c
    axis = np.array([u2[0] * cp, u2[1] * cp, sp])

    def at(sig: float) -> np.ndarray:
        return np.array([*(c0 + u2 * (sig * cp + height / 2.0 * sp) + n2 * t_c), a + sig * sp - height / 2.0 * cp])

    spread = float(np.sqrt(np.mean((t - t_c) ** 2)))
    return RodFit(np.array([centre_xy[0], centre_xy[1], z_c]), axis, yaw, pitch, hi - lo, t_hi - t_lo,
                  (at(lo), at(hi)), int(len(s)), spread)


def _top_line(s: np.ndarray, z: np.ndarray, bins: int = 10) -> tuple[float, float]:
    """Line z = a + b s through the upper envelope of the points (least squares over bins)."""
    edges = np.linspace(s.min(), s.max() + 1e-9, bins + 1)
    idx = np.clip(np.digitize(s, edges) - 1, 0, bins - 1)
    xs, zs = [], []
    for k in range(bins):
        sel = idx == k
        if sel.sum() >= 3:
            xs.append(float(np.median(s[sel])))
            zs.append(float(np.percentile(z[sel], 90)))
    if len(xs) < 3:
        return float(np.percentile(z, 90)), 0.0
    b, a = np.polyfit(xs, zs, 1)
    return float(a), float(b)


def _robust_extent(x: np.ndarray, trim: int = 2) -> tuple[float, float]:
    """Min and max, ignoring the `trim` most extreme points at each end (isolated stray pixels);
    on a rod the ends hold many pixels, so this costs well under a pixel."""
    if len(x) <= 4 * trim + 4:
        return float(x.min()), float(x.max())
    part = np.partition(x, (trim, len(x) - 1 - trim))
    return float(part[trim]), float(part[len(x) - 1 - trim])
