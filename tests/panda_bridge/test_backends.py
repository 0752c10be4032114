"""Arm backends: the frankapy adapter against a fake FrankaArm, and the MuJoCo backend's delegation."""
import numpy as np
import pytest
from mde_core.geometry import gripper_down_quat, quat_from_yaw, quat_to_matrix, yaw_of
from mde_core.skills import GRIPPER_OPEN, pick_calls
from mde_core.tasks import load_task
from mde_core.world import ObjectState, SkillCall, WorldState
from panda_bridge.backends import FrankaInterfaceBackend, MujocoBackend, SimpleRigidTransform, make_backend, make_pose

TASK = load_task('rod_in_box')


class FakeFrankaArm:
    """Records frankapy calls and checks their arguments the way franka-interface would."""

    def __init__(self):
        self.calls = []
        self.pose = SimpleRigidTransform(quat_to_matrix(gripper_down_quat(0.0)), np.array([0.30, 0.0, 0.40]))
        self.width = 0.08
        self.cancel_after = None

    def goto_pose(self, tool_pose, duration=3, use_impedance=True, dynamic=False, block=True, **kw):
        assert tool_pose.from_frame == 'franka_tool' and tool_pose.to_frame == 'world'
        r = np.asarray(tool_pose.rotation)
        assert np.allclose(r @ r.T, np.eye(3), atol=1e-9) and np.linalg.det(r) > 0
        assert r[2, 2] < -0.999, 'the tool must point down'
        assert TASK.in_workspace(np.asarray(tool_pose.translation)) is None, tool_pose.translation
        assert duration > 0 and use_impedance
        self.calls.append(('goto_pose', np.asarray(tool_pose.translation).copy(), yaw_of_matrix(r), duration))
        self.pose = tool_pose

    def goto_gripper(self, width, grasp=False, speed=0.04, force=0.0, **kw):
        assert 0.0 <= width <= 0.08 and speed > 0 and force >= 0
        self.calls.append(('goto_gripper', width, grasp, force))
        self.width = width

    def open_gripper(self):
        self.calls.append(('open_gripper',))
        self.width = GRIPPER_OPEN

    def is_skill_done(self):
        return True

    def stop_skill(self):
        self.calls.append(('stop_skill',))

    def get_pose(self):
        return self.pose

    def get_gripper_width(self):
        return self.width

    def get_joints(self):
        return np.array([0, -0.785, 0, -2.356, 0, 1.571, 0.785])


def yaw_of_matrix(r):
    return float(np.arctan2(r[1, 0], r[0, 0]))


def perceived_state(arm):
    rod = ObjectState('rod_0', 'rod', [0.50, 0.10, 0.01], quat_from_yaw(0.4), [0.20, 0.02, 0.02])
    rod1 = ObjectState('rod_1', 'rod', [0.45, -0.05, 0.009], quat_from_yaw(-0.3), [0.26, 0.018, 0.018])
    return WorldState(arm.pose.translation, gripper_down_quat(0.0), arm.width, [rod, rod1, TASK.box_object()])


def test_pick_becomes_the_frankapy_sequence():
    arm = FakeFrankaArm()
    backend = FrankaInterfaceBackend('rod_in_box', arm=arm)
    state = perceived_state(arm)
    call = pick_calls(state, 'rod_0')[0]
    phases = []
    r = backend.execute(call, state=state, feedback=lambda p, x: phases.append(p))
    assert r.success, r.message
    kinds = [c[0] for c in arm.calls]
    assert kinds == ['open_gripper', 'goto_pose', 'goto_pose', 'goto_gripper', 'goto_pose']
    x, y, z, yaw = call.params
    h = TASK.transit_height
    above, grasp, lift = arm.calls[1], arm.calls[2], arm.calls[4]
    np.testing.assert_allclose(above[1], [x, y, h])
    np.testing.assert_allclose(grasp[1], [x, y, z])
    np.testing.assert_allclose(lift[1], [x, y, h])
    assert abs(above[2] - yaw) < 1e-9 and abs(grasp[2] - yaw) < 1e-9
    assert grasp[3] >= above[3] * 0 + 1.0              # at least the minimum duration
    _, width, grasp_flag, force = arm.calls[3]
    assert grasp_flag and abs(width - 0.02) < 1e-9 and force == pytest.approx(TASK.physics['grip_force'])
    assert list(dict.fromkeys(phases)) == ['open', 'transit', 'descend', 'grasp', 'lift']
    # the real arm knows no rods: its state is the grasp frame and the width
    st = backend.state()
    assert st.objects == [] and abs(yaw_of(st.ee_quaternion) - yaw) < 1e-6


