"""A cell's camera calibration from a ChArUco board (charuco.py), as `./mde calibrate --cell`
solves it from what a real cell delivers: each camera's images and camera_info, and the arm's
reported grasp-frame pose of each wrist-camera image. Never a camera's true pose.

- wrist camera (eye in hand): each image's board pose T_cam_board from its corners (solvePnP),
  then OpenCV's hand-eye solvers: `calibrateRobotWorldHandEye` (X, the camera in the grasp frame,
  and Z, the board in the world, together; methods SHAH, LI) and `calibrateHandEye` (X; methods
  TSAI, PARK, HORAUD, ANDREFF, DANIILIDIS, with Z the mean of G_k X T_cam_board). The candidate
  that reprojects the corners best is taken (no truth needed to choose). `refine=True` then runs
  calibrate.py's least squares over every corner's reprojection from it (the solver
  `./mde calibrate` used alone before the board had ids): bench/bench_cell_calibration.py prints
  both side by side.
- fixed camera (eye to hand): the board's corners averaged by id over several frames, solvePnP,
  chained with Z: the camera in world = Z inv(T_cam_board). `refine=True` adds calibrate.py's fit
  of the board face's depth (the tilt a far camera cannot see in the corners alone).

Refused (CalibrationFailed, one line that says what to change): no images, the board seen in no
image, too few poses that see it, poses that turn about one axis only, a residual over the limit.
Plain Python (numpy, OpenCV, scipy), no ROS.
"""
from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field

import numpy as np
from mde_core.charuco import CharucoTarget

from .calibrate import (
    MIN_HAND_VIEWS,
    CalibrationFailed,
    CameraFit,
    Observation,
    _angle_deg,
    _check_views,
    _grasp_pose,
    _inv,
    _k,
    _pose,
    _project,
    _rotvec_matrix,
    face_depth_rays,
)
from .calibration import Calibration, CameraMount

MAX_RMS_PX = 1.0          # a camera whose corners reproject worse than this (rms) is refused
HAND_EYE_METHODS = ('SHAH', 'LI', 'TSAI', 'PARK', 'HORAUD', 'ANDREFF', 'DANIILIDIS')
CORNER_SIGMA_PX = 0.15    # the corners' weight in the depth fit (as calibrate.py's; the depth's is face_depth_rays')

__all__ = ['MAX_RMS_PX', 'MIN_HAND_VIEWS', 'BoardView', 'CalibrationFailed', 'CellCalibration', 'board_middle',
           'calibrate_cell', 'detect_views', 'score']


@dataclass
class BoardView:
    """One image's board corners: ids, pixels, and what the cell reported beside the image."""
    ids: np.ndarray
    pixels: np.ndarray
    intrinsics: tuple[float, float, float, float]
    distortion: np.ndarray | None
    grasp: np.ndarray | None          # T_world_grasp of the image's instant (wrist camera)
    depth: np.ndarray | None = None


@dataclass
class CellCalibration:
    calibration: Calibration
    fits: dict[str, CameraFit]
    target_in_world: np.ndarray               # T_world_board, estimated
    methods: dict[str, str] = field(default_factory=dict)     # camera: how it was solved
    candidates: dict[str, dict[str, CameraMount]] = field(default_factory=dict)   # every solver's estimate, for the bench


def detect_views(views: Iterable[Observation], target: CharucoTarget, *, hand: bool) -> tuple[list[BoardView], int]:
    """(the views the board was found in, how many views there were)."""
    out, n = [], 0
    for obs in views:
        n += 1
        found = target.detect(obs.rgb)
        if found is None:
            continue
        pixels = found[1]
        dist = getattr(obs, 'distortion', None)
        if dist is not None and np.any(dist):
            # the corners where an ideal pinhole camera of the same K would see them
            import cv2
            k = _k(obs.intrinsics)
            pixels = cv2.undistortPoints(pixels.reshape(-1, 1, 2), k, np.asarray(dist, float), P=k).reshape(-1, 2)
        fx, fy, cx, cy = (float(v) for v in obs.intrinsics)
        out.append(BoardView(found[0], pixels, (fx, fy, cx, cy), None, _grasp_pose(obs) if hand else None,
                             getattr(obs, 'depth', None)))
    return out, n


