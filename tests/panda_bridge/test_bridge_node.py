"""The panda_bridge node in its own process: reset_scene, settle_world, the execute_skill action with
feedback and cancel, bad goals, the state topics' rate during a skill, and the cameras."""
import math
import threading
import time

import numpy as np
import pytest

from mdecli.launcher import NodeSpec

pytestmark = [pytest.mark.graph, pytest.mark.slow]

BRIDGE = NodeSpec(name='panda_bridge', package='panda_bridge', executable='bridge',
                  params_file='config/params/panda_bridge.yaml', parameters={'camera_rate_hz': 0.5},
                  services=['/panda_bridge/reset_scene', '/panda_bridge/settle_world'], actions=['/panda_bridge/execute_skill'],
                  topics=['/panda_bridge/true_state'])


@pytest.fixture(scope='module')
def bridge():
    """One bridge for the module (starting MuJoCo and EGL takes seconds); each test resets it."""
    from panda_bridge.client import BridgeClient

    from mdecli.launcher import Launcher, StackSpec
    launcher = Launcher(StackSpec('bridge', [BRIDGE], 120.0), out=print)
    with launcher:
        client = BridgeClient(node_name='bridge_test_client')
        try:
            yield client
        finally:
            client.close()


def test_reset_is_deterministic_for_a_seed(bridge):
    a = bridge.reset('rod_in_box', 11)
    b = bridge.reset('rod_in_box', 12)
    c = bridge.reset('rod_in_box', 11)
    pa = np.concatenate([o.position for o in a.rods()])
    pb = np.concatenate([o.position for o in b.rods()])
    pc = np.concatenate([o.position for o in c.rods()])
    assert np.allclose(pa, pc, atol=1e-6)
    assert not np.allclose(pa, pb, atol=1e-3)
    assert {o.name for o in a.objects} == {'rod_0', 'rod_1', 'box'}
    with pytest.raises(ValueError, match='unknown task'):
        bridge.reset('rod_on_moon', 1)
    d = bridge.reset('rod_in_drawer', 3)
    assert d.get('drawer') is not None and d.get('box') is None


def test_centre_pick_through_the_action_with_feedback_and_steady_state_rate(bridge):
    from mde_core import skills
    state = bridge.reset('rod_in_box', 5)
    from mde_interfaces.msg import WorldState
    stamps, arrivals = [], []

    def keep(m):
        stamps.append(m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec)
        arrivals.append(time.monotonic())
    sub = bridge.node.create_subscription(WorldState, '/panda_bridge/true_state', keep, 50)
    phases = []
    call = skills.pick_calls(state, 'rod_0', n=1)[0]
    out = bridge.execute(call, on_feedback=lambda ph, pr: phases.append((ph, pr)))
    bridge.node.destroy_subscription(sub)
    assert out.success, out.message
    assert out.duration_s > 0
    # feedback came through the skill's phases. Not its last message: feedback and result travel
    # apart (a topic and a service), and rclpy's action client drops a goal's feedback once its
    # result is in (seen under load: the bridge sent progress 1.0, the client kept 0.925)
    assert len({p for p, _ in phases}) >= 3, phases
    assert all(0.0 <= pr <= 1.0 for _, pr in phases) and max(pr for _, pr in phases) > 0.0, phases
    rod = out.final_state.object('rod_0')
    assert rod.position[2] > 0.10, 'the picked rod was lifted'
    # the bridge kept publishing while the skill ran (stamps: when each state was taken): a skill that
    # held the state timer up would leave a silence as long as the skill. Outcome, not rate: a
    # quarter of the configured 20 Hz, never a silence of a second (at a load average of 15 on 2
    # cores gaps of 0.47 s were seen; bench/bench_arm_tf.py and bench_load.py measure the rate)
    taken = np.sort(np.array(stamps))
    gaps = np.diff(taken)
    rate = (len(taken) - 1) / (taken[-1] - taken[0])
    assert len(taken) > 5 and rate >= 5.0, f'true_state taken at {rate:.1f} per second during the skill'
    assert np.max(gaps) < 1.0, f'largest gap between true states {np.max(gaps):.3f} s'
    # and they arrived here throughout too
    assert (len(arrivals) - 1) / (arrivals[-1] - arrivals[0]) >= 5.0


