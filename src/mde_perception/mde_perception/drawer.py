"""Drawer opening, in order of trust:
  1. overhead view: the handle's centre where it has a colour of its own (`handle_color`), else
     the top face of the drawer's front panel found by height in the depth image (no colour
     needed: nothing else lies at the panel's height just in front of the chest);
  2. the robot's state: while the gripper is closed on the handle, the handle moves with it;
  3. the last estimate (or the task's start distribution before any).
The opening is a displacement along the slide (world +y), so one coordinate suffices: the
midpoint of the handle's or panel's extent across y, which is symmetric about its centre from any
view. `PerceptionResult.sources['drawer']` says which was used; the confidence follows it.
"""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from mde_core.tasks import Task, TaskError
from mde_core.world import ObjectState

from .camera import CheckedFrame, valid_depth
from .segment import HsvRange, color_mask, significant_blobs

VISION, VISION_DEPTH, HAND_DEPTH, ROBOT, LAST, PRIOR = (
    'overhead_handle', 'overhead_front_panel', 'hand_front_panel', 'robot_state', 'last_estimate', 'task_prior')


@dataclass
class DrawerConfig:
    min_pixels: int = 30
    conf_vision: float = 0.9
    conf_vision_depth: float = 0.85
    panel_tol_z: float = 0.006     # panel top-face points within this of its height (m)
    panel_tol_y: float = 0.008     # measured panel thickness within this of the spec (m)
    conf_robot: float = 0.7
    conf_last: float = 0.5
    conf_prior: float = 0.3
    grasp_tol: float = 0.03        # ee within this of the handle (y, z) to count as holding it (m)
    width_margin: float = 0.012    # gripper closed to the handle's thickness plus this


