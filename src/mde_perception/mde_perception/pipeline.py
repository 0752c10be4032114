"""The perception pipeline: camera frames plus the robot's own state in, a WorldState out.

Per rod, in order of trust:
  1. the cameras saw the whole rod (both ends measured; the overhead view alone where it suffices,
     joined by the in-hand view where it does not): its pose;
  2. the rod is between the closed fingers (in-hand camera, or the gripper geometry when there is
     no usable hand image) and is marked held: placed from the cameras where they see one real end
     of it, else on the axis line they see at the place along it where the fingers hold it, else
     with the pose relative to the gripper it had when last seen;
  3. the cameras saw part of it: the partial estimate (placed from its visible end);
  4. not seen: its last pose, at low confidence.
Everything that makes an estimate doubtful is reported in `problems` and lowers that object's
confidence; nothing raises.
"""
from __future__ import annotations

import math
import traceback
from dataclasses import dataclass, field

import numpy as np
from mde_core.geometry import compose_pose, quat_from_yaw, quat_to_matrix, relative_pose, rod_offset
from mde_core.tasks import RodSpec, Task, load_task
from mde_core.world import BOX, DRAWER, ROD, ObjectState, WorldState

from .camera import CheckedFrame, Frame, check_frame, valid_depth
from .drawer import DrawerConfig, DrawerEstimator
from .hand import FingerRegion, InHandObservation, detect_in_hand
from .overhead import OverheadRodDetector, RodDetectorConfig, RodObservation
from .rodfit import axis_quaternion
from .segment import HsvRange, color_mask, to_hsv

# Where an object's pose came from (PerceptionResult.sources).
SRC_OVERHEAD, SRC_PARTIAL, SRC_CONSISTENT, SRC_GRIPPER, SRC_LAST, SRC_NEVER, SRC_TASK = (
    'overhead', 'overhead_partial', 'last_full_view', 'gripper_relative', 'last_seen', 'never_seen', 'task')


@dataclass
class PerceptionConfig:
    detector: RodDetectorConfig = field(default_factory=RodDetectorConfig)
    fingers: FingerRegion = field(default_factory=FingerRegion)
    drawer: DrawerConfig = field(default_factory=DrawerConfig)
    held_width_margin: float = 0.012   # gripper closed to at most rod width + this: can hold it
    held_min_width: float = 0.006      # fingers closed tighter than rod width - this: closed on nothing
    held_lateral_tol: float = 0.025    # geometric fallback: grasp point this close to the rod axis
    conf_consistent: float = 0.85      # partly hidden, but what shows matches the last full view
    consistent_tol: float = 0.004      # how well it must match (m)
    conf_held: float = 0.6             # rod placed relative to the gripper
    conf_held_geometric: float = 0.45  # ... and "held" decided without the hand camera
    conf_lost: float = 0.3             # not seen: last pose
    conf_covered: float = 0.5          # not seen, but its last pose is covered by something nearer
    conf_never: float = 0.0            # never seen: a placeholder pose
    cross_margin: float = 0.003        # rods closer than half their widths + this: crossing/touching
    fuse_hand_view: bool = True        # fit rods to the in-hand camera's points too (False: overhead only)


@dataclass
class PerceptionResult:
    state: WorldState
    problems: list[str]
    sources: dict[str, str] = field(default_factory=dict)   # object name -> where its pose came from


@dataclass
class _RodTrack:
    spec: RodSpec
    position: np.ndarray
    quaternion: np.ndarray
    seen: bool = False
    full: bool = False           # the pose comes from a complete overhead view of the rod at rest
    held: bool = False
    rel: tuple[np.ndarray, np.ndarray] | None = None   # pose in the grasp frame while held


