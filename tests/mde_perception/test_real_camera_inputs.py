"""Perception as the hardware stack runs it, fed the way a real cell feeds it: camera drivers that
publish as realsense2_camera does (`color/image_raw`, `aligned_depth_to_color/image_raw` in 16UC1
millimetres, `color/camera_info`, frames `<camera>_color_optical_frame`), each camera with stamps of
its own and neither sharing one with the robot states, which come at their own rate on
`/panda_bridge/robot_state`; the camera poses from `/tf_static` (calibration_publisher), no pose
topics, no scene announcement from a bridge. The test plays the cell: an EmulatedWorld renders the
images in this process. The planner beside perception announces each goal's task, and perception
perceives that task's scene."""
from __future__ import annotations

import threading
import time

import numpy as np
import pytest

from mdecli.launcher import NodeSpec

pytestmark = [pytest.mark.graph, pytest.mark.slow]

CAMERAS = ('overhead_camera', 'hand_camera')
PERCEPTION = NodeSpec(name='perception', package='mde_perception', executable='perception',
                      params_file='config/params/perception_hardware.yaml', topics=['/perception/world_state'])
PLANNER = NodeSpec(name='mde_planner', package='mde_planner', executable='planner',
                   params_file='config/params/planner.yaml',
                   parameters={'preconditions': 'rule_oracle', 'state_timeout_s': 10.0, 'service_wait_s': 0.5},
                   actions=['/mde_planner/plan_task'])
HAND_LAG_S = 0.04      # the hand camera's capture lags the overhead one's: no shared stamp


