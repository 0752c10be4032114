"""`./mde check-cell`: the bring-up check of a real cell (or the simulated lab) with the hardware
stack running: every topic, frame, calibration entry and camera rate the stack needs, the arm's
reach over the task's workspace and the arm's connection (frankapy or franky, as the running bridge
says), one line each, with what to do when one
fails. Listens for a few seconds; starts nothing; moves nothing.

    ./mde check-cell [--task rod_in_box] [--calibration config/calibration/emulated.yaml] [--listen 5]

Exit code 0 when every check passes, 1 otherwise.
"""
from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass, field
from typing import Any

CAMERAS = ('overhead_camera', 'hand_camera')
# what a realsense2_camera driver publishes per camera, as perception reads it on a real cell
COLOR, DEPTH, INFO = 'color/image_raw', 'aligned_depth_to_color/image_raw', 'color/camera_info'


def camera_base(camera: str, names: dict[str, str] | None = None, namespace: str = 'camera') -> str:
    """Where a camera's topics are: `/<namespace>/<driver's camera_name>` (realsense2_camera's layout)."""
    from mde_core.camera import camera_topic
    return camera_topic((names or {}).get(camera, camera), '', namespace).rstrip('/')
MOUNT_FRAMES = {'world': 'world', 'grasp': 'panda_hand_tcp'}


@dataclass
class Check:
    name: str
    ok: bool
    detail: str
    fix: str = ''

    def lines(self) -> list[str]:
        out = [f'{"ok  " if self.ok else "FAIL"}  {self.name}: {self.detail}']
        if not self.ok and self.fix:
            out.append(f'      -> {self.fix}')
        return out


@dataclass
class Seen:
    """What arrived on one topic while listening."""
    stamps: list[float] = field(default_factory=list)   # receipt times (monotonic)
    last: Any = None

    def rate(self) -> float:
        if len(self.stamps) < 2:
            return 0.0
        return (len(self.stamps) - 1) / max(self.stamps[-1] - self.stamps[0], 1e-6)


def rate_check(name: str, seen: Seen | None, min_hz: float, fix: str) -> Check:
    if seen is None or not seen.stamps:
        return Check(name, False, 'nothing received', fix)
    hz = seen.rate()
    return Check(name, hz >= min_hz, f'{hz:.1f} Hz' + ('' if hz >= min_hz else f' (needs {min_hz:g} Hz or more)'), fix)


