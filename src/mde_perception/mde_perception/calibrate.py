"""Estimating a cell's camera calibration from what the cell observes by itself, as a lab does it:
a checkerboard target lies still on the table; the arm moves the wrist camera through poses that
look at it; the fixed camera sees it too.

- wrist camera (eye in hand): its hand-eye transform X (camera in the grasp frame) and the
  target's pose Z in the world, together, from the target's corners in each image and the arm's
  reported grasp-frame pose G_k of that image: a corner P of the target is seen at
  project(inv(G_k X) Z P). Started from the design (the nominal calibration) and each image's
  own solvePnP, refined by least squares over the reprojection error of every corner of every
  image (the robot poses taken as exact: the arm's repeatability, 0.1 mm, is below what the
  images resolve).
- fixed camera (eye to hand): the target's corners averaged over several frames (each frame its
  own noise), solvePnP with the camera's intrinsics, chained with the target's pose Z from the
  wrist camera: the camera in world = Z inv(T_camera_target).

Input: the images (as delivered, with their noise), each camera's intrinsics from its
camera_info (fx, fy, cx, cy; no distortion) and the grasp-frame poses the arm reports; never a
camera's true pose. Output: a Calibration (calibration.py) and each camera's residuals.
Plain Python (numpy, OpenCV, scipy), no ROS.
"""
from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np
from mde_core.geometry import quat_to_matrix

from .calibration import Calibration, CalibrationError, CameraMount

MIN_HAND_VIEWS = 4        # a hand-eye problem needs rotations about two axes; 4 leaves some redundancy
MIN_ROTATION_DEG = 5.0    # the poses' rotations must span at least this much, about two axes


class CalibrationFailed(CalibrationError):
    """The observations cannot give a calibration (target not seen, too few or too alike poses);
    the message says which camera and what to change."""


@dataclass(frozen=True)
class Target:
    """A checkerboard: `corners` inner corners (x, y) of squares of side `square` (m). Its frame:
    origin at the first inner corner, x along a row, z out of the printed face."""
    corners: tuple[int, int] = (7, 6)
    square: float = 0.030
    margin: float = 1.5           # the flat printed face reaches this many squares beyond the outer corners

    def object_points(self) -> np.ndarray:
        nx, ny = self.corners
        j, i = np.mgrid[0:ny, 0:nx]
        return np.column_stack([i.ravel() * self.square, j.ravel() * self.square, np.zeros(nx * ny)])


class Observation(Protocol):
    """One image and what the cell reports beside it (panda_emulation.calibration_cell.View has these)."""
    camera: str
    rgb: np.ndarray
    depth: np.ndarray                                  # m, planar; 0 where invalid (the fixed camera's is used)
    intrinsics: tuple[float, float, float, float]     # fx, fy, cx, cy (px)
    ee_position: np.ndarray
    ee_quaternion: np.ndarray


@dataclass
class CameraFit:
    """One camera's estimate and how well it explains its images."""
    camera: str
    mount: CameraMount
    rms_px: float                 # reprojection error over every corner used
    max_px: float
    views_used: int
    views_total: int
    per_view_rms_px: list[float] = field(default_factory=list)

    def line(self) -> str:
        return (f'{self.camera}: {self.views_used}/{self.views_total} images used, reprojection error '
                f'rms {self.rms_px:.3f} px, max {self.max_px:.3f} px')


@dataclass
class CalibrationResult:
    calibration: Calibration
    fits: dict[str, CameraFit]
    target_in_world: tuple[np.ndarray, np.ndarray]    # (position, rotation) of the target, estimated


# --- detection --------------------------------------------------------------------------------
def detect(rgb: np.ndarray, target: Target) -> np.ndarray | None:
    """The target's inner corners (N x 2, px, row by row) in an image, or None when not found.
    OpenCV's sector-based detector (robust to noise, subpixel by itself); the classic detector
    with cornerSubPix where it fails."""
    import cv2
    grey = cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY) if rgb.ndim == 3 else rgb
    ok, corners = cv2.findChessboardCornersSB(grey, target.corners, flags=cv2.CALIB_CB_ACCURACY)
    if not ok:
        ok, corners = cv2.findChessboardCorners(grey, target.corners)
        if not ok:
            return None
        corners = cv2.cornerSubPix(grey, corners, (5, 5), (-1, -1),
                                   (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 40, 0.001))
    return corners.reshape(-1, 2).astype(float)