class DrawerEstimator:
    def __init__(self, task: Task, *, handle_color: str | None = None,
                 color_ranges: dict[str, list[HsvRange]] | None = None, config: DrawerConfig | None = None):
        drawer = task.drawer
        if drawer is None:
            raise TaskError(f'task {task.name} has no drawer to estimate')
        self.task = task
        self.d: dict[str, Any] = drawer
        self.handle_color = handle_color
        self.color_ranges = color_ranges
        self.config = config or DrawerConfig()
        self.reset()

    def reset(self, joint_position: float | None = None) -> None:
        self.grasping = False
        if joint_position is None:
            lo, hi = self.task.start.get('drawer_opening', [0.0, 0.0])
            self.joint, self.source = 0.5 * (lo + hi), PRIOR
        else:
            self.joint, self.source = float(joint_position), LAST

    @property
    def slide(self) -> tuple[float, float]:
        return tuple(self.d['slide'])

    def handle_y0(self) -> float:
        return float(self.task.drawer_handle_position(0.0)[1])

    def update(self, frame: CheckedFrame | None, hsv: np.ndarray | None, ee_position, gripper_width: float,
               *, hand: CheckedFrame | None = None, exclude: Callable[[str], np.ndarray] | None = None
               ) -> tuple[ObjectState, str, list[str]]:
        """`hand`: the in-hand frame, used for the front panel where the overhead view misses it
        (the arm over the panel after a pull or a drop). `exclude(label)`: for a camera ('overhead',
        'hand'), a mask of pixels that are not the drawer (the rods: one lying on the panel sits at
        nearly its height)."""
        cfg = self.config
        problems: list[str] = []
        joint, source = None, None
        if frame is not None and hsv is not None and self.handle_color is not None:
            joint = self._from_image(frame, hsv, self.handle_color, problems)
            source = VISION if joint is not None else None
        for label, f in (('overhead', frame), ('hand', hand)):
            if joint is None and f is not None and f.depth is not None:
                joint = self._from_front_panel(f, exclude(label) if exclude is not None else None)
                source = (VISION_DEPTH if label == 'overhead' else HAND_DEPTH) if joint is not None else None
        if joint is None:
            joint = self._from_robot(ee_position, gripper_width)
            source = ROBOT if joint is not None else None
        if joint is None:
            joint, source = self.joint, (LAST if self.source != PRIOR else PRIOR)
            if frame is not None:
                problems.append(f'drawer: neither handle nor front panel seen in the overhead image and the '
                                f'handle is not held; keeping the last opening {joint * 1e3:.0f} mm')
        lo, hi = self.slide
        if not (lo - 0.01 <= joint <= hi + 0.01):
            problems.append(f'drawer: estimated opening {joint * 1e3:.0f} mm is outside the slide '
                            f'[{lo * 1e3:.0f}, {hi * 1e3:.0f}] mm; clamped')
        joint = float(np.clip(joint, lo, hi))
        assert source is not None   # named above wherever the opening was found
        self.joint, self.source = joint, source
        conf = {VISION: cfg.conf_vision, VISION_DEPTH: cfg.conf_vision_depth, HAND_DEPTH: cfg.conf_vision_depth,
                ROBOT: cfg.conf_robot, LAST: cfg.conf_last, PRIOR: cfg.conf_prior}[source]
        obj = self.task.drawer_object(joint)
        obj.confidence = conf if not problems else min(conf, cfg.conf_last)
        return obj, source, problems

    def _from_image(self, frame: CheckedFrame, hsv: np.ndarray, handle_color: str, problems: list[str]) -> float | None:
        blobs = significant_blobs(color_mask(hsv, handle_color, self.color_ranges), min_area=10)
        if blobs is None or len(blobs.u) < self.config.min_pixels:
            return None
        if frame.depth is not None:
            d = frame.depth[blobs.v, blobs.u]
            ok = valid_depth(d)
            pts = frame.camera.back_project(blobs.u[ok], blobs.v[ok], d[ok])
        else:
            pts = frame.camera.intersect_plane_z(blobs.u, blobs.v, self.d['handle_z'] + self.d['handle_size'][2] / 2)
        # Only points where a handle can be: its height and its x span (drops other green things).
        hx = self.task.drawer_handle_position(0.0)[0]
        sel = (np.abs(pts[:, 2] - self.d['handle_z']) < 0.02) & (np.abs(pts[:, 0] - hx) < self.d['handle_size'][0])
        pts = pts[sel & np.all(np.isfinite(pts), axis=1)]
        if len(pts) < self.config.min_pixels:
            return None
        y_lo, y_hi = np.percentile(pts[:, 1], [1, 99])
        if blobs.touches_border:
            problems.append('drawer: handle mask touches the image border; opening may be off')
        return 0.5 * (y_lo + y_hi) - self.handle_y0()

    def _from_front_panel(self, frame: CheckedFrame, exclude: np.ndarray | None = None) -> float | None:
        """The panel's top face: the points at its height in the strip in front of the chest
        (pixels in `exclude` left out). Needs depth (the caller checks)."""
        if frame.depth is None:
            raise ValueError('the front panel is found in a depth image, and the frame has none')
        d, cfg = self.d, self.config
        chest_front = d['chest_center'][1] + d['chest_size'][1] / 2.0
        top = self.task.drawer_front_z()[1]
        fx, fy = d['front_size'][0], d['front_size'][1]
        lo, hi = self.slide
        # Pixels whose rays cross the panel's top plane inside the strip it can occupy. The strip
        # starts at the chest's front face: the chest top may be as high as the panel's.
        y0, y1 = chest_front + 0.001, chest_front + fy + hi + 0.005
        x0, x1 = d['chest_center'][0] - fx / 2.0 + 0.01, d['chest_center'][0] + fx / 2.0 - 0.01
        corners = np.array([[x, y, top] for x in (x0, x1) for y in (y0, y1)])
        u, v, z = frame.camera.project(corners)
        if not np.all(np.isfinite(u)) or np.any(z <= 0):
            return None
        c0, c1 = int(max(np.floor(u.min()), 0)), int(min(np.ceil(u.max()) + 1, frame.camera.width))
        r0, r1 = int(max(np.floor(v.min()), 0)), int(min(np.ceil(v.max()) + 1, frame.camera.height))
        if c1 - c0 < 2 or r1 - r0 < 2:
            return None
        vv, uu = np.mgrid[r0:r1, c0:c1]
        depth = frame.depth[r0:r1, c0:c1]
        ok = valid_depth(depth)
        if exclude is not None:
            ok &= exclude[r0:r1, c0:c1] == 0
        pts = frame.camera.back_project(uu[ok], vv[ok], depth[ok])
        sel = ((np.abs(pts[:, 2] - top) < cfg.panel_tol_z) & (pts[:, 0] > x0) & (pts[:, 0] < x1)
               & (pts[:, 1] > y0) & (pts[:, 1] < y1))
        if sel.sum() < self.config.min_pixels:
            return None
        ys = np.sort(pts[sel, 1])
        y_lo, y_hi = ys[min(2, len(ys) - 1)], ys[max(len(ys) - 3, 0)]
        if y_hi - y_lo > fy + cfg.panel_tol_y:
            # Not a clean band: depth noise lets points of the tray and the floor behind the panel
            # pass the height test. The panel is still the densest band of its thickness.
            return self._densest_band(ys, fy, chest_front)
        if abs((y_hi - y_lo) - fy) < 0.003:
            return 0.5 * (y_lo + y_hi) - (chest_front + fy / 2.0)
        # Nearly closed: the panel's inner edge merges with the chest top (same height), so only
        # its outer edge is measured; pixel centres lie on average half a pixel inside an edge.
        # The edge is the median over strips along x of each strip's outermost point: a real
        # sensor's flying pixels put a few points beyond it here and there (with the D435 model,
        # the few most extreme points read a drawer 2.4 mm open as 7.6 mm).
        half_px = 0.5 * float(np.median(np.linalg.norm(pts[sel] - frame.camera.position, axis=1))) / frame.camera.fx
        return float(_outer_edge(pts[sel], y_hi) + half_px - (chest_front + fy))

    def _densest_band(self, ys: np.ndarray, fy: float, chest_front: float) -> float | None:
        """The opening from the window of the panel's thickness that holds the most points (and,
        within it, their median); None if that window holds too few or is not clearly denser
        than what lies around it (the arm over the panel, or something else at its height)."""
        n = len(ys)
        hi_idx = np.searchsorted(ys, ys + fy, side='right')
        counts = hi_idx - np.arange(n)
        best = int(np.argmax(counts))
        inside = ys[best:hi_idx[best]]
        if counts[best] < self.config.min_pixels or counts[best] < 0.5 * n:
            return None
        return float(np.median(inside)) - (chest_front + fy / 2.0)

    def _from_robot(self, ee_position, gripper_width: float) -> float | None:
        """While the gripper is closed on the handle, the handle moves with it. Grasping starts
        with the grasp point at the handle's estimated position; once grasping, only the slide
        direction is free (y), so a low update rate during a pull does not lose the handle."""
        thickness = float(min(self.d['handle_size'][1], self.d['handle_size'][2]))
        ee = np.asarray(ee_position, float)
        h = self.task.drawer_handle_position(self.joint)
        on_bar = (gripper_width <= thickness + self.config.width_margin
                  and abs(ee[0] - h[0]) <= self.d['handle_size'][0] / 2.0 and abs(ee[2] - h[2]) <= self.config.grasp_tol)
        joint = float(ee[1] - self.handle_y0())
        lo, hi = self.slide
        if on_bar and (abs(ee[1] - h[1]) <= self.config.grasp_tol
                       or (self.grasping and lo - 0.01 <= joint <= hi + 0.01)):
            self.grasping = True
            return joint
        self.grasping = False
        return None


def _outer_edge(pts: np.ndarray, fallback: float, strip_m: float = 0.004, min_points: int = 3) -> float:
    """The largest y of a band of points, robustly: in strips along x, each strip's largest y, and
    the median over the strips that hold `min_points` or more; `fallback` with fewer than 5 strips."""
    strip = np.floor(pts[:, 0] / strip_m).astype(int)
    uniq, inv = np.unique(strip, return_inverse=True)
    counts = np.bincount(inv, minlength=len(uniq))
    hi = np.full(len(uniq), -np.inf)
    np.maximum.at(hi, inv, pts[:, 1])
    keep = counts >= min_points
    return float(np.median(hi[keep])) if keep.sum() >= 5 else float(fallback)
