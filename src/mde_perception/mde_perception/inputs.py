"""What the perception node does with its inputs before the pipeline sees them, as plain Python:
pairing messages whose stamps differ, the robot state at a frame's instant, camera poses from
static transforms, and the checks that keep a frame out of the world state.

A camera driver (realsense2_camera, the simulated lab's drivers) stamps each image with its own
capture time: the colour image and its aligned depth share a stamp, or nearly; the overhead and
hand cameras do not; neither shares one with a robot state. The emulated bridge publishes all of
them with one stamp. The rules here serve both: the nearest partner within a tolerance (an exact
match is the nearest), the robot state interpolated between the two that bracket the frame.
"""
from __future__ import annotations

import bisect
from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import Any, Generic, TypeVar

import numpy as np
from mde_core.geometry import quat_to_matrix, slerp
from mde_core.world import WorldState

from .camera import valid_depth

T = TypeVar('T')
EXACT_S = 1e-6     # stamps this close are one instant (float seconds of a ROS stamp)


class StampedBuffer(Generic[T]):
    """The last `size` items of one stream, sorted by stamp (messages may arrive out of order)."""

    def __init__(self, size: int = 8) -> None:
        self.size = size
        self.stamps: list[float] = []
        self.items: list[T] = []

    def __len__(self) -> int:
        return len(self.stamps)

    def add(self, stamp: float, item: T) -> None:
        i = bisect.bisect_right(self.stamps, stamp)
        self.stamps.insert(i, stamp)
        self.items.insert(i, item)
        del self.stamps[:-self.size], self.items[:-self.size]

    def remove(self, index: int) -> T:
        del self.stamps[index]
        return self.items.pop(index)

    def clear(self) -> None:
        self.stamps.clear()
        self.items.clear()

    @property
    def latest(self) -> float | None:
        return self.stamps[-1] if self.stamps else None

    def nearest(self, stamp: float, tolerance: float) -> int | None:
        """Index of the item nearest in time to `stamp`, if within `tolerance` (s)."""
        i = bisect.bisect_left(self.stamps, stamp)
        best = None
        for j in (i - 1, i):
            if 0 <= j < len(self.stamps):
                dt = abs(self.stamps[j] - stamp)
                if dt <= tolerance + EXACT_S and (best is None or dt < abs(self.stamps[best] - stamp)):
                    best = j
        return best

    def has_at(self, stamp: float) -> bool:
        j = self.nearest(stamp, 0.0)
        return j is not None

    def settled(self, stamp: float, tolerance: float) -> bool:
        """No later arrival can be nearer to `stamp` than what is here: an item with exactly this
        stamp, or one at or after it (a stream arrives in its own stamp order)."""
        return self.has_at(stamp) or (bool(self.stamps) and self.stamps[-1] >= stamp)


@dataclass
class Parts:
    """An image waiting for its depth (and, with `camera_poses: topic`, its pose)."""
    image: Any
    depth: Any = None
    pose: Any = None


class PartPairer:
    """Pairs one camera's image with its depth image and pose: the nearest of each within
    `tolerance` of the image's stamp. Generic in the messages: `add` takes a stamp and the
    message; `complete` gives (stamp, image, depth or None, pose or None) for each finished image,
    oldest first."""

    def __init__(self, *, tolerance: float = 0.02, needs_depth: bool = True, needs_pose: bool = True,
                 size: int = 8) -> None:
        self.tolerance = tolerance
        self.needs_depth = needs_depth
        self.needs_pose = needs_pose
        self.images: StampedBuffer[Any] = StampedBuffer(size)
        self.depths: StampedBuffer[Any] = StampedBuffer(size)
        self.poses: StampedBuffer[Any] = StampedBuffer(size)

    def add(self, kind: str, stamp: float, msg: Any) -> list[tuple[float, Any, Any, Any]]:
        {'image': self.images, 'depth': self.depths, 'pose': self.poses}[kind].add(stamp, msg)
        return self.complete()

    def complete(self) -> list[tuple[float, Any, Any, Any]]:
        out = []
        i = 0
        while i < len(self.images):
            t = self.images.stamps[i]
            d = self.depths.nearest(t, self.tolerance) if self.needs_depth else None
            p = self.poses.nearest(t, self.tolerance) if self.needs_pose else None
            if (self.needs_depth and d is None) or (self.needs_pose and p is None):
                i += 1
                continue
            image = self.images.remove(i)
            depth = self.depths.remove(d) if d is not None else None
            pose = self.poses.remove(p) if p is not None else None
            out.append((t, image, depth, pose))
        return out


def interpolate_robot(stamps: list[float], states: list[WorldState], stamp: float, *,
                      max_gap: float = 0.5) -> WorldState | None:
    """The robot state at `stamp`: one with that stamp, else the two that bracket it interpolated
    (position and gripper width linearly, orientation by slerp) where they are at most `max_gap`
    apart, else the nearest one. None: no state at all."""
    if not states:
        return None
    i = bisect.bisect_left(stamps, stamp - EXACT_S)
    if i < len(stamps) and abs(stamps[i] - stamp) <= EXACT_S:
        return states[i]
    if i == 0:
        return states[0]
    if i == len(stamps):
        return states[-1]
    t0, t1 = stamps[i - 1], stamps[i]
    a, b = states[i - 1], states[i]
    if t1 - t0 > max_gap:
        return a if stamp - t0 <= t1 - stamp else b
    s = (stamp - t0) / (t1 - t0)
    pos = (1 - s) * a.ee_position + s * b.ee_position
    # a state from a message may hold a quaternion a little off unit length: slerp takes unit ends
    quat = slerp(a.ee_quaternion / np.linalg.norm(a.ee_quaternion), b.ee_quaternion / np.linalg.norm(b.ee_quaternion), s)
    width = (1 - s) * a.gripper_width + s * b.gripper_width
    return WorldState(pos, quat, float(width), [], stamp)