def _orderings(corners: np.ndarray, target: Target) -> list[np.ndarray]:
    """The corner orders a detector may return for one board: as is, turned a half turn, and
    the two mirrored ones (rejected later: they put the board's face away from the camera)."""
    nx, ny = target.corners
    grid = corners.reshape(ny, nx, 2)
    return [grid.reshape(-1, 2), grid[::-1, ::-1].reshape(-1, 2), grid[::-1, :].reshape(-1, 2), grid[:, ::-1].reshape(-1, 2)]


# --- geometry ---------------------------------------------------------------------------------
def _k(intr: Sequence[float]) -> np.ndarray:
    fx, fy, cx, cy = intr
    return np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])


def _pose(rot: np.ndarray, pos: np.ndarray) -> np.ndarray:
    t = np.eye(4)
    t[:3, :3], t[:3, 3] = rot, pos
    return t


def _inv(t: np.ndarray) -> np.ndarray:
    r, p = t[:3, :3], t[:3, 3]
    return _pose(r.T, -r.T @ p)


def _rotvec_matrix(v: np.ndarray) -> np.ndarray:
    import cv2
    return cv2.Rodrigues(np.asarray(v, dtype=float).reshape(3, 1))[0]


def _angle_deg(a: np.ndarray, b: np.ndarray) -> float:
    c = (np.trace(a.T @ b) - 1.0) / 2.0
    return math.degrees(math.acos(max(-1.0, min(1.0, c))))


def _project(points_cam: np.ndarray, intr: Sequence[float]) -> np.ndarray:
    fx, fy, cx, cy = intr
    z = points_cam[:, 2]
    return np.column_stack([fx * points_cam[:, 0] / z + cx, fy * points_cam[:, 1] / z + cy])


def _solve_pnp(obj: np.ndarray, img: np.ndarray, intr: Sequence[float]) -> tuple[np.ndarray, float] | None:
    """T_camera_target from one image's corners, with its rms reprojection error; None if the
    solution puts the board behind the camera or shows its back (a mirrored corner order)."""
    import cv2
    ok, rvec, tvec = cv2.solvePnP(obj, img, _k(intr), None, flags=cv2.SOLVEPNP_ITERATIVE)
    if not ok:
        return None
    rvec, tvec = cv2.solvePnPRefineLM(obj, img, _k(intr), None, rvec, tvec)
    t = _pose(_rotvec_matrix(rvec), tvec.reshape(3))
    if t[2, 3] <= 0 or t[:3, 2] @ t[:3, 3] >= 0:      # the printed face (+z) must face the camera
        return None
    pts = (t[:3, :3] @ obj.T).T + t[:3, 3]
    return t, float(np.sqrt(np.mean(np.sum((_project(pts, intr) - img) ** 2, axis=1))))


def _grasp_pose(obs: Observation) -> np.ndarray:
    return _pose(quat_to_matrix(np.asarray(obs.ee_quaternion, dtype=float)), np.asarray(obs.ee_position, dtype=float))


