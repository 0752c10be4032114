"""Colour segmentation in HSV (OpenCV: H 0..179, S and V 0..255).

Saturation, not brightness, separates the painted rods from the grey table, the white arm and
shadows, so the ranges ask for clear saturation and accept a wide range of values (shaded side
faces are darker). The saturation floor is moderate (60 of 255): a brightly lit top face washes a
red bar out to pink (saturation 70-120 seen in MuJoCo), while grey and white stay below 25.
Red wraps around hue 0 and needs two ranges.
"""
from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

HsvRange = tuple[tuple[int, int, int], tuple[int, int, int]]

COLOR_RANGES: dict[str, list[HsvRange]] = {
    'red': [((0, 60, 40), (7, 255, 255)), ((173, 60, 40), (179, 255, 255))],
    'blue': [((102, 60, 30), (130, 255, 255))],
    'green': [((45, 60, 30), (80, 255, 255))],
    'yellow': [((22, 60, 60), (35, 255, 255))],
}


def to_hsv(rgb: np.ndarray) -> np.ndarray:
    return cv2.cvtColor(rgb, cv2.COLOR_RGB2HSV)


def color_mask(hsv: np.ndarray, color: str, ranges: dict[str, list[HsvRange]] | None = None) -> np.ndarray:
    """uint8 mask (0/255) of the pixels in the colour's HSV ranges."""
    table = COLOR_RANGES if ranges is None else ranges
    if color not in table:
        raise KeyError(f'no HSV range for colour {color!r} (have {sorted(table)})')
    if not table[color]:
        raise ValueError(f'the HSV ranges of colour {color!r} are an empty list')
    (lo, hi), *more = table[color]
    mask = cv2.inRange(hsv, np.array(lo, np.uint8), np.array(hi, np.uint8))
    for lo, hi in more:
        mask = cv2.bitwise_or(mask, cv2.inRange(hsv, np.array(lo, np.uint8), np.array(hi, np.uint8)))
    return mask


@dataclass
class Blobs:
    """The significant connected pieces of one colour's mask."""
    v: np.ndarray          # row of every kept pixel
    u: np.ndarray          # column of every kept pixel
    pieces: int            # number of kept connected components
    areas: list[int]       # their pixel counts, largest first
    touches_border: bool   # a kept piece reaches the image's outermost rows/columns


def significant_blobs(mask: np.ndarray, *, min_area: int, min_fraction: float = 0.05) -> Blobs | None:
    """Connected components of a mask, dropping specks (anti-aliasing, reflections).

    A piece is kept if it has at least `min_area` pixels and at least `min_fraction` of the largest
    piece: an occluder (the hand, another rod) can cut one rod into several large pieces, which
    must all be kept so that the rod's full extent is still measured.
    """
    h, w = mask.shape
    # Work on the mask's bounding box: the rods cover a small part of the image, and labelling
    # and listing pixels cost in proportion to the area processed.
    x0, y0, bw, bh = cv2.boundingRect(mask)
    if bw == 0 or bh == 0:
        return None
    crop = mask[y0:y0 + bh, x0:x0 + bw]
    n, labels, stats, _ = cv2.connectedComponentsWithStats(crop, connectivity=8)
    if n <= 1:
        return None
    areas = stats[1:, cv2.CC_STAT_AREA]
    largest = int(areas.max())
    keep = [i + 1 for i, a in enumerate(areas) if a >= min_area and a >= min_fraction * largest]
    if not keep:
        return None
    kept = labels == keep[0] if len(keep) == 1 else np.isin(labels, keep)
    v, u = np.nonzero(kept)
    v += y0
    u += x0
    touches = bool(v.min() == 0 or u.min() == 0 or v.max() == h - 1 or u.max() == w - 1)
    return Blobs(v, u, len(keep), sorted((int(stats[i, cv2.CC_STAT_AREA]) for i in keep), reverse=True), touches)
