"""The recorder node and the MDE service node, started as separate processes."""
import math
import signal
import time

import numpy as np
import pytest
from mde_core.ros_runtime import wait_until_service_answers
from panda_bridge.client import result_of as wait

from mdecli.launcher import NodeSpec

pytestmark = pytest.mark.graph


def _wait_line(launcher, text, timeout=30.0):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if any(text in ln for ln in launcher.lines):
            return
        time.sleep(0.05)
    raise AssertionError(f'no line with {text!r}; last lines: {launcher.lines[-10:]}')


def _publisher(ros_node):
    from mde_interfaces.msg import Transition
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    pub = ros_node.create_publisher(Transition, '/mde/transitions', QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE))
    deadline = time.monotonic() + 20
    while pub.get_subscription_count() < 1:
        assert time.monotonic() < deadline, 'the recorder never subscribed'
        time.sleep(0.05)
    return pub


def _recorder(launch, tmp_path, name):
    return launch([NodeSpec(name='transition_recorder', package='mde_estimators', executable='transition_recorder',
                            parameters={'bag_dir': str(tmp_path), 'bag_name': name})])


def test_recorder_killed_with_sigkill_keeps_every_recorded_transition(launch, ros_node, tmp_path, small_bags):
    from mde_core import ros_convert
    from mde_estimators import bags
    recs = bags.read_transitions([small_bags[1]])[:12]
    launcher = _recorder(launch, tmp_path, 'killed')
    _wait_line(launcher, 'recording /mde/transitions')
    pub = _publisher(ros_node)
    for r in recs:
        pub.publish(ros_convert.transition_to_msg(r.transition))
    _wait_line(launcher, f'recorded {len(recs)} transitions')
    launcher.children[0].signal(signal.SIGKILL)
    deadline = time.monotonic() + 10
    while launcher.children[0].poll() is None and time.monotonic() < deadline:
        time.sleep(0.05)
    assert launcher.children[0].poll() == -signal.SIGKILL
    path = tmp_path / 'killed'
    assert bags.is_unclosed(path)
    assert bags.repair_bag(path) == len(recs)
    got = bags.read_transitions([path])
    assert [g.transition.episode_id for g in got] == [r.transition.episode_id for r in recs]
    assert [g.transition.step for g in got] == [r.transition.step for r in recs]
    assert np.allclose(got[-1].transition.next_state.ee_position, recs[-1].transition.next_state.ee_position)


def test_recorder_stopped_cleanly_closes_its_bag(launch, ros_node, tmp_path, small_bags):
    from mde_core import ros_convert
    from mde_estimators import bags
    recs = bags.read_transitions([small_bags[1]])[:5]
    launcher = _recorder(launch, tmp_path, 'clean')
    _wait_line(launcher, 'recording /mde/transitions')
    pub = _publisher(ros_node)
    for r in recs:
        pub.publish(ros_convert.transition_to_msg(r.transition))
    _wait_line(launcher, f'recorded {len(recs)} transitions')
    launcher.stop()
    assert launcher.children[0].poll() == 0
    assert not bags.is_unclosed(tmp_path / 'clean')
    assert len(bags.read_transitions([tmp_path / 'clean'])) == 5


@pytest.fixture
def mde_service(launch, ros_node, trained):
    from mde_interfaces.srv import EstimateDeviation
    launcher = launch([NodeSpec(name='mde', package='mde_estimators', executable='mde_service',
                                parameters={'artifacts': str(trained)}, services=['/mde/estimate_deviation'])])
    client = ros_node.create_client(EstimateDeviation, '/mde/estimate_deviation')
    assert wait_until_service_answers(client, EstimateDeviation.Request(), 30.0)
    return launcher, client


def _request(model, states, calls, task=None):
    from mde_interfaces.srv import EstimateDeviation

    from mde_core import ros_convert
    req = EstimateDeviation.Request()
    req.model = model
    req.states = [ros_convert.state_to_msg(s) for s in states]
    req.skills = [ros_convert.skill_to_msg(c) for c in calls]
    if task is not None and hasattr(req, 'task'):
        req.task = task
    return req


