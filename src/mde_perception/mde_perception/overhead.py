"""Rod detection in the overhead camera: segmentation, back-projection, fit, and the checks that
keep a wrong estimate from passing silently (rod cut by the image border, hidden in part, merged
with another object of its colour, split by something lying across it)."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from mde_models.tasks import RodSpec

from .camera import CheckedFrame, valid_depth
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
    conf_clean: float = 0.95
    conf_split: float = 0.7         # complete extent, but an object lies across the rod
    conf_border: float = 0.4
    conf_one_end: float = 0.5       # partly hidden, centre placed from its one visible end
    conf_short: float = 0.3         # ... and under 40 % of it visible: its direction is uncertain
    conf_no_end: float = 0.2
    conf_merged: float = 0.3
    conf_plane: float = 0.8         # factor when no depth image (table-plane fallback)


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

    @property
    def yaw(self) -> float:
        return self.fit.yaw


class OverheadRodDetector:
    def __init__(self, rods: list[RodSpec], *, color_ranges: dict[str, list[HsvRange]] | None = None,
                 config: RodDetectorConfig | None = None):
        self.rods = list(rods)
        self.color_ranges = color_ranges
        self.config = config or RodDetectorConfig()

    def detect(self, frame: CheckedFrame, label: str = 'overhead') -> dict[str, RodObservation | None]:
        """One observation per rod name (None where the rod's colour is not in the image)."""
        hsv = to_hsv(frame.rgb)
        return {spec.name: self._detect_one(frame, hsv, spec, label) for spec in self.rods}

    def _detect_one(self, frame: CheckedFrame, hsv: np.ndarray, spec: RodSpec, label: str) -> RodObservation | None:
        cfg = self.config
        blobs = significant_blobs(color_mask(hsv, spec.color, self.color_ranges), min_area=max(4, cfg.min_pixels // 4))
        if blobs is None or len(blobs.u) < cfg.min_pixels:
            return None
        size = np.array(spec.size)
        if frame.depth is not None:
            d = frame.depth[blobs.v, blobs.u]
            ok = valid_depth(d)
            pts = frame.camera.back_project(blobs.u[ok], blobs.v[ok], d[ok])
        else:
            # No depth: assume the rod lies on the table, so its top face is at z = height.
            pts = frame.camera.intersect_plane_z(blobs.u, blobs.v, float(size[2]))
        fit = fit_rod(pts, size)
        if fit is None:
            return None
        return self._judge(frame, spec, fit, blobs.pieces, blobs.touches_border, label)

    # --- checks ---------------------------------------------------------------------------
    def _judge(self, frame: CheckedFrame, spec: RodSpec, fit: RodFit, pieces: int, touches_border: bool,
               label: str) -> RodObservation:
        cfg = self.config
        length, width = float(spec.size[0]), float(min(spec.size[1], spec.size[2]))
        who = f'{label}: {spec.name} ({spec.color})'
        ends = (self._end_state(frame, fit, 0, spec), self._end_state(frame, fit, 1, spec))
        position, conf, complete, problems = fit.position.copy(), cfg.conf_clean, True, []
        dl = fit.length - length

        if fit.width > width + cfg.width_tol or dl > cfg.length_tol:
            problems.append(f'{who}: mask is {fit.length * 1e3:.0f} x {fit.width * 1e3:.0f} mm but the rod is '
                            f'{length * 1e3:.0f} x {width * 1e3:.0f} mm: merged with another object or crossing '
                            f'rods; pose unreliable')
            conf, complete = cfg.conf_merged, False
        elif dl < -cfg.length_tol:
            free = [i for i in (0, 1) if ends[i] == FREE]
            why = ', '.join(f'{"low" if i == 0 else "high"} end {ends[i]}' for i in (0, 1) if ends[i] != FREE)
            if len(free) == 1:
                # The visible end is a real end: the centre lies half a rod length from it.
                e, other = fit.ends[free[0]], fit.ends[1 - free[0]]
                direction = (other - e) / max(np.linalg.norm(other - e), 1e-9)
                position = e + direction * (length / 2.0)
                short = fit.length < 0.4 * length
                conf = cfg.conf_short if short else cfg.conf_one_end
                problems.append(f'{who}: only {fit.length * 1e3:.0f} of {length * 1e3:.0f} mm visible ({why}); '
                                f'centre placed from its visible end' + ('; direction uncertain' if short else ''))
            else:
                conf = cfg.conf_no_end
                problems.append(f'{who}: only {fit.length * 1e3:.0f} of {length * 1e3:.0f} mm visible '
                                f'({why or "no end hidden: unexplained"}); centre unreliable')
            complete = False
        if touches_border:
            problems.append(f'{who}: mask touches the image border (rod partly out of view)')
            conf, complete = min(conf, cfg.conf_border), False
        if pieces > 1 and complete:
            problems.append(f'{who}: mask split into {pieces} pieces (something lies across the rod: crossing '
                            f'rod or the arm); extent still complete')
            conf = min(conf, cfg.conf_split)
        if frame.depth is None:
            conf *= cfg.conf_plane
        return RodObservation(spec.name, position, axis_quaternion(fit.axis), conf, complete, fit, ends, pieces, problems)

    def _end_state(self, frame: CheckedFrame, fit: RodFit, which: int, spec: RodSpec) -> str:
        """What lies just beyond one end of the measured extent: table (free), something nearer to
        the camera than the rod would be (occluded), or the image border."""
        end = fit.ends[which]
        outward = fit.axis if which == 1 else -fit.axis
        top = end + np.array([0.0, 0.0, spec.size[2] / 2.0])
        probes = np.array([top + outward * d for d in self.config.end_probe])
        u, v, z = frame.camera.project(probes)
        cam = frame.camera
        state = FREE
        for ui, vi, zi in zip(u, v, z):
            c, r = int(round(ui)), int(round(vi))
            if not (np.isfinite(ui) and np.isfinite(vi)) or zi <= 0 or not (0 <= c < cam.width and 0 <= r < cam.height):
                return BORDER
            if frame.depth is None:
                state = UNKNOWN
                continue
            measured = frame.depth[r, c]
            if valid_depth(measured) and measured < zi - self.config.occlusion_margin:
                state = OCCLUDED
        return state
