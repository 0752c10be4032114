"""In-hand camera: is a rod between the fingers?

Colour alone is not enough (the hand camera also sees rods lying on the table below the open
hand), so the rod's pixels are back-projected with the depth image and expressed in the grasp
frame: only points inside the box between the finger pads count. The grasp frame's fingers close
along its y axis (docs/interfaces.md); the box is symmetric in x and z, so it does not matter whether the
frame's z points into or out of the hand.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from mde_core.geometry import quat_to_matrix
from mde_core.tasks import RodSpec

from .camera import CheckedFrame, on_surface
from .rodfit import RodFit, fit_rod
from .segment import HsvRange, color_mask, significant_blobs, to_hsv


@dataclass
class FingerRegion:
    half_x: float = 0.025      # along the pads (the rod's direction when grasped across)
    half_z: float = 0.025      # along the fingers
    margin_y: float = 0.004    # beyond the inner pad faces (gripper_width / 2)
    min_points: int = 25       # rod pixels inside the region needed to say "between the fingers"
    window_x: float = 0.10     # points within this of the grasp point refine the held rod's pose
    min_fit_points: int = 80
    max_points: int = 8000     # a rod right under the camera fills the image: thin the pixels
    max_fit_points: int = 2000


@dataclass
class InHandObservation:
    name: str
    between: bool              # rod pixels with depth inside the finger region
    n_points: int              # how many
    fit: RodFit | None         # the rod's axis line near the fingers, in the world (length unreliable)


def detect_in_hand(frame: CheckedFrame, rods: list[RodSpec], ee_position, ee_quaternion, gripper_width: float,
                   *, region: FingerRegion | None = None,
                   color_ranges: dict[str, list[HsvRange]] | None = None,
                   hsv: np.ndarray | None = None) -> dict[str, InHandObservation]:
    """Per rod, whether it lies between the fingers. Needs depth (the caller checks). `hsv`: the
    frame's HSV image where already made."""
    if frame.depth is None:
        raise ValueError('the rods between the fingers are found in a depth image, and the hand frame has none')
    region = region or FingerRegion()
    hsv = to_hsv(frame.rgb) if hsv is None else hsv
    rot = quat_to_matrix(ee_quaternion)
    ee = np.asarray(ee_position, float)
    half_y = max(float(gripper_width), 0.0) / 2.0 + region.margin_y
    out: dict[str, InHandObservation] = {}
    for spec in rods:
        blobs = significant_blobs(color_mask(hsv, spec.color, color_ranges), min_area=10)
        if blobs is None:
            out[spec.name] = InHandObservation(spec.name, False, 0, None)
            continue
        # Thinning by a fixed stride keeps the counts proportional (scaled back below) and the
        # fit unbiased, at a fraction of the cost.
        step = max(1, -(-len(blobs.u) // region.max_points))
        v, u = blobs.v[::step], blobs.u[::step]
        d = frame.depth[v, u]
        # flying pixels between a rod on the table and the fingers would land between the fingers
        ok = on_surface(frame.depth, blobs.v, blobs.u, v, u, frame.camera.fx)
        pts = frame.camera.back_project(u[ok], v[ok], d[ok])
        local = (pts - ee) @ rot            # grasp-frame coordinates
        lateral = np.abs(local[:, 1]) <= half_y
        vertical = np.abs(local[:, 2]) <= region.half_z
        inside = lateral & vertical & (np.abs(local[:, 0]) <= region.half_x)
        n = int(inside.sum()) * step
        fit = None
        near = lateral & vertical & (np.abs(local[:, 0]) <= region.window_x)
        if n >= region.min_points and near.sum() * step >= region.min_fit_points:
            near_pts = pts[near]
            fit = fit_rod(near_pts[::max(1, -(-len(near_pts) // region.max_fit_points))], np.array(spec.size))
        out[spec.name] = InHandObservation(spec.name, n >= region.min_points, n, fit)
    return out
