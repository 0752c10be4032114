"""Pinhole camera model, camera frames and their validation. Plain Python (numpy only).

Conventions (OpenCV): the camera frame has x right, y down, z forward (along the optical axis);
`rotation` maps camera-frame vectors to the world frame and `position` is the optical centre in
the world. Pixel (u, v) = (column, row) and the centre of pixel (0, 0) is at (0, 0), so a camera
whose principal point lies at the middle of a W x H image has cx = (W - 1) / 2. (MuJoCo's
rasteriser samples pixel i at i + 0.5 of its continuous image coordinate: a MuJoCo camera
therefore has cx = W / 2 - 0.5; using W / 2 shifts every point by half a pixel, about 0.9 mm at
1 m for a 45 deg, 480 row camera.)

Depth images hold the z coordinate in the camera frame (planar depth, metres), which is what
MuJoCo's depth rendering and ROS's 32FC1 depth images hold. A uint16 depth image is read as
millimetres (ROS's 16UC1 convention).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np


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

    def __post_init__(self) -> None:
        self.width = int(self.width)
        self.height = int(self.height)
        self.fx, self.fy, self.cx, self.cy = (float(v) for v in (self.fx, self.fy, self.cx, self.cy))
        self.position = np.asarray(self.position, dtype=float).reshape(3)
        self.rotation = np.asarray(self.rotation, dtype=float).reshape(3, 3)

    @classmethod
    def from_any(cls, obj: Any) -> 'CameraModel':
        """Accept any object with the same attribute names (e.g. the emulator's CameraModel)."""
        if isinstance(obj, cls):
            return obj
        return cls(obj.width, obj.height, obj.fx, obj.fy, obj.cx, obj.cy, obj.position, obj.rotation)

    @classmethod
    def from_fovy(cls, width: int, height: int, fovy_deg: float, position, rotation) -> 'CameraModel':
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


@dataclass
class Frame:
    """One camera image pair as it arrives: colour, depth (may be None), model (None when the
    camera_info is missing) and time stamp (s)."""
    rgb: Any
    depth: Any = None
    camera: Any = None
    stamp: float = 0.0


@dataclass
class CheckedFrame:
    """A frame that passed validation: arrays of known shape and dtype, a usable camera model."""
    rgb: np.ndarray                # (H, W, 3) uint8
    depth: np.ndarray | None       # (H, W) float32 metres (filter with valid_depth); None: use a plane
    camera: CameraModel
    stamp: float


BLACK_LEVEL = 8       # an image whose brightest pixel is below this is treated as black
MAX_DEPTH = 20.0      # metres; beyond this a depth value is background / far plane


def check_frame(frame: Frame | None, label: str) -> tuple[CheckedFrame | None, list[str]]:
    """Validate a frame. Returns (usable frame or None, problems). Never raises.

    A frame with a good colour image and camera model but no usable depth is still returned
    (depth None): the rods are then placed with the table-plane fallback, and the problem says so.
    """
    if frame is None:
        return None, []
    problems: list[str] = []
    rgb = frame.rgb
    if not isinstance(rgb, np.ndarray):
        return None, [f'{label}: no colour image (got {type(rgb).__name__})']
    if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.shape[0] < 8 or rgb.shape[1] < 8:
        return None, [f'{label}: colour image has shape {tuple(rgb.shape)}, expected (H, W, 3)']
    if rgb.dtype != np.uint8:
        return None, [f'{label}: colour image has dtype {rgb.dtype}, expected uint8']
    if int(rgb.max()) < BLACK_LEVEL:
        return None, [f'{label}: colour image is all black (camera not rendering, covered or unlit)']
    if frame.camera is None:
        return None, [f'{label}: no camera model (camera_info missing); cannot place pixels in the world']
    try:
        cam = CameraModel.from_any(frame.camera)
    except (AttributeError, TypeError, ValueError) as exc:
        return None, [f'{label}: unreadable camera model ({exc})']
    bad = cam.problems()
    if bad:
        return None, [f'{label}: {b}' for b in bad]
    h, w = rgb.shape[:2]
    if (cam.width, cam.height) != (w, h):
        return None, [f'{label}: camera model is {cam.width}x{cam.height} but the image is {w}x{h}']
    depth = _check_depth(frame.depth, (h, w), label, problems)
    return CheckedFrame(rgb, depth, cam, float(frame.stamp or 0.0)), problems


def _check_depth(depth: Any, shape: tuple[int, int], label: str, problems: list[str]) -> np.ndarray | None:
    if depth is None:
        problems.append(f'{label}: no depth image; rods placed with the table plane (less accurate)')
        return None
    if not isinstance(depth, np.ndarray):
        problems.append(f'{label}: unreadable depth image ({type(depth).__name__}); using the table plane')
        return None
    if depth.ndim == 3 and depth.shape[2] == 1:
        depth = depth[..., 0]
    if depth.shape != shape:
        problems.append(f'{label}: depth image has shape {tuple(depth.shape)}, expected {shape}; using the table plane')
        return None
    if depth.dtype == np.uint16:
        d = depth.astype(np.float32) / 1000.0
    elif depth.dtype in (np.float32, np.float64):
        d = depth.astype(np.float32, copy=False)
    else:
        problems.append(f'{label}: depth image has dtype {depth.dtype}, expected float32 metres; using the table plane')
        return None
    # Checked on a sparse grid (a full pass costs about 1 ms at 640x480): the pixels actually used
    # are filtered with valid_depth() where they are read.
    if not valid_depth(d[::4, ::4]).any():
        problems.append(f'{label}: depth image holds no valid value; using the table plane')
        return None
    return d


def valid_depth(values: np.ndarray) -> np.ndarray:
    """Depth values that can be back-projected: finite, in front of the camera, not background."""
    with np.errstate(invalid='ignore'):
        return np.isfinite(values) & (values > 0) & (values < MAX_DEPTH)
