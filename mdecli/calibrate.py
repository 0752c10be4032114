"""`./mde calibrate`: estimate the emulated cell's camera calibration as a lab does, and write it.

A checkerboard (7 x 6 inner corners, 30 mm squares) lies on the table of a calibration scene (the
task scenes never have it). The overhead camera takes a few frames of it with the arm at home;
the arm then moves the wrist camera through --poses poses that look at it from 0.32-0.42 m,
tilted up to 30 deg in every direction. mde_perception.calibrate estimates, from the images
(with the sensor model's noise), the cameras' intrinsics and the arm's reported grasp-frame poses
only, the wrist camera's hand-eye transform with the target's pose, then the overhead camera
from the target. The start is the design calibration (--nominal, config/calibration/nominal.yaml).

It prints per-pose progress, each camera's reprojection error and (emulation only, for the
record) its error against the emulator's true pose and the design's, and writes --out with a
header that says how it was made. Perception reads the file with `camera_poses: calibration`.

`./mde calibrate --cell` calibrates a cell (a real one, or a simulated lab) through the hardware
stack's topics only: the camera drivers' colour images, aligned depth and camera_info, the bridge's
robot state, and the bridge's ~/move_tool action, which moves the wrist camera over a ChArUco
board (mde_core.charuco) lying on the table. mde_perception.cell_calibration solves it; the cell's
file (config/calibration/cell.yaml by default) is written with its residuals and the date, the old
one kept beside it, and a new estimate that explains the images worse than the current file is
asked about first (docs/calibration.md).
"""
from __future__ import annotations

import os
import pathlib
import sys
import time
from dataclasses import dataclass
from typing import Any

from .setup_env import ROOT

OVERHEAD_CAMERA, HAND_CAMERA = 'overhead_camera', 'hand_camera'

DEFAULT_OUT = 'config/calibration/emulated.yaml'
DEFAULT_NOMINAL = 'config/calibration/nominal.yaml'


def _bar(done: int, total: int, note: str, width: int = 24) -> str:
    filled = int(round(width * done / max(total, 1)))
    return f'  [{"#" * filled}{"." * (width - filled)}] {done:>2}/{total} {note}'


def run_calibration(*, cell_seed: int, poses: int, overhead_frames: int = 8, sensor_model: str = 'd435',
                    nominal_file: str | pathlib.Path = DEFAULT_NOMINAL, camera_width: int = 640,
                    camera_height: int = 480, pose_seed: int = 0, echo: Any = print) -> dict[str, Any]:
    """Calibrate the emulated cell: {'result': CalibrationResult, 'errors': {camera: (mm, deg)},
    'nominal_errors': {...}, 'seconds': s}. Raises CalibrationFailed (one line) when it cannot."""
    os.environ.setdefault('MUJOCO_GL', 'egl')
    from mde_perception.calibrate import Target, calibrate, detect, pose_error
    from mde_perception.calibration import Calibration
    from panda_emulation.calibration_cell import HAND_CAMERA, OVERHEAD, CalibrationCell, Checkerboard

    t0 = time.monotonic()
    nominal = Calibration.load(_path(nominal_file))
    target = Target()
    cell = CalibrationCell(cell_seed=cell_seed, sensor_model=sensor_model, camera_width=camera_width,
                           camera_height=camera_height, board=Checkerboard(corners=target.corners, square=target.square))
    try:
        echo(f'calibration cell: seed {cell_seed}, sensor model {sensor_model}, {camera_width}x{camera_height}; '
             f'target {target.corners[0]}x{target.corners[1]} corners of {target.square * 1e3:.0f} mm')
        fixed = cell.overhead_views(overhead_frames)
        seen = sum(detect(v.rgb, target) is not None for v in fixed)
        echo(f'{OVERHEAD}: {overhead_frames} frames with the arm at home, target found in {seen}')
        mount = nominal.mount(HAND_CAMERA)
        plan = cell.hand_poses(poses, (mount.position, mount.rotation), seed=pose_seed)
        echo(f'{HAND_CAMERA}: {poses} arm poses')
        hand = []
        for k, view in enumerate(cell.hand_views(plan), start=1):
            hand.append(view)
            found = detect(view.rgb, target) is not None
            echo(_bar(k, poses, 'target seen' if found else 'target NOT seen'))
        result = calibrate(fixed, hand, target, nominal)
        truth = cell.true_poses()
    finally:
        cell.close()
    errors = {cam: pose_error(result.calibration.mount(cam), truth[cam][1], truth[cam][2]) for cam in truth}
    before = {cam: pose_error(nominal.mount(cam), truth[cam][1], truth[cam][2]) for cam in truth}
    return {'result': result, 'errors': errors, 'nominal_errors': before, 'seconds': time.monotonic() - t0,
            'cell_seed': cell_seed, 'poses': poses, 'overhead_frames': overhead_frames, 'sensor_model': sensor_model}