def test_the_arms_links_on_tf_move_with_the_arm_during_a_skill(bridge):
    """/tf carries the arm's frames with every state update; walked up from panda_hand_tcp to world,
    each message's chain puts the TCP where the true state of the same stamp puts the grasp frame,
    while a pick moves it down to the rod and back up."""
    from mde_core.geometry import quat_to_matrix
    from mde_interfaces.msg import WorldState
    from panda_bridge.arm_frames import ARM_FRAMES, TCP_FRAME
    from tf2_msgs.msg import TFMessage

    from mde_core import skills
    state = bridge.reset('rod_in_box', 6)
    tcps, ee, lock = {}, {}, threading.Lock()

    def key(stamp):
        return (stamp.sec, stamp.nanosec)

    def on_tf(m):
        frames = {t.child_frame_id: t for t in m.transforms}
        if TCP_FRAME not in frames:
            return    # another node's frames
        assert set(frames) == set(ARM_FRAMES) and len({key(t.header.stamp) for t in m.transforms}) == 1
        frame, pos = TCP_FRAME, np.zeros(3)
        while frame != 'world':
            t = frames[frame]
            q, p = t.transform.rotation, t.transform.translation
            pos = quat_to_matrix([q.w, q.x, q.y, q.z]) @ pos + np.array([p.x, p.y, p.z])
            frame = t.header.frame_id
        with lock:
            tcps[key(m.transforms[0].header.stamp)] = pos

    def on_state(m):
        with lock:
            ee[key(m.header.stamp)] = np.array([m.ee_pose.position.x, m.ee_pose.position.y, m.ee_pose.position.z])
    subs = [bridge.node.create_subscription(TFMessage, '/tf', on_tf, 100),
            bridge.node.create_subscription(WorldState, '/panda_bridge/true_state', on_state, 100)]
    out = bridge.execute(skills.pick_calls(state, 'rod_0', n=1)[0])
    time.sleep(0.5)
    for sub in subs:
        bridge.node.destroy_subscription(sub)
    assert out.success, out.message
    with lock:
        both = sorted(k for k in tcps if k in ee)
        pairs = [(tcps[k], ee[k]) for k in both]
    assert len(pairs) > 10, f'{len(tcps)} arm frames and {len(ee)} true states, {len(pairs)} of one stamp'
    z = np.array([p[2] for p, _ in pairs])
    assert z.max() - z.min() > 0.1, f'the TCP on /tf did not follow the pick (z {z.min():.3f} .. {z.max():.3f})'
    # joints and grasp frame are read together; MuJoCo's site pose is the one computed at the start
    # of the last physics step, so a moving arm's grasp frame lags its joints by one 2 ms step
    # (0.56 mm seen; 2 mm would be the arm at 1 m/s). Read apart, they differed by up to 17 mm.
    # Still (after the pick, the world no longer steps) they agree to within the last step's creep
    # (12 um seen).
    errors = np.array([np.linalg.norm(p - e) for p, e in pairs])
    assert errors.max() < 2e-3 and errors[-1] < 1e-4, (errors[-1], np.median(errors), errors.max())


@pytest.mark.parametrize('call, message', [
    (('wave', 'rod_0', [0.5, 0.1, 0.01, 0.0]), "unknown skill 'wave'"),
    (('pick', 'rod_7', [0.5, 0.1, 0.01, 0.0]), "unknown target 'rod_7'"),
    (('pick', 'box', [0.5, 0.1, 0.01, 0.0]), 'cannot act on'),
    (('pick', 'rod_0', [0.5, 0.1, 0.01]), 'takes 4 params'),
    (('pick', 'rod_0', [0.5, math.nan, 0.01, 0.0]), 'NaN or infinite'),
    (('pick', 'rod_0', [0.5, 0.1, math.inf, 0.0]), 'NaN or infinite'),
    (('pick', 'rod_0', [1.5, 0.1, 0.01, 0.0]), 'outside the workspace'),
])
def test_bad_goals_abort_with_a_message_and_nothing_moves(bridge, call, message):
    from mde_core.world import SkillCall
    before = bridge.reset('rod_in_box', 2)
    out = bridge.execute(SkillCall(*call))
    assert not out.success and message in out.message
    after = out.final_state
    assert np.allclose(before.ee_position, after.ee_position, atol=2e-3)
    for o in before.rods():
        assert np.allclose(o.position, after.object(o.name).position, atol=2e-3)


