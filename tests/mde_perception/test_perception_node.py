"""The perception node beside the bridge, both in their own processes: a fresh perceived state
after a reset that matches the true one, and bad camera input reported while the node keeps
publishing."""
import threading
import time

import numpy as np
import pytest

from mdecli.launcher import NodeSpec

pytestmark = [pytest.mark.graph, pytest.mark.slow]

NODES = [
    NodeSpec(name='panda_bridge', package='panda_bridge', executable='bridge',
             params_file='config/params/panda_bridge.yaml', parameters={'camera_rate_hz': 1.0},
             services=['/panda_bridge/reset_scene'], actions=['/panda_bridge/execute_skill']),
    NodeSpec(name='perception', package='mde_perception', executable='perception',
             params_file='config/params/perception.yaml', topics=['/perception/world_state']),
]


@pytest.fixture(scope='module')
def graph():
    from panda_bridge.client import BridgeClient

    from mdecli.launcher import Launcher, StackSpec
    with Launcher(StackSpec('perception', NODES, 120.0), out=print):
        client = BridgeClient(node_name='perception_test_client')
        try:
            # warm up: the first frames only reach perception once discovery has matched the
            # camera topics; the timing claims below are about a running graph
            # (both scenes: the bridge builds a scene's MuJoCo model and GL renderers the first time
            # it switches to it, a one-time cost of the emulation of up to a second on a loaded machine)
            for task in ('rod_in_drawer', 'rod_in_box'):
                truth = client.reset(task, 1)
                deadline = time.monotonic() + 20.0
                while time.monotonic() < deadline:
                    seen = client.latest_state('/perception/world_state', timeout=1.0, newer_than=truth.stamp)
                    if (seen is not None and seen.get('rod_0') is not None
                            and np.linalg.norm(seen.object('rod_0').position - truth.object('rod_0').position) < 0.004):
                        break
            yield client
        finally:
            client.close()


def test_perceived_state_after_reset_matches_the_true_state(graph):
    for seed in (3, 8):
        truth = graph.reset('rod_in_box', seed)
        # the first state from a frame taken after the reset is right. How soon it comes is the
        # camera rate plus the machine's load (a frame that reaches perception more than
        # max_frame_age_s behind the robot states is refused, as it should be): a ceiling, not a
        # latency figure (bench/bench_perception.py measures that; CI once waited 2.3 s here)
        seen = graph.latest_state('/perception/world_state', timeout=15.0, newer_than=truth.stamp)
        assert seen is not None, 'no world state from a frame taken after the reset within 15 s'
        errors = [np.linalg.norm(seen.object(r.name).position[:2] - r.position[:2]) for r in truth.rods()]
        assert max(errors) < 0.004, f'seed {seed}: perceived rods off by {errors} m'
        assert {o.name for o in seen.objects} >= {'rod_0', 'rod_1', 'box'}


def test_bad_camera_input_is_reported_and_the_node_keeps_publishing(graph, ros_node):
    from geometry_msgs.msg import PoseStamped
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import Image
    from std_msgs.msg import String
    problems = []
    got = threading.Event()
    ros_node.create_subscription(String, '/perception/problems', lambda m: (problems.append(m.data), got.set()), 10)
    qos = QoSProfile(depth=2, reliability=ReliabilityPolicy.RELIABLE)
    img_pub = ros_node.create_publisher(Image, '/overhead_camera/image_raw', qos)
    depth_pub = ros_node.create_publisher(Image, '/overhead_camera/depth/image_raw', qos)
    pose_pub = ros_node.create_publisher(PoseStamped, '/overhead_camera/pose', qos)
    deadline = time.monotonic() + 10.0
    while time.monotonic() < deadline and not any('colour image has shape' in p for p in problems):
        # sent until the node's subscriptions have matched ours (discovery takes a moment)
        stamp = ros_node.get_clock().now().to_msg()
        bad = Image(height=480, width=640, encoding='rgb8', step=1920)
        bad.data = bytes(1000)                       # far too short for 640x480
        depth = Image(height=480, width=640, encoding='32FC1', step=2560)
        depth.data = np.ones((480, 640), np.float32).tobytes()
        pose = PoseStamped()
        pose.pose.orientation.w = 1.0
        for m in (bad, depth, pose):
            m.header.stamp = stamp
        pose_pub.publish(pose)
        depth_pub.publish(depth)
        img_pub.publish(bad)
        time.sleep(0.5)
    assert any('overhead: colour image has shape (1000,)' in p for p in problems), problems
    # the node is still alive and publishes good states from the next real frames
    truth = graph.reset('rod_in_box', 5)
    seen = graph.latest_state('/perception/world_state', timeout=30.0, newer_than=graph.now())
    assert seen is not None, 'perception published nothing after the bad frames'
    # a state of frames at least half a second later, whatever the machine's load
    seen = graph.latest_state('/perception/world_state', timeout=30.0, newer_than=seen.stamp + 0.5)
    assert seen is not None, 'perception stopped publishing after the bad frames'
    err = np.linalg.norm(seen.object('rod_0').position[:2] - truth.object('rod_0').position[:2])
    assert err < 0.004