def _pnp(target: CharucoTarget, v: BoardView) -> np.ndarray | None:
    import cv2
    obj = target.object_points()[v.ids]
    img = v.pixels
    ok, rvec, tvec = cv2.solvePnP(obj, img, _k(v.intrinsics), v.distortion, flags=cv2.SOLVEPNP_IPPE)
    if not ok:
        ok, rvec, tvec = cv2.solvePnP(obj, img, _k(v.intrinsics), v.distortion, flags=cv2.SOLVEPNP_ITERATIVE)
        if not ok:
            return None
    rvec, tvec = cv2.solvePnPRefineLM(obj, img, _k(v.intrinsics), v.distortion, rvec, tvec)
    t = _pose(_rotvec_matrix(rvec), tvec.reshape(3))
    return t if t[2, 3] > 0 else None


def _reproject(target: CharucoTarget, v: BoardView, t_cam_board: np.ndarray) -> np.ndarray:
    """Per-corner pixel errors (M,) of one view under a board pose in its camera."""
    obj = target.object_points()[v.ids]
    if v.distortion is not None and np.any(v.distortion):
        import cv2
        rvec = cv2.Rodrigues(t_cam_board[:3, :3])[0]
        proj = cv2.projectPoints(obj, rvec, t_cam_board[:3, 3], _k(v.intrinsics), v.distortion)[0].reshape(-1, 2)
    else:
        proj = _project((t_cam_board[:3, :3] @ obj.T).T + t_cam_board[:3, 3], v.intrinsics)
    return np.linalg.norm(proj - v.pixels, axis=1)


def _hand_errors(target: CharucoTarget, views: Sequence[BoardView], x: np.ndarray, z: np.ndarray) -> list[np.ndarray]:
    assert all(v.grasp is not None for v in views)
    return [_reproject(target, v, _inv(v.grasp @ x) @ z) for v in views]


def _fit(camera: str, mount: CameraMount, errors: list[np.ndarray], total: int) -> CameraFit:
    err = np.concatenate(errors) if errors else np.zeros(1)
    return CameraFit(camera, mount, float(np.sqrt(np.mean(err ** 2))), float(err.max()), len(errors), total,
                     [float(np.sqrt(np.mean(e ** 2))) for e in errors])


# --- the wrist camera ---------------------------------------------------------------------------
def _opencv_hand_eye(grasps: list[np.ndarray], boards: list[np.ndarray]) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """{method: (X = T_grasp_camera, Z = T_world_board)} from every OpenCV solver that answers."""
    import cv2
    out = {}
    g_r = [g[:3, :3] for g in grasps]
    g_t = [g[:3, 3].reshape(3, 1) for g in grasps]
    b_r = [b[:3, :3] for b in boards]
    b_t = [b[:3, 3].reshape(3, 1) for b in boards]
    inv_g = [_inv(g) for g in grasps]
    for name in HAND_EYE_METHODS:
        try:
            if name in ('SHAH', 'LI'):
                # OpenCV's "world" is the board: world2cam = T_cam_board, base2gripper = inv(G)
                r_bw, t_bw, r_gc, t_gc = cv2.calibrateRobotWorldHandEye(
                    b_r, b_t, [g[:3, :3] for g in inv_g], [g[:3, 3].reshape(3, 1) for g in inv_g],
                    method=getattr(cv2, f'CALIB_ROBOT_WORLD_HAND_EYE_{name}'))
                x = _inv(_pose(np.asarray(r_gc), np.asarray(t_gc).reshape(3)))
                z = _inv(_pose(np.asarray(r_bw), np.asarray(t_bw).reshape(3)))
            else:
                r_cg, t_cg = cv2.calibrateHandEye(g_r, g_t, b_r, b_t, method=getattr(cv2, f'CALIB_HAND_EYE_{name}'))
                x = _pose(np.asarray(r_cg), np.asarray(t_cg).reshape(3))
                zs = [g @ x @ b for g, b in zip(grasps, boards)]
                z = _mean_pose(zs)
        except cv2.error:
            continue
        if np.all(np.isfinite(x)) and np.all(np.isfinite(z)) and abs(np.linalg.det(x[:3, :3]) - 1.0) < 1e-3:
            out[name] = (x, z)
    return out