def test_pick_from_low_rises_first_and_drop_opens_to_release_width():
    arm = FakeFrankaArm()
    arm.pose = SimpleRigidTransform(quat_to_matrix(gripper_down_quat(0.0)), np.array([0.5, 0.1, 0.05]))
    backend = FrankaInterfaceBackend('rod_in_box', arm=arm)
    r = backend.execute(SkillCall('lift_and_drop', 'box', [0.5, -0.27, 0.16, 0.0]))
    assert r.success, r.message
    poses = [c[1] for c in arm.calls if c[0] == 'goto_pose']
    np.testing.assert_allclose(poses[0], [0.5, 0.1, TASK.transit_height])   # straight up first
    np.testing.assert_allclose(poses[2], [0.5, -0.27, 0.16])
    assert ('goto_gripper', 0.035, False, 0.0) in arm.calls


def test_open_drawer_sequence_pulls_along_y():
    drawer_task = load_task('rod_in_drawer')
    arm = FakeFrankaArm()
    backend = FrankaInterfaceBackend('rod_in_drawer', arm=arm)
    h = drawer_task.drawer_handle_position(0.02)
    r = backend.execute(SkillCall('open_drawer', 'drawer', [h[0], h[1], h[2], 0.0, h[1] + 0.15]))
    assert r.success, r.message
    kinds = [c[0] for c in arm.calls]
    assert kinds == ['goto_gripper', 'goto_pose', 'goto_pose', 'goto_gripper', 'goto_pose', 'goto_gripper',
                     'goto_pose', 'open_gripper']
    pull = arm.calls[4]
    np.testing.assert_allclose(pull[1], [h[0], h[1] + 0.15, h[2]])
    assert arm.calls[3][2] is True


@pytest.mark.parametrize('call,expect', [
    (SkillCall('pick', 'rod_0', [0.5, 0.1, 0.01]), 'takes 4 params'),
    (SkillCall('pick', 'rod_0', [0.5, 0.1, float('nan'), 0.0]), 'NaN'),
    (SkillCall('pick', 'rod_0', [0.5, 0.9, 0.01, 0.0]), 'y=0.900 is outside the workspace'),
    (SkillCall('wave', 'rod_0', [0.5, 0.1, 0.01, 0.0]), 'unknown skill'),
])
def test_bad_calls_never_reach_the_arm(call, expect):
    arm = FakeFrankaArm()
    r = FrankaInterfaceBackend('rod_in_box', arm=arm).execute(call)
    assert not r.success and expect in r.message
    assert arm.calls == []


def test_precondition_checked_against_the_perceived_state():
    arm = FakeFrankaArm()
    state = perceived_state(arm)
    r = FrankaInterfaceBackend('rod_in_box', arm=arm).execute(SkillCall('lift_and_drop', 'box', [0.5, -0.27, 0.16, 0.0]),
                                                             state=state)
    assert not r.success and 'needs a rod between the fingers' in r.message and arm.calls == []


def test_cancel_stops_the_skill():
    arm = FakeFrankaArm()
    state = perceived_state(arm)
    n = {'polls': 0}

    def cancel():
        n['polls'] += 1
        return n['polls'] > 2

    r = FrankaInterfaceBackend('rod_in_box', arm=arm).execute(pick_calls(state, 'rod_0')[0], state=state, should_cancel=cancel)
    assert r.canceled and not r.success and 'canceled' in r.message
    assert arm.calls[-1] == ('stop_skill',)