def camera_checks(camera: str, topics: dict[str, Seen], static: dict[tuple[str, str], Any], calibration: Any,
                  min_hz: float, base: str | None = None) -> list[Check]:
    """Colour, depth and camera_info of one camera (under `base`, its topics' prefix): there, fast
    enough, the encodings perception reads, sizes that agree, a frame id the calibration on
    /tf_static names."""
    base = base or camera_base(camera)
    name = base.rsplit('/', 1)[-1]
    ns = base[:-len(name)].strip('/')
    driver = (f'start the {camera} driver (realsense2_camera with camera_namespace:={ns or "/"} '
              f'camera_name:={name}, align_depth.enable:=true)')
    out = [rate_check(f'{base}/{COLOR}', topics.get(f'{base}/{COLOR}'), min_hz, driver),
           rate_check(f'{base}/{DEPTH}', topics.get(f'{base}/{DEPTH}'), min_hz,
                      driver + '; the aligned depth stream must be on')]
    img = (topics.get(f'{base}/{COLOR}') or Seen()).last
    depth = (topics.get(f'{base}/{DEPTH}') or Seen()).last
    info = (topics.get(f'{base}/{INFO}') or Seen()).last
    if info is None:
        out.append(Check(f'{base}/{INFO}', False, 'nothing received', driver))
    elif img is not None:
        same = (info.width, info.height) == (img.width, img.height) and info.k[0] > 0
        out.append(Check(f'{base}/{INFO}', same, f'{info.width} x {info.height}, fx {info.k[0]:.1f}'
                         + ('' if same else f' but the image is {img.width} x {img.height}'),
                         'use the camera_info of the colour stream the images come from'))
    if img is not None:
        enc_ok = img.encoding in ('rgb8', 'bgr8')
        out.append(Check(f'{camera} colour encoding', enc_ok, img.encoding, 'set the driver to rgb8 or bgr8 colour'))
    if depth is not None:
        enc_ok = depth.encoding in ('16UC1', '32FC1')
        out.append(Check(f'{camera} depth encoding', enc_ok, depth.encoding, '16UC1 millimetres (realsense default) or 32FC1 metres'))
    from mde_core.camera import color_optical_frame
    frame = img.header.frame_id if img is not None else ''
    want = color_optical_frame(camera)
    if img is not None:
        out.append(Check(f'{camera} frame id', frame == want, frame or '(empty)',
                         f'the images must carry {want} (the frame the calibration places on /tf_static)'))
    entry = None
    try:
        entry = calibration.mount(camera) if calibration is not None else None
    except Exception as exc:
        out.append(Check(f'calibration of {camera}', False, str(exc), f'run ./mde calibrate --cell, or add {camera} to the file'))
    if entry is not None:
        parent = MOUNT_FRAMES.get(entry.mount, entry.mount)
        tf = static.get((parent, want))
        if tf is None:
            out.append(Check(f'/tf_static {parent} -> {want}', False, 'not published',
                             'start calibration_publisher (the hardware stack has it) with the cell\'s calibration file'))
        else:
            dp, da = _pose_gap(tf, entry)
            ok = dp < 1e-3 and da < 0.05
            out.append(Check(f'/tf_static {parent} -> {want}', ok, f'{dp * 1e3:.2f} mm, {da:.3f} deg from the calibration file',
                             'calibration_publisher reads another file than this check: give both the same one'))
    return out


def _pose_gap(tf: Any, entry: Any) -> tuple[float, float]:
    import numpy as np
    from mde_core.geometry import quat_to_matrix
    t, r = tf.transform.translation, tf.transform.rotation
    dp = float(np.linalg.norm(np.array([t.x, t.y, t.z]) - entry.position))
    rel = quat_to_matrix(np.array([r.w, r.x, r.y, r.z])).T @ entry.rotation
    da = math.degrees(math.acos(max(-1.0, min(1.0, (float(np.trace(rel)) - 1.0) / 2.0))))
    return dp, da


@dataclass
class Bridge:
    """What the running bridge says of its arm (its parameters; defaults: a frankapy bridge)."""
    backend: str = 'franka_interface'
    franky_address: str = ''
    publish_arm_frames: bool = True
    frankapy_adapter: str = ''


def connection_check(bridge: Bridge, arm_answers: bool) -> Check:
    detail = '/panda_bridge/execute_skill answers' if arm_answers else '/panda_bridge/execute_skill does not answer'
    if bridge.backend == 'franky':
        where = bridge.franky_address or 'its franky_address'
        return Check('franky connection', arm_answers, detail,
                     f'is the arm at {where} on, unlocked and in FCI mode (Desk: "Activate FCI"), and does the franky '
                     f'build match its firmware (PyPI\'s: FR3; a Panda needs libfranka 0.9.2)? On the franky lab: is '
                     f'franky_lab running on this ROS domain? The bridge\'s log says why it could not connect')
    where = bridge.frankapy_adapter or 'its frankapy_adapter address'
    return Check('frankapy connection', arm_answers, detail,
                 f'is the frankapy adapter running at {where}, in frankapy\'s environment (python3 '
                 f'src/panda_bridge/panda_bridge/frankapy_adapter.py --listen {where}), franka-interface on the '
                 'control PC, the robot unlocked and in FCI mode? The adapter\'s and the bridge\'s logs say '
                 'which link is down')


@dataclass
class CameraNames:
    """Where perception reads each camera (its parameters; defaults: realsense2_camera's layout)."""
    namespace: str = 'camera'
    names: dict[str, str] = field(default_factory=lambda: {c: c for c in CAMERAS})

    def base(self, camera: str) -> str:
        return camera_base(camera, self.names, self.namespace)


