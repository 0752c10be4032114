"""Drawer opening: from the overhead view where the handle has a colour of its own, otherwise from
the robot's state (the gripper closed on the handle moves it), otherwise the last estimate.

The opening is the handle's displacement along the slide (world +y), so one coordinate of the
handle's centre suffices; its across-bar extent (y) is symmetric about the centre from any view.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mde_models.tasks import Task
from mde_models.world import ObjectState

from .camera import CheckedFrame
from .segment import HsvRange, color_mask, significant_blobs

VISION, ROBOT, LAST, PRIOR = 'overhead', 'robot_state', 'last_estimate', 'task_prior'


@dataclass
class DrawerConfig:
    min_pixels: int = 30
    conf_vision: float = 0.9
    conf_robot: float = 0.7
    conf_last: float = 0.5
    conf_prior: float = 0.3
    grasp_tol: float = 0.03        # ee within this of the handle (y, z) to count as holding it (m)
    width_margin: float = 0.012    # gripper closed to the handle's thickness plus this


class DrawerEstimator:
    def __init__(self, task: Task, *, handle_color: str | None = 'green',
                 color_ranges: dict[str, list[HsvRange]] | None = None, config: DrawerConfig | None = None):
        self.task = task
        self.d = task.drawer
        self.handle_color = handle_color
        self.color_ranges = color_ranges
        self.config = config or DrawerConfig()
        self.reset()

    def reset(self, joint_position: float | None = None) -> None:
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

    def update(self, frame: CheckedFrame | None, hsv: np.ndarray | None, ee_position, gripper_width: float
               ) -> tuple[ObjectState, str, list[str]]:
        cfg, problems = self.config, []
        joint, source = None, None
        if frame is not None and hsv is not None and self.handle_color is not None:
            joint = self._from_image(frame, hsv, problems)
            source = VISION if joint is not None else None
        if joint is None:
            joint = self._from_robot(ee_position, gripper_width)
            source = ROBOT if joint is not None else None
        if joint is None:
            joint, source = self.joint, (LAST if self.source != PRIOR else PRIOR)
            if self.handle_color is not None and frame is not None:
                problems.append(f'drawer: handle ({self.handle_color}) not seen in the overhead image and not '
                                f'held; keeping the last opening {joint * 1e3:.0f} mm')
        lo, hi = self.slide
        if not (lo - 0.01 <= joint <= hi + 0.01):
            problems.append(f'drawer: estimated opening {joint * 1e3:.0f} mm is outside the slide '
                            f'[{lo * 1e3:.0f}, {hi * 1e3:.0f}] mm; clamped')
        joint = float(np.clip(joint, lo, hi))
        self.joint, self.source = joint, source
        conf = {VISION: cfg.conf_vision, ROBOT: cfg.conf_robot, LAST: cfg.conf_last, PRIOR: cfg.conf_prior}[source]
        obj = self.task.drawer_object(joint)
        obj.confidence = conf if not problems else min(conf, cfg.conf_last)
        return obj, source, problems

    def _from_image(self, frame: CheckedFrame, hsv: np.ndarray, problems: list[str]) -> float | None:
        blobs = significant_blobs(color_mask(hsv, self.handle_color, self.color_ranges), min_area=10)
        if blobs is None or len(blobs.u) < self.config.min_pixels:
            return None
        if frame.depth is not None:
            d = frame.depth[blobs.v, blobs.u]
            ok = np.isfinite(d)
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

    def _from_robot(self, ee_position, gripper_width: float) -> float | None:
        """While the gripper is closed on the handle, the handle moves with it."""
        thickness = float(min(self.d['handle_size'][1], self.d['handle_size'][2]))
        if gripper_width > thickness + self.config.width_margin:
            return None
        ee = np.asarray(ee_position, float)
        h = self.task.drawer_handle_position(self.joint)
        if abs(ee[0] - h[0]) > self.d['handle_size'][0] / 2.0 or abs(ee[2] - h[2]) > self.config.grasp_tol \
                or abs(ee[1] - h[1]) > self.config.grasp_tol:
            return None
        return float(ee[1] - self.handle_y0())