def test_pose_factory_without_autolab_core():
    p = make_pose(np.eye(3), [0.1, 0.2, 0.3])
    assert p.from_frame == 'franka_tool' and p.to_frame == 'world'
    np.testing.assert_allclose(p.translation, [0.1, 0.2, 0.3])


def test_franka_backend_without_frankapy_says_so():
    try:
        import frankapy  # noqa: F401
        pytest.skip('frankapy is installed here')
    except ImportError:
        pass
    with pytest.raises(RuntimeError, match='frankapy'):
        make_backend('franka_interface', task='rod_in_box')
    with pytest.raises(ValueError, match='unknown arm backend'):
        make_backend('ur5')


def test_mujoco_backend_delegates_to_the_emulator():
    pytest.importorskip('mujoco')

    class World:
        def __init__(self):
            self.log = []

        def execute(self, call, feedback=None, should_cancel=None):
            self.log.append(('execute', call.skill))
            return 'result'

        def true_state(self):
            return 'state'

        def reset(self, task, seed):
            self.log.append(('reset', task, seed))
            return 'state'

    w = World()
    b = MujocoBackend(w)
    assert b.emulated and b.state() == 'state' and b.reset('rod_in_box', 3) == 'state'
    assert b.execute(SkillCall('pick', 'rod_0', [0, 0, 0, 0])) == 'result'
    assert w.log == [('reset', 'rod_in_box', 3), ('execute', 'pick')]


class EmptyHandedArm(FakeFrankaArm):
    """A hand that closes fully: the rod was not where perception said (or slipped out)."""

    def __init__(self, close_to=0.0, lose_on_lift=False):
        super().__init__()
        self.close_to, self.lose_on_lift = close_to, lose_on_lift
        self.grasped = False

    def goto_gripper(self, width, grasp=False, **kw):
        super().goto_gripper(width, grasp=grasp, **kw)
        if grasp:
            self.width, self.grasped = self.close_to if not self.lose_on_lift else width, True

    def goto_pose(self, tool_pose, **kw):
        super().goto_pose(tool_pose, **kw)
        if self.lose_on_lift and self.grasped:
            self.width = 0.0


def test_franka_pick_that_closes_on_nothing_or_loses_the_rod_says_so():
    state = perceived_state(FakeFrankaArm())
    call = pick_calls(state, 'rod_0')[0]
    arm = EmptyHandedArm()
    r = FrankaInterfaceBackend('rod_in_box', arm=arm).execute(call, state=state)
    assert not r.success and r.outcome == 'missed' and 'closed on nothing' in r.message, r.message
    assert [c[0] for c in arm.calls][-1] == 'goto_pose'          # it still lifted back up
    arm = EmptyHandedArm(lose_on_lift=True)
    r = FrankaInterfaceBackend('rod_in_box', arm=arm).execute(call, state=state)
    assert not r.success and r.outcome == 'lost' and 'after the lift' in r.message, r.message
    ok = FrankaInterfaceBackend('rod_in_box', arm=FakeFrankaArm()).execute(call, state=state)
    assert ok.success and ok.outcome == ''


def test_state_and_joint_state_of_one_instant():
    """The node reads both through one call: the emulation holds its physics lock once, other
    backends read one after the other."""
    class World:
        def state_and_joints(self):
            return 'state', (['j'], np.zeros(1), np.zeros(1))
    assert MujocoBackend(World()).state_and_joint_state()[0] == 'state'
    arm = FakeFrankaArm()
    state, (names, q, _) = FrankaInterfaceBackend('rod_in_box', arm=arm).state_and_joint_state()
    assert np.allclose(state.ee_position, [0.30, 0.0, 0.40]) and names[0] == 'panda_joint1'
    assert np.allclose(q[:7], arm.get_joints())