# --- the wrist camera: hand-eye X and the target's pose Z together -------------------------------
def calibrate_hand(views: Iterable[Observation], target: Target, nominal: CameraMount, *,
                   camera: str = 'hand_camera') -> tuple[CameraFit, np.ndarray]:
    """(the wrist camera's fit, T_world_target) from images of the still target."""
    from scipy.optimize import least_squares
    views = list(views)
    obj = target.object_points()
    x0 = _pose(nominal.rotation, nominal.position)
    # each image's candidates: (corner order, T_world_target through the design hand-eye)
    seen: list[tuple[np.ndarray, Sequence[float], list[tuple[np.ndarray, np.ndarray]]]] = []
    for obs in views:
        corners = detect(obs.rgb, target)
        if corners is None:
            continue
        g = _grasp_pose(obs)
        cands = [(order, g @ x0 @ sol[0]) for order in _orderings(corners, target)
                 if (sol := _solve_pnp(obj, order, obs.intrinsics)) is not None]
        if cands:
            seen.append((g, obs.intrinsics, cands))
    # The target lies still: the images that agree on where it is are right. The largest group of
    # candidates that agree (there are two, a half turn apart: take the one with x towards +x)
    # sets the target's frame; an image with no candidate in it (a corner grid found on part of
    # the board, cut by the image's edge) is left out.
    every = [z for _, _, cands in seen for _, z in cands]
    used: list[tuple[np.ndarray, np.ndarray, Sequence[float]]] = []    # (G_k, corners, intrinsics)
    z_all = []
    z_ref = max(every, key=lambda z: (sum(_agrees(z, o) for o in every), z[0, 0])) if every else np.eye(4)
    for g, intr, cands in seen:
        order, z = min(cands, key=lambda c: _pose_distance(c[1], z_ref))
        if _agrees(z, z_ref):
            used.append((g, order, intr))
            z_all.append(z)
    _check_views(camera, len(used), len(views), [u[0] for u in used])
    z0 = z_all[0].copy()
    z0[:3, 3] = np.mean([z[:3, 3] for z in z_all], axis=0)

    def unpack(p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        x = _pose(_rotvec_matrix(p[0:3]) @ x0[:3, :3], x0[:3, 3] + p[3:6])
        z = _pose(_rotvec_matrix(p[6:9]) @ z0[:3, :3], z0[:3, 3] + p[9:12])
        return x, z

    def residuals(p: np.ndarray) -> np.ndarray:
        x, z = unpack(p)
        out = []
        for g, img, intr in used:
            t = _inv(g @ x) @ z
            out.append((_project((t[:3, :3] @ obj.T).T + t[:3, 3], intr) - img).ravel())
        return np.concatenate(out)

    sol = least_squares(residuals, np.zeros(12), method='lm', x_scale='jac')
    x, z = unpack(sol.x)
    err = np.linalg.norm(residuals(sol.x).reshape(-1, 2), axis=1)
    per_view = [float(np.sqrt(np.mean(e ** 2))) for e in np.split(err, len(used))]
    fit = CameraFit(camera, CameraMount('grasp', x[:3, 3].copy(), x[:3, :3].copy()), float(np.sqrt(np.mean(err ** 2))),
                    float(err.max()), len(used), len(views), per_view)
    return fit, z


def _pose_distance(a: np.ndarray, b: np.ndarray) -> float:
    """Degrees plus centimetres between two poses."""
    return _angle_deg(a[:3, :3], b[:3, :3]) + 100.0 * float(np.linalg.norm(a[:3, 3] - b[:3, 3]))


def _agrees(a: np.ndarray, b: np.ndarray) -> bool:
    """Two estimates of the still target's pose that the design hand-eye's error (mm, tenths of a
    degree) could explain."""
    return bool(np.linalg.norm(a[:3, 3] - b[:3, 3]) < 0.015 and _angle_deg(a[:3, :3], b[:3, :3]) < 3.0)


def _check_views(camera: str, n_used: int, n_total: int, grasp_poses: list[np.ndarray]) -> None:
    if n_total == 0:
        raise CalibrationFailed(f'{camera}: no images to calibrate from')
    if n_used == 0:
        raise CalibrationFailed(f'{camera}: the target was found in none of its {n_total} images: is it in view, '
                                'lit and not covered?')
    if n_used < MIN_HAND_VIEWS:
        raise CalibrationFailed(f'{camera}: the target was found in only {n_used} of {n_total} images; the hand-eye '
                                f'transform needs at least {MIN_HAND_VIEWS}, with rotations about different axes: add poses')
    import cv2
    r0 = grasp_poses[0][:3, :3]
    turns = [cv2.Rodrigues(r0.T @ g[:3, :3])[0].ravel() for g in grasp_poses[1:]]
    # the turns' spread across their second direction (rms, deg): near zero when all are about one axis
    second = np.linalg.svd(np.array(turns), compute_uv=False)[1] if len(turns) >= 2 else 0.0
    if math.degrees(second / math.sqrt(max(len(turns), 1))) < MIN_ROTATION_DEG:
        raise CalibrationFailed(f'{camera}: the arm\'s poses turn the camera about one axis only (or hardly at all); '
                                'the hand-eye transform needs tilts in different directions')


# --- the fixed camera: from the target of known (estimated) pose -------------------------------
def calibrate_fixed(views: Iterable[Observation], target: Target, target_in_world: np.ndarray, nominal: CameraMount, *,
                    camera: str = 'overhead_camera') -> CameraFit:
    """The fixed camera's pose in world from frames of the still target whose pose in world is
    known (T_world_target, from calibrate_hand)."""
    views = list(views)
    obj = target.object_points()
    found = [(c, obs.intrinsics) for obs in views if (c := detect(obs.rgb, target)) is not None]
    if not views:
        raise CalibrationFailed(f'{camera}: no images to calibrate from')
    if not found:
        raise CalibrationFailed(f'{camera}: the target was found in none of its {len(views)} images: is it in view '
                                'and not covered by the arm?')
    nominal_pose = _pose(nominal.rotation, nominal.position)
    ref, intr = found[0]
    best = None
    for order in _orderings(ref, target):
        sol = _solve_pnp(obj, order, intr)
        if sol is None:
            continue
        # the order that puts the target where the wrist camera saw it (the half turn)
        score = _angle_deg((nominal_pose @ sol[0])[:3, :3], target_in_world[:3, :3])
        if best is None or score < best[0]:
            best = (score, order)
    if best is None:
        raise CalibrationFailed(f'{camera}: the target\'s corners give no pose with its face towards the camera')
    ref = best[1]
    frames = [ref]
    for c, _ in found[1:]:   # each frame's order: the one nearest the first frame's
        frames.append(min(_orderings(c, target), key=lambda o: float(np.sum((o - ref) ** 2))))
    mean = np.mean(frames, axis=0)
    sol = _solve_pnp(obj, mean, intr)
    if sol is None:
        raise CalibrationFailed(f'{camera}: the target\'s corners give no pose with its face towards the camera')
    world = _refine_with_depth(target_in_world @ _inv(sol[0]), frames, [obs for obs in views], target, target_in_world, intr)
    t_cam_target = _inv(world) @ target_in_world
    pts = (t_cam_target[:3, :3] @ obj.T).T + t_cam_target[:3, 3]
    proj = _project(pts, intr)
    per_frame = [np.linalg.norm(proj - f, axis=1) for f in frames]
    err = np.concatenate(per_frame)
    return CameraFit(camera, CameraMount('world', world[:3, 3].copy(), world[:3, :3].copy()), float(np.sqrt(np.mean(err ** 2))),
                     float(err.max()), len(found), len(views), [float(np.sqrt(np.mean(e ** 2))) for e in per_frame])


# A fixed camera a metre away sees the target small: from its corners alone, a tilt and a sideways
# shift that keep the target's middle on the same ray cannot be told apart (0.5 deg and 9 mm at 1 m
# move no corner by more than the noise). The depth of the target's face tells the tilt: its plane
# is known in world (the wrist camera measured it). Weights: the corners' and the depth's noise.
CORNER_SIGMA_PX = 0.15
DEPTH_SIGMA_M = 0.003


def face_depth_rays(world0: np.ndarray, outline: np.ndarray, target_in_world: np.ndarray, depths: list[np.ndarray],
                    intr: Sequence[float]) -> tuple[np.ndarray, np.ndarray] | None:
    """The target face's depth, averaged over the frames, as points in the fixed camera's frame
    (N, 3) and their weights (1/sigma, more for pixels valid in more frames): the pixels inside
    `outline` (the face, in the target's frame) as `world0` projects it, valid in at least half
    the frames. None where fewer than 100 are."""
    import cv2
    t0 = _inv(world0) @ target_in_world
    poly = _project((t0[:3, :3] @ outline.T).T + t0[:3, 3], intr)
    mask = np.zeros(depths[0].shape, np.uint8)
    cv2.fillConvexPoly(mask, np.round(poly).astype(np.int32), 1)
    stack = np.stack(depths)
    valid = (stack > 0) & mask.astype(bool)[None]
    count = valid.sum(axis=0)
    v, u = np.nonzero(count >= max(1, len(depths) // 2))
    if len(u) < 100:
        return None
    z = np.where(valid, stack, 0.0).sum(axis=0)[v, u] / count[v, u]
    fx, fy, cx, cy = intr
    return np.column_stack([(u - cx) / fx * z, (v - cy) / fy * z, z]), np.sqrt(count[v, u]) / DEPTH_SIGMA_M


def _refine_with_depth(world0: np.ndarray, frames: list[np.ndarray], views: list[Any], target: Target,
                       target_in_world: np.ndarray, intr: Sequence[float]) -> np.ndarray:
    """The fixed camera's T_world_camera: corners (each frame's) and the target face's depth
    (averaged over the frames) fitted together; world0 (from the corners) where no depth came."""
    from scipy.optimize import least_squares
    depths = [np.asarray(v.depth, dtype=float) for v in views if getattr(v, 'depth', None) is not None]
    obj_world = (target_in_world[:3, :3] @ target.object_points().T).T + target_in_world[:3, 3]
    if not depths:
        return world0
    # the printed face, a margin inside its outline, as the first estimate projects it
    nx, ny = target.corners
    m, sq = target.margin, target.square
    outline = np.array([[-m, -m, 0.0], [nx - 1 + m, -m, 0.0], [nx - 1 + m, ny - 1 + m, 0.0], [-m, ny - 1 + m, 0.0]]) * sq
    face = face_depth_rays(world0, outline, target_in_world, depths, intr)
    if face is None:
        return world0
    rays, weight = face
    normal, origin = target_in_world[:3, 2], target_in_world[:3, 3]

    def unpack(p: np.ndarray) -> np.ndarray:
        return _pose(_rotvec_matrix(p[:3]) @ world0[:3, :3], world0[:3, 3] + p[3:])

    def residuals(p: np.ndarray) -> np.ndarray:
        w = unpack(p)
        cam = _inv(w)
        pts = (cam[:3, :3] @ obj_world.T).T + cam[:3, 3]
        proj = _project(pts, intr)
        corner = np.concatenate([(proj - f).ravel() for f in frames]) / CORNER_SIGMA_PX
        plane = (((w[:3, :3] @ rays.T).T + w[:3, 3] - origin) @ normal) * weight
        return np.concatenate([corner, plane])

    sol = least_squares(residuals, np.zeros(6), method='trf', loss='soft_l1', f_scale=3.0, x_scale='jac')
    return unpack(sol.x)


def calibrate(fixed_views: Iterable[Observation], hand_views: Iterable[Observation], target: Target,
              nominal: Calibration, *, fixed_camera: str = 'overhead_camera', hand_camera: str = 'hand_camera') -> CalibrationResult:
    """Both cameras: the wrist camera's hand-eye transform (and with it the target's pose), then
    the fixed camera from the target. `nominal`: the design poses, the estimate's start."""
    hand, z = calibrate_hand(hand_views, target, nominal.mount(hand_camera), camera=hand_camera)
    fixed = calibrate_fixed(fixed_views, target, z, nominal.mount(fixed_camera), camera=fixed_camera)
    cal = Calibration({fixed_camera: fixed.mount, hand_camera: hand.mount})
    return CalibrationResult(cal, {fixed_camera: fixed, hand_camera: hand}, (z[:3, 3].copy(), z[:3, :3].copy()))


def pose_error(estimate: CameraMount, truth_position: Any, truth_rotation: Any) -> tuple[float, float]:
    """(position error in mm, rotation error in deg) of an estimated mount against a known one
    (emulation only: a real cell has no truth to compare with)."""
    return (float(np.linalg.norm(estimate.position - np.asarray(truth_position))) * 1e3,
            _angle_deg(estimate.rotation, np.asarray(truth_rotation)))
