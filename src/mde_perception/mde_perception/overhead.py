"""Rod detection from one or more calibrated cameras (the overhead one, and the in-hand one where
it sees the rod): segmentation, back-projection of every view into the world frame, one 3D fit to
all the points, and the checks that keep a wrong estimate from passing silently (rod cut by an
image border, hidden in part by the arm, a wall or the chest, merged with another object of its
colour, split by something lying across it).

Why all views in one fit: after a skill the arm stands over the rod it just moved and hides most of
it from the overhead camera, while the in-hand camera looks straight at it; the views together see
both ends where neither does alone. The points of every view are world points, so they simply add.

Confidence is computed from the evidence, not set per case: how much of the rod's length was
measured and whether its ends are real ends, how well the points fit a bar of the rod's size
(residual across the axis, points outside the fitted bar), whether the views agree, and how many
points there were. `bench/bench_perception.py` checks it against the error it should predict.
"""
from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from mde_core.tasks import RodSpec

from .camera import CheckedFrame, on_surface, stereo_sigma, valid_depth
from .rodfit import RodFit, axis_quaternion, fit_rod
from .segment import HsvRange, color_mask, significant_blobs, to_hsv

FREE, OCCLUDED, BORDER, UNKNOWN = 'free', 'occluded', 'border', 'unknown'


@dataclass
class RodDetectorConfig:
    min_pixels: int = 40            # fewer mask pixels than this: not found
    length_tol: float = 0.012       # |measured - spec length| above this: partial or merged (m)
    width_tol: float = 0.010        # measured width above spec width + this: merged / crossing (m)
    occlusion_margin: float = 0.006 # a pixel beyond a rod end this much nearer than the rod: occluded (m)
    end_probe: tuple[float, ...] = (0.003, 0.006, 0.010)   # probe distances beyond each end (m)
    # ... and farther ones, read only where none of those holds a valid depth: a real camera leaves
    # a band of invalid (or flying) pixels beside an occluder's edge, just where the near probes look
    end_probe_far: tuple[float, ...] = (0.015, 0.020, 0.025)
    conf_clean: float = 0.95
    conf_split: float = 0.7         # complete extent, but an object lies across the rod
    conf_border: float = 0.4
    conf_one_end: float = 0.5       # partly hidden, centre placed from its one visible end
    conf_short: float = 0.3         # ... and under 40 % of it visible: its direction is uncertain
    conf_no_end: float = 0.2
    conf_merged: float = 0.3
    conf_plane: float = 0.8         # factor when no depth image (table-plane fallback)
    max_points_per_view: int = 2500 # a close in-hand view holds tens of thousands: thinned by a stride
    inlier_tol: float = 0.003       # a point farther than this outside the fitted bar disagrees with it (m),
                                    # plus inlier_sigmas times the depth noise expected at the view's range
    inlier_sigmas: float = 2.5
    few_points: int = 150           # below this many points the confidence shrinks in proportion
    # Depth noise of the camera (a stereo camera's RMS error, sigma_z = z^2 * subpixel / (f * baseline);
    # the D435's datasheet figures): what the depth tolerances below are relative to.
    stereo_subpixel_px: float = 0.08
    stereo_baseline_m: float = 0.050
    # Flying pixels (a stereo camera's depth between the near and the far side of an edge) and the
    # colour's anti-aliased rim: a mask pixel whose depth is off the median of the rod's own valid
    # depths in its (2r+1)^2 neighbourhood by more than flying_tol + flying_sigmas * sigma_z is dropped.
    flying_radius: int = 2
    flying_tol: float = 0.006
    flying_sigmas: float = 4.0
    # A rod standing on end: its top at least standing_top * length above the table (a rod tilted
    # less than ~60 deg from the table never reaches that high; one leaning on a box wall at 35 deg
    # with only its upper end in view looks otherwise much like a standing one), its top face's
    # points within standing_face_tol (+ 3 sigma_z) of the top, every point within the cross-section's
    # diagonal + standing_lean * length of the top face's centre (a lean of up to ~15 deg).
    standing_top: float = 0.85
    standing_face_tol: float = 0.004
    # the top face is the highest height at which this many points (or 5 % of the rod's, if more)
    # lie within the face's band: a few flying pixels or a stray depth above it are not a face
    standing_face_min: int = 5
    standing_lean: float = 0.25
    # its lean from the side faces of a view with at least this many points below the top face
    # (where none has: the column's principal direction)
    side_face_min: int = 30
    conf_standing: float = 0.85         # its top face seen whole
    conf_standing_partial: float = 0.4
    conf_standing_raised: float = 0.6   # its top face seen whole, its foot not on a support (on the other rod?)