def test_a_picked_rod_is_perceived_held_in_the_gripper(graph):
    from mde_core import skills
    state = graph.reset('rod_in_box', 6)
    out = graph.execute(skills.pick_calls(state, 'rod_1', n=1)[0])
    assert out.success, out.message
    t_done, t0 = out.final_state.stamp, time.monotonic()   # the bridge renders after stamping its result
    # a state from a frame taken after the skill comes (the wait is a ceiling, not a latency figure:
    # bench/bench_perception.py measures that)
    seen = graph.latest_state('/perception/world_state', timeout=20.0, newer_than=t_done)
    assert seen is not None, f'no fresh state within {time.monotonic() - t0:.0f} s after the skill'
    assert seen.object('rod_1').held, 'the lifted rod is not marked held'
    rod = seen.object('rod_1')
    truth = out.final_state.object('rod_1')
    assert np.linalg.norm(rod.position - truth.position) < 0.01
    assert np.linalg.norm(rod.position - seen.ee_position) < 0.03, 'the held rod is placed in the gripper'
    assert not seen.object('rod_0').held


def test_perception_follows_task_switches(graph):
    """The bridge announces each reset's task; the first state from a frame taken after the reset
    names the new scene's objects, with the rods and the drawer where they are."""
    for task, seed in (('rod_in_drawer', 2), ('rod_in_box', 4), ('rod_in_drawer', 7), ('rod_in_box', 9)):
        truth = graph.reset(task, seed)
        # (a ceiling, not a latency figure: bench/bench_perception.py measures that)
        expected = {'rod_0', 'rod_1', 'drawer' if task == 'rod_in_drawer' else 'box'}
        deadline, after, stale = time.monotonic() + 20.0, truth.stamp, []
        while True:
            seen = graph.latest_state('/perception/world_state', timeout=max(0.0, deadline - time.monotonic()),
                                      newer_than=after)
            assert seen is not None, f'{task}: no world state of the new scene within 20 s after the reset'
            if set(seen.names()) == expected:
                break
            stale.append(seen.names())
            after = seen.stamp
        # the bridge renders the reset's first frame only once perception has its announcement,
        # which perception takes apart from the frames: no frame after a reset is seen as the old scene
        assert not stale, f'{task}: states of the previous scene after the reset: {stale}'
        for rod in truth.rods():
            err = np.linalg.norm(seen.object(rod.name).position - rod.position)
            assert err < 0.004, f'{task} seed {seed}: {rod.name} off by {err * 1e3:.1f} mm'
        if task == 'rod_in_drawer':
            opening, true_opening = seen.object('drawer').joint_position, truth.object('drawer').joint_position
            assert abs(opening - true_opening) < 0.005, f'drawer opening {opening:.4f}, true {true_opening:.4f}'


def test_an_unknown_task_announcement_is_reported_and_ignored(graph, ros_node):
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from std_msgs.msg import String
    problems = []
    ros_node.create_subscription(String, '/perception/problems', lambda m: problems.append(m.data), 10)
    latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
    pub = ros_node.create_publisher(String, '/panda_bridge/task', latched)
    truth = graph.reset('rod_in_drawer', 3)
    deadline = time.monotonic() + 10.0
    while time.monotonic() < deadline and not any('unknown task' in p for p in problems):
        pub.publish(String(data='rod_on_moon'))
        time.sleep(0.3)
    assert any("announced an unknown task" in p and 'rod_on_moon' in p for p in problems), problems
    # still perceiving the drawer scene
    seen = graph.latest_state('/perception/world_state', timeout=5.0, newer_than=graph.now())
    assert seen is not None and set(seen.names()) == {'rod_0', 'rod_1', 'drawer'}
    assert np.linalg.norm(seen.object('rod_0').position - truth.object('rod_0').position) < 0.004