def _mean_pose(poses: Sequence[np.ndarray]) -> np.ndarray:
    """The chordal mean of rotations (SVD) and the mean of positions."""
    u, _, vt = np.linalg.svd(sum(p[:3, :3] for p in poses))
    r = u @ vt
    if np.linalg.det(r) < 0:
        u[:, -1] *= -1
        r = u @ vt
    return _pose(r, np.mean([p[:3, 3] for p in poses], axis=0))


def _refine_hand(target: CharucoTarget, views: Sequence[BoardView], x0: np.ndarray, z0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """calibrate.py's least squares: X and Z together over every corner's reprojection."""
    from scipy.optimize import least_squares

    def unpack(p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return (_pose(_rotvec_matrix(p[0:3]) @ x0[:3, :3], x0[:3, 3] + p[3:6]),
                _pose(_rotvec_matrix(p[6:9]) @ z0[:3, :3], z0[:3, 3] + p[9:12]))

    obj = target.object_points()

    def residuals(p: np.ndarray) -> np.ndarray:
        x, z = unpack(p)
        out = []
        for v in views:
            t = _inv(v.grasp @ x) @ z
            pts = (t[:3, :3] @ obj[v.ids].T).T + t[:3, 3]
            out.append((_project(pts, v.intrinsics) - v.pixels).ravel())
        return np.concatenate(out)

    sol = least_squares(residuals, np.zeros(12), method='lm', x_scale='jac')
    return unpack(sol.x)


def calibrate_hand(views: Iterable[Observation], target: CharucoTarget, *, refine: bool = True,
                   camera: str = 'hand_camera') -> tuple[CameraFit, np.ndarray, str, dict[str, CameraMount]]:
    """(fit, T_world_board, method, {solver: estimate}) of the wrist camera."""
    found, total = detect_views(views, target, hand=True)
    posed = [(v, t) for v in found if (t := _pnp(target, v)) is not None]
    _check_views(camera, len(posed), total, [v.grasp for v, _ in posed])      # type: ignore[misc]
    used = [v for v, _ in posed]
    solved = _opencv_hand_eye([v.grasp for v in used], [t for _, t in posed])   # type: ignore[misc]
    if not solved:
        raise CalibrationFailed(f'{camera}: no OpenCV hand-eye solver found a transform from {len(used)} poses: '
                                'add poses tilted in different directions')
    scored = {name: float(np.sqrt(np.mean(np.concatenate(_hand_errors(target, used, x, z)) ** 2)))
              for name, (x, z) in solved.items()}
    best = min(scored, key=lambda n: scored[n])
    x, z = solved[best]
    candidates = {f'opencv {n}': CameraMount('grasp', xz[0][:3, 3].copy(), xz[0][:3, :3].copy()) for n, xz in solved.items()}
    method = f'OpenCV {"calibrateRobotWorldHandEye" if best in ("SHAH", "LI") else "calibrateHandEye"} ({best})'
    if refine:
        x, z = _refine_hand(target, used, x, z)
        candidates['refined'] = CameraMount('grasp', x[:3, 3].copy(), x[:3, :3].copy())
        method += ', refined by least squares on the reprojection error'
    mount = CameraMount('grasp', x[:3, 3].copy(), x[:3, :3].copy())
    return _fit(camera, mount, _hand_errors(target, used, x, z), total), z, method, candidates


# --- the fixed camera ----------------------------------------------------------------------------
def _average_frames(found: Sequence[BoardView]) -> BoardView:
    """The corners seen in at least half the frames, averaged by id (a still board: the noise
    averages out)."""
    ids = np.unique(np.concatenate([v.ids for v in found]))
    keep, px = [], []
    for i in ids:
        pts = [v.pixels[np.searchsorted(v.ids, i)] for v in found if i in v.ids]
        if len(pts) * 2 >= len(found):
            keep.append(i)
            px.append(np.mean(pts, axis=0))
    ref = found[0]
    return BoardView(np.asarray(keep, int), np.asarray(px, float).reshape(-1, 2), ref.intrinsics, ref.distortion, None)


def calibrate_fixed(views: Iterable[Observation], target: CharucoTarget, target_in_world: np.ndarray, *,
                    refine: bool = True, camera: str = 'overhead_camera') -> tuple[CameraFit, str, dict[str, CameraMount]]:
    views = list(views)
    found, total = detect_views(views, target, hand=False)
    if total == 0:
        raise CalibrationFailed(f'{camera}: no images to calibrate from')
    if not found:
        raise CalibrationFailed(f'{camera}: the board was found in none of its {total} images: is it in view, lit '
                                'and not covered by the arm?')
    mean = _average_frames(found)
    if len(mean.ids) < 6:
        raise CalibrationFailed(f'{camera}: too few of the board\'s corners are seen steadily ({len(mean.ids)}): '
                                'is the board still and in full view?')
    t = _pnp(target, mean)
    if t is None:
        raise CalibrationFailed(f'{camera}: the board\'s corners give no pose in front of the camera')
    world = target_in_world @ _inv(t)
    candidates = {'opencv solvePnP': CameraMount('world', world[:3, 3].copy(), world[:3, :3].copy())}
    method = 'OpenCV solvePnP on the corners averaged over the frames'
    depths = [np.asarray(v.depth, float) for v in views if getattr(v, 'depth', None) is not None]
    if refine and depths:
        world = _refine_with_depth(world, found, depths, target, target_in_world)
        candidates['refined'] = CameraMount('world', world[:3, 3].copy(), world[:3, :3].copy())
        method += ', refined with the board face\'s depth (least squares)'
    t_cam_board = _inv(world) @ target_in_world
    errors = [_reproject(target, v, t_cam_board) for v in found]
    return (_fit(camera, CameraMount('world', world[:3, 3].copy(), world[:3, :3].copy()), errors, total), method,
            candidates)


def _refine_with_depth(world0: np.ndarray, frames: Sequence[BoardView], depths: list[np.ndarray], target: CharucoTarget,
                       target_in_world: np.ndarray) -> np.ndarray:
    """calibrate.py's fit for the fixed camera: every frame's corners and the board face's depth
    (averaged over the frames) together; the board's plane in world is Z's."""
    from scipy.optimize import least_squares
    intr = frames[0].intrinsics
    obj = target.object_points()
    w, h = target.size
    inset = 0.5 * target.square
    outline = np.array([[inset, inset, 0.0], [w - inset, inset, 0.0], [w - inset, h - inset, 0.0], [inset, h - inset, 0.0]])
    face = face_depth_rays(world0, outline, target_in_world, depths, intr)
    if face is None:
        return world0
    rays, weight = face
    normal, origin = target_in_world[:3, 2], target_in_world[:3, 3]
    world_pts = [(target_in_world[:3, :3] @ obj[f.ids].T).T + target_in_world[:3, 3] for f in frames]

    def unpack(p: np.ndarray) -> np.ndarray:
        return _pose(_rotvec_matrix(p[:3]) @ world0[:3, :3], world0[:3, 3] + p[3:])

    def residuals(p: np.ndarray) -> np.ndarray:
        wp = unpack(p)
        cam = _inv(wp)
        corner = np.concatenate([(_project((cam[:3, :3] @ pts.T).T + cam[:3, 3], intr) - f.pixels).ravel()
                                 for f, pts in zip(frames, world_pts)]) / CORNER_SIGMA_PX
        plane = (((wp[:3, :3] @ rays.T).T + wp[:3, 3] - origin) @ normal) * weight
        return np.concatenate([corner, plane])

    sol = least_squares(residuals, np.zeros(6), method='trf', loss='soft_l1', f_scale=3.0, x_scale='jac')
    return unpack(sol.x)


# --- both ----------------------------------------------------------------------------------------
def calibrate_cell(fixed_views: Iterable[Observation], hand_views: Iterable[Observation], target: CharucoTarget, *,
                   refine_hand: bool = True, refine_fixed: bool = True, max_rms_px: float = MAX_RMS_PX,
                   fixed_camera: str = 'overhead_camera', hand_camera: str = 'hand_camera') -> CellCalibration:
    """Both cameras: the wrist camera (and with it the board's pose), then the fixed camera."""
    hand, z, hand_method, hand_cands = calibrate_hand(hand_views, target, refine=refine_hand, camera=hand_camera)
    fixed, fixed_method, fixed_cands = calibrate_fixed(fixed_views, target, z, refine=refine_fixed, camera=fixed_camera)
    for fit in (hand, fixed):
        if fit.rms_px > max_rms_px:
            raise CalibrationFailed(f'{fit.camera}: the board\'s corners reproject with {fit.rms_px:.2f} px rms, over the '
                                    f'limit of {max_rms_px:g} px: did the board or the camera move during the calibration, '
                                    'or is camera_info not this camera\'s?')
    cal = Calibration({fixed_camera: fixed.mount, hand_camera: hand.mount})
    return CellCalibration(cal, {fixed_camera: fixed, hand_camera: hand}, z,
                           {hand_camera: hand_method, fixed_camera: fixed_method},
                           {hand_camera: hand_cands, fixed_camera: fixed_cands})


def score(calibration: Calibration, fixed_views: Iterable[Observation], hand_views: Iterable[Observation],
          target: CharucoTarget, *, fixed_camera: str = 'overhead_camera', hand_camera: str = 'hand_camera') -> float:
    """How well a calibration explains these images: the rms reprojection error (px) of every
    corner of both cameras with the calibration's mounts held and only the board's pose fitted.
    Compares the current file with a new estimate on the same images."""
    from scipy.optimize import least_squares
    hand, _ = detect_views(hand_views, target, hand=True)
    fixed, _ = detect_views(fixed_views, target, hand=False)
    xm, fm = calibration.mount(hand_camera), calibration.mount(fixed_camera)
    x = _pose(xm.rotation, xm.position)
    f = _pose(fm.rotation, fm.position)
    starts = [v.grasp @ x @ t for v in hand if (t := _pnp(target, v)) is not None]
    starts += [f @ t for v in fixed if (t := _pnp(target, v)) is not None]
    if not starts:
        return math.inf
    z0 = _mean_pose(starts)
    obj = target.object_points()

    def residuals(p: np.ndarray) -> np.ndarray:
        z = _pose(_rotvec_matrix(p[:3]) @ z0[:3, :3], z0[:3, 3] + p[3:])
        out = [(_project(((t := _inv(v.grasp @ x) @ z)[:3, :3] @ obj[v.ids].T).T + t[:3, 3], v.intrinsics) - v.pixels).ravel()
               for v in hand]
        tf = _inv(f) @ z
        out += [(_project((tf[:3, :3] @ obj[v.ids].T).T + tf[:3, 3], v.intrinsics) - v.pixels).ravel() for v in fixed]
        return np.concatenate(out)

    sol = least_squares(residuals, np.zeros(6), method='lm')
    r = residuals(sol.x).reshape(-1, 2)
    return float(np.sqrt(np.mean(np.sum(r ** 2, axis=1))))


def board_middle(fixed_views: Iterable[Observation], target: CharucoTarget, fixed_mount: CameraMount) -> np.ndarray:
    """Where the board's middle is in world as a fixed camera at `fixed_mount` sees it (the
    current or design calibration: to aim the wrist camera, never for the estimate)."""
    found, total = detect_views(fixed_views, target, hand=False)
    if not found:
        raise CalibrationFailed(f'the board was found in none of the fixed camera\'s {total} images: is it on the table, '
                                'in view and not covered by the arm?')
    t = _pnp(target, _average_frames(found))
    if t is None:
        raise CalibrationFailed('the board\'s corners give no pose in front of the fixed camera')
    w, h = target.size
    world = _pose(fixed_mount.rotation, fixed_mount.position) @ t
    return world[:3, :3] @ np.array([w / 2.0, h / 2.0, 0.0]) + world[:3, 3]


def angle_between(a: CameraMount, b: CameraMount) -> float:
    return _angle_deg(a.rotation, b.rotation)
