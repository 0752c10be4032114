"""When the emulated cameras render: at their rate and after every skill, and with
`render_during_skills` false (what `./mde collect` sets) never while a skill runs, the frame after
it still coming, stamped no earlier than the skill's end; with no periodic frames at all
(`camera_rate_hz` 0), one when a planning goal announces its task."""
import threading

import pytest

from mdecli.launcher import NodeSpec

pytestmark = [pytest.mark.graph, pytest.mark.slow]

BRIDGE = NodeSpec(name='panda_bridge', package='panda_bridge', executable='bridge',
                  params_file='config/params/panda_bridge.yaml',
                  # real time: a pick lasts seconds, long enough for frames at 4 Hz to fall inside it
                  parameters={'camera_rate_hz': 4.0, 'real_time_factor': 1.0, 'publish_arm_frames': False},
                  services=['/panda_bridge/reset_scene'], actions=['/panda_bridge/execute_skill'],
                  topics=['/panda_bridge/true_state'])


_CLIENTS: dict[int, object] = {}


def _set(ros_node, name, value, *, ok=True):
    """Set one of the bridge's parameters. The request is resent until answered, as the project's
    clients do: a client that has just found the service can lose its first reply (Fast DDS drops
    a reply when the server does not yet know the client's reader: seen in CI, no answer in 30 s),
    and setting a parameter twice is the same as once. One client per test node, made on its first
    call and kept with the node: each new client is a new pair of DDS endpoints to be matched, and
    a restore in a test's cleanup once went unanswered for 30 s on a client made there (CI)."""
    import time

    from panda_bridge.client import wait_future
    from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
    from rcl_interfaces.srv import SetParameters
    client = _CLIENTS.get(id(ros_node))
    if client is None or getattr(client, 'node', ros_node) is not ros_node:
        client = _CLIENTS[id(ros_node)] = ros_node.create_client(SetParameters, '/panda_bridge/set_parameters')
        client.node = ros_node
    assert client.wait_for_service(timeout_sec=30.0)
    pv = (ParameterValue(type=ParameterType.PARAMETER_BOOL, bool_value=value) if isinstance(value, bool)
          else ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=float(value)))
    request = SetParameters.Request(parameters=[Parameter(name=name, value=pv)])
    deadline, res = time.monotonic() + 30.0, None
    while res is None and time.monotonic() < deadline:
        res = wait_future(client.call_async(request), min(3.0, max(0.0, deadline - time.monotonic())))
    assert res is not None, f'/panda_bridge/set_parameters did not answer {name} in 30 s'
    assert res.results[0].successful == ok, res
    return res.results[0].reason


def _overhead_stamps(ros_node):
    """(stamps of the overhead frames as they come, a condition notified on each)."""
    from sensor_msgs.msg import Image
    stamps: list[float] = []
    cond = threading.Condition()

    def keep(m):
        with cond:
            stamps.append(m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec)
            cond.notify_all()
    sub = ros_node.create_subscription(Image, '/overhead_camera/image_raw', keep, 10)
    return stamps, cond, sub


def _frames_around_a_pick(ros_node, seed):
    """Stamps of the overhead frames up to the one after a pick, and the pick's start and end on
    the bridge's clock (its final state's stamp, less the skill's duration)."""
    from panda_bridge.client import BridgeClient

    from mde_core import skills
    stamps, cond, sub = _overhead_stamps(ros_node)
    with BridgeClient(node_name=f'frames_client_{seed}') as arm:
        state = arm.reset('rod_in_box', seed)
        out = arm.execute(skills.pick_calls(state, 'rod_0', n=1)[0])
    assert out.success, out.message
    assert out.ended_at is not None, 'the final state carries no stamp'
    with cond:   # the frame rendered after the skill
        assert cond.wait_for(lambda: any(s >= out.ended_at for s in stamps), 15.0), 'no frame after the pick'
        got = list(stamps)
    ros_node.destroy_subscription(sub)
    return got, out.ended_at - out.duration_s, out.ended_at, out.duration_s


@pytest.fixture(scope='module')
def bridge():
    from mdecli.launcher import Launcher, StackSpec
    with Launcher(StackSpec('bridge', [BRIDGE], 120.0), out=print):
        yield


def test_frames_come_during_a_skill_by_default_and_none_with_render_during_skills_false(bridge, ros_node):
    stamps, start, end, duration = _frames_around_a_pick(ros_node, 3)
    assert duration > 2.0, f'a pick in real time lasted {duration:.1f} s'
    inside = [s for s in stamps if start + 0.3 < s < end - 0.3]
    assert len(inside) >= 2, f'{len(inside)} frames during a {duration:.1f} s pick at 4 Hz'

    _set(ros_node, 'render_during_skills', False)
    try:
        stamps, start, end, duration = _frames_around_a_pick(ros_node, 4)
        inside = [s for s in stamps if start + 0.3 < s < end - 0.3]
        assert inside == [], f'{len(inside)} frames rendered during the pick with render_during_skills false'
    finally:
        _set(ros_node, 'render_during_skills', True)


def test_a_goal_announcement_brings_a_frame_when_no_periodic_frame_comes(bridge, ros_node):
    """camera_rate_hz 0 (settable at run time): frames only on events. A planning goal's task on
    /mde_planner/task is one: the planner waits for a state perceived after its goal's start, and
    with frames this rare (./mde collect's) it would otherwise wait for the next periodic one."""
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from std_msgs.msg import String
    assert 'Hz, 0 or more' in _set(ros_node, 'camera_rate_hz', -1.0, ok=False)
    stamps, cond, sub = _overhead_stamps(ros_node)
    latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
    pub = ros_node.create_publisher(String, '/mde_planner/task', latched)
    try:
        t_set = ros_node.get_clock().now().nanoseconds * 1e-9
        _set(ros_node, 'camera_rate_hz', 0.0)
        with cond:   # the loop takes the new rate at once, with one frame
            assert cond.wait_for(lambda: any(s >= t_set for s in stamps), 15.0), 'no frame after the rate change'
        for _ in range(3):   # each announcement, one frame stamped after it
            t_goal = ros_node.get_clock().now().nanoseconds * 1e-9
            pub.publish(String(data='rod_in_box'))
            with cond:
                assert cond.wait_for(lambda t=t_goal: any(s >= t for s in stamps), 15.0), \
                    'no frame after a goal announced its task, with camera_rate_hz 0'
        # render_after_reset false (./mde collect's): the reset brings no frame, the goal after it does
        from panda_bridge.client import BridgeClient
        _set(ros_node, 'render_after_reset', False)
        with BridgeClient(node_name='frames_client_reset') as arm:
            t_reset = ros_node.get_clock().now().nanoseconds * 1e-9
            arm.reset('rod_in_box', 5)
        t_goal = ros_node.get_clock().now().nanoseconds * 1e-9
        pub.publish(String(data='rod_in_box'))
        with cond:
            assert cond.wait_for(lambda: any(s >= t_reset for s in stamps), 15.0), 'no frame after the goal'
            first = min(s for s in stamps if s >= t_reset)
        assert first >= t_goal, f'a frame {t_goal - first:.3f} s before the goal, after a reset with render_after_reset false'
    finally:
        # the bridge's rates restored first, on the node as the test used it
        _set(ros_node, 'camera_rate_hz', 4.0)
        _set(ros_node, 'render_after_reset', True)
        ros_node.destroy_publisher(pub)
        ros_node.destroy_subscription(sub)