class Cell:
    """The cell's drivers: cameras at ~3 Hz and the arm's state at 20 Hz, each stamped when read.
    One thread renders (MuJoCo's GL contexts belong to it) and runs whatever the test asks of the
    world between frames; `fault` publishes the overhead frames broken in one way."""

    def __init__(self, node, world) -> None:
        from mde_interfaces.msg import WorldState as WorldStateMsg
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from sensor_msgs.msg import CameraInfo, Image
        self.node, self.world = node, world
        qos = QoSProfile(depth=2, reliability=ReliabilityPolicy.RELIABLE)
        # as realsense2_camera publishes them by default: /camera/<camera_name>/...
        self.pubs = {cam: (node.create_publisher(Image, f'/camera/{cam}/color/image_raw', qos),
                           node.create_publisher(Image, f'/camera/{cam}/aligned_depth_to_color/image_raw', qos),
                           node.create_publisher(CameraInfo, f'/camera/{cam}/color/camera_info', qos),
                           node.create_publisher(CameraInfo, f'/camera/{cam}/aligned_depth_to_color/camera_info', qos))
                     for cam in CAMERAS}
        self.robot_pub = node.create_publisher(WorldStateMsg, '/panda_bridge/robot_state', 10)
        self.fault: str | None = None
        self.bad_stamps: list[float] = []
        self.frames: list[float] = []          # stamps of the overhead frames sent
        self.jobs: list[tuple] = []
        self.lock = threading.Lock()
        self.stop = threading.Event()
        self.threads = [threading.Thread(target=self._cameras, daemon=True),
                        threading.Thread(target=self._robot, daemon=True)]
        for t in self.threads:
            t.start()

    def now(self) -> float:
        return self.node.get_clock().now().nanoseconds * 1e-9

    def do(self, job, timeout: float = 30.0):
        """Run job(world) in the camera thread, between frames (a reset, a skill)."""
        done, out = threading.Event(), []
        with self.lock:
            self.jobs.append((job, done, out))
        assert done.wait(timeout), 'the camera thread did not run the job'
        if isinstance(out[0], BaseException):
            raise out[0]
        return out[0]

    def close(self) -> None:
        self.stop.set()
        for t in self.threads:
            t.join(timeout=10.0)   # the camera thread closes its renderers (their GL contexts are its own)

    def _robot(self) -> None:
        from mde_core.world import WorldState

        from mde_core import ros_convert
        while not self.stop.wait(0.05):
            s = self.world.true_state()
            robot = WorldState(s.ee_position, s.ee_quaternion, s.gripper_width, [])
            self.robot_pub.publish(ros_convert.state_to_msg(robot, stamp=_stamp(self.now())))

    def _cameras(self) -> None:
        try:
            while not self.stop.wait(0.3):
                with self.lock:
                    jobs, self.jobs = self.jobs, []
                for job, done, out in jobs:
                    try:
                        out.append(job(self.world))
                    except BaseException as exc:   # handed to the waiting test
                        out.append(exc)
                    done.set()
                t = self.now()
                _, frames = self.world.capture(list(CAMERAS))
                fault = self.fault
                t_over = t - 3.0 if fault == 'stale' else t
                for cam, stamp in (('overhead_camera', t_over), ('hand_camera', t + HAND_LAG_S)):
                    self._publish(cam, stamp, *frames[cam], fault if cam == 'overhead_camera' else None)
                if fault is not None:
                    self.bad_stamps.append(t_over)
                else:
                    self.frames.append(t_over)
        finally:
            self.world.close_renderers()

    def _publish(self, cam, stamp, rgb, depth, model, fault) -> None:
        from sensor_msgs.msg import CameraInfo, Image
        img_pub, depth_pub, info_pub, depth_info_pub = self.pubs[cam]
        frame_id = f'{cam}_color_optical_frame'
        mm = np.clip(np.round(np.nan_to_num(depth, nan=0.0, posinf=0.0) * 1000.0), 0, 65535).astype(np.uint16)
        mm[depth > 10.0] = 0                       # the far plane: no return, invalid as a driver gives it
        if fault == 'zero_depth':
            mm[:] = 0
        width, height = (1280, 720) if fault == 'info_size' else (model.width, model.height)
        info = CameraInfo(width=width, height=height, distortion_model='plumb_bob')
        info.k = [model.fx, 0.0, model.cx, 0.0, model.fy, model.cy, 0.0, 0.0, 1.0]
        info.p = [model.fx, 0.0, model.cx, 0.0, 0.0, model.fy, model.cy, 0.0, 0.0, 0.0, 1.0, 0.0]
        info.r = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
        info.d = [0.0] * 5
        img = Image(height=rgb.shape[0], width=rgb.shape[1], encoding='rgb8', step=rgb.shape[1] * 3)
        img.data = np.ascontiguousarray(rgb).tobytes()
        d = Image(height=mm.shape[0], width=mm.shape[1], encoding='16UC1', step=mm.shape[1] * 2)
        d.data = mm.tobytes()
        for m in (img, d, info):
            m.header.stamp, m.header.frame_id = _stamp(stamp), frame_id
        info_pub.publish(info)
        depth_info_pub.publish(info)
        depth_pub.publish(d)
        img_pub.publish(img)


def _stamp(t: float):
    from builtin_interfaces.msg import Time
    sec = int(t)
    return Time(sec=sec, nanosec=int(round((t - sec) * 1e9)) % 1_000_000_000)


class Seen:
    """Every world state and problem line perception sends."""

    def __init__(self, node) -> None:
        from mde_interfaces.msg import WorldState as WorldStateMsg
        from std_msgs.msg import String

        from mde_core import ros_convert
        self.states: list = []
        self.problems: list[str] = []
        self.cond = threading.Condition()

        def on_state(m):
            with self.cond:
                self.states.append(ros_convert.state_from_msg(m))
                self.cond.notify_all()

        def on_problem(m):
            with self.cond:
                self.problems.append(m.data)
                self.cond.notify_all()
        node.create_subscription(WorldStateMsg, '/perception/world_state', on_state, 50)
        node.create_subscription(String, '/perception/problems', on_problem, 50)

    def wait(self, predicate, timeout: float):
        """The first true value of predicate() (called under the lock as messages come), or None."""
        deadline = time.monotonic() + timeout
        with self.cond:
            while True:
                value = predicate()
                if value:
                    return value
                left = deadline - time.monotonic()
                if left <= 0:
                    return None
                self.cond.wait(left)

    def state_after(self, t: float, timeout: float = 20.0, names: set[str] | None = None):
        return self.wait(lambda: next((s for s in self.states if s.stamp > t + 1e-6
                                       and (names is None or set(s.names()) == names)), None), timeout)

    def problem(self, text: str, timeout: float = 20.0, since: int = 0):
        return self.wait(lambda: next((p for p in self.problems[since:] if text in p), None), timeout)


