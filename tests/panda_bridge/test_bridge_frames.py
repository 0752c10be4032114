"""When the emulated cameras render: at their rate and after every skill, and with
`render_during_skills` false (what `./mde collect` sets) never while a skill runs, the frame after
it still coming, stamped no earlier than the skill's end."""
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


def _set(ros_node, name, value):
    from panda_bridge.client import result_of
    from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
    from rcl_interfaces.srv import SetParameters
    client = ros_node.create_client(SetParameters, '/panda_bridge/set_parameters')
    assert client.wait_for_service(timeout_sec=30.0)
    req = SetParameters.Request(parameters=[Parameter(name=name, value=ParameterValue(
        type=ParameterType.PARAMETER_BOOL, bool_value=value))])
    res = result_of(client.call_async(req))
    assert res is not None and res.results[0].successful, res


def _frames_around_a_pick(ros_node, seed):
    """Stamps of the overhead frames up to the one after a pick, and the pick's start and end on
    the bridge's clock (its final state's stamp, less the skill's duration)."""
    from panda_bridge.client import BridgeClient
    from sensor_msgs.msg import Image

    from mde_core import skills
    stamps = []
    cond = threading.Condition()

    def keep(m):
        with cond:
            stamps.append(m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec)
            cond.notify_all()
    sub = ros_node.create_subscription(Image, '/overhead_camera/image_raw', keep, 10)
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