def names_check(cameras: CameraNames, published: set[str]) -> Check:
    """Which camera streams the graph has, beside the ones perception reads: a driver started
    with another name or namespace is named, with the parameter to set."""
    seen = sorted(t[:-len('/' + COLOR)] for t in published if t.endswith('/' + COLOR))
    wanted = [cameras.base(c) for c in CAMERAS]
    missing = [w for w in wanted if w not in seen]
    detail = (f'perception reads {", ".join(wanted)}; the graph has colour streams under '
              f'{", ".join(seen) if seen else "no camera"}')
    others = [t for t in seen if t not in wanted]
    fix = ''
    if missing and others:
        fix = (f'start the drivers as perception expects (camera_namespace:={cameras.namespace or "/"}, camera_name:='
               f'{" / ".join(cameras.names[c] for c in CAMERAS)}), or tell perception where they are: its parameters '
               f'camera_namespace, overhead_camera_name and hand_camera_name (e.g. {others[0]} is camera_namespace '
               f'{others[0].rsplit("/", 2)[-2] if others[0].count("/") > 1 else "(empty)"}, name '
               f'{others[0].rsplit("/", 1)[-1]})')
    elif missing:
        fix = 'start the camera drivers (realsense2_camera, one per camera)'
    return Check('camera names', not missing, detail, fix)


def evaluate(topics: dict[str, Seen], static: dict[tuple[str, str], Any], calibration: Any, calibration_error: str,
             arm_answers: bool, services: set[str], actions: set[str], reach: tuple[int, list[str]], task: str,
             min_hz: float, bridge: Bridge | None = None, cameras: CameraNames | None = None,
             published: set[str] | None = None) -> list[Check]:
    """Every check from what was seen (plain Python: tests feed it directly)."""
    bridge = bridge or Bridge()
    cameras = cameras or CameraNames()
    has = f'{calibration.source}: {", ".join(sorted(calibration.cameras))}' if calibration is not None else ''
    checks = [Check('calibration file', calibration is not None, has or calibration_error,
                    'calibrate the cell: ./mde calibrate --cell --out <file> (a ChArUco board on the table, '
                    'docs/calibration.md); config/calibration/cell.example.yaml says what each entry means')]
    checks.append(names_check(cameras, published if published is not None else set(topics)))
    for cam in CAMERAS:
        checks += camera_checks(cam, topics, static, calibration, min_hz, cameras.base(cam))
    start = ('start the hardware stack (./mde up --config config/stack/hardware.yaml); the bridge serves once '
             + ('franky reaches the arm' if bridge.backend == 'franky' else 'frankapy reaches franka-interface'))
    checks.append(rate_check('/joint_states', topics.get('/joint_states'), 5.0, start))
    checks.append(rate_check('/panda_bridge/robot_state', topics.get('/panda_bridge/robot_state'), 5.0, start))
    if bridge.publish_arm_frames:
        tf = topics.get('/tf')
        has_tcp = tf is not None and tf.last is not None and any(t.child_frame_id == 'panda_hand_tcp' for t in tf.last.transforms)
        checks.append(Check('/tf arm frames', has_tcp, 'panda_hand_tcp published' if has_tcp else 'no panda_hand_tcp on /tf',
                            'the bridge publishes the arm\'s frames from /joint_states (publish_arm_frames: true)'))
    checks.append(connection_check(bridge, arm_answers))
    tried, bad = reach
    checks.append(Check(f'arm reach over {task}', not bad, f'{tried - len(bad)} of {tried} poses reachable'
                        + ('' if not bad else ': ' + '; '.join(bad[:3])),
                        'move the task\'s workspace (its task file) or the robot base'))
    checks.append(rate_check('/perception/world_state', topics.get('/perception/world_state'), 1.0,
                             'start perception (in the hardware stack); its problems are on /perception/problems'))
    problems = topics.get('/perception/problems')
    if problems is not None and problems.last is not None:
        # a note, not a failure: a rod half hidden by the arm is a fact of the scene
        checks.append(Check('/perception/problems', True, 'note, the latest: ' + problems.last.data[:200]))
    for name in ('/models/analytical_pick_place/predict', '/models/analytical_drawer/predict',
                 '/models/simulator/predict', '/mde/estimate_deviation'):
        checks.append(Check(name, name in services, 'offered' if name in services else 'not offered',
                            'start the hardware stack\'s model services and MDE service'))
    checks.append(Check('/mde_planner/plan_task', '/mde_planner/plan_task' in actions,
                        'offered' if '/mde_planner/plan_task' in actions else 'not offered', 'start the planner'))
    return checks