def test_settle_world_brings_a_dropped_rod_to_rest_and_refuses_bad_durations_and_busy_arms(bridge):
    from mde_core.tasks import load_task

    from mde_core import skills
    task = load_task('rod_in_box')
    state = bridge.reset('rod_in_box', 5)
    picked = bridge.execute(skills.pick_calls(state, 'rod_0', n=1)[0])
    assert picked.success, picked.message
    dropped = bridge.execute(skills.drop_calls(picked.final_state, task, n=1)[0])
    assert dropped.success, dropped.message
    rested = bridge.settle()
    again = bridge.settle(0.5)
    # the world ran: the ee holds still, and after the first second the rod no longer moves
    assert np.linalg.norm(rested.ee_position - dropped.final_state.ee_position) < 0.005
    moved = np.linalg.norm(again.object('rod_0').position - rested.object('rod_0').position)
    assert moved < 0.001, f'the rod moved {moved * 1000:.1f} mm in the half second after settling'
    assert not rested.object('rod_0').held
    for bad in (-1.0, 11.0, math.nan):
        with pytest.raises(ValueError, match='not a time to settle'):
            bridge.settle(bad)
    # not while a skill runs, and the bridge serves on
    started = threading.Event()
    handle = bridge.send(skills.pick_calls(bridge.reset('rod_in_box', 6), 'rod_1', n=1)[0],
                         on_feedback=lambda ph, pr: started.set())
    assert handle is not None and started.wait(20.0)
    with pytest.raises(ValueError, match='while a skill runs'):
        bridge.settle()
    assert bridge.cancel(handle) and bridge.result(handle).canceled
    assert bridge.settle(0.1) is not None


def test_a_pick_that_closes_on_nothing_is_aborted_with_the_reason(bridge):
    from action_msgs.msg import GoalStatus
    from mde_core.world import SkillCall

    from mde_core import skills
    state = bridge.reset('rod_in_box', 3)
    centre = skills.pick_calls(state, 'rod_0', n=1)[0]
    out = bridge.execute(SkillCall('pick', 'rod_0', [*centre.params[:2], 0.07, centre.params[3]]))
    assert not out.success and not out.canceled and out.status == GoalStatus.STATUS_ABORTED
    assert 'closed on nothing' in out.message, out.message
    assert not out.final_state.object('rod_0').held and out.duration_s > 1.0


def test_cancel_stops_the_arm_and_a_second_goal_is_refused(bridge):
    from action_msgs.msg import GoalStatus

    from mde_core import skills
    state = bridge.reset('rod_in_box', 4)
    call = skills.pick_calls(state, 'rod_1', n=1)[0]
    started = threading.Event()
    handle = bridge.send(call, on_feedback=lambda ph, pr: started.set())
    assert handle is not None and started.wait(20.0)
    second = bridge.execute(call, timeout=30.0)
    assert not second.success and 'busy' in second.message
    time.sleep(0.3)
    assert bridge.cancel(handle)
    out = bridge.result(handle)
    assert out.canceled and out.status == GoalStatus.STATUS_CANCELED and 'cancel' in out.message.lower()
    held = out.final_state.ee_position
    time.sleep(0.5)
    later = bridge.latest_state(newer_than=bridge.now())
    assert later is not None and np.linalg.norm(later.ee_position - held) < 0.01, 'the arm holds after cancel'
    # and the bridge still serves
    assert bridge.reset('rod_in_box', 4) is not None


def test_cameras_publish_images_and_info_after_a_reset(bridge, ros_node):
    from sensor_msgs.msg import CameraInfo, Image
    got = {}
    done = threading.Event()

    def keep(name):
        def cb(m):
            got[name] = m
            if len(got) == 4:
                done.set()
        return cb
    for cam in ('overhead_camera', 'hand_camera'):
        ros_node.create_subscription(Image, f'/{cam}/image_raw', keep(cam), 2)
        ros_node.create_subscription(CameraInfo, f'/{cam}/camera_info', keep(cam + '_info'), 2)
    time.sleep(0.5)
    bridge.reset('rod_in_box', 1)
    assert done.wait(15.0), f'got only {sorted(got)}'
    img = got['overhead_camera']
    assert img.encoding == 'rgb8' and img.width > 0 and len(img.data) == img.width * img.height * 3
    info = got['overhead_camera_info']
    assert info.k[0] > 0 and info.width == img.width