def header(run: dict[str, Any]) -> str:
    fits, err = run['result'].fits, run['errors']
    lines = [f'Estimated by `./mde calibrate --cell-seed {run["cell_seed"]} --poses {run["poses"]}` on the emulated cell '
             f'({time.strftime("%Y-%m-%d")}; sensor model {run["sensor_model"]}):',
             'a checkerboard on the table seen by the wrist camera from the arm\'s poses (hand-eye transform and the',
             'target\'s pose, least squares on the reprojection error) and by the overhead camera (its corners and',
             'its face\'s depth); from the images, camera_info and the arm\'s grasp-frame poses only.',
             'Reprojection error (rms, max):']
    lines += [f'  {cam}: {f.rms_px:.3f} px, {f.max_px:.3f} px over {f.views_used}/{f.views_total} images' for cam, f in fits.items()]
    lines += ['Against the emulator\'s true poses (emulation only; the design was off by '
              + ', '.join(f'{mm:.2f} mm / {deg:.3f} deg' for mm, deg in run['nominal_errors'].values()) + '):']
    lines += [f'  {cam}: {mm:.3f} mm, {deg:.4f} deg' for cam, (mm, deg) in err.items()]
    lines += ['The overhead camera in world, the hand camera in the grasp frame (panda_hand_tcp).']
    return '\n'.join(lines)


def _path(p: str | pathlib.Path) -> pathlib.Path:
    p = pathlib.Path(p)
    return p if p.is_absolute() else ROOT / p


def main(args: Any) -> int:
    from mde_core.tasks import world_config
    from mde_perception.calibrate import CalibrationFailed
    from mde_perception.calibration import CalibrationError
    if getattr(args, 'cell', False):
        return run_cell(args)
    if args.poses < 1:
        print('mde calibrate: --poses must be at least 1', file=sys.stderr)
        return 2
    seed = int(world_config().get('cell_seed', 0)) if args.cell_seed is None else args.cell_seed
    try:
        run = run_calibration(cell_seed=seed, poses=args.poses, overhead_frames=args.overhead_frames,
                              sensor_model=args.sensor_model, nominal_file=args.nominal)
    except CalibrationFailed as exc:
        print(f'mde calibrate: {exc}', file=sys.stderr)
        return 1
    except CalibrationError as exc:      # the design calibration file
        print(f'mde calibrate: {exc} (write it with: python bench/emulated_calibration.py)', file=sys.stderr)
        return 2
    print('residuals:')
    for cam, fit in run['result'].fits.items():
        mm, deg = run['errors'][cam]
        mm0, deg0 = run['nominal_errors'][cam]
        print(f'  {fit.line()}')
        print(f'    against the true pose (emulation only): {mm:.3f} mm, {deg:.4f} deg (design: {mm0:.2f} mm, {deg0:.3f} deg)')
    out = run['result'].calibration.save(_path(args.out or DEFAULT_OUT), header=header(run))
    print(f'wrote {out} ({run["seconds"]:.0f} s)')
    return 0