DISCOVERY_S = 8.0       # how long the cell's streams are waited for in the graph before listening


def listen(seconds: float) -> tuple[dict[str, Seen], dict[tuple[str, str], Any], bool, set[str], set[str], Bridge,
                                    set[str], CameraNames]:
    import rclpy
    from mde_core.ros_runtime import ActionClient, SpinThread, close_node
    from mde_interfaces.action import ExecuteSkill
    from rclpy.context import Context
    from rclpy.executors import MultiThreadedExecutor
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import CameraInfo, Image, JointState
    from std_msgs.msg import String
    from tf2_msgs.msg import TFMessage

    from mde_core import ros_convert
    ctx = Context()
    rclpy.init(context=ctx, args=['--ros-args', '--log-level', 'warn'])
    node = rclpy.create_node('check_cell', context=ctx)
    executor = MultiThreadedExecutor(num_threads=2, context=ctx)
    executor.add_node(node)
    thread = SpinThread(executor)
    thread.start()
    topics: dict[str, Seen] = {}
    static: dict[tuple[str, str], Any] = {}
    lock = threading.Lock()
    # reliable, as the drivers and the stack publish (realsense2_camera's default QoS too): a best-effort
    # reader loses whole megabyte frames to one lost fragment
    reliable = QoSProfile(depth=5, reliability=ReliabilityPolicy.RELIABLE)

    def on(name: str):
        def cb(msg) -> None:
            with lock:
                seen = topics.setdefault(name, Seen())
                seen.stamps.append(time.monotonic())
                seen.last = msg
        return cb

    def on_static(msg) -> None:
        with lock:
            for t in msg.transforms:
                static[(t.header.frame_id, t.child_frame_id)] = t
    try:
        cameras = camera_names(node)
        for cam in CAMERAS:
            base = cameras.base(cam)
            node.create_subscription(Image, f'{base}/{COLOR}', on(f'{base}/{COLOR}'), reliable)
            node.create_subscription(Image, f'{base}/{DEPTH}', on(f'{base}/{DEPTH}'), reliable)
            node.create_subscription(CameraInfo, f'{base}/{INFO}', on(f'{base}/{INFO}'), reliable)
        node.create_subscription(JointState, '/joint_states', on('/joint_states'), reliable)
        node.create_subscription(ros_convert.WorldStateMsg, '/panda_bridge/robot_state', on('/panda_bridge/robot_state'), reliable)
        node.create_subscription(ros_convert.WorldStateMsg, '/perception/world_state', on('/perception/world_state'), reliable)
        node.create_subscription(String, '/perception/problems', on('/perception/problems'), reliable)
        node.create_subscription(TFMessage, '/tf', on('/tf'), reliable)
        latched = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
        node.create_subscription(TFMessage, '/tf_static', on_static, latched)
        arm = ActionClient(node, ExecuteSkill, '/panda_bridge/execute_skill')
        # the listening starts once each subscription has found the publishers the graph lists for
        # its topic (discovery takes a second or more on a loaded machine: a camera heard for only
        # part of the window would read as too slow)
        # A publisher the graph does not list yet is not waited for by that test alone: a node
        # discovered late (the bridge, under load) would be heard for none of the window. So the
        # cell's own streams (the cameras' colour, the arm's joints and state) are waited for until
        # the graph lists them too, up to DISCOVERY_S; a cell without them then reads as such.
        subs = list(node.subscriptions)
        expected = [f'{cameras.base(cam)}/{COLOR}' for cam in CAMERAS] + ['/joint_states', '/panda_bridge/robot_state']
        deadline = time.monotonic() + max(DISCOVERY_S, seconds)
        while time.monotonic() < deadline and (
                any(sub.get_publisher_count() < node.count_publishers(sub.topic_name) for sub in subs)
                or any(node.count_publishers(t) == 0 for t in expected)):
            time.sleep(0.05)
        with lock:
            for seen in topics.values():
                seen.stamps.clear()     # rates from the listening window only
        t_end = time.monotonic() + seconds
        arm_answers = arm.wait_until_answering(seconds)
        time.sleep(max(0.0, t_end - time.monotonic()))
        services = {name for name, _ in node.get_service_names_and_types()}
        actions = {name[:-len('/_action/send_goal')] for name in services if name.endswith('/_action/send_goal')}
        bridge = bridge_parameters(node) if '/panda_bridge/get_parameters' in services else Bridge()
        published = {name for name, _ in node.get_topic_names_and_types()}
        with lock:
            return dict(topics), dict(static), arm_answers, services, actions, bridge, published, cameras
    finally:
        close_node(node, executor, thread, context=ctx)


