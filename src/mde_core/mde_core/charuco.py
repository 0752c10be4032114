"""A ChArUco calibration board (OpenCV's cv2.aruco): a checkerboard whose white squares hold ArUco
markers, so that every corner found has its own id and a view that shows only part of the board
still gives corners of known board coordinates (a tilted wrist camera, the arm over the board).

Board frame (OpenCV's): origin at the board's outer corner of the first square (the image's top
left as generated), x along the first row, y down the image's columns, z into the board (away
from a viewer looking at the printed face). A corner with id i sits at object_points()[i].

Plain Python (numpy, OpenCV), no ROS.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property
from typing import Any

import numpy as np

MIN_CORNERS = 6          # corners a view needs to count (fewer give no stable pose)


@dataclass(frozen=True)
class CharucoTarget:
    """`squares` (columns, rows) of side `square` m, markers of side `marker` m from
    `dictionary` (a cv2.aruco predefined dictionary's name). The default: 9 x 7 squares of 36 mm
    (324 x 252 mm, 48 inner corners), 27 mm 4x4 markers: a 6-cell marker in an 8-cell square,
    so that the board is drawn exactly on a grid of 4.5 mm cells."""
    squares: tuple[int, int] = (9, 7)
    square: float = 0.036
    marker: float = 0.027
    dictionary: str = 'DICT_4X4_50'

    def describe(self) -> str:
        return (f'ChArUco {self.squares[0]}x{self.squares[1]} squares of {self.square * 1e3:g} mm, '
                f'{self.marker * 1e3:g} mm markers ({self.dictionary})')

    @cached_property
    def board(self) -> Any:
        import cv2
        d = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, self.dictionary))
        return cv2.aruco.CharucoBoard(tuple(int(v) for v in self.squares), float(self.square), float(self.marker), d)

    @cached_property
    def _detector(self) -> Any:
        import cv2
        params = cv2.aruco.DetectorParameters()
        params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
        cparams = cv2.aruco.CharucoParameters()
        cparams.minMarkers = 1
        return cv2.aruco.CharucoDetector(self.board, cparams, params)

    def object_points(self) -> np.ndarray:
        """(N, 3) inner corners in the board frame, row by row; index = the corner's id."""
        return np.asarray(self.board.getChessboardCorners(), dtype=float).reshape(-1, 3)

    @property
    def size(self) -> tuple[float, float]:
        return self.squares[0] * self.square, self.squares[1] * self.square

    def image(self, px_per_square: int = 8) -> np.ndarray:
        """The printed board, grey uint8, px_per_square pixels a square, no margin."""
        w, h = self.squares[0] * px_per_square, self.squares[1] * px_per_square
        return np.asarray(self.board.generateImage((w, h), marginSize=0, borderBits=1))

    def detect(self, rgb: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
        """(ids (M,), corners (M, 2) px) of the board's inner corners found in an image, or None
        when fewer than MIN_CORNERS are found."""
        import cv2
        grey = cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY) if rgb.ndim == 3 else rgb
        corners, ids, _, _ = self._detector.detectBoard(np.ascontiguousarray(grey))
        if ids is None or corners is None or len(ids) < MIN_CORNERS:
            return None
        ids = np.asarray(ids, dtype=int).reshape(-1)
        pts = np.asarray(corners, dtype=float).reshape(-1, 2)
        order = np.argsort(ids)
        return ids[order], pts[order]


def black_runs(target: CharucoTarget, px_per_square: int = 8) -> list[tuple[int, int, int]]:
    """The printed board's black pixels as horizontal runs (row, first column, length) of the
    image at px_per_square: what a scene builds its black patches from."""
    img = target.image(px_per_square) < 128
    runs = []
    for r, row in enumerate(img):
        c = 0
        n = len(row)
        while c < n:
            if row[c]:
                start = c
                while c < n and row[c]:
                    c += 1
                runs.append((r, start, c - start))
            else:
                c += 1
    return runs


def aim_hand_poses(n: int, middle, hand_mount, *, seed: int = 0, distance: tuple[float, float] = (0.32, 0.42),
                   tilt_deg: float = 30.0) -> list[tuple[np.ndarray, np.ndarray]]:
    """n grasp-frame poses (position, quaternion w x y z) from which a wrist camera looks at a
    board's `middle` (world) from `distance`, tilted up to `tilt_deg` from straight down in evenly
    spread directions (so that the rotations span more than one axis), turned about its view up to
    40 deg. `hand_mount` (position, rotation of the camera in the grasp frame) is what the lab
    believes (the design): good enough to aim with."""
    from mde_core.geometry import quat_from_matrix
    rng = np.random.default_rng(seed)
    middle = np.asarray(middle, dtype=float)
    cam_in_grasp, cam_rot_in_grasp = (np.asarray(v, dtype=float) for v in hand_mount)
    poses = []
    for k in range(n):
        # spread the tilts' directions evenly, so that the rotations span more than one axis
        az = 2.0 * math.pi * (k + rng.uniform(-0.2, 0.2)) / max(n, 1)
        tilt = math.radians(tilt_deg) * math.sqrt(rng.uniform(0.3, 1.0))
        up = np.array([math.sin(tilt) * math.cos(az), math.sin(tilt) * math.sin(az), math.cos(tilt)])
        cam_pos = middle + rng.uniform(*distance) * up
        z = -up                                      # optical axis towards the target
        # image x as near world -y as the tilt allows: the hand's yaw near 0, mid-range of joint 7
        x = np.array([0.0, -1.0, 0.0]) + z * z[1]
        x /= np.linalg.norm(x)
        y = np.cross(z, x)
        roll = math.radians(rng.uniform(-40.0, 40.0))
        cam_rot = np.column_stack([x, y, z]) @ np.array([[math.cos(roll), -math.sin(roll), 0.0],
                                                         [math.sin(roll), math.cos(roll), 0.0], [0.0, 0.0, 1.0]])
        grasp_rot = cam_rot @ cam_rot_in_grasp.T
        grasp_pos = cam_pos - grasp_rot @ cam_in_grasp
        poses.append((grasp_pos, quat_from_matrix(grasp_rot)))
    return poses