# --- ./mde calibrate --cell: a cell through its topics -------------------------------------------
CELL_OUT = 'config/calibration/cell.yaml'
SETTLE_S = 0.4          # the arm at rest this long after a move before the image that counts


@dataclass
class CellView:
    """One image of a cell's camera as its driver sent it, with the arm's reported grasp frame of
    that instant (mde_perception.calibrate's Observation)."""
    camera: str
    rgb: Any
    depth: Any
    intrinsics: tuple[float, float, float, float]
    distortion: Any
    ee_position: Any
    ee_quaternion: Any
    stamp: float = 0.0


class CellCalibrationError(RuntimeError):
    """Why --cell cannot go on (a topic or the bridge missing), one line with what to do."""


def image_to_array(msg: Any) -> Any:
    """A sensor_msgs/Image as numpy: rgb8/bgr8 -> (h, w, 3) RGB uint8; 16UC1 (mm) and 32FC1 (m) -> metres."""
    import numpy as np
    h, w, enc = int(msg.height), int(msg.width), msg.encoding
    data = np.frombuffer(bytes(msg.data), dtype=np.uint8)
    if enc in ('rgb8', 'bgr8'):
        img = data.reshape(h, int(msg.step))[:, :w * 3].reshape(h, w, 3)
        return img[:, :, ::-1].copy() if enc == 'bgr8' else img.copy()
    if enc in ('mono8', '8UC1'):
        return np.repeat(data.reshape(h, int(msg.step))[:, :w, None], 3, axis=2)
    if enc in ('16UC1', 'mono16'):
        return np.frombuffer(bytes(msg.data), dtype=np.uint16).reshape(h, int(msg.step) // 2)[:, :w].astype(float) / 1000.0
    if enc == '32FC1':
        z = np.frombuffer(bytes(msg.data), dtype=np.float32).reshape(h, int(msg.step) // 4)[:, :w].astype(float)
        return np.where(np.isfinite(z), z, 0.0)
    raise CellCalibrationError(f'image encoding {enc!r} is not one a RealSense driver sends (rgb8, bgr8, 16UC1, 32FC1)')


class CellLink:
    """The hardware stack as --cell sees it: the drivers' colour images, camera_info and aligned
    depth, the bridge's robot state and its ~/move_tool action; and, on a simulated lab only,
    /lab/true_camera_poses (to report the error; the estimate never reads it)."""

    def __init__(self, namespace: str, cameras: dict[str, str]) -> None:
        """`cameras`: {camera as the calibration file names it: its name on the driver's topics}."""
        import threading

        import rclpy
        from mde_core.camera import DRIVER_COLOR, DRIVER_COLOR_INFO, DRIVER_DEPTH, camera_topic
        from mde_core.ros_runtime import ActionClient, SpinThread
        from mde_interfaces.action import MoveTool
        from rclpy.context import Context
        from rclpy.executors import MultiThreadedExecutor
        from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
        from sensor_msgs.msg import CameraInfo, Image
        from std_msgs.msg import String

        from mde_core import ros_convert
        self.ctx = Context()
        rclpy.init(context=self.ctx, args=['--ros-args', '--log-level', 'warn'])
        self.node = rclpy.create_node('calibrate_cell', context=self.ctx)
        self.executor = MultiThreadedExecutor(num_threads=3, context=self.ctx)
        self.executor.add_node(self.node)
        self.thread = SpinThread(self.executor)
        self.thread.start()
        self.lock = threading.Condition()
        self.images: dict[str, list] = {c: [] for c in cameras}      # (stamp, msg), newest last
        self.depths: dict[str, list] = {c: [] for c in cameras}
        self.infos: dict[str, Any] = {}
        self.states: list = []                                          # (stamp, WorldState)
        self.truth: str | None = None
        self.topics = {c: camera_topic(d, DRIVER_COLOR, namespace) for c, d in cameras.items()}
        self.info_topics = {c: camera_topic(d, DRIVER_COLOR_INFO, namespace) for c, d in cameras.items()}
        reliable = QoSProfile(depth=2, reliability=ReliabilityPolicy.RELIABLE)
        latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)

        def keep(store: list, item: Any, n: int = 4) -> None:
            with self.lock:
                store.append(item)
                del store[:-n]
                self.lock.notify_all()

        def stamped(store: list, n: int = 4):
            return lambda m: keep(store, (ros_convert.time_from_msg(m.header.stamp), m), n)

        for cam in cameras:
            self.node.create_subscription(Image, self.topics[cam], stamped(self.images[cam]), reliable)
            self.node.create_subscription(Image, camera_topic(cameras[cam], DRIVER_DEPTH, namespace), stamped(self.depths[cam], 8),
                                          reliable)
            self.node.create_subscription(CameraInfo, self.info_topics[cam], lambda m, c=cam: self._info(c, m), reliable)

        def on_state(m: Any) -> None:
            keep(self.states, (ros_convert.time_from_msg(m.header.stamp), ros_convert.state_from_msg(m)), 50)
        self.node.create_subscription(ros_convert.WorldStateMsg, '/panda_bridge/robot_state', on_state, 10)
        self.node.create_subscription(String, '/lab/true_camera_poses', lambda m: setattr(self, 'truth', m.data), latched)
        self.move = ActionClient(self.node, MoveTool, '/panda_bridge/move_tool')
        self.MoveTool = MoveTool

    def _info(self, cam: str, msg: Any) -> None:
        with self.lock:
            self.infos[cam] = msg
            self.lock.notify_all()

    def close(self) -> None:
        from mde_core.ros_runtime import close_node
        close_node(self.node, self.executor, self.thread, context=self.ctx)

    def wait_ready(self, timeout_s: float) -> None:
        import time
        deadline = time.monotonic() + timeout_s
        with self.lock:
            while time.monotonic() < deadline:
                missing = [self.info_topics[c] for c in self.images if c not in self.infos]
                missing += [self.topics[c] for c in self.images if not self.images[c]]
                missing += [] if self.states else ['/panda_bridge/robot_state']
                if not missing:
                    break
                self.lock.wait(0.2)
            else:
                raise CellCalibrationError(f'nothing heard within {timeout_s:g} s on {", ".join(missing)}: are the camera '
                                           'drivers and the hardware stack up (./mde up --config config/stack/hardware.yaml)? '
                                           'Cameras in another namespace: --camera-namespace')
        if not self.move.wait_until_answering(max(5.0, deadline - time.monotonic())):
            raise CellCalibrationError('the bridge\'s /panda_bridge/move_tool does not answer: is the bridge up, and one '
                                       'that has move_tool (rebuilt with ./mde setup)?')

    def view(self, camera: str, *, after: float, timeout_s: float = 10.0) -> CellView:
        """The first image of `camera` stamped after `after` (wall clock s), with the robot state
        received for an instant at or after it (the arm is at rest) and the nearest depth."""
        import time

        import numpy as np
        deadline = time.monotonic() + timeout_s
        with self.lock:
            while True:
                found = [(s, m) for s, m in self.images[camera] if s > after]
                if found:
                    stamp, msg = found[0]
                    states = [st for s, st in self.states if s >= stamp]
                    if states:
                        break
                if time.monotonic() > deadline:
                    raise CellCalibrationError(f'no image of {camera} on {self.topics[camera]} (with a robot state after it) '
                                               f'within {timeout_s:g} s')
                self.lock.wait(0.1)
            info = self.infos[camera]
            depth = min(self.depths[camera], key=lambda d: abs(d[0] - stamp), default=None)
        k = info.k
        dist = np.asarray(info.d, float) if len(info.d) and np.any(np.asarray(info.d, float)) else None
        state = states[0]
        d = image_to_array(depth[1]) if depth is not None and abs(depth[0] - stamp) < 1e-3 else None
        return CellView(camera, image_to_array(msg), d, (float(k[0]), float(k[4]), float(k[2]), float(k[5])), dist,
                        state.ee_position.copy(), state.ee_quaternion.copy(), stamp)

    def latest_state(self) -> Any:
        with self.lock:
            return self.states[-1][1]

    def move_tool(self, position: Any, quaternion: Any, *, speed: float = 0.0, timeout_s: float = 60.0) -> tuple[bool, str, str]:
        """(success, outcome, message) of one tool move through the bridge."""
        import time

        from mde_core import ros_convert
        goal = self.MoveTool.Goal(pose=ros_convert.pose_to_msg(position, quaternion), speed=float(speed))
        future = self.move.send_goal_async(goal)
        deadline = time.monotonic() + timeout_s
        while not future.done() and time.monotonic() < deadline:
            time.sleep(0.02)
        handle = future.result() if future.done() else None
        if handle is None or not handle.accepted:
            return False, 'refused', 'the bridge did not take the move_tool goal'
        res_future = handle.get_result_async()
        while not res_future.done() and time.monotonic() < deadline:
            time.sleep(0.02)
        if not res_future.done():
            handle.cancel_goal_async()
            return False, 'fault', f'the move did not end within {timeout_s:g} s (canceled)'
        r = res_future.result().result
        return bool(r.success), str(r.outcome), str(r.message)


STILL_PX = 0.15         # the board's corners moved less than this (median) between two frames: the arm is at rest
STILL_FRAMES = 2        # ... twice in a row
STILL_TIMEOUT_S = 30.0


def still_view(link: CellLink, target: Any, *, after: float) -> tuple[CellView, Any]:
    """The wrist camera's first image, after `after`, whose board corners have not moved since the
    frame before, twice in a row (median under STILL_PX): an arm whose motion has ended may still be settling
    (an impedance controller, a simulated world slower than the clock), and the reported pose
    would then not be the image's. The last image after STILL_TIMEOUT_S."""
    import time

    import numpy as np
    deadline = time.monotonic() + STILL_TIMEOUT_S
    view = link.view(HAND_CAMERA, after=after)
    found = target.detect(view.rgb)
    still = 0
    while time.monotonic() < deadline and found is not None:
        nxt = link.view(HAND_CAMERA, after=view.stamp)
        seen = target.detect(nxt.rgb)
        if seen is None:
            return nxt, None
        common, a, b = np.intersect1d(found[0], seen[0], return_indices=True)
        view, moved = nxt, (float(np.median(np.linalg.norm(found[1][a] - seen[1][b], axis=1))) if len(common) else 1e9)
        found = seen
        still = still + 1 if moved < STILL_PX else 0
        if still >= STILL_FRAMES:
            break
    return view, found


def collect_cell(link: CellLink, *, poses: int, overhead_frames: int, start: Any, board_at: Any, seed: int,
                 speed: float = 0.0, echo: Any = print) -> tuple[list[CellView], list[CellView], Any]:
    """The overhead camera's frames with the arm where it is, then the wrist camera over the board
    from `poses` arm poses; the arm back where it started. Returns (fixed, hand, start pose)."""
    import time

    import numpy as np
    from mde_core.charuco import CharucoTarget, aim_hand_poses
    from mde_perception.cell_calibration import CalibrationFailed, board_middle
    target = CharucoTarget()
    home = link.latest_state()
    home_pose = (home.ee_position.copy(), home.ee_quaternion.copy())
    fixed = []
    t = time.time()
    for _ in range(overhead_frames):
        v = link.view(OVERHEAD_CAMERA, after=t)
        fixed.append(v)
        t = v.stamp
    seen = [target.detect(v.rgb) for v in fixed]
    echo(f'{OVERHEAD_CAMERA}: {len(fixed)} frames with the arm where it is, board found in '
         f'{sum(s is not None for s in seen)}')
    if board_at is None:
        try:
            middle = board_middle(fixed, target, start.mount(OVERHEAD_CAMERA))
        except CalibrationFailed as exc:
            raise CalibrationFailed(f'{exc} (or give where the board lies: --board-at X,Y)') from None
        echo(f'the board\'s middle, as the current calibration places it: ({middle[0]:.3f}, {middle[1]:.3f}, {middle[2]:.3f})')
    else:
        middle = np.array([board_at[0], board_at[1], 0.0])
    mount = start.mount(HAND_CAMERA)
    plan = aim_hand_poses(3 * poses, middle, (mount.position, mount.rotation), seed=seed)
    # every third first, so that the tilts' directions stay spread if some are refused
    order = plan[0::3] + plan[1::3] + plan[2::3]
    hand: list[CellView] = []
    tried = 0
    for pos, quat in order:
        if len(hand) >= poses:
            break
        tried += 1
        ok, outcome, message = link.move_tool(pos, quat, speed=speed)
        if not ok:
            if outcome in ('refused', 'unreached'):
                echo(f'  pose skipped: {message}')
                continue
            said = ' '.join(message.split())      # libfranka's errors come in several lines
            raise CellCalibrationError(f'the arm stopped: {said}; check the cell, then run ./mde calibrate --cell again')
        view, found = still_view(link, target, after=time.time() + SETTLE_S)
        hand.append(view)
        echo(_bar(len(hand), poses, f'board seen ({len(found[0])} corners)' if found is not None else 'board NOT seen'))
    ok, _, message = link.move_tool(*home_pose, speed=speed)
    if not ok:
        echo(f'  the arm could not go back to where it started: {message}')
    if len(hand) < poses:
        echo(f'{HAND_CAMERA}: {len(hand)} of {poses} poses reached ({tried} tried)')
    return fixed, hand, middle


def replace_file(path: pathlib.Path, new: Any, *, new_score: float, old_score: float | None, yes: bool,
                 interactive: bool, ask: Any = input, echo: Any = print, header: str = '') -> pathlib.Path | None:
    """Write `new` (a Calibration) to `path`, keeping what was there (renamed with its date). Where
    the current file explains today's images better than the new estimate (old_score < new_score,
    rms px), ask first: --yes accepts, and without a terminal nothing is replaced. None when
    nothing was written."""
    import datetime
    if path.exists() and old_score is not None and old_score < new_score:
        what = (f'the current {path} explains these images better than the new estimate '
                f'({old_score:.3f} px rms against {new_score:.3f} px)')
        if not yes:
            if not interactive:
                echo(f'mde calibrate: {what}; not replaced (no terminal to ask: --yes replaces it anyway)')
                return None
            answer = str(ask(f'{what}. Replace it (the old file is kept)? [y/N] ')).strip().lower()
            if answer not in ('y', 'yes'):
                echo(f'{path} left as it was')
                return None
        else:
            echo(f'{what}; replacing it (--yes)')
    if path.exists():
        stamp = datetime.datetime.fromtimestamp(path.stat().st_mtime).strftime('%Y-%m-%dT%H%M%S')
        backup = path.with_name(f'{path.stem}.{stamp}{path.suffix}')
        k = 1
        while backup.exists():
            backup = path.with_name(f'{path.stem}.{stamp}-{k}{path.suffix}')
            k += 1
        path.rename(backup)
        echo(f'the old calibration kept as {backup}')
    return new.save(path, header=header)


def run_cell(args: Any, *, echo: Any = print) -> int:
    """./mde calibrate --cell."""
    import datetime
    import time

    import yaml
    from mde_core.charuco import CharucoTarget
    from mde_perception.calibrate import pose_error
    from mde_perception.calibration import Calibration, CalibrationError
    from mde_perception.cell_calibration import CalibrationFailed, calibrate_cell, score
    t0 = time.monotonic()
    out = _path(args.out or CELL_OUT)
    start_file = out if out.exists() else _path(args.nominal)
    try:
        start = Calibration.load(start_file)
        start.mount(OVERHEAD_CAMERA), start.mount(HAND_CAMERA)
    except CalibrationError as exc:
        print(f'mde calibrate: {exc} (the design poses aim the camera: --nominal FILE, see '
              'config/calibration/cell.example.yaml)', file=sys.stderr)
        return 2
    if args.poses < 4:
        print(f'mde calibrate: --poses {args.poses}: the hand-eye transform needs at least 4 poses', file=sys.stderr)
        return 2
    target = CharucoTarget()
    echo(f'calibrating the cell through its topics: {target.describe()}; aiming from {start_file}')
    link = CellLink(args.camera_namespace, {OVERHEAD_CAMERA: getattr(args, 'overhead_camera', OVERHEAD_CAMERA),
                                            HAND_CAMERA: getattr(args, 'hand_camera', HAND_CAMERA)})
    try:
        link.wait_ready(args.timeout)
        fixed, hand, _ = collect_cell(link, poses=args.poses, overhead_frames=args.overhead_frames, start=start,
                                      board_at=args.board_at, seed=args.pose_seed,
                                      speed=getattr(args, 'speed', 0.0), echo=echo)
        truth = link.truth
    except (CellCalibrationError, CalibrationFailed) as exc:
        print(f'mde calibrate: {exc}', file=sys.stderr)
        return 1
    finally:
        link.close()
    try:
        result = calibrate_cell(fixed, hand, target, max_rms_px=args.max_rms)
    except CalibrationFailed as exc:
        print(f'mde calibrate: {exc}', file=sys.stderr)
        return 1
    new_score = score(result.calibration, fixed, hand, target)
    old_score = None
    if out.exists():
        try:
            old_score = score(Calibration.load(out), fixed, hand, target)
        except CalibrationError as exc:
            echo(f'the current {out} cannot be read ({exc}): it is kept beside the new one')
    echo('residuals:')
    for cam, fit in result.fits.items():
        echo(f'  {fit.line()}')
        echo(f'    {result.methods[cam]}')
    errors = {}
    if truth:
        doc = yaml.safe_load(truth)
        true_cal = {cam: (e['position'], e['quaternion']) for cam, e in doc.items()}
        from mde_core.geometry import quat_to_matrix
        for cam, fit in result.fits.items():
            if cam in true_cal:
                errors[cam] = pose_error(fit.mount, true_cal[cam][0], quat_to_matrix(true_cal[cam][1]))
                echo(f'    {cam} against the simulated lab\'s true pose (/lab/true_camera_poses): {errors[cam][0]:.3f} mm, '
                     f'{errors[cam][1]:.4f} deg')
    echo(f'the images explained: {new_score:.3f} px rms by the new estimate'
         + (f', {old_score:.3f} px by the current {out.name}' if old_score is not None else ''))
    today = datetime.datetime.now(datetime.UTC)
    result.calibration.meta = {
        'date': today.strftime('%Y-%m-%dT%H:%M:%SZ'),
        'made_by': 'mde calibrate --cell',
        'target': target.describe(),
        'poses': len(hand), 'overhead_frames': len(fixed),
        'residuals_px': {cam: {'rms': round(f.rms_px, 4), 'max': round(f.max_px, 4), 'images': f'{f.views_used}/{f.views_total}'}
                         for cam, f in result.fits.items()},
        'methods': dict(result.methods),
    }
    if errors:
        result.calibration.meta['true_pose_error'] = {cam: {'mm': round(mm, 4), 'deg': round(deg, 5)} for cam, (mm, deg) in errors.items()}
    header = (f'Written by `./mde calibrate --cell` on {today:%Y-%m-%d %H:%M} UTC from the cell\'s topics ({target.describe()}).\n'
              'The overhead camera in world, the hand camera in the grasp frame (panda_hand_tcp); config/calibration/'
              'cell.example.yaml says what every entry means.')
    written = replace_file(out, result.calibration, new_score=new_score, old_score=old_score, yes=args.yes,
                           interactive=sys.stdin.isatty(), echo=echo, header=header)
    if written is None:
        return 3
    echo(f'wrote {written} ({time.monotonic() - t0:.0f} s)')
    return 0