def node_parameters(node: Any, target: str, names: list[str], timeout_s: float = 5.0) -> list[Any] | None:
    """A running node's parameter values (its get_parameters service), None if it does not answer."""
    from rcl_interfaces.srv import GetParameters
    client = node.create_client(GetParameters, f'{target}/get_parameters')
    if not client.wait_for_service(timeout_sec=timeout_s):
        return None
    future = client.call_async(GetParameters.Request(names=names))
    deadline = time.monotonic() + timeout_s
    while not future.done() and time.monotonic() < deadline:
        time.sleep(0.05)
    if not future.done() or future.result() is None or len(future.result().values) != len(names):
        return None
    return list(future.result().values)


def bridge_parameters(node: Any, timeout_s: float = 5.0) -> Bridge:
    """The running bridge's backend parameters; defaults if it does not answer."""
    values = node_parameters(node, '/panda_bridge', ['backend', 'franky_address', 'publish_arm_frames',
                                                     'frankapy_adapter'], timeout_s)
    if values is None:
        return Bridge()
    return Bridge(values[0].string_value or 'mujoco', values[1].string_value, bool(values[2].bool_value),
                  values[3].string_value)


def camera_names(node: Any, timeout_s: float = 3.0) -> CameraNames:
    """Where the running perception reads its cameras (realsense2_camera's layout if none answers)."""
    values = node_parameters(node, '/perception', ['camera_namespace', 'overhead_camera_name', 'hand_camera_name'],
                             timeout_s)
    if values is None:
        return CameraNames()
    return CameraNames(values[0].string_value, {'overhead_camera': values[1].string_value or 'overhead_camera',
                                                'hand_camera': values[2].string_value or 'hand_camera'})


def main(args: Any) -> int:
    from mde_core.tasks import load_task
    from mde_perception.calibration import Calibration, CalibrationError
    from panda_emulation.reach import unreachable

    from .setup_env import ROOT
    calibration, calibration_error = None, ''
    path = args.calibration if args.calibration.startswith('/') else str(ROOT / args.calibration)
    try:
        calibration = Calibration.load(path)
    except CalibrationError as exc:
        calibration_error = str(exc)
    task = load_task(args.task)
    print(f'mde check-cell: listening {args.listen:g} s for the {args.task} cell ...', flush=True)
    topics, static, arm_answers, services, actions, bridge, published, cameras = listen(args.listen)
    checks = evaluate(topics, static, calibration, calibration_error, arm_answers, services, actions,
                      unreachable(task), args.task, args.min_rate, bridge, cameras, published)
    for c in checks:
        for line in c.lines():
            print(line)
    failed = [c for c in checks if not c.ok]
    print(f'{len(checks) - len(failed)} of {len(checks)} checks passed' + (f'; {len(failed)} failed' if failed else ''))
    return 1 if failed else 0