# --- camera poses from static transforms ------------------------------------------------------

@dataclass
class Transform:
    parent: str
    child: str
    position: np.ndarray    # the child's origin in the parent frame (m)
    rotation: np.ndarray    # child frame -> parent frame


@dataclass
class StaticTransforms:
    """The static transforms heard so far (all of /tf_static: each publisher's latched message adds
    its own), and how a camera's optical frame reaches `world` through them: a fixed camera directly,
    a wrist camera through the grasp frame (whose pose is the robot state's)."""
    world: str = 'world'
    grasp: str = 'panda_hand_tcp'
    by_child: dict[str, Transform] = field(default_factory=dict)

    def add(self, transforms: Iterable[Transform]) -> list[str]:
        """Adds (or replaces) transforms; returns the children that are new or changed."""
        changed = []
        for t in transforms:
            old = self.by_child.get(t.child)
            if old is None or old.parent != t.parent or not (np.allclose(old.position, t.position)
                                                             and np.allclose(old.rotation, t.rotation)):
                changed.append(t.child)
            self.by_child[t.child] = t
        return changed

    def chain(self, frame: str) -> tuple[str, np.ndarray, np.ndarray] | str:
        """(root, position, rotation) of `frame` in `world` or in the grasp frame, composed through
        the static transforms; a string: what is missing."""
        pos, rot = np.zeros(3), np.eye(3)
        at, seen = frame, set()
        while at not in (self.world, self.grasp):
            t = self.by_child.get(at)
            if t is None:
                if at == frame:
                    return f'no transform to {frame} on /tf_static yet'
                return f'{frame} hangs from {at}, which no transform on /tf_static joins to {self.world} or {self.grasp}'
            if at in seen:
                return f'the static transforms above {frame} form a loop at {at}'
            seen.add(at)
            pos, rot = t.position + t.rotation @ pos, t.rotation @ rot
            at = t.parent
        return at, pos, rot

    def camera_pose(self, frame: str, robot: WorldState | None) -> tuple[np.ndarray, np.ndarray] | str:
        """(optical centre, camera -> world rotation) of an image's frame_id; a string: why not."""
        if not frame:
            return 'its image has no frame_id: cannot tell which transform places it'
        found = self.chain(frame)
        if isinstance(found, str):
            return found
        root, pos, rot = found
        if root == self.world:
            return pos, rot
        if robot is None:
            return f'{frame} is on the hand ({self.grasp}) and no robot state has come yet'
        r_ee = quat_to_matrix(robot.ee_quaternion)
        return np.asarray(robot.ee_position, float) + r_ee @ pos, r_ee @ rot


def transforms_from_msg(msg: Any) -> list[Transform]:
    """A tf2_msgs/TFMessage's transforms (quaternions normalised; unusable ones left out)."""
    out = []
    for t in msg.transforms:
        tr, q = t.transform.translation, t.transform.rotation
        quat = np.array([q.w, q.x, q.y, q.z], float)
        pos = np.array([tr.x, tr.y, tr.z], float)
        n = float(np.linalg.norm(quat))
        if not (np.isfinite(pos).all() and np.isfinite(quat).all() and n > 1e-9):
            continue
        out.append(Transform(t.header.frame_id.lstrip('/'), t.child_frame_id.lstrip('/'), pos, quat_to_matrix(quat / n)))
    return out


# --- checks that keep a frame out of the world state ----------------------------------------

def frame_input_problems(label: str, *, image_size: tuple[int, int] | None, info_size: tuple[int, int] | None,
                         depth: Any = None, needs_depth: bool = True, stamp: float | None = None,
                         newest_robot: float | None = None, max_age: float = 1.0) -> list[str]:
    """Why a frame must not give a world state (empty: it may). `image_size` and `info_size` are
    (width, height); depth is the array as decoded (None where the camera has none)."""
    problems = []
    if stamp is not None and newest_robot is not None and newest_robot - stamp > max_age:
        problems.append(f'{label}: frame taken {newest_robot - stamp:.2f} s before the newest robot state '
                        f'(more than max_frame_age_s {max_age:g}): too old to pair with where the arm was; not used')
    if image_size is not None and info_size is not None and image_size != info_size:
        problems.append(f'{label}: camera_info is {info_size[0]}x{info_size[1]} but the image is '
                        f'{image_size[0]}x{image_size[1]}: intrinsics of another resolution; not used')
    if needs_depth and isinstance(depth, np.ndarray) and depth.ndim >= 2 and depth.size:
        d = depth.astype(np.float32) / 1000.0 if depth.dtype == np.uint16 else depth
        if d.dtype.kind == 'f' and not valid_depth(d).any():
            problems.append(f'{label}: every depth pixel is invalid (0 or not finite): the depth camera sees '
                            f'nothing (covered, too close, or the emitter off); not used')
    return problems
