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

import warnings
from dataclasses import dataclass
from typing import Any

import numpy as np
from mde_core.camera import CameraModel


@dataclass
class Frame:
    """One camera image pair as it arrives: colour, depth (may be None), model (None when the
    camera_info is missing), time stamp (s) and the image's frame_id (which transform places it)."""
    rgb: Any
    depth: Any = None
    camera: Any = None
    stamp: float = 0.0
    frame_id: str = ''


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


def stereo_sigma(z: Any, fx: float, *, subpixel_px: float = 0.08, baseline_m: float = 0.050) -> np.ndarray:
    """The depth noise (RMS, m) a stereo camera has at range z (m) with focal length fx (px):
    sigma_z = z^2 * subpixel / (fx * baseline). The defaults are the RealSense D400 series'
    datasheet figures (0.08 px subpixel RMS, the D435's 50 mm baseline): 2.8 mm at 1 m for
    fx = 579 px, 0.1 mm at 0.2 m."""
    return np.asarray(z, float) ** 2 * (subpixel_px / (fx * baseline_m))


def on_surface(depth: np.ndarray, mask_v: np.ndarray, mask_u: np.ndarray, v: np.ndarray, u: np.ndarray, fx: float,
               *, radius: int = 2, tol: float = 0.006, sigmas: float = 4.0, subpixel_px: float = 0.08,
               baseline_m: float = 0.050) -> np.ndarray:
    """Which of the pixels (v, u) of an object's mask (all its pixels: mask_v, mask_u) have a depth
    on the object's surface: within `tol` (the surface's own slope over a few pixels) plus `sigmas`
    times the stereo noise at that range of the median of the valid depths of the mask's pixels in
    their (2 radius + 1)^2 neighbourhood. A real depth camera's flying pixels (a depth between the
    near and the far side of an edge), and rim pixels of the object's colour that carry the
    background's depth, are far from it; invalid pixels are never on it. On exact depth every
    pixel that lies on the object is."""
    d = depth[v, u]
    if radius <= 0 or len(v) == 0:
        return valid_depth(d)
    r = int(radius)
    h, w = depth.shape
    v0, v1 = max(int(mask_v.min()) - r, 0), min(int(mask_v.max()) + r + 1, h)
    u0, u1 = max(int(mask_u.min()) - r, 0), min(int(mask_u.max()) + r + 1, w)
    own = np.full((v1 - v0 + 2 * r, u1 - u0 + 2 * r), np.nan, np.float32)
    dm = depth[mask_v, mask_u]
    good = valid_depth(dm)
    own[mask_v[good] - v0 + r, mask_u[good] - u0 + r] = dm[good]
    dy, dx = np.mgrid[-r:r + 1, -r:r + 1]
    win = own[(v - v0 + r)[:, None] + dy.ravel(), (u - u0 + r)[:, None] + dx.ravel()]
    with warnings.catch_warnings():
        warnings.simplefilter('ignore', RuntimeWarning)     # a window with no valid depth: NaN, dropped
        med = np.nanmedian(win, axis=1)
    limit = tol + sigmas * stereo_sigma(med, fx, subpixel_px=subpixel_px, baseline_m=baseline_m)
    with np.errstate(invalid='ignore'):
        return valid_depth(d) & np.isfinite(med) & (np.abs(d - med) <= limit)