def _calibration_of(world, path):
    """The test cell's calibration file: its cameras where they truly are (a lab's calibration
    file, without a calibration's error)."""
    from mde_perception.calibration import Calibration, mount_from_world
    s = world.true_state()
    over, hand = world.camera_model('overhead_camera'), world.camera_model('hand_camera')
    Calibration({'overhead_camera': mount_from_world('world', over.position, over.rotation),
                 'hand_camera': mount_from_world('grasp', hand.position, hand.rotation, s.ee_position, s.ee_quaternion)}
                ).save(path, header='the test cell\'s cameras (test_real_camera_inputs.py)')
    return str(path)


@pytest.fixture(scope='module')
def cell(rclpy_context, tmp_path_factory):
    import rclpy
    from mde_core.ros_runtime import SpinThread, close_node
    from panda_emulation.emulator import EmulatedWorld
    from rclpy.executors import MultiThreadedExecutor
    node = rclpy.create_node('real_camera_cell', context=rclpy_context)
    executor = MultiThreadedExecutor(num_threads=4, context=rclpy_context)
    executor.add_node(node)
    spin = SpinThread(executor)
    spin.start()
    world = EmulatedWorld('rod_in_box', sensor_model='none')
    world.reset('rod_in_box', 3)
    calibration = _calibration_of(world, tmp_path_factory.mktemp('cell') / 'calibration.yaml')
    seen = Seen(node)
    c = Cell(node, world)
    try:
        yield c, seen, calibration
    finally:
        c.close()
        close_node(node, executor, spin)


@pytest.fixture(scope='module')
def graph(cell):
    """Perception first: until the static transforms come it says what it waits for; then the
    calibration publisher and the planner."""
    from mdecli.launcher import Launcher, StackSpec
    c, seen, calibration = cell
    publisher = NodeSpec(name='calibration_publisher', package='mde_perception', executable='calibration_publisher',
                         parameters={'calibration_file': calibration}, topics=['/tf_static'])
    with Launcher(StackSpec('real_cameras_perception', [PERCEPTION], 90.0), out=print) as first:
        first.wait_ready(90.0)
        waiting = seen.problem('overhead: waiting for its camera pose: no transform to '
                               'overhead_camera_color_optical_frame on /tf_static yet', timeout=30.0)
        assert waiting is not None, seen.problems[-5:]
        assert not seen.states, 'a world state before any camera pose was known'
        with Launcher(StackSpec('real_cameras_rest', [publisher, PLANNER], 90.0), out=print) as rest:
            rest.wait_ready(90.0)
            yield c, seen


def _rod_errors(seen_state, truth):
    return {r.name: float(np.linalg.norm(seen_state.object(r.name).position - r.position)) for r in truth.rods()}


def test_a_bad_calibration_file_stops_the_publisher_with_one_line(launch, tmp_path):
    # first: once the module's graph is up, its publisher already serves /tf_static
    from mdecli.launcher import LaunchError
    bad = tmp_path / 'cell.yaml'
    bad.write_text('overhead_camera: {mount: world, position: [0, 0, 1], quaternion: [1, 1, 0, 0]}\n')
    node = NodeSpec(name='calibration_publisher', package='mde_perception', executable='calibration_publisher',
                    parameters={'calibration_file': str(bad)}, topics=['/tf_static'])
    with pytest.raises(LaunchError) as err:
        launch([node], timeout=60)
    assert 'calibration_publisher:' in str(err.value) and 'quaternion has norm 1.4142' in str(err.value), str(err.value)


