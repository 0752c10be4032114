"""What a real RGB-D camera does to the emulator's exact images: depth noise growing with the
square of range, millimetre quantisation, invalid pixels at depth edges, at the image border and
at random, flying pixels between foreground and background, frame-to-frame noise; colour shot and
read noise, exposure and white balance that drift a little. Plain numpy, seeded: one stream per
camera, so that a run repeats.

The parameters of `d435` and where they come from (an Intel RealSense D435-class active stereo
camera; the emulated cameras keep their own intrinsics):
- depth RMS error: sigma_z = z^2 * sigma_d / (f * B), the stereo relation between range z, focal
  length f (px, from the camera's intrinsics), the D435's baseline B = 50 mm and a subpixel
  disparity error sigma_d = 0.08 px, the figure Intel gives for the D400 series' subpixel RMS (and
  the one issue 23 measured with). At the overhead camera's 1 m with f = 579 px: 2.8 mm; at the
  wrist camera's 0.2 m: 0.1 mm.
- quantisation: 1 mm, as the driver's 16UC1 depth (depth_units 0.001) has it.
- invalid (0) pixels: a 3-pixel band beside depth discontinuities over 2 cm (stereo occlusion and
  the edge's failed matches), 1.5 % at random, and 4 pixels at the image border.
- flying pixels: half of the pixels in the band, where not invalid, take a value between the
  near and the far side.
- colour: read noise sigma 2/255, shot noise with a full well of 4000 electrons at 255 (sigma
  sqrt(I * 255 / 4000) grey levels), exposure gain drifting by 2 % and each channel's white
  balance by 1 % from frame to frame.
- mounting (extrinsic) error: each camera truly sits off its design pose by a fixed distance and
  angle in a direction drawn from the cell's seed (`cell_seed`: one per cell, the same in every
  scene and episode: a camera does not move between trials). The fixed overhead camera, bolted to
  a frame a metre above the table, by 3 mm and 0.3 deg: the play of a bracket placed to a drawing
  plus the tolerance of the optical centre inside the housing (a few tenths of a degree there is
  5 mm on the table at 1 m, the error issue 23 measured perception under). The wrist camera,
  on a machined bracket on the hand, by 1.5 mm and 0.25 deg (its hand-eye transform).
"""
from __future__ import annotations

import math
import zlib
from dataclasses import dataclass

import numpy as np

MODELS = ('none', 'd435')


@dataclass(frozen=True)
class SensorParams:
    baseline_m: float = 0.050
    subpixel_px: float = 0.08
    quantum_m: float = 0.001
    edge_jump_m: float = 0.02
    edge_band_px: int = 3
    dropout: float = 0.015
    border_px: int = 4
    flying_fraction: float = 0.5
    read_noise: float = 2.0           # grey levels (of 255)
    full_well: float = 4000.0         # electrons at grey level 255
    exposure_jitter: float = 0.02
    white_balance_jitter: float = 0.01
    fixed_offset_m: float = 0.003     # a fixed camera's mounting error (per cell; see above)
    fixed_tilt_deg: float = 0.3
    hand_offset_m: float = 0.0015     # a camera on the hand: its hand-eye transform's error
    hand_tilt_deg: float = 0.25


D435 = SensorParams()


def check_model(name: str) -> str:
    if name not in MODELS:
        raise ValueError(f'unknown sensor model {name!r}: expected one of {", ".join(MODELS)}')
    return name


def mounting_error(name: str, camera: str, cell_seed: int, *, on_hand: bool,
                   params: SensorParams = D435) -> tuple[np.ndarray, np.ndarray]:
    """(offset (m), rotation quaternion w x y z) of a camera's true mount against its design pose,
    both in the mount's (parent body's) frame; zero for `none`. Fixed by the cell's seed and the
    camera's name: the same for every scene of one cell."""
    if check_model(name) == 'none':
        return np.zeros(3), np.array([1.0, 0.0, 0.0, 0.0])
    rng = np.random.default_rng([int(cell_seed), zlib.crc32(camera.encode())])
    dist, tilt = (params.hand_offset_m, params.hand_tilt_deg) if on_hand else (params.fixed_offset_m, params.fixed_tilt_deg)
    shift, axis = rng.normal(size=3), rng.normal(size=3)
    half = math.radians(tilt) / 2.0
    quat = np.concatenate([[math.cos(half)], math.sin(half) * axis / np.linalg.norm(axis)])
    return dist * shift / np.linalg.norm(shift), quat


