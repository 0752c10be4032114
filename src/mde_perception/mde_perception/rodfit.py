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
from mde_core.geometry import quat_from_matrix, wrap_half_turn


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
    points: np.ndarray | None = field(default=None, repr=False)   # the points fitted (outliers dropped)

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


def fit_rod(points: np.ndarray, size: np.ndarray, *, above_tol: float = 0.004) -> RodFit | None:
    """Fit a rod of known cross-section to surface points (N, 3). None if too few points.

    Outliers are dropped in two steps before the fit. Points well above the rod: anti-aliased
    edge pixels next to an occluder carry the rod's colour but the occluder's depth, and
    back-project centimetres away; the bin medians of the heights lie on the rod (top or side
    faces) whatever such a minority does, so nothing more than a rod height above them is the rod.
    Then, against the top face (the upper envelope): points more than `above_tol` above it, and
    points at or below the rod's bottom (the support seen through the silhouette edge).
    """
    pts = points[np.all(np.isfinite(points), axis=1)]
    if len(pts) < 10:
        return None
    near = near_line(pts, float(math.hypot(size[1], size[2])))
    if near.sum() >= 10:
        pts = pts[near]
    height = float(size[2])
    _, _, _, s, _, z = _frame_2d(pts)
    a, b = _top_line(s, z, 0.5)
    keep = z <= a + b * s + (height + above_tol) / math.cos(math.atan(b))
    if keep.sum() >= 10:
        pts = pts[keep]
    _, _, _, s, _, z = _frame_2d(pts)
    a, b = _top_line(s, z, 0.9)
    cp = math.cos(math.atan(b))
    line = a + b * s
    keep = (z <= line + above_tol / cp) & (z > line - height / cp + 0.15 * height)
    if keep.sum() >= 10:
        pts = pts[keep]
    return _fit(pts, height, float(size[1]))


def near_line(pts: np.ndarray, diagonal: float, *, margin: float = 0.005, tries: int = 48) -> np.ndarray:
    """The points near the bar's axis line: a line through two of the points (seeded random
    pairs; the one with the most points within `diagonal` of it), refined as the principal axis of
    those points, and every point within `diagonal + margin` of that. A bar's own points all lie
    within half its cross-section's diagonal of its axis, so this keeps all of them (and a touching
    neighbour of its colour, which the width check reports); what it drops is stray: a real depth
    camera's flying pixels left by the pixel filter, a speck of the colour elsewhere."""
    n = len(pts)
    if n < 20:
        return np.ones(n, bool)
    rng = np.random.default_rng(n)
    i, j = rng.integers(0, n, tries), rng.integers(0, n, tries)
    d = pts[j] - pts[i]
    norm = np.linalg.norm(d, axis=1)
    use = norm > 2.0 * diagonal
    if not use.any():
        return np.ones(n, bool)
    starts, dirs = pts[i[use]], d[use] / norm[use, None]
    best, score = None, -1
    for a, u in zip(starts, dirs):
        rel = pts - a
        dist = np.linalg.norm(rel - (rel @ u)[:, None] * u, axis=1)
        inside = dist <= diagonal
        k = int(inside.sum())
        if k > score:
            best, score = inside, k
    sel = pts[best]
    c = sel.mean(axis=0)
    _, _, vt = np.linalg.svd(sel - c, full_matrices=False)
    rel = pts - c
    dist = np.linalg.norm(rel - (rel @ vt[0])[:, None] * vt[0], axis=1)
    return dist <= diagonal + margin


def _frame_2d(pts: np.ndarray):
    """Yaw by PCA of the points on the table plane, and the points in that frame: centroid c0,
    axis u2 and normal n2, coordinates s (along), t (across), z."""
    c0 = pts[:, :2].mean(axis=0)
    xy = pts[:, :2] - c0
    _, _, vt = np.linalg.svd(xy, full_matrices=False)
    yaw = wrap_half_turn(math.atan2(vt[0][1], vt[0][0]))
    u2 = np.array([math.cos(yaw), math.sin(yaw)])
    n2 = np.array([-u2[1], u2[0]])
    return c0, yaw, (u2, n2), xy @ u2, xy @ n2, pts[:, 2]