def test_perceived_rods_match_the_truth_from_realsense_style_frames(graph):
    c, seen = graph
    truth = c.do(lambda w: w.reset('rod_in_box', 5))
    t = c.now()
    state = None
    for _ in range(6):    # the first frames after the reset: within a few of them the rods are right
        state = seen.state_after(t, names={'rod_0', 'rod_1', 'box'})
        assert state is not None, f'no world state from the realsense-style frames; problems: {seen.problems[-3:]}'
        if max(_rod_errors(state, truth).values()) < 0.004:
            break
        t = state.stamp
    errors = _rod_errors(state, truth)
    assert max(errors.values()) < 0.004, errors
    # the state carries the overhead frame's stamp, which no robot state and no hand frame shares
    assert any(abs(state.stamp - f) < 1e-6 for f in c.frames)
    assert np.linalg.norm(state.ee_position - truth.ee_position) < 1e-3


def test_a_held_rod_is_placed_through_the_hand_eye_transform(graph):
    from mde_core import skills
    c, seen = graph
    state = c.do(lambda w: w.reset('rod_in_box', 6))
    out = c.do(lambda w: w.execute(skills.pick_calls(state, 'rod_1', n=1)[0]))
    assert out.success, out.message
    truth = out.final_state
    t = c.now()
    got = seen.wait(lambda: next((s for s in seen.states if s.stamp > t and s.get('rod_1') is not None
                                  and s.object('rod_1').held), None), 20.0)
    assert got is not None, f'rod_1 never perceived held; problems: {seen.problems[-3:]}'
    assert np.linalg.norm(got.object('rod_1').position - truth.object('rod_1').position) < 0.01


@pytest.mark.parametrize('fault, text', [
    ('zero_depth', 'overhead: every depth pixel is invalid'),
    ('info_size', 'overhead: camera_info is 1280x720 but the image is 640x480'),
    ('stale', 'before the newest robot state (more than max_frame_age_s 1)'),
])
def test_bad_frames_are_reported_and_give_no_state(graph, fault, text):
    c, seen = graph
    c.do(lambda w: w.reset('rod_in_box', 4))
    since = len(seen.problems)
    c.fault = fault
    try:
        assert seen.problem(text, since=since) is not None, seen.problems[-3:]
    finally:
        c.fault = None
    # the node is still up and perceives the next good frame
    t = c.now()
    assert seen.state_after(t) is not None, f'no state after the {fault} frames'
    with seen.cond:
        stamps = [s.stamp for s in seen.states]
    used = [b for b in c.bad_stamps if any(abs(b - s) < 1e-6 for s in stamps)]
    assert not used, f'world states from {fault} frames: {used}'


def test_the_planners_goal_switches_perceptions_scene(graph):
    """No bridge announces the scene on a real cell: the planner's goal does, on /mde_planner/task,
    and the planner starts from a state of that scene. (No model services here: the goal ends
    there, after its start state, saying so.)"""
    from mde_planner.client import PlannerClient
    c, seen = graph
    truth = c.do(lambda w: w.reset('rod_in_drawer', 2))
    t = c.now()
    assert seen.state_after(t, timeout=10.0, names={'rod_0', 'rod_1', 'box'}) is not None  # still the box model
    with PlannerClient(node_name='real_camera_planner_client') as planner:
        out = planner.plan('rod_in_drawer', method='single_model', models=['simulator'], seed=2)
    assert out.aborted and 'model service /models/simulator/predict is not available' in out.message, out.message
    state = seen.state_after(t, names={'rod_0', 'rod_1', 'drawer'})
    assert state is not None, 'perception did not switch to the drawer scene'
    got = seen.wait(lambda: next((s for s in seen.states if set(s.names()) == {'rod_0', 'rod_1', 'drawer'}
                                  and max(_rod_errors(s, truth).values()) < 0.004), None), 20.0)
    assert got is not None, 'the drawer scene\'s rods not where they are'
    assert abs(got.object('drawer').joint_position - truth.object('drawer').joint_position) < 0.005