@dataclass
class RodObservation:
    name: str
    position: np.ndarray
    quaternion: np.ndarray
    confidence: float
    complete: bool                  # the whole rod was measured: the pose can be trusted as is
    fit: RodFit
    ends: tuple[str, str]
    pieces: int
    problems: list[str] = field(default_factory=list)
    views: tuple[str, ...] = ()     # the cameras whose points went into the fit
    free_ends: int = 0              # ends measured as real ends (0, 1 or 2)
    evidence: dict = field(default_factory=dict)   # what the confidence was computed from
    standing: bool = False          # seen as a rod standing on end (its top face from above)

    @property
    def yaw(self) -> float:
        return self.fit.yaw


class OverheadRodDetector:
    def __init__(self, rods: list[RodSpec], *, color_ranges: dict[str, list[HsvRange]] | None = None,
                 config: RodDetectorConfig | None = None, floor: Callable[[float, float], float] | None = None):
        """`floor(x, y)`: the height of the lowest surface a rod standing at (x, y) can rest on
        (the table, the box's floor: the task's supports); None: the table plane."""
        self.floor = floor or (lambda x, y: 0.0)
        self.rods = list(rods)
        self.color_ranges = color_ranges
        self.config = config or RodDetectorConfig()

    def detect(self, frame: CheckedFrame, label: str = 'overhead') -> dict[str, RodObservation | None]:
        """One observation per rod name from one camera (None where the rod's colour is not seen)."""
        return self.detect_views([(label, frame)])

    def detect_views(self, views: list[tuple[str, CheckedFrame]], *, always_fuse: bool = False,
                     hsv: dict[str, np.ndarray] | None = None) -> dict[str, RodObservation | None]:
        """One observation per rod name. The first view (the overhead camera, fixed and calibrated
        once) alone where it sees the whole rod; all views together where it does not and they give
        the more confident estimate (the in-hand view where it sees more). `always_fuse`: all views
        together, whatever the first one sees. `hsv`: the views' HSV images where already made."""
        hsv = hsv or {}
        prepared = [(label, frame, hsv[label] if label in hsv else to_hsv(frame.rgb))
                    for label, frame in views if frame is not None]
        out = {}
        points: dict = {}     # (view, rod) -> its points: a view is segmented once per rod
        for spec in self.rods:
            if always_fuse:
                out[spec.name] = self._detect_one(prepared, spec, points)
                continue
            ob = self._detect_one(prepared[:1], spec, points)
            if len(prepared) > 1 and (ob is None or not (ob.complete and ob.free_ends == 2)):
                fused = self._detect_one(prepared, spec, points)
                if fused is not None and (ob is None or fused.confidence > ob.confidence):
                    ob = fused
            out[spec.name] = ob
        return out

    def _points(self, frame: CheckedFrame, hsv: np.ndarray, spec: RodSpec):
        cfg = self.config
        blobs = significant_blobs(color_mask(hsv, spec.color, self.color_ranges), min_area=max(4, cfg.min_pixels // 4))
        if blobs is None or len(blobs.u) < cfg.min_pixels:
            return None, None
        # thinned by a fixed stride: the extent (what places the centre) loses well under a pixel
        step = max(1, -(-len(blobs.u) // cfg.max_points_per_view))
        v, u = blobs.v[::step], blobs.u[::step]
        if frame.depth is not None:
            d = frame.depth[v, u]
            ok = on_surface(frame.depth, blobs.v, blobs.u, v, u, frame.camera.fx, radius=cfg.flying_radius,
                            tol=cfg.flying_tol, sigmas=cfg.flying_sigmas, subpixel_px=cfg.stereo_subpixel_px,
                            baseline_m=cfg.stereo_baseline_m)
            pts = frame.camera.back_project(u[ok], v[ok], d[ok])
        else:
            # No depth: assume the rod lies on the table, so its top face is at z = height.
            pts = frame.camera.intersect_plane_z(u, v, float(spec.size[2]))
        return pts, blobs

    def depth_sigma(self, z, fx: float) -> np.ndarray:
        """The depth noise (RMS, m) expected at range z (m) from a camera of focal length fx (px)."""
        cfg = self.config
        return stereo_sigma(z, fx, subpixel_px=cfg.stereo_subpixel_px, baseline_m=cfg.stereo_baseline_m)

    def _detect_one(self, views, spec: RodSpec, memo: dict | None = None) -> RodObservation | None:
        size = np.array(spec.size)
        clouds, used, pieces, border = [], [], 0, False
        memo = {} if memo is None else memo
        for label, frame, hsv in views:
            if (label, spec.name) not in memo:
                memo[label, spec.name] = self._points(frame, hsv, spec)
            pts, blobs = memo[label, spec.name]
            if pts is None or len(pts) < 10:
                continue
            clouds.append(pts)
            used.append((label, frame, len(pts)))
            if label == views[0][0]:
                pieces, border = blobs.pieces, blobs.touches_border
        if not clouds:
            return None
        raw = np.concatenate(clouds)
        standing = self._standing(used, spec, raw)
        if standing is not None:
            return standing
        fit = fit_rod(raw, size)
        if fit is None:
            return None
        return self._judge(used, spec, fit, max(pieces, 1), border, raw)

    def _standing(self, used, spec: RodSpec, raw: np.ndarray) -> RodObservation | None:
        return standing_observation(self, used, spec, raw)

    def _noise_at_range(self, used, point: np.ndarray) -> float:
        """sigma_z (m) at a point of the noisiest of the views used (0 where none has depth)."""
        sig = [float(self.depth_sigma(np.linalg.norm(point - f.camera.position), f.camera.fx))
               for _, f, _ in used if f.depth is not None]
        return max(sig) if sig else 0.0

    # --- checks ---------------------------------------------------------------------------
    def _judge(self, used, spec: RodSpec, fit: RodFit, pieces: int, touches_border: bool,
               raw: np.ndarray) -> RodObservation:
        cfg = self.config
        length, width = float(spec.size[0]), float(min(spec.size[1], spec.size[2]))
        labels = tuple(label for label, _, _ in used)
        who = f'{"+".join(labels)}: {spec.name} ({spec.color})'
        frames = [frame for _, frame, _ in used]
        ends = (self._combined_end_state(frames, fit, 0, spec), self._combined_end_state(frames, fit, 1, spec))
        position, complete, problems = fit.position.copy(), True, []
        dl = fit.length - length
        free = [i for i in (0, 1) if ends[i] in (FREE, UNKNOWN)]

        # --- the evidence ---------------------------------------------------------------
        inside, per_view = self._inliers(fit, spec, used, raw)
        visible = min(fit.length / length, 1.0)
        resid = fit.spread / width            # about 0.3 for a bar's top face, 0.5 with one side face
        n_points = int(fit.n_points)
        g_fit = float(np.clip((inside - 0.80) / 0.15, 0.0, 1.0))
        g_fit *= float(np.clip((0.75 - resid) / 0.2, 0.0, 1.0)) if resid > 0.55 else 1.0
        g_views = float(np.clip((min(per_view.values()) - 0.8) / 0.15, 0.0, 1.0)) if len(per_view) > 1 else 1.0
        g_points = min(1.0, n_points / cfg.few_points)
        evidence = dict(visible=round(visible, 3), free_ends=len(free), inliers=round(inside, 3),
                        residual=round(resid, 3), views={k: round(v, 3) for k, v in per_view.items()},
                        points=n_points, length_error_mm=round(dl * 1e3, 1))

        if fit.width > width + cfg.width_tol or dl > cfg.length_tol:
            problems.append(f'{who}: mask is {fit.length * 1e3:.0f} x {fit.width * 1e3:.0f} mm but the rod is '
                            f'{length * 1e3:.0f} x {width * 1e3:.0f} mm: merged with another object or crossing '
                            f'rods; pose unreliable')
            base, complete = cfg.conf_merged, False
        elif dl < -cfg.length_tol:
            why = ', '.join(f'{"low" if i == 0 else "high"} end {ends[i]}' for i in (0, 1) if ends[i] != FREE)
            complete = False
            if len(free) == 1:
                # The visible end is a real end: the centre lies half a rod length from it.
                e, other = fit.ends[free[0]], fit.ends[1 - free[0]]
                direction = (other - e) / max(np.linalg.norm(other - e), 1e-9)
                position = e + direction * (length / 2.0)
                # the direction, and so the centre, is as good as the length it was measured over
                base = cfg.conf_one_end + (cfg.conf_clean - cfg.conf_one_end) * float(np.clip((visible - 0.5) / 0.3, 0, 1))
                if visible < 0.4:
                    base = cfg.conf_short
                problems.append(f'{who}: only {fit.length * 1e3:.0f} of {length * 1e3:.0f} mm visible ({why}); '
                                f'centre placed from its visible end' + ('; direction uncertain' if visible < 0.4 else ''))
            else:
                base = cfg.conf_no_end
                problems.append(f'{who}: only {fit.length * 1e3:.0f} of {length * 1e3:.0f} mm visible '
                                f'({why or "no end hidden: unexplained"}); centre unreliable')
        elif len(free) == 1 and ends[1 - free[0]] != UNKNOWN:
            # The extent is about complete, but one end touches something nearer to a camera (the
            # arm over it, a wall it lies against): up to length_tol of the rod may hide there, so
            # the centre comes from the real end.
            e, other = fit.ends[free[0]], fit.ends[1 - free[0]]
            direction = (other - e) / max(np.linalg.norm(other - e), 1e-9)
            position = e + direction * (length / 2.0)
            base = cfg.conf_clean
        elif not free:
            problems.append(f'{who}: both ends touch something nearer to a camera; centre from the extent')
            base = cfg.conf_split
        else:
            base = cfg.conf_clean
        if touches_border and not complete:
            problems.append(f'{who}: mask touches the image border (rod partly out of view)')
            base = min(base, cfg.conf_border)
        if pieces > 1 and complete:
            problems.append(f'{who}: mask split into {pieces} pieces (something lies across the rod: crossing '
                            f'rod, the arm or a fixed obstacle such as a bar over it); extent still complete')
        if g_fit < 1.0:
            problems.append(f'{who}: points fit a bar of its size poorly ({(1 - inside) * 100:.0f} % outside, '
                            f'residual {resid:.2f} of its width)')
        if g_views < 1.0:
            problems.append(f'{who}: the cameras disagree about it (points inside the fit per view: '
                            + ', '.join(f'{k} {v:.2f}' for k, v in per_view.items()) + ')')
        conf = base * g_fit * g_views * g_points
        if all(f.depth is None for f in frames):
            conf *= cfg.conf_plane
        return RodObservation(spec.name, position, axis_quaternion(fit.axis), float(conf), complete, fit, ends, pieces,
                              problems, labels, len(free), evidence)

    def _inliers(self, fit: RodFit, spec: RodSpec, used, raw: np.ndarray) -> tuple[float, dict[str, float]]:
        """Fraction of all the rod-coloured points (the fit's outliers included) inside the fitted bar
        (a cylinder round its axis through its corners, so the bar's unknown roll does not matter),
        and how far each view confirms the bar."""
        pts = raw[np.all(np.isfinite(raw), axis=1)]
        if len(pts) == 0:
            return 0.0, {}
        rel = pts - fit.position
        along = rel @ fit.axis
        across = np.linalg.norm(rel - along[:, None] * fit.axis, axis=1)
        tol = self.config.inlier_tol + self.config.inlier_sigmas * self._noise_at(fit, used)
        radius = math.hypot(spec.size[1], spec.size[2]) / 2.0 + tol
        half = max(spec.size[0], fit.length) / 2.0 + tol
        ok = (across <= radius) & (np.abs(along) <= half)
        views = {label: self._view_inliers(fit, spec, frame) for label, frame, _ in used} if len(used) > 1 else {}
        return float(ok.mean()), views

    def _noise_at(self, fit: RodFit, used) -> float:
        """The depth noise (RMS, m) at the rod of the noisiest view whose points went into the fit
        (the inlier test covers all of them)."""
        return self._noise_at_range(used, fit.position)

    def _view_inliers(self, fit: RodFit, spec: RodSpec, frame: CheckedFrame) -> float:
        """How far one view confirms the fitted bar: of the bar's top-face centre line (sampled) where
        it lies inside that image and nothing nearer hides it, the fraction at the depth the view
        measures; the rest the view sees through (a bar that is not there)."""
        if frame.depth is None:
            return 1.0
        t = np.linspace(-0.45, 0.45, 19) * fit.length
        lift = np.cross(fit.axis, np.cross([0.0, 0.0, 1.0], fit.axis))
        n = np.linalg.norm(lift)
        lift = lift / n if n > 1e-6 else np.array([0.0, 0.0, 1.0])
        line = fit.position + t[:, None] * fit.axis + lift * spec.size[2] / 2.0
        u, v, z = frame.camera.project(line)
        c, r = np.round(u), np.round(v)
        ok = np.isfinite(c) & np.isfinite(r) & (z > 0) & (c >= 0) & (c < frame.camera.width) & (r >= 0) & (r < frame.camera.height)
        if ok.sum() < 3:
            return 1.0
        d = frame.depth[r[ok].astype(int), c[ok].astype(int)]
        good = valid_depth(d)
        zz = z[ok]
        agree = good & (np.abs(d - zz) <= 0.01)
        hidden = good & (d < zz - 0.01)          # something nearer: says nothing about the rod
        # an invalid pixel (a real sensor's hole: an edge, a dropout) says nothing either
        seen = good & ~hidden
        if seen.sum() < 3:
            return 1.0
        return float(agree[seen].mean())

    def _combined_end_state(self, frames: list[CheckedFrame], fit: RodFit, which: int, spec: RodSpec) -> str:
        """An end is real (free) if any view sees past it; hidden if a view shows something nearer."""
        states = [self._end_state(f, fit, which, spec) for f in frames]
        for s in (FREE, UNKNOWN, OCCLUDED):
            if s in states:
                return s
        return BORDER

    def _end_state(self, frame: CheckedFrame, fit: RodFit, which: int, spec: RodSpec) -> str:
        """What lies just beyond one end of the measured extent: table (free), something nearer to
        the camera than the rod would be (occluded), or the image border."""
        end = fit.ends[which]
        outward = fit.axis if which == 1 else -fit.axis
        top = end + np.array([0.0, 0.0, spec.size[2] / 2.0])
        near, far = self.config.end_probe, self.config.end_probe_far
        probes = np.array([top + outward * d for d in (*near, *far)])
        u, v, z = frame.camera.project(probes)
        cam = frame.camera
        state, measured_any = FREE, False
        for k, (ui, vi, zi) in enumerate(zip(u, v, z)):
            if k >= len(near) and (measured_any or frame.depth is None):
                break               # the far probes only stand in for near ones without depth
            c, r = int(round(ui)), int(round(vi))
            if not (np.isfinite(ui) and np.isfinite(vi)) or zi <= 0 or not (0 <= c < cam.width and 0 <= r < cam.height):
                return BORDER if k < len(near) else state
            if frame.depth is None:
                state = UNKNOWN
                continue
            measured = frame.depth[r, c]
            if not valid_depth(measured):
                continue
            measured_any = True
            if measured < zi - self.config.occlusion_margin:
                state = OCCLUDED
        if frame.depth is not None and not measured_any:
            return OCCLUDED         # nothing measured beyond it: no evidence that this is the end
        return state


def top_face_height(z: np.ndarray, band: float, min_points: int) -> float:
    """The height of the highest level that `min_points` or more heights support within `band`
    below it: where a small top face is sampled by few points (a far, noisy view of a standing
    rod), a handful of outliers above it must not set its height (a quantile does). The median of
    the supporting points; the highest height where none is supported so."""
    zs = np.sort(np.asarray(z, float))
    if len(zs) == 0:
        return float('nan')
    n = min(int(min_points), len(zs))
    lo = np.searchsorted(zs, zs - band, side='left')
    support = np.arange(len(zs)) - lo + 1
    ok = np.flatnonzero(support >= n)
    if len(ok) == 0:
        return float(zs[-1])
    i = int(ok[-1])
    return float(np.median(zs[lo[i]:i + 1]))


def side_face_axis(points: np.ndarray, view_of: np.ndarray, below: float, length: float, *,
                   min_points: int = 30, min_span: float = 0.25) -> tuple[np.ndarray, float] | None:
    """A standing rod's axis (pointing up) from its side faces, and the slope's standard error
    (rad): in each view, the points below `below` (the top face's band) fitted as xy = a + b z.
    A face is parallel to the axis, so b is the axis's lean per unit of height wherever the face
    lies off the axis. Robust to a few stray points far down (the top edge's mixed depths along
    the view ray, which a least-squares slope follows for their leverage): of the least-squares
    line and the upright one (b = 0) the one with the smaller median residual is kept, the points
    off it by over 3 robust sigmas dropped, and the line fitted again, twice. Views are weighed
    by their sum of squared heights about the mean (the slope's information). None where no view
    shows `min_points` such points whose middle 80 % span `min_span` * length of height."""
    num, den, resid = np.zeros(2), 0.0, []
    for v in np.unique(view_of):
        p = points[(view_of == v) & (points[:, 2] < below)]
        if len(p) < min_points or float(np.subtract(*np.quantile(p[:, 2], [0.9, 0.1]))) < min_span * length:
            continue
        z, xy = p[:, 2], p[:, :2]
        b, a = _line_fit(z, xy)
        upright = (np.zeros(2), np.median(xy, axis=0))
        if _median_residual(z, xy, *upright) < _median_residual(z, xy, b, a):
            b, a = upright
        keep = np.ones(len(p), bool)
        for _ in range(2):
            r = np.linalg.norm(xy - (a + np.outer(z, b)), axis=1)
            scale = 1.4826 * float(np.median(np.abs(r - np.median(r)))) + 1e-4
            inside = r <= np.median(r) + 3.0 * scale
            if inside.sum() < min_points // 2:
                break               # too few left: keep the last fit and the points it was made on
            keep = inside
            b, a = _line_fit(z[keep], xy[keep])
        zc = z[keep] - z[keep].mean()
        sz = float(zc @ zc)
        if sz <= 0.0:
            continue
        r = np.linalg.norm(xy[keep] - (a + np.outer(z[keep], b)), axis=1)
        num += sz * b
        den += sz
        resid.append(float(np.sqrt(np.mean(r ** 2))))
    if den <= 0.0:
        return None
    b = num / den
    axis = np.array([b[0], b[1], 1.0])
    return axis / np.linalg.norm(axis), float(np.mean(resid)) / math.sqrt(den)


def _line_fit(z: np.ndarray, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Least squares xy = a + b z: (b, a)."""
    zc = z - z.mean()
    sz = float(zc @ zc)
    b = (zc @ (xy - xy.mean(axis=0))) / sz if sz > 0 else np.zeros(2)
    return b, xy.mean(axis=0) - b * z.mean()


def _median_residual(z: np.ndarray, xy: np.ndarray, b: np.ndarray, a: np.ndarray) -> float:
    return float(np.median(np.linalg.norm(xy - (a + np.outer(z, b)), axis=1)))


def standing_observation(det: OverheadRodDetector, used, spec: RodSpec, raw: np.ndarray) -> RodObservation | None:
    """A rod standing on end (after a drop into the box it can land upright): seen from above it
    is a small patch, its top face, whose height says its top is about a rod length above the
    support, with a side face or two below it. None where the points are not such a column.

    The top face's height is the highest of the views' own (`top_face_height` in each: a view
    too near the top face to measure it, as a D435 closer than its minimum range, sees side
    faces only). The rod rests on a support (`floor`): its pitch is the one that puts the top
    face that high above it, in the lean's direction the column's points show, where their
    principal direction agrees within 10 deg (else it stands on something else, the other rod:
    theirs). A top face lower than the rod's length above the support, with the column upright,
    was not seen: the rod is placed standing on the support, seen only in part. The centre lies
    half a length below the top face's centre along the axis. A rod in the gripper is never
    taken for one (the pipeline drops the observation of a held rod that looks like this).

    The lean comes from the side faces alone where a view shows enough of them (`side_face_axis`),
    and the column's principal direction only where none does: the top face's points lie on the
    axis and a side face's half a width off it, towards the camera, so the whole column's direction
    leans towards the camera that sees it (10.7 deg for an upright rod seen from the hand camera,
    placed 18 mm off). Where both the height and the side faces give a pitch, each is weighed by
    its own noise: the height's grows as 1/cos(pitch) towards upright, the slope's with the side
    points' scatter over their height."""
    cfg = det.config
    length, width = float(spec.size[0]), float(min(spec.size[1], spec.size[2]))
    finite = np.all(np.isfinite(raw), axis=1)
    pts = raw[finite]
    view_of = np.repeat(np.arange(len(used)), [n for _, _, n in used])[finite]
    if len(pts) < 20:
        return None
    sigma = det._noise_at_range(used, pts.mean(axis=0))
    band = cfg.standing_face_tol + 3.0 * sigma
    tops = []
    start = 0
    for _, _, n in used:              # raw is the views' points in `used` order
        z = raw[start:start + n, 2]
        start += n
        z = z[np.isfinite(z)]
        if len(z) >= cfg.standing_face_min:
            tops.append(top_face_height(z, band, max(cfg.standing_face_min, int(round(0.05 * len(z))))))
    if not tops:
        return None
    z_top = max(tops)
    if z_top < cfg.standing_top * length:
        return None
    top = pts[np.abs(pts[:, 2] - z_top) <= band]
    if len(top) == 0:
        return None
    xy = top[:, :2]
    centre_xy = 0.5 * (np.quantile(xy, 0.02, axis=0) + np.quantile(xy, 0.98, axis=0))
    diag = math.hypot(spec.size[1], spec.size[2])
    column = np.linalg.norm(pts[:, :2] - centre_xy, axis=1) <= diag + cfg.standing_lean * length
    if column.mean() < 0.9 or np.ptp(xy, axis=0).max() > diag + 0.01:
        return None                 # points spread along the table: a lying or carried rod
    col = pts[column]
    axis = np.array([0.0, 0.0, 1.0])
    span = float(np.ptp(col[:, 2]))
    side = side_face_axis(col, view_of[column], z_top - band, length, min_points=cfg.side_face_min)
    slope_sigma, lean_from = None, 'none (upright)'
    if side is not None and side[0][2] >= math.cos(math.radians(30.0)):
        (axis, slope_sigma), lean_from = side, 'side faces'
    elif span > 0.3 * length:
        c = col.mean(axis=0)
        _, _, vt = np.linalg.svd(col - c, full_matrices=False)
        a = vt[0] if vt[0][2] >= 0 else -vt[0]
        if a[2] >= math.cos(math.radians(30.0)):
            axis, lean_from = a, 'column'
    floor = float(det.floor(float(centre_xy[0]), float(centre_xy[1])))
    rise = (z_top - floor) / length          # sin(pitch) if it stands on the support
    col_pitch = math.asin(min(1.0, float(axis[2])))
    on_floor = bool(rise <= 1.0 + band / length)
    if on_floor and abs(math.asin(min(1.0, rise)) - col_pitch) <= math.radians(10.0):
        # upright where the top is within the face's band of a full length up and the side faces
        # lean less than 5 deg: near 90 deg a pitch from a height is ill-conditioned (0.4 mm of
        # height is 3.6 deg on a 200 mm rod). The column's direction, where no side face gave one,
        # vetoes nothing: it is then the top face's points and a few strays (it leaned 5-10 deg
        # for a rod standing upright on a development scene, placed 5.6 mm off), and with the lean's
        # direction unknown the centre is best put straight under the top
        upright = length - (z_top - floor) <= band and (math.pi / 2 - col_pitch <= math.radians(5.0)
                                                       or lean_from == 'column')
        pitch = math.pi / 2 if upright else math.asin(min(1.0, rise))
        if not upright and slope_sigma is not None:
            # the height's pitch (noise band / 3 in height) and the side faces' weighed by their noise
            h_sigma = (band / 3.0 / length) / max(math.cos(pitch), 1e-3)
            w_h, w_s = 1.0 / h_sigma ** 2, 1.0 / max(slope_sigma, 1e-4) ** 2
            pitch = (w_h * pitch + w_s * col_pitch) / (w_h + w_s)
        lean = axis[:2] / max(float(np.linalg.norm(axis[:2])), 1e-9)
        axis = np.array([*(math.cos(pitch) * lean), math.sin(pitch)]) if pitch < math.radians(89.0) else np.array([0.0, 0.0, 1.0])
    top_centre = np.array([*centre_xy, z_top])
    position = top_centre - axis * (length / 2.0)
    bottom = float(position[2] - axis[2] * length / 2.0)
    unseen_top = bool(bottom < floor - band)
    if unseen_top:
        # into the support: the highest side-face points were taken for the top; it stands on it
        position = position + np.array([0.0, 0.0, floor - bottom])
    # the top face seen whole (its extent the cross-section's) and enough of it: a clean view
    extent = np.ptp(xy, axis=0)
    whole = bool(len(top) >= 15 and extent.max() <= diag + 0.004 + 3.0 * sigma and extent.min() >= 0.6 * width
                 and not unseen_top)
    grounded = abs(bottom - floor) <= band + 0.004
    conf = (cfg.conf_standing if grounded else cfg.conf_standing_raised) if whole else cfg.conf_standing_partial
    labels = tuple(label for label, _, _ in used)
    how = ('its top face not seen (too near a camera, or hidden): placed standing on the support below it'
           if unseen_top else 'placed from its top face' + ('' if whole else ', seen only in part'))
    if whole and not grounded:
        how += f' (its foot {1e3 * (bottom - floor):.0f} mm above the support: on something else?)'
    problems = [f'{"+".join(labels)}: {spec.name} ({spec.color}): standing on end (top {z_top * 1e3:.0f} mm up); {how}']
    fit = RodFit(position, axis, 0.0, math.asin(min(1.0, float(axis[2]))), span, float(extent.max()),
                 (position - axis * length / 2.0, position + axis * length / 2.0), int(len(pts)), 0.0, pts)
    evidence = dict(standing=True, top_points=int(len(top)), top_extent_mm=[round(float(e) * 1e3, 1) for e in extent],
                    points=int(len(pts)), top_seen=not unseen_top, foot_above_support_mm=round(1e3 * (bottom - floor), 1),
                    lean_from=lean_from)
    return RodObservation(spec.name, position, axis_quaternion(axis), float(conf), whole, fit, (FREE, FREE), 1,
                          problems, labels, 2 if whole else 0, evidence, standing=True)