def test_service_answers_batches_as_the_estimator_does_in_process(mde_service, trained, small_bags):
    from mde_estimators.bags import read_transitions
    from mde_estimators.inference import DeviationEstimator
    launcher, client = mde_service
    est = DeviationEstimator.load(trained)
    _wait_line(launcher, f'weights sha256 {est.hash[:16]}')
    recs = read_transitions([small_bags[1]])
    states = [r.transition.state for r in recs]
    calls = [r.transition.skill for r in recs]
    for model in ('analytical_pick_place', 'simulator'):
        res = wait(client.call_async(_request(model, states, calls)))
        assert res.success, res.message
        expected = est.predict(model, states, calls, 'rod_in_box')
        assert np.allclose(res.deviations, expected, atol=1e-9)


def test_service_refuses_bad_requests_and_keeps_serving(mde_service, small_bags):
    from mde_core.world import SkillCall
    from mde_estimators.bags import read_transitions
    _, client = mde_service
    recs = read_transitions([small_bags[1]])[:4]
    states = [r.transition.state for r in recs]
    calls = [r.transition.skill for r in recs]
    res = wait(client.call_async(_request('physics', states, calls)))
    assert not res.success and "no MDE for model 'physics'" in res.message
    res = wait(client.call_async(_request('simulator', states, [SkillCall('push', 'rod_0', [0.5, 0, 0, 0])] * 4)))
    assert not res.success and "'push'" in res.message
    res = wait(client.call_async(_request('simulator', states, calls[:2])))
    assert not res.success and 'same length' in res.message
    bad = states[0].copy()
    bad.ee_position[0] = math.nan
    res = wait(client.call_async(_request('simulator', [bad], calls[:1])))
    assert not res.success and 'states[0]' in res.message
    res = wait(client.call_async(_request('simulator', states, calls)))
    assert res.success and len(res.deviations) == 4


def test_recorder_with_record_visuals_writes_camera_images_beside_the_transitions(launch, ros_node, tmp_path):
    """For a replay in Foxglove: the bridge's camera frames go into the bag with the transitions,
    as ROS 2 messages of their own types; off by default."""
    from mde_interfaces.msg import Transition
    from rclpy.serialization import deserialize_message
    from rosbags.rosbag2 import Reader
    from sensor_msgs.msg import Image
    bridge = NodeSpec(name='panda_bridge', package='panda_bridge', executable='bridge',
                      params_file='config/params/panda_bridge.yaml', parameters={'camera_rate_hz': 2.0},
                      services=['/panda_bridge/reset_scene'], topics=['/overhead_camera/image_raw'])
    recorder = NodeSpec(name='transition_recorder', package='mde_estimators', executable='transition_recorder',
                        parameters={'bag_dir': str(tmp_path), 'bag_name': 'visual', 'record_visuals': True})
    launcher = launch([bridge, recorder])
    _wait_line(launcher, 'visual topics')
    pub = _publisher(ros_node)
    msg = Transition(episode_id='e1', step=1, task='rod_in_box')
    pub.publish(msg)
    frames = []
    ros_node.create_subscription(Image, '/overhead_camera/image_raw', frames.append, 10)
    deadline = time.monotonic() + 40.0
    while len(frames) < 3 and time.monotonic() < deadline:   # the bridge is sending frames (2 Hz)
        time.sleep(0.1)
    assert len(frames) >= 3, 'the bridge sent no camera frames'
    time.sleep(1.0)
    launcher.stop()
    with Reader(tmp_path / 'visual') as bag:
        counts = {c.topic: c.msgcount for c in bag.connections}
        kinds = {c.topic: c.msgtype for c in bag.connections}
        image = next((raw for c, _, raw in bag.messages() if c.topic == '/overhead_camera/image_raw'), None)
    assert counts["/mde/transitions"] == 1, counts
    assert counts['/overhead_camera/image_raw'] >= 2, counts
    assert kinds['/overhead_camera/image_raw'] == 'sensor_msgs/msg/Image'
    assert kinds['/mde/scene'] == 'visualization_msgs/msg/MarkerArray' and kinds['/tf'] == 'tf2_msgs/msg/TFMessage'
    frame = deserialize_message(image, Image)
    assert (frame.width, frame.height) == (640, 480) and len(frame.data) == 640 * 480 * 3
