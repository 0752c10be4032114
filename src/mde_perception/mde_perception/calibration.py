"""A cell's camera calibration: where each camera's optical frame is, as a lab's calibration gives
it. A fixed camera is mounted in `world` (its extrinsics); a wrist camera in `grasp`, the grasp
frame between the fingertips (its hand-eye transform), so its pose in the world follows the arm:
the robot state of the frame's instant composed with the mount.

File (YAML), one entry per camera; rotations as quaternions w x y z of the optical frame (OpenCV
axes: x right, y down, z along the view) in the mount frame:

    overhead_camera:
      mount: world
      position: [0.50, 0.0, 1.20]
      quaternion: [0.0, 1.0, 0.0, 0.0]
    hand_camera:
      mount: grasp
      position: [0.0, 0.0, -0.068]
      quaternion: [...]

One top-level key is not a camera: `calibration` (optional), what made the file (date, method,
target, each camera's residuals: `./mde calibrate --cell` writes it); it is kept in `meta` and
never read as a camera (config/calibration/cell.example.yaml says what every entry means).

Plain Python; the perception node reads it when `camera_poses` is `calibration`.
"""
from __future__ import annotations

import math
import pathlib
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import yaml
from mde_core.geometry import quat_from_matrix, quat_to_matrix

MOUNTS = ('world', 'grasp')
META_KEY = 'calibration'     # the file's record of how it was made, not a camera


class CalibrationError(ValueError):
    """A calibration file that cannot be used; the message names the file and the entry."""


@dataclass
class CameraMount:
    mount: str               # 'world' or 'grasp'
    position: np.ndarray     # the optical centre in the mount frame (m)
    rotation: np.ndarray     # optical frame -> mount frame

    def pose(self, ee_position: Any = None, ee_quaternion: Any = None) -> tuple[np.ndarray, np.ndarray]:
        """(position, camera -> world rotation) in `world`; a grasp mount needs the grasp frame's pose."""
        if self.mount == 'world':
            return self.position.copy(), self.rotation.copy()
        if ee_position is None or ee_quaternion is None:
            raise CalibrationError('a camera on the hand needs the arm\'s grasp frame pose of the frame\'s instant')
        r_ee = quat_to_matrix(np.asarray(ee_quaternion, dtype=float))
        return np.asarray(ee_position, dtype=float) + r_ee @ self.position, r_ee @ self.rotation


@dataclass
class Calibration:
    cameras: dict[str, CameraMount]
    source: str = ''
    meta: dict[str, Any] = field(default_factory=dict)

    @classmethod
    def load(cls, path: str | pathlib.Path) -> Calibration:
        p = pathlib.Path(path)
        try:
            doc = yaml.safe_load(p.read_text())
        except FileNotFoundError:
            raise CalibrationError(f'{p}: no such calibration file') from None
        except yaml.YAMLError as exc:
            raise CalibrationError(f'{p}: not valid YAML ({exc})') from None
        if not isinstance(doc, dict) or not doc:
            raise CalibrationError(f'{p}: expected a mapping of camera names to their mounts')
        cameras = {}
        meta = doc.pop(META_KEY, None)
        if meta is not None and not isinstance(meta, dict):
            raise CalibrationError(f'{p}: {META_KEY}: expected a mapping (date, method, residuals)')
        if not doc:
            raise CalibrationError(f'{p}: no camera entries (only {META_KEY})')
        for name, entry in doc.items():
            where = f'{p}: {name}'
            if not isinstance(entry, dict):
                raise CalibrationError(f'{where}: expected mount, position and quaternion')
            mount = entry.get('mount')
            if mount not in MOUNTS:
                raise CalibrationError(f'{where}: mount {mount!r}, expected one of {", ".join(MOUNTS)}')
            pos = np.asarray(entry.get('position', []), dtype=float).reshape(-1)
            quat = np.asarray(entry.get('quaternion', []), dtype=float).reshape(-1)
            if pos.shape != (3,) or quat.shape != (4,) or not (np.isfinite(pos).all() and np.isfinite(quat).all()):
                raise CalibrationError(f'{where}: position needs 3 finite numbers and quaternion 4 (w x y z)')
            norm = float(np.linalg.norm(quat))
            if not math.isclose(norm, 1.0, abs_tol=1e-3):
                raise CalibrationError(f'{where}: quaternion has norm {norm:.4f}, expected 1')
            cameras[str(name)] = CameraMount(mount, pos, quat_to_matrix(quat / norm))
        return cls(cameras, str(p), dict(meta or {}))

    def save(self, path: str | pathlib.Path, *, header: str = '') -> pathlib.Path:
        cams = {name: {'mount': m.mount, 'position': [round(float(v), 6) + 0.0 for v in m.position],
                      'quaternion': [round(float(v), 8) + 0.0 for v in quat_from_matrix(m.rotation)]}
               for name, m in self.cameras.items()}
        out: dict[str, Any] = {META_KEY: self.meta, **cams} if self.meta else cams
        p = pathlib.Path(path)
        p.parent.mkdir(parents=True, exist_ok=True)
        text = ''.join(f'# {line}\n' if line else '#\n' for line in header.splitlines())
        p.write_text(text + yaml.safe_dump(out, sort_keys=False, default_flow_style=None))
        return p

    def mount(self, camera: str) -> CameraMount:
        if camera not in self.cameras:
            raise CalibrationError(f'{self.source or "the calibration"} has no entry for {camera} '
                                   f'(it has {", ".join(sorted(self.cameras))})')
        return self.cameras[camera]


def mount_from_world(mount: str, cam_position: Any, cam_rotation: Any, ee_position: Any = None,
                     ee_quaternion: Any = None) -> CameraMount:
    """The mount that puts a camera where it is seen now: a fixed camera's pose as it is, a hand
    camera's relative to the grasp frame of the same instant."""
    pos, rot = np.asarray(cam_position, dtype=float), np.asarray(cam_rotation, dtype=float)
    if mount == 'world':
        return CameraMount('world', pos.copy(), rot.copy())
    r_ee = quat_to_matrix(np.asarray(ee_quaternion, dtype=float))
    return CameraMount('grasp', r_ee.T @ (pos - np.asarray(ee_position, dtype=float)), r_ee.T @ rot)