def _fit(pts: np.ndarray, height: float, width: float) -> RodFit:
    # Yaw: a rod seen from above is long and thin, so the first principal direction of its points
    # on the table plane is its axis; side faces only add points inside the footprint.
    c0, yaw, (u2, n2), s, t, z = _frame_2d(pts)
    # Where an occluder leaves only a sliver along one edge, those points pull the principal
    # direction sideways; the centre lines of the cross-sections seen whole do not.
    dyaw = _axis_correction(s, t, width)
    if dyaw:
        yaw = wrap_half_turn(yaw + dyaw)
        u2 = np.array([math.cos(yaw), math.sin(yaw)])
        n2 = np.array([-u2[1], u2[0]])
        xy = pts[:, :2] - c0
        s, t = xy @ u2, xy @ n2
    # Top face: the highest points along the rod, binned so that a visible end face or side face
    # (lower points) does not tilt the line. Its slope is the pitch.
    a, b = _top_line(s, z, 0.9)
    a -= _noise_offset(z - (a + b * s), height)
    pitch = math.atan(b)
    cp, sp = math.cos(pitch), math.sin(pitch)

    # Extent along the 3D axis (through the top line) and across it; midpoints give the centre.
    sigma = s * cp + (z - a) * sp
    lo, hi = _robust_extent(sigma)
    t_lo, t_hi = _robust_extent(t)
    mid = 0.5 * (lo + hi)
    t_c = 0.5 * (t_lo + t_hi)

    def at(sig: float) -> np.ndarray:
        """The axis point at `sig`: on the top line, moved down by h/2 along the body's z axis
        (-sin p, cos p) in the vertical plane of the axis."""
        xy = c0 + u2 * (sig * cp + height / 2.0 * sp) + n2 * t_c
        return np.array([xy[0], xy[1], a + sig * sp - height / 2.0 * cp])

    axis = np.array([u2[0] * cp, u2[1] * cp, sp])
    spread = float(np.sqrt(np.mean((t - t_c) ** 2)))
    return RodFit(at(mid), axis, yaw, pitch, hi - lo, t_hi - t_lo, (at(lo), at(hi)), int(len(s)), spread, pts)


def _bins(s: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Split positions along the axis into n equal bins: (order, starts, counts) such that
    order[starts[k]:starts[k] + counts[k]] are the indices of bin k (empty bins have count 0)."""
    edges = np.linspace(s.min(), s.max() + 1e-9, n + 1)
    idx = np.clip(np.digitize(s, edges) - 1, 0, n - 1)
    counts = np.bincount(idx, minlength=n)
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    return idx, starts, counts


def _axis_correction(s: np.ndarray, t: np.ndarray, width: float, bin_len: float = 0.01) -> float:
    """Angle between the PCA axis and the line through the centres of the complete cross-sections
    (bins along the axis whose points span at least 80 % of the rod's width). 0 if fewer than
    three bins are complete or all are (nothing occluded: PCA is as good)."""
    n = max(int((s.max() - s.min()) / bin_len), 1)
    idx, starts, counts = _bins(s, n)
    order = np.argsort(idx, kind='stable')
    full = counts >= 4
    if not full.any():
        return 0.0
    ts = t[order]
    at = np.minimum(starts, len(ts) - 1)          # reduceat needs valid indices; empty bins are masked
    t_min = np.minimum.reduceat(ts, at)[full]
    t_max = np.maximum.reduceat(ts, at)[full]
    s_mean = (np.bincount(idx, weights=s, minlength=n) / np.maximum(counts, 1))[full]
    complete = (t_max - t_min) >= 0.8 * width
    if complete.sum() < 3 or complete.all() or np.ptp(s_mean[complete]) < 0.04:
        return 0.0
    slope = np.polyfit(s_mean[complete], 0.5 * (t_min + t_max)[complete], 1)[0]
    return math.atan(slope)


def _top_line(s: np.ndarray, z: np.ndarray, q: float, bins: int = 10, rounds: int = 2) -> tuple[float, float]:
    """Line z = a + b s through the q-quantile of the heights in each bin along the axis
    (least squares over bins with at least 3 points). Repeated on the residuals: on a pitched
    rod the height changes within a bin, and the quantile of raw heights would sit high."""
    idx, starts, counts = _bins(s, bins)
    ok = counts >= 3
    if ok.sum() < 3:
        return float(np.quantile(z, q)), 0.0
    sm = (np.bincount(idx, weights=s, minlength=bins) / np.maximum(counts, 1))[ok]
    a = b = 0.0
    for _ in range(rounds):
        r = z - (a + b * s)
        order = np.lexsort((r, idx))              # by bin, then by residual within the bin
        rq = r[order][starts[ok] + np.floor(q * (counts[ok] - 1)).astype(int)]
        db, da = np.polyfit(sm, rq, 1)
        a, b = a + float(da), b + float(db)
    return a, b


def _noise_offset(r: np.ndarray, height: float) -> float:
    """How far above the top face the 0.9-quantile line sits because of depth noise. The top face's
    heights scatter about it (sigma); the line through their 0.9 quantile is then 1.28 sigma above
    it. The upper tail holds top-face points only (side faces are lower), so the gap between its
    0.97 and 0.90 quantiles, 0.60 sigma for normal noise, tells sigma; exact depth gives 0."""
    top = r[r > -0.5 * height]
    if len(top) < 30:
        return 0.0
    q90, q97 = np.quantile(top, [0.90, 0.97])
    sigma = max(0.0, float(q97 - q90)) / 0.5994
    return 1.2816 * sigma - float(q90)


def _robust_extent(x: np.ndarray, trim: int = 2) -> tuple[float, float]:
    """Min and max, ignoring the `trim` most extreme points at each end (isolated stray pixels);
    on a rod the ends hold many pixels, so this costs well under a pixel."""
    if len(x) <= 4 * trim + 4:
        return float(x.min()), float(x.max())
    part = np.partition(x, (trim, len(x) - 1 - trim))
    return float(part[trim]), float(part[len(x) - 1 - trim])