class PerceptionPipeline:
    """Stateful: remembers each rod's last pose and, while held, its pose in the grasp frame."""

    def __init__(self, task: str | Task, *, config: PerceptionConfig | None = None,
                 color_ranges: dict[str, list[HsvRange]] | None = None, drawer_handle_color: str | None = None):
        self.task = load_task(task) if isinstance(task, str) else task
        self.config = config or PerceptionConfig()
        self.color_ranges = color_ranges
        task_ = self.task
        # where a standing rod's foot rests: the highest static surface under it (the box's floor in
        # the box, the table beside it)
        self.detector = OverheadRodDetector(self.task.rods, color_ranges=color_ranges, config=self.config.detector,
                                            floor=lambda x, y: float(task_.support_below(x, y, 10.0).top))
        self.drawer = (DrawerEstimator(self.task, handle_color=drawer_handle_color, color_ranges=color_ranges,
                                       config=self.config.drawer) if self.task.drawer is not None else None)
        self.reset()

    def reset(self, initial: WorldState | None = None) -> None:
        """Forget everything; optionally start from a known state (e.g. the scene reset's)."""
        s = self.task.start
        prior = np.array([np.mean(s['rod_x']), np.mean(s['rod_y'])])
        self.tracks: dict[str, _RodTrack] = {}
        for spec in self.task.rods:
            self.tracks[spec.name] = _RodTrack(spec, np.array([*prior, spec.size[2] / 2.0]), quat_from_yaw(0.0))
        if initial is not None:
            for o in initial.rods():
                if o.name in self.tracks:
                    t = self.tracks[o.name]
                    t.position, t.quaternion, t.seen = o.position.copy(), o.quaternion.copy(), True
        if self.drawer is not None:
            d = initial.get(DRAWER) if initial is not None else None
            self.drawer.reset(d.joint_position if d is not None else None)
        self._ee = (np.zeros(3), np.array([1.0, 0, 0, 0]), 0.08)
        self._last: PerceptionResult | None = None

    # --- the one entry point ------------------------------------------------------------------
    def update(self, overhead: Frame | None, hand: Frame | None, ee_position, ee_quaternion,
               gripper_width: float, stamp: float | None = None) -> PerceptionResult:
        try:
            return self._update(overhead, hand, ee_position, ee_quaternion, gripper_width, stamp)
        except Exception as exc:
            where = traceback.extract_tb(exc.__traceback__)[-1]
            problem = f'perception failed on this frame ({type(exc).__name__}: {exc} at {where.name}:{where.lineno}); ' \
                      f'state is the previous one at reduced confidence'
            state = self._last.state.copy() if self._last is not None else self._placeholder_state()
            for o in state.objects:
                o.confidence = min(o.confidence, self.config.conf_lost)
            return PerceptionResult(state, [problem], {o.name: SRC_LAST for o in state.objects})

    def _update(self, overhead, hand, ee_position, ee_quaternion, gripper_width, stamp) -> PerceptionResult:
        cfg = self.config
        problems: list[str] = []
        sources: dict[str, str] = {}
        ee_p, ee_q, width = self._robot_state(ee_position, ee_quaternion, gripper_width, problems)

        top, top_problems = check_frame(overhead, 'overhead')
        problems += top_problems
        if overhead is None:
            problems.append('overhead: no image this cycle')
        hand_frame, hand_problems = check_frame(hand, 'hand')
        if hand_frame is not None and hand_frame.depth is None:
            hand_problems = [p for p in hand_problems if 'table plane' not in p]
            hand_problems.append('hand: no usable depth image; held rods decided from the gripper geometry')
            hand_frame = None
        problems += hand_problems

        # the in-hand view joins the overhead one wherever it sees a rod (it looks straight at the
        # rod the arm hides from above after a skill)
        hsv = {label: to_hsv(f.rgb) for label, f in (('overhead', top), ('hand', hand_frame)) if f is not None}
        views = [(label, f) for label, f in (('overhead', top), ('hand', hand_frame if cfg.fuse_hand_view else None))
                 if f is not None]
        obs: dict[str, RodObservation | None] = self.detector.detect_views(views, hsv=hsv) if views else {}
        in_hand: dict[str, InHandObservation] = (
            detect_in_hand(hand_frame, self.task.rods, ee_p, ee_q, width, region=cfg.fingers,
                           color_ranges=self.color_ranges, hsv=hsv['hand']) if hand_frame is not None else {})

        objects: list[ObjectState] = []
        for name, track in self.tracks.items():
            obj, src, rod_problems = self._update_rod(track, obs.get(name), in_hand.get(name),
                                                      top, hand_frame is not None, ee_p, ee_q, width)
            objects.append(obj)
            sources[name] = src
            problems += rod_problems
        problems += self._check_crossing(objects, obs)

        if self.task.box is not None:
            box = self.task.box_object()    # static, from the task file
            box.confidence = 1.0
            objects.append(box)
            sources[BOX] = SRC_TASK
        if self.drawer is not None:
            drawer, src, drawer_problems = self.drawer.update(top, hsv.get('overhead'), ee_p, width, hand=hand_frame,
                                                              exclude=lambda label: self._rod_pixels(hsv[label]))
            objects.append(drawer)
            sources[DRAWER] = src
            problems += drawer_problems

        stamps = [f.stamp for f in (top, hand_frame) if f is not None]
        t = float(stamp) if stamp is not None else (max(stamps) if stamps else 0.0)
        result = PerceptionResult(WorldState(ee_p, ee_q, width, objects, t), problems, sources)
        self._last = result
        return result

    # --- pieces -------------------------------------------------------------------------------
    def _robot_state(self, ee_position, ee_quaternion, gripper_width, problems):
        try:
            p = np.asarray(ee_position, float).reshape(3)
            q = np.asarray(ee_quaternion, float).reshape(4)
            w = float(gripper_width)
            ok = np.all(np.isfinite(p)) and np.all(np.isfinite(q)) and math.isfinite(w) and np.linalg.norm(q) > 1e-6
        except (TypeError, ValueError):
            ok = False
        if not ok:
            problems.append('robot state: end-effector pose or gripper width missing or not finite; using the last one')
            return self._ee
        q = q / np.linalg.norm(q)
        self._ee = (p, q, w)
        return p, q, w

    def _holding_width(self, spec: RodSpec, width: float) -> bool:
        rod_w = float(min(spec.size[1], spec.size[2]))
        return rod_w - self.config.held_min_width <= width <= rod_w + self.config.held_width_margin

    def _at_fingers(self, spec: RodSpec, position, quaternion, ee_p) -> bool:
        """The grasp point lies on this pose's axis, within the rod (as mde_core.world.held_object)."""
        along, lateral = rod_offset(position, quaternion, ee_p)
        return abs(along) <= spec.size[0] / 2.0 and lateral <= self.config.held_lateral_tol

    def _geometric_hold(self, track: _RodTrack, ob: RodObservation | None, ee_p, width: float) -> bool:
        """No hand image: the gripper is closed to the rod's width on its axis, as last seen or
        as seen now (the arm may have closed and lifted between two frames), or it already held
        the rod and has not opened since."""
        if not self._holding_width(track.spec, width):
            return False
        if track.held:
            return True
        return self._at_fingers(track.spec, track.position, track.quaternion, ee_p) or (
            ob is not None and self._at_fingers(track.spec, ob.position, ob.quaternion, ee_p))

    def _pose_at_grasp(self, track: _RodTrack, ob: RodObservation | None, ee_p) -> tuple[np.ndarray, np.ndarray]:
        """The rod's world pose when the fingers closed on it, for its grasp-frame pose. Its last
        pose, if the fingers are on it; else (the arm closed and moved between two frames) the pose
        seen now, if the fingers are on that; else its last pose carried along with the fingers:
        its axis through the grasp point, held at the same place along it."""
        if self._at_fingers(track.spec, track.position, track.quaternion, ee_p):
            return track.position, track.quaternion
        if ob is not None and self._at_fingers(track.spec, ob.position, ob.quaternion, ee_p):
            return ob.position, ob.quaternion
        along, _ = rod_offset(track.position, track.quaternion, ee_p, planar=True)
        axis = quat_to_matrix(track.quaternion)[:, 0]
        return np.asarray(ee_p, float) - along * axis, track.quaternion

    def _update_rod(self, track: _RodTrack, ob: RodObservation | None, ih: InHandObservation | None,
                    top: CheckedFrame | None, have_hand: bool, ee_p, ee_q, width) -> tuple[ObjectState, str, list[str]]:
        cfg = self.config
        spec = track.spec
        who = f'{spec.name} ({spec.color})'
        problems: list[str] = []
        if have_hand:
            held = bool(ih is not None and ih.between and self._holding_width(spec, width))
            conf_held = cfg.conf_held
        else:
            held = self._geometric_hold(track, ob, ee_p, width)
            conf_held = cfg.conf_held_geometric
        was_held = track.held
        track.held = held
        if not held:
            track.rel = None
        if held and ob is not None and ob.standing:
            ob = None           # a rod high in the fingers can look like one standing on end: it is not

        if ob is not None and ob.complete:
            # Seen whole from above: trust it (held or not), and refresh the grasp-frame pose.
            track.position, track.quaternion, track.seen, track.full = ob.position, ob.quaternion, True, not held
            if held:
                track.rel = relative_pose(ee_p, ee_q, ob.position, ob.quaternion)
            problems += ob.problems
            return self._object(track, ob.confidence, held), SRC_OVERHEAD, problems

        if held and ob is not None and ob.free_ends == 1 and ob.confidence >= cfg.conf_held:
            # Held, and one real end seen with most of the rod: the cameras place it better than
            # the grasp-frame pose kept since the grasp (a rod grasped near an end pivots).
            track.position, track.quaternion, track.seen, track.full = ob.position, ob.quaternion, True, False
            track.rel = relative_pose(ee_p, ee_q, ob.position, ob.quaternion)
            problems += ob.problems
            return self._object(track, ob.confidence, True), SRC_PARTIAL, problems

        if held:
            if track.rel is None:
                # Just closed on it: its grasp-frame pose is its pose at the grasp seen from the
                # gripper's current pose.
                track.rel = relative_pose(ee_p, ee_q, *self._pose_at_grasp(track, ob, ee_p))
            track.position, track.quaternion = compose_pose(ee_p, ee_q, *track.rel)
            track.full = False
            line = self._held_line(track, ob, ih)
            if line is not None:
                self._pivot_onto(track, line, ee_p, ee_q)
            if not track.seen:
                problems.append(f'{who}: held but never seen from above; pose along the fingers unknown')
            return self._object(track, conf_held if track.seen else cfg.conf_never, True), SRC_GRIPPER, problems

        if ob is not None:
            if track.full and self._consistent(track, ob):
                # Something (usually the arm) hides part of a rod that has not moved: the last
                # complete view is better than a fit to the visible part.
                problems.append(f'{who}: partly hidden ({ob.fit.length * 1e3:.0f} of {spec.size[0] * 1e3:.0f} mm '
                                f'visible) but consistent with its last full view; keeping that pose')
                return self._object(track, cfg.conf_consistent, False), SRC_CONSISTENT, problems
            track.position, track.quaternion, track.seen, track.full = ob.position, ob.quaternion, True, False
            problems += ob.problems
            return self._object(track, ob.confidence, False), SRC_PARTIAL, problems

        conf = cfg.conf_lost
        if top is not None:
            if was_held:
                problems.append(f'{who}: released and not seen from above; keeping its pose at release')
            elif track.seen and self._covered(track, top):
                problems.append(f'{who}: not visible: something nearer to the camera (the arm?) covers its last '
                                f'pose; keeping that pose')
                conf = cfg.conf_covered
            else:
                problems.append(f'{who}: not found in the overhead image; keeping its last pose')
        if not track.seen:
            return self._object(track, cfg.conf_never, False), SRC_NEVER, problems
        return self._object(track, conf, False), SRC_LAST, problems

    def _consistent(self, track: _RodTrack, ob: RodObservation) -> bool:
        """Nearly all visible points lie inside the rod's footprint in its last pose (its box
        grown by `consistent_tol`). Tested on the points, not on the fit: a short piece cut
        diagonally by an occluder gives a skewed axis, but its points still lie on the rod."""
        pts = ob.fit.points
        if pts is None or len(pts) == 0:
            return False
        tol = self.config.consistent_tol
        r = quat_to_matrix(track.quaternion)
        local = (pts - track.position) @ r
        half = np.array(track.spec.size) / 2.0 + tol
        inside = np.all(np.abs(local) <= half, axis=1)
        return bool(inside.mean() >= 0.97)

    @staticmethod
    def _covered(track: _RodTrack, top: CheckedFrame) -> bool:
        """Most of the rod's last top-face centre line lies behind something nearer to the camera."""
        if top.depth is None:
            return False
        axis = quat_to_matrix(track.quaternion)[:, 0]
        half = track.spec.size[0] / 2.0
        line = np.array([track.position + axis * t + [0, 0, track.spec.size[2] / 2.0]
                         for t in np.linspace(-0.9 * half, 0.9 * half, 9)])
        u, v, z = top.camera.project(line)
        c, r = np.round(u), np.round(v)
        inside = np.isfinite(c) & np.isfinite(r) & (c >= 0) & (c < top.camera.width) & (r >= 0) & (r < top.camera.height)
        if inside.sum() < 3:
            return False
        d = top.depth[r[inside].astype(int), c[inside].astype(int)]
        nearer = valid_depth(d) & (d < z[inside] - 0.01)
        return bool(nearer.mean() >= 0.8)

    def _held_line(self, track: _RodTrack, ob: RodObservation | None, ih: InHandObservation | None):
        """The held rod's axis line as the cameras see it: the fit to all views where it covers a
        good part of the rod, else the in-hand fit near the fingers (None: neither)."""
        if ob is not None and ob.fit.length >= 0.25 * track.spec.size[0] and ob.evidence.get('inliers', 0) >= 0.95:
            return ob.fit
        return ih.fit if ih is not None and ih.fit is not None else None

    def _pivot_onto(self, track: _RodTrack, line, ee_p, ee_q) -> None:
        """Put the held rod on the seen axis line, held at the same place along it as when grasped: a
        rod grasped off centre pivots about the grasp point (and neither camera may see an end),
        but the part of the rod between the fingers stays the same."""
        assert track.rel is not None   # a held rod's grasp-frame pose: _update_rod sets it first
        rel_p, rel_q = track.rel
        along = -float(rel_p @ quat_to_matrix(rel_q)[:, 0])   # the grasp point's offset from the centre, along the rod
        axis = line.axis if line.axis @ quat_to_matrix(track.quaternion)[:, 0] >= 0 else -line.axis
        # the fingers let it turn only about the axis they close along (the grasp frame's y): the
        # seen axis's component along it is fit error
        r_ee = quat_to_matrix(ee_q)
        local = r_ee.T @ axis
        local[1] = 0.0
        if np.linalg.norm(local) > 0.5:
            axis = r_ee @ (local / np.linalg.norm(local))
        at_fingers = line.position + float((np.asarray(ee_p) - line.position) @ axis) * axis
        track.position = at_fingers - along * axis
        track.quaternion = axis_quaternion(axis)
        track.rel = relative_pose(ee_p, ee_q, track.position, track.quaternion)

    def _object(self, track: _RodTrack, confidence: float, held: bool) -> ObjectState:
        return ObjectState(track.spec.name, ROD, track.position.copy(), track.quaternion.copy(), track.spec.size,
                           confidence=float(confidence), held=held)

    def _check_crossing(self, objects: list[ObjectState], obs: dict[str, RodObservation | None]) -> list[str]:
        """Two rods seen on top of each other in the table plane: each fit may hold the other's
        pixels at the crossing, and the upper one rests on the lower one (raised, pitched)."""
        out = []
        rods = [o for o in objects if o.kind == ROD and obs.get(o.name) is not None and not o.held]
        for i in range(len(rods)):
            for j in range(i + 1, len(rods)):
                a, b = rods[i], rods[j]
                gap = _segment_distance_xy(a, b)
                if gap < (min(a.size[1:]) + min(b.size[1:])) / 2.0 + self.config.cross_margin:
                    out.append(f'{a.name} and {b.name} cross or touch (axes {gap * 1e3:.0f} mm apart); '
                               f'their poses may be off')
                    a.confidence = min(a.confidence, self.config.detector.conf_split)
                    b.confidence = min(b.confidence, self.config.detector.conf_split)
        return out

    def _rod_pixels(self, hsv: np.ndarray) -> np.ndarray:
        """Pixels of any rod's colour (uint8 0/255)."""
        mask = np.zeros(hsv.shape[:2], np.uint8)
        for spec in self.task.rods:
            mask |= color_mask(hsv, spec.color, self.color_ranges)
        return mask

    def _placeholder_state(self) -> WorldState:
        objs = [self._object(t, 0.0, False) for t in self.tracks.values()]
        if self.task.box is not None:
            objs.append(self.task.box_object())
        if self.drawer is not None:
            objs.append(self.task.drawer_object(self.drawer.joint))
        p, q, w = self._ee
        return WorldState(p, q, w, objs)


def _segment_distance_xy(a: ObjectState, b: ObjectState, samples: int = 41) -> float:
    """Closest distance between two rods' axis segments on the table plane (sampled)."""
    def seg(o):
        t = np.linspace(-o.size[0] / 2.0, o.size[0] / 2.0, samples)
        return o.position[:2] + t[:, None] * o.axis[:2]
    pa, pb = seg(a), seg(b)
    return float(np.min(np.linalg.norm(pa[:, None, :] - pb[None, :, :], axis=2)))
