"""The pinhole camera model shared by the emulated cameras (which produce it) and perception
(which back-projects with it). Plain Python (numpy only).

OpenCV conventions: the camera frame has x right, y down, z forward (along the optical axis);
`rotation` maps camera-frame vectors to the world frame and `position` is the optical centre in
the world. Pixel (u, v) = (column, row); the centre of pixel (0, 0) is at (0, 0), so a camera
whose principal point lies at the middle of a W x H image has cx = (W - 1) / 2 (MuJoCo's
rasteriser samples pixel i at i + 0.5). Depth is planar: the z coordinate in the camera frame.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

# realsense2_camera (4.x) publishes under /<camera_namespace>/<camera_name>/..., its namespace
# `camera` by default; these are its topics perception reads
DRIVER_NAMESPACE = 'camera'
DRIVER_COLOR, DRIVER_DEPTH = 'color/image_raw', 'aligned_depth_to_color/image_raw'
DRIVER_COLOR_INFO, DRIVER_DEPTH_INFO = 'color/camera_info', 'aligned_depth_to_color/camera_info'


def camera_topic(camera: str, topic: str, namespace: str = DRIVER_NAMESPACE) -> str:
    """A camera's topic as its driver publishes it: `/<namespace>/<camera>/<topic>`, or
    `/<camera>/<topic>` with no namespace (the emulated bridge's layout)."""
    ns = namespace.strip('/')
    return f'/{ns}/{camera}/{topic.strip("/")}' if ns else f'/{camera}/{topic.strip("/")}'


def color_optical_frame(camera: str) -> str:
    """The frame a real camera's colour images (and aligned depth) carry, as realsense2_camera names
    it, and in which its calibration is given: `<camera>_color_optical_frame`, OpenCV axes."""
    return f'{camera}_color_optical_frame'


@dataclass
class CameraModel:
    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    position: np.ndarray      # optical centre in the world frame (3,)
    rotation: np.ndarray      # camera -> world rotation (3, 3), OpenCV camera axes
    name: str = ''            # e.g. overhead_camera

    def __post_init__(self) -> None:
        self.width = int(self.width)
        self.height = int(self.height)
        self.fx, self.fy, self.cx, self.cy = (float(v) for v in (self.fx, self.fy, self.cx, self.cy))
        self.position = np.asarray(self.position, dtype=float).reshape(3)
        self.rotation = np.asarray(self.rotation, dtype=float).reshape(3, 3)

    @classmethod
    def from_any(cls, obj: Any) -> CameraModel:
        """Accept any object with the same attribute names (e.g. the emulator's CameraModel)."""
        if isinstance(obj, cls):
            return obj
        return cls(obj.width, obj.height, obj.fx, obj.fy, obj.cx, obj.cy, obj.position, obj.rotation)

    @classmethod
    def from_fovy(cls, width: int, height: int, fovy_deg: float, position, rotation) -> CameraModel:
        """A MuJoCo-style camera: square pixels, vertical field of view, centred principal point."""
        f = 0.5 * height / math.tan(math.radians(fovy_deg) / 2.0)
        return cls(width, height, f, f, width / 2.0 - 0.5, height / 2.0 - 0.5, position, rotation)

    def problems(self) -> list[str]:
        """What is wrong with the model itself (empty when usable)."""
        out = []
        nums = np.concatenate([[self.fx, self.fy, self.cx, self.cy], self.position, self.rotation.ravel()])
        if not np.all(np.isfinite(nums)):
            out.append('camera model holds NaN or infinite values')
            return out
        if self.width <= 0 or self.height <= 0:
            out.append(f'camera model has an empty image size {self.width}x{self.height}')
        if self.fx <= 0 or self.fy <= 0:
            out.append(f'camera model has non-positive focal lengths fx={self.fx} fy={self.fy}')
        if not np.allclose(self.rotation @ self.rotation.T, np.eye(3), atol=1e-4) or np.linalg.det(self.rotation) < 0:
            out.append('camera model rotation is not a rotation matrix')
        return out

    # --- geometry ------------------------------------------------------------------------
    def rays(self, u: np.ndarray, v: np.ndarray) -> np.ndarray:
        """World-frame directions (N, 3) through pixels, scaled so that their camera z is 1."""
        cam = np.stack([(np.asarray(u, float) - self.cx) / self.fx,
                        (np.asarray(v, float) - self.cy) / self.fy,
                        np.ones(np.shape(u))], axis=-1)
        return cam @ self.rotation.T

    def back_project(self, u: np.ndarray, v: np.ndarray, depth: np.ndarray) -> np.ndarray:
        """World points (N, 3) of pixels with planar depth."""
        return self.position + self.rays(u, v) * np.asarray(depth, float)[..., None]

    def intersect_plane_z(self, u: np.ndarray, v: np.ndarray, z: float) -> np.ndarray:
        """World points where the pixels' rays meet the horizontal plane at height z (NaN if parallel
        or behind the camera): the fallback when there is no depth image."""
        r = self.rays(u, v)
        with np.errstate(divide='ignore', invalid='ignore'):
            t = (z - self.position[2]) / r[:, 2]
        t = np.where(t > 0, t, np.nan)
        return self.position + r * t[:, None]

    def project(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Pixel coordinates (u, v) and planar depth of world points (N, 3)."""
        cam = (np.atleast_2d(points) - self.position) @ self.rotation
        with np.errstate(divide='ignore', invalid='ignore'):
            u = self.fx * cam[:, 0] / cam[:, 2] + self.cx
            v = self.fy * cam[:, 1] / cam[:, 2] + self.cy
        return u, v, cam[:, 2]