class SensorModel:
    """One camera's sensor: `apply(rgb, depth, fx)` gives the images as the camera would deliver
    them. Each call is a new frame (new noise); the stream is fixed by the seed."""

    def __init__(self, name: str = 'd435', *, seed: int = 0, params: SensorParams = D435) -> None:
        self.name = check_model(name)
        self.params = params
        self.rng = np.random.default_rng(seed)

    def apply(self, rgb: np.ndarray, depth: np.ndarray, fx: float) -> tuple[np.ndarray, np.ndarray]:
        if self.name == 'none':
            return rgb, depth
        return self.colour(rgb), self.depth(depth, fx)

    def depth(self, depth: np.ndarray, fx: float) -> np.ndarray:
        p, rng = self.params, self.rng
        z = depth.astype(np.float32)
        valid = np.isfinite(z) & (z > 0)
        z_in, z_out = np.where(valid, z, np.inf).astype(np.float32), np.where(valid, z, 0.0).astype(np.float32)
        sigma = z * z * np.float32(p.subpixel_px / (fx * p.baseline_m))
        noisy = z + rng.standard_normal(z.shape, dtype=np.float32) * sigma
        # depth edges: where a pixel's neighbours differ by more than edge_jump_m
        edge = valid & ((_max_filter(z_out, 1) - _min_filter(z_in, 1)) > p.edge_jump_m)
        band = _dilate(edge, p.edge_band_px)
        u = rng.random(z.shape, dtype=np.float32)
        fly = band & (u < p.flying_fraction)
        if fly.any():
            lo, hi = _min_filter(z_in, p.edge_band_px), _max_filter(z_out, p.edge_band_px)
            ok = fly & np.isfinite(lo) & (hi > 0)
            noisy[ok] = lo[ok] + (u[ok] / p.flying_fraction) * (hi[ok] - lo[ok])
        out = np.round(noisy / np.float32(p.quantum_m)) * np.float32(p.quantum_m)
        invalid = ~valid | (band & ~fly) | (rng.random(z.shape, dtype=np.float32) < p.dropout)
        b = p.border_px
        if b:
            invalid[:b, :] = invalid[-b:, :] = True
            invalid[:, :b] = invalid[:, -b:] = True
        out[invalid] = 0.0
        return out.astype(np.float32)

    def colour(self, rgb: np.ndarray) -> np.ndarray:
        p, rng = self.params, self.rng
        gain = ((1.0 + rng.normal(0.0, p.exposure_jitter)) * (1.0 + rng.normal(0.0, p.white_balance_jitter, 3))).astype(np.float32)
        x = rgb.astype(np.float32) * gain
        var = np.clip(x, 0.0, None) * np.float32(255.0 / p.full_well) + np.float32(p.read_noise ** 2)
        x += rng.standard_normal(x.shape, dtype=np.float32) * np.sqrt(var)
        return np.clip(np.rint(x), 0, 255).astype(np.uint8)


def _kernel(r: int) -> np.ndarray:
    return np.ones((2 * r + 1, 2 * r + 1), np.uint8)


def _min_filter(a: np.ndarray, r: int) -> np.ndarray:
    """The smallest value within r pixels (OpenCV's erosion; outside the image counts as +inf)."""
    import cv2
    return cv2.erode(a.astype(np.float32, copy=False), _kernel(r), borderType=cv2.BORDER_CONSTANT, borderValue=np.inf)


def _max_filter(a: np.ndarray, r: int) -> np.ndarray:
    import cv2
    return cv2.dilate(a.astype(np.float32, copy=False), _kernel(r), borderType=cv2.BORDER_CONSTANT, borderValue=0.0)


def _dilate(mask: np.ndarray, r: int) -> np.ndarray:
    return _max_filter(mask.astype(np.float32), r) > 0
