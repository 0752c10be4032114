"""Arm backends: the frankapy adapter against the simulated lab's FrankaArm (panda_lab.frankapy)
talking to a real SimulatedControlPC over the link, in this process; the stand-in's frankapy
behaviour; and the MuJoCo backend's delegation. FakeFrankaArm and perceived_state (the lab's
FrankaArm on a control PC without physics) are for test_skill_phases.py's way-point comparisons."""
import inspect
import math
import time
from dataclasses import dataclass

import numpy as np
import pytest
from mde_core.geometry import gripper_down_quat, quat_from_yaw, quat_to_matrix, yaw_of
from mde_core.skills import DROP_RELEASE_WIDTH, drawer_calls, drop_calls, pick_calls
from mde_core.tasks import load_task
from mde_core.world import ObjectState, SkillCall, WorldState
from panda_bridge.backends import FrankaInterfaceBackend, MujocoBackend, make_backend, make_pose
from panda_lab.frankapy import FrankaArm as LabFrankaArm

TASK = load_task('rod_in_box')
GRASP_FORCE = 2 * float(TASK.physics['grip_force'])     # the whole hand's: 40 N, 20 N a finger
COMMANDS = ('goto_pose', 'goto_gripper', 'open_gripper', 'close_gripper', 'stop_skill')


@dataclass
class Cell:
    world: object
    control_pc: object
    frankapy: object       # the lab's FrankaArm (frankapy's stand-in), in this process
    arm: object            # the backend's FrankaArm: the frankapy adapter holding `frankapy`, over its socket
    address: str
    adapter: object


@pytest.fixture(scope='module')
def cell(tmp_path_factory):
    """The emulated Panda, its control PC serving the link on a socket of this test's own,
    frankapy's FrankaArm (the lab's) that found it through MDE_LAB_ADDRESS, and the frankapy
    adapter holding that FrankaArm on a socket of its own, as a cell runs it: the backend talks
    to the adapter (panda_bridge.frankapy_link.AdapterArm), never to frankapy."""
    pytest.importorskip('mujoco')
    from panda_bridge.frankapy_adapter import Adapter
    from panda_bridge.frankapy_link import AdapterArm
    from panda_emulation.emulator import EmulatedWorld
    from panda_lab.control_pc import SimulatedControlPC
    from panda_lab.frankapy import FrankaArm
    from panda_lab.link import LinkServer
    world = EmulatedWorld('rod_in_box', sensor_model='none')
    control_pc = SimulatedControlPC(world)
    where = tmp_path_factory.mktemp('lab')
    address = str(where / 'control_pc.sock')
    server = LinkServer(control_pc, address)
    adapter = None
    try:
        with pytest.MonkeyPatch.context() as mp:
            mp.setenv('MDE_LAB_ADDRESS', address)
            mp.setenv('MDE_LAB_CONNECT_TIMEOUT_S', '5')
            frankapy = FrankaArm()
            adapter = Adapter(frankapy, str(where / 'adapter.sock'), franka_module='panda_lab.frankapy').start()
            arm = AdapterArm(str(where / 'adapter.sock'), connect_timeout_s=5.0)
            yield Cell(world, control_pc, frankapy, arm, address, adapter)
    finally:
        control_pc.stop_skill()
        if adapter is not None:
            adapter.close()
        server.close()


@pytest.fixture
def lab(cell):
    """The cell with rod_in_box set up anew (seed 0), the arm idle, the world as fast as it runs."""
    cell.frankapy.stop_skill()
    cell.world.real_time_factor = 0.0
    cell.control_pc.reset('rod_in_box', 0)
    yield cell
    cell.world.real_time_factor = 0.0
    cell.frankapy.stop_skill()


class Recording:
    """A FrankaArm that records each call (name, positional and keyword arguments), then makes it."""

    def __init__(self, arm):
        self._arm = arm
        self.calls = []

    def __getattr__(self, name):
        target = getattr(self._arm, name)
        if not callable(target):
            return target

        def call(*args, **kwargs):
            self.calls.append((name, args, kwargs))
            return target(*args, **kwargs)
        return call

    def commands(self):
        """The calls that move something (reads and polls left out)."""
        return [c for c in self.calls if c[0] in COMMANDS]


def yaw_of_matrix(r):
    r = np.asarray(r, float)
    return float(np.arctan2(r[1, 0], r[0, 0]))


def angle_between(a, b):
    return abs(math.remainder(a - b, 2 * math.pi))


def distance_to_rod(xy, rod):
    """How far the point xy is from the rod's axis (a segment its length long), in the plane."""
    yaw = yaw_of(rod.quaternion)
    axis = np.array([math.cos(yaw), math.sin(yaw)])
    d = np.asarray(xy, float) - rod.position[:2]
    along = float(np.clip(d @ axis, -rod.size[0] / 2, rod.size[0] / 2))
    return float(np.linalg.norm(d - along * axis))


def finger_force_limits(world):
    s = world._scene
    return world.model.actuator_forcerange[s.finger_act].copy()


def down_pose(xyz, yaw=0.0, **frames):
    return make_pose(quat_to_matrix(gripper_down_quat(yaw)), np.asarray(xyz, float), **frames)


# --- the backend on the lab's arm ------------------------------------------------------------------

def test_pick_becomes_the_frankapy_sequence(lab):
    arm = Recording(lab.arm)
    backend = FrankaInterfaceBackend('rod_in_box', arm=arm)
    state = lab.world.true_state()          # exact images: what perception would see
    call = pick_calls(state, 'rod_0')[0]
    phases = []
    r = backend.execute(call, state=state, feedback=lambda p, x: phases.append(p))
    assert r.success, r.message
    cmds = arm.commands()
    assert [c[0] for c in cmds] == ['open_gripper', 'goto_pose', 'goto_pose', 'goto_gripper', 'goto_pose']
    assert cmds[0][1:] == ((), {'block': True, 'skill_desc': 'open'})
    x, y, z, yaw = call.params
    h = TASK.transit_height
    (_, (above,), above_kw), (_, (grasp,), grasp_kw), (_, (lift,), lift_kw) = cmds[1], cmds[2], cmds[4]
    np.testing.assert_allclose(above.translation, [x, y, h])
    np.testing.assert_allclose(grasp.translation, [x, y, z])
    np.testing.assert_allclose(lift.translation, [x, y, h])
    for pose in (above, grasp, lift):
        assert pose.from_frame == 'franka_tool' and pose.to_frame == 'world'
        assert angle_between(yaw_of_matrix(pose.rotation), yaw) < 1e-9
    # non-blocking, polled with ignore_errors=False, at the default (stiff) impedance, named after the phase
    for kw, phase in ((above_kw, 'transit'), (grasp_kw, 'descend'), (lift_kw, 'lift')):
        assert kw['use_impedance'] is True and kw['block'] is False and kw['ignore_errors'] is False
        assert kw['skill_desc'] == phase and 'cartesian_impedances' not in kw
        assert kw['duration'] >= backend.cfg.min_duration
    polls = [c for c in arm.calls if c[0] == 'is_skill_done']
    assert polls and all(c[2] == {'ignore_errors': False} for c in polls)
    _, (width,), kw = cmds[3]
    rod = state.object('rod_0')
    assert width == pytest.approx(min(rod.size[1:]))
    assert kw == {'grasp': True, 'speed': backend.cfg.gripper_speed, 'force': GRASP_FORCE,
                  'epsilon_inner': backend.cfg.grasp_epsilon_inner, 'epsilon_outer': backend.cfg.grasp_epsilon_outer,
                  'block': True, 'ignore_errors': False, 'skill_desc': 'grasp'}
    assert list(dict.fromkeys(phases)) == ['open', 'transit', 'descend', 'grasp', 'lift']
    # the control PC took the hand's 40 N and squeezed with 20 N a finger
    assert lab.control_pc.last_gripper_command['force'] == pytest.approx(GRASP_FORCE)
    np.testing.assert_allclose(finger_force_limits(lab.world), [[-GRASP_FORCE / 2, GRASP_FORCE / 2]] * 2)
    # the rod is really between the fingers, lifted off the table
    true = lab.world.true_state().object('rod_0')
    assert true.held and true.position[2] > h - 0.05
    # the real arm knows no rods: its state is the grasp frame and the width
    st = backend.state()
    assert st.objects == [] and angle_between(yaw_of(st.ee_quaternion), yaw) < 0.02
    assert st.gripper_width == pytest.approx(min(rod.size[1:]), abs=0.003)


def test_the_grasp_force_is_the_whole_hand_s(lab):
    """frankapy's force is the hand's: close_gripper's 60 N is 30 N a finger on the emulated hand."""
    lab.frankapy.close_gripper()
    assert lab.control_pc.last_gripper_command == {'width': 0.0, 'grasp': True, 'speed': 0.04, 'force': 60.0,
                                                   'epsilon_inner': 0.08, 'epsilon_outer': 0.08}
    np.testing.assert_allclose(finger_force_limits(lab.world), [[-30.0, 30.0]] * 2)
    assert lab.arm.get_gripper_width() < 0.002        # nothing between the fingers: they met


def test_pick_from_low_rises_first_and_drop_opens_to_release_width(lab):
    backend = FrankaInterfaceBackend('rod_in_box', arm=lab.arm)
    state = lab.world.true_state()
    assert backend.execute(pick_calls(state, 'rod_0')[0], state=state).success
    # the rod carried low, 5 cm over the table
    here = lab.arm.get_pose()
    lab.arm.goto_pose(make_pose(here.rotation, [here.translation[0], here.translation[1], 0.05]), duration=2.0)
    start = lab.arm.get_pose().translation
    state = lab.world.true_state()
    assert state.object('rod_0').held
    call = drop_calls(state, TASK)[0]
    arm = Recording(lab.arm)
    r = FrankaInterfaceBackend('rod_in_box', arm=arm).execute(call, state=state)
    assert r.success, r.message
    poses = [c[1][0].translation for c in arm.commands() if c[0] == 'goto_pose']
    np.testing.assert_allclose(poses[0], [start[0], start[1], TASK.transit_height])   # straight up first
    np.testing.assert_allclose(poses[2], call.params[:3])
    release = [c for c in arm.commands() if c[0] == 'goto_gripper']
    assert release == [('goto_gripper', (DROP_RELEASE_WIDTH,),
                        {'speed': 0.04, 'block': True, 'ignore_errors': False, 'skill_desc': 'release'})]
    # the rod let go into the box
    after = lab.world.true_state()
    assert not after.object('rod_0').held and TASK.in_container(after, 'rod_0'), TASK.goal_problem(after, 'rod_0')


def test_open_drawer_pulls_along_y_with_the_pull_impedances(lab):
    drawer_task = load_task('rod_in_drawer')
    state = lab.control_pc.reset('rod_in_drawer', 0)
    opening = state.object('drawer').joint_position
    call = drawer_calls(state, drawer_task)[0]
    arm = Recording(lab.arm)
    backend = FrankaInterfaceBackend('rod_in_drawer', arm=arm)
    r = backend.execute(call, state=state)
    assert r.success, r.message
    cmds = arm.commands()
    assert [c[0] for c in cmds] == ['goto_gripper', 'goto_pose', 'goto_pose', 'goto_gripper', 'goto_pose',
                                    'goto_gripper', 'goto_pose', 'open_gripper']
    hx, hy, hz, _, pull_to = call.params
    _, (pull,), pull_kw = cmds[4]
    np.testing.assert_allclose(pull.translation, [hx, pull_to, hz])
    assert pull_kw['skill_desc'] == 'pull'
    assert pull_kw['cartesian_impedances'] == [600, 600, 600, 50, 50, 50] == backend.cfg.pull_cartesian_impedances
    # only the pull is soft
    assert all('cartesian_impedances' not in c[2] for i, c in enumerate(cmds) if c[0] == 'goto_pose' and i != 4)
    assert cmds[3][2]['grasp'] is True and cmds[3][2]['force'] == pytest.approx(GRASP_FORCE)
    # the drawer came out along y by about the pull
    pulled = lab.world.true_state().object('drawer').joint_position - opening
    assert pulled > 0.5 * (pull_to - hy), pulled


@pytest.mark.parametrize('call,expect', [
    (SkillCall('pick', 'rod_0', [0.5, 0.1, 0.01]), 'takes 4 params'),
    (SkillCall('pick', 'rod_0', [0.5, 0.1, float('nan'), 0.0]), 'NaN'),
    (SkillCall('pick', 'rod_0', [0.5, 0.9, 0.01, 0.0]), 'y=0.900 is outside the workspace'),
    (SkillCall('wave', 'rod_0', [0.5, 0.1, 0.01, 0.0]), 'unknown skill'),
    # inside the task's workspace, outside frankapy's virtual walls: refused before the open
    (SkillCall('pick', 'rod_0', [0.5, 0.5, 0.01, 0.0]), "transit way-point (0.500, 0.500, 0.180) is outside frankapy's virtual walls"),
])
def test_bad_calls_never_reach_the_arm(lab, call, expect):
    arm = Recording(lab.arm)
    runs = lab.control_pc.skills_run
    r = FrankaInterfaceBackend('rod_in_box', arm=arm).execute(call)
    assert not r.success and expect in r.message
    assert arm.commands() == [] and lab.control_pc.skills_run == runs


def test_precondition_checked_against_the_perceived_state(lab):
    arm = Recording(lab.arm)
    state = lab.world.true_state()      # the hand is empty
    r = FrankaInterfaceBackend('rod_in_box', arm=arm).execute(SkillCall('lift_and_drop', 'box', [0.5, -0.27, 0.16, 0.0]),
                                                             state=state)
    assert not r.success and 'needs a rod between the fingers' in r.message and arm.commands() == []


def test_cancel_stops_the_skill(lab):
    lab.world.real_time_factor = 1.0      # the transit takes seconds: the cancel comes during it
    arm = Recording(lab.arm)
    state = lab.world.true_state()
    call = pick_calls(state, 'rod_0')[0]
    n = {'asks': 0}

    def cancel():
        n['asks'] += 1       # before the open, before the transit, then the first poll in it
        return n['asks'] > 2

    r = FrankaInterfaceBackend('rod_in_box', arm=arm).execute(call, state=state, should_cancel=cancel)
    assert r.canceled and not r.success and 'canceled during transit' in r.message, r.message
    assert arm.commands()[-1] == ('stop_skill', (), {})
    assert lab.arm.is_skill_done() and not lab.control_pc.busy()
    # stopped where it was, short of the transit's end
    target = np.array([call.params[0], call.params[1], TASK.transit_height])
    assert np.linalg.norm(lab.world.true_state().ee_position - target) > 0.05


def test_franka_pick_that_closes_on_nothing_says_missed(lab):
    """Perception places rod_0 10 cm from where it lies: the fingers close on nothing."""
    true = lab.world.true_state()
    rod = true.object('rod_0')
    perceived = true.copy()
    perceived.objects = [o.copy(position=o.position + [0.10, 0.0, 0.0]) if o.name == 'rod_0' else o
                         for o in perceived.objects]
    call = pick_calls(perceived, 'rod_0')[0]
    grasp_xy = np.asarray(call.params[:2])
    assert all(distance_to_rod(grasp_xy, o) > 0.05 for o in true.objects if o.kind == 'rod')
    arm = Recording(lab.arm)
    r = FrankaInterfaceBackend('rod_in_box', arm=arm).execute(call, state=perceived)
    assert not r.success and r.outcome == 'missed' and 'closed on nothing' in r.message, r.message
    assert arm.commands()[-1][0] == 'goto_pose'          # it still lifted back up
    assert not any(o.held for o in lab.world.true_state().objects)
    assert np.allclose(lab.world.true_state().object('rod_0').position, rod.position, atol=0.005)


def test_franka_pick_that_loses_the_rod_on_the_lift_says_lost(lab):
    """The rod leaves the fingers as the lift starts (taken out of the emulated hand, as a slip
    would): the width read after the lift tells."""
    import mujoco
    world = lab.world

    class Slipping(Recording):
        def goto_pose(self, tool_pose, **kw):
            if kw.get('skill_desc') == 'lift':
                with world._lock:
                    m, d = world.model, world.data
                    j = m.joint('rod_0')
                    d.qpos[j.qposadr[0]:j.qposadr[0] + 7] = [0.30, -0.08, 0.0105, 1.0, 0.0, 0.0, 0.0]
                    d.qvel[j.dofadr[0]:j.dofadr[0] + 6] = 0.0
                    mujoco.mj_forward(m, d)
            return self.__getattr__('goto_pose')(tool_pose, **kw)

    state = world.true_state()
    arm = Slipping(lab.arm)
    r = FrankaInterfaceBackend('rod_in_box', arm=arm).execute(pick_calls(state, 'rod_0')[0], state=state)
    assert not r.success and r.outcome == 'lost' and 'after the lift' in r.message, r.message
    assert [c[0] for c in arm.commands()] == ['open_gripper', 'goto_pose', 'goto_pose', 'goto_gripper', 'goto_pose']


def test_a_reflex_a_blocking_goto_pose_swallows_ends_the_backend_s_skill_as_a_fault(lab):
    from panda_lab.frankapy import FrankaArmException
    arm = lab.frankapy
    home = arm.get_pose()
    target = home.translation + [0.12, 0.0, -0.05]
    # frankapy's default: a blocking goto_pose waits with errors ignored, even with ignore_errors=False
    lab.control_pc.inject_reflex(0.3)
    assert arm.goto_pose(make_pose(home.rotation, target), duration=2.0, block=True, ignore_errors=False) is None
    assert arm.is_skill_done(ignore_errors=False)                 # nothing left to raise
    assert np.linalg.norm(arm.get_pose().translation - target) > 0.05   # it stopped part-way
    # polled with ignore_errors=False, the reflex raises with libfranka's words
    lab.control_pc.inject_reflex(0.3)
    arm.goto_pose(make_pose(home.rotation, target), duration=2.0, block=False)
    with pytest.raises(FrankaArmException, match='motion aborted by reflex'):
        for _ in range(3000):
            if arm.is_skill_done(ignore_errors=False):
                break
            time.sleep(0.01)
    assert arm.is_skill_done()
    # the backend polls so: the skill ends as a fault, with the reflex's words
    state = lab.control_pc.reset('rod_in_box', 0)
    lab.control_pc.inject_reflex(0.3)
    recording = Recording(lab.arm)
    r = FrankaInterfaceBackend('rod_in_box', arm=recording).execute(pick_calls(state, 'rod_0')[0], state=state)
    assert not r.success and r.outcome == 'fault', r.message
    assert 'motion aborted by reflex' in r.message and 'cartesian_reflex' in r.message
    assert [c[0] for c in recording.commands()] == ['open_gripper', 'goto_pose']
    # and the arm takes the next skill
    arm.goto_pose(home, duration=1.0)
    assert np.linalg.norm(arm.get_pose().translation - home.translation) < 0.01


def test_state_and_joint_state_of_one_instant(lab):
    """The node reads both through one call: the emulation holds its physics lock once, other
    backends read one after the other."""
    class World:
        def state_and_joints(self):
            return 'state', (['j'], np.zeros(1), np.zeros(1))
    assert MujocoBackend(World()).state_and_joint_state()[0] == 'state'
    state, (names, q, dq) = FrankaInterfaceBackend('rod_in_box', arm=lab.arm).state_and_joint_state()
    true = lab.world.true_state()
    _, q_true, _ = lab.world.joint_state()
    assert np.allclose(state.ee_position, true.ee_position, atol=1e-4) and names[0] == 'panda_joint1'
    assert np.allclose(q[:7], q_true[:7], atol=1e-4) and q[7] + q[8] == pytest.approx(true.gripper_width, abs=1e-4)
    assert dq.shape == (9,) and np.all(np.abs(dq[:7]) < 0.01)     # at rest


# --- the stand-in behaves as frankapy ---------------------------------------------------------------

FRANKAPY_SIGNATURES = {
    '__init__': [('rosnode_name', 'franka_arm_client'), ('ros_log_level', None), ('robot_num', 1),
                 ('with_gripper', True), ('old_gripper', False), ('offline', False), ('init_node', True)],
    'goto_pose': [('tool_pose', inspect.Parameter.empty), ('duration', 3), ('use_impedance', True), ('dynamic', False),
                  ('buffer_time', 0.2), ('force_thresholds', None), ('torque_thresholds', None),
                  ('cartesian_impedances', None), ('joint_impedances', None), ('block', True),
                  ('ignore_errors', True), ('ignore_virtual_walls', False), ('skill_desc', 'GoToPose')],
    'goto_gripper': [('width', inspect.Parameter.empty), ('grasp', False), ('speed', 0.04), ('force', 0.0),
                     ('epsilon_inner', 0.08), ('epsilon_outer', 0.08), ('block', True), ('ignore_errors', True),
                     ('skill_desc', 'GoToGripper')],
    'open_gripper': [('block', True), ('skill_desc', 'OpenGripper')],
    'close_gripper': [('grasp', True), ('block', True), ('skill_desc', 'CloseGripper')],
    'stop_skill': [], 'wait_for_skill': [], 'is_skill_done': [('ignore_errors', True)],
    'get_pose': [('include_tool_offset', True)], 'get_joints': [], 'get_joint_velocities': [],
    'get_gripper_width': [],
}


def test_the_stand_in_has_frankapy_s_signatures_and_refuses_other_keywords(lab):
    from panda_lab.frankapy import FrankaArm
    for name, expected in FRANKAPY_SIGNATURES.items():
        params = list(inspect.signature(getattr(FrankaArm, name)).parameters.values())[1:]
        assert [(p.name, p.default) for p in params] == expected, name
        assert all(p.kind == p.POSITIONAL_OR_KEYWORD for p in params), name
    arm, runs = lab.frankapy, lab.control_pc.skills_run
    pose = arm.get_pose()
    bad = [lambda: FrankaArm(address=lab.address),
           lambda: arm.goto_pose(pose, blocking=True),
           lambda: arm.goto_pose(pose, duration=1.0, impedance=True),
           lambda: arm.goto_gripper(0.04, forse=10.0),
           lambda: arm.goto_gripper(0.04, grasp=True, epsilon=0.01),
           lambda: arm.open_gripper(width=0.08),
           lambda: arm.close_gripper(force=20.0),
           lambda: arm.is_skill_done(ignore_error=False),
           lambda: arm.stop_skill(block=True),
           lambda: arm.get_pose(include_offset=True)]
    for call in bad:
        with pytest.raises(TypeError):
            call()
    assert lab.control_pc.skills_run == runs and arm.is_skill_done()


def test_a_command_while_a_skill_is_active_is_refused_with_frankapy_s_words(lab):
    lab.world.real_time_factor = 1.0        # a 3 s motion takes 3 s
    arm = lab.arm
    home = arm.get_pose()
    arm.goto_pose(make_pose(home.rotation, home.translation + [0.1, 0.0, 0.0]), duration=3.0, block=False)
    assert not arm.is_skill_done()
    with pytest.raises(ValueError, match=r'^Cannot send another command when the previous skill is active!$'):
        arm.goto_pose(home, duration=1.0)
    arm.stop_skill()
    assert arm.is_skill_done() and not lab.control_pc.busy()
    arm.goto_pose(home, duration=1.0, block=True)         # taken once the skill is over


def test_poses_outside_the_walls_or_in_other_frames_are_refused_before_sending(lab):
    arm, runs = lab.frankapy, lab.control_pc.skills_run
    frames = 'pose has invalid frame names! Make sure pose has from_frame=franka_tool and to_frame=world'
    for pose in (down_pose([0.4, 0.0, 0.3], from_frame='franka_tool_base'), down_pose([0.4, 0.0, 0.3], to_frame='base')):
        with pytest.raises(ValueError) as exc:
            arm.goto_pose(pose)
        assert str(exc.value) == frames
    # the walls are an open box: -0.41 < x < 0.75, -0.46 < y < 0.46, -0.05 < z < 1.0
    for xyz in ([0.76, 0.0, 0.3], [0.75, 0.0, 0.3], [-0.41, 0.0, 0.3], [0.4, 0.46, 0.3], [0.4, -0.5, 0.3],
                [0.4, 0.0, -0.05], [0.4, 0.0, 1.0]):
        with pytest.raises(ValueError) as exc:
            arm.goto_pose(down_pose(xyz), block=False)
        assert str(exc.value) == 'Target pose is outside of workspace virtual walls!', xyz
    for width in (-0.001, 0.081):
        with pytest.raises(ValueError) as exc:
            arm.goto_gripper(width)
        assert str(exc.value) == 'gripper width must be within the gripper limits of 0 and 0.08'
    with pytest.raises(NotImplementedError, match='contact'):
        arm.goto_pose(down_pose([0.4, 0.0, 0.3]), force_thresholds=[10.0] * 6)
    assert lab.control_pc.skills_run == runs and arm.is_skill_done()


# --- a FrankaArm without physics, for the way-point comparisons of test_skill_phases.py -------------

class KinematicControlPC:
    """Answers the lab's FrankaArm as SimulatedControlPC does (its calls and keywords), without
    physics: the arm is at once where it was sent, a grasp stops at the width asked for (as on a
    rod of that width), a skill is done when polled. Records ('goto_pose', translation, yaw,
    duration) and ('goto_gripper', width, grasp, force)."""

    def __init__(self):
        self.calls = []
        self.pose = make_pose(quat_to_matrix(gripper_down_quat(0.0)), np.array([0.30, 0.0, 0.40]))
        self.width = 0.08

    def goto_pose(self, translation, rotation, duration=3.0, use_impedance=True, *, buffer_time=0.2,
                  cartesian_impedances=None, joint_impedances=None, skill_desc='GoToPose', block=True):
        self.calls.append(('goto_pose', np.asarray(translation, float).copy(), yaw_of_matrix(rotation), duration))
        self.pose = make_pose(rotation, translation)

    def goto_gripper(self, width, grasp=False, speed=0.04, force=0.0, epsilon_inner=0.08, epsilon_outer=0.08,
                     block=True):
        self.calls.append(('goto_gripper', width, grasp, force))
        self.width = width

    def stop_skill(self, include_hand=True):
        self.calls.append(('stop_skill',))

    def is_skill_done(self):
        return True

    def get_pose(self):
        return np.asarray(self.pose.translation, float), np.asarray(self.pose.rotation, float)

    def get_joints(self):
        return np.array([0, -0.785, 0, -2.356, 0, 1.571, 0.785])

    def get_joint_velocities(self):
        return np.zeros(7)

    def get_gripper_width(self):
        return self.width


class FakeFrankaArm(LabFrankaArm):
    """The lab's FrankaArm, frankapy's client side unchanged (signatures, frame and wall checks,
    the in-skill flag), on a KinematicControlPC instead of the link: where only the commanded
    way-points matter (tests/panda_bridge/test_skill_phases.py). The backend's own tests above
    run on the real control PC."""

    GRIPPER_CMD_SLEEP_S = 0.0     # no hand moves here: nothing to wait for

    def __init__(self):
        self._in_skill, self._offline, self._with_gripper = False, False, True
        self._link = self._hand = KinematicControlPC()

    def _call(self, link, name, *args, **kwargs):
        return getattr(link, name)(*args, **kwargs)

    @property
    def calls(self):
        return self._link.calls

    @property
    def pose(self):
        return self._link.pose

    @pose.setter
    def pose(self, value):
        self._link.pose = value

    @property
    def width(self):
        return self._link.width

    @width.setter
    def width(self, value):
        self._link.width = value


def perceived_state(arm):
    """Two rods and the box as perception might see them, the hand as `arm` has it."""
    rod = ObjectState('rod_0', 'rod', [0.50, 0.10, 0.01], quat_from_yaw(0.4), [0.20, 0.02, 0.02])
    rod1 = ObjectState('rod_1', 'rod', [0.45, -0.05, 0.009], quat_from_yaw(-0.3), [0.26, 0.018, 0.018])
    return WorldState(arm.pose.translation, gripper_down_quat(0.0), arm.width, [rod, rod1, TASK.box_object()])


def test_the_kinematic_fake_is_the_lab_s_frankaarm():
    arm = FakeFrankaArm()
    state = perceived_state(arm)
    r = FrankaInterfaceBackend('rod_in_box', arm=arm).execute(pick_calls(state, 'rod_0')[0], state=state)
    assert r.success, r.message
    assert [c[0] for c in arm.calls] == ['goto_gripper', 'goto_pose', 'goto_pose', 'goto_gripper', 'goto_pose']
    with pytest.raises(TypeError):
        arm.goto_pose(arm.pose, blocking=True)
    with pytest.raises(ValueError, match='virtual walls'):
        arm.goto_pose(down_pose([0.8, 0.0, 0.3]))


# --- without an arm --------------------------------------------------------------------------------

def test_pose_factory_without_autolab_core():
    p = make_pose(np.eye(3), [0.1, 0.2, 0.3])
    assert p.from_frame == 'franka_tool' and p.to_frame == 'world'
    np.testing.assert_allclose(p.translation, [0.1, 0.2, 0.3])


def test_franka_backend_without_an_adapter_serves_and_says_what_to_start(tmp_path):
    backend = make_backend('franka_interface', task='rod_in_box', adapter=str(tmp_path / 'nobody.sock'),
                           connect_timeout_s=0.2)
    with pytest.raises(ConnectionError, match='no frankapy adapter answers at .*nobody.sock.*frankapy_adapter.py'):
        backend.state()
    state = WorldState(np.array([0.3, 0.0, 0.3]), gripper_down_quat(0.0), 0.08, [])
    r = backend.execute(SkillCall('pick', 'rod_0', [0.4, 0.0, 0.01, 0.0]), state=state)
    assert not r.success and r.outcome == 'unavailable' and 'no frankapy adapter answers' in r.message, r.message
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


# --- the frankapy adapter: frankapy's side of the link, in frankapy's own environment --------------

ADAPTER = 'src/panda_bridge/panda_bridge/frankapy_adapter.py'


def test_the_adapter_runs_on_frankapys_python_and_imports_nothing_of_the_project():
    """frankapy runs on Noetic's Python 3.8: vermin finds what the file needs, and finds a 3.9
    construct in a copy that has one (the check can fail)."""
    import ast
    import pathlib
    import subprocess
    import sys

    from mdecli.launcher import ROOT
    source = (ROOT / ADAPTER).read_text()
    tree = ast.parse(source, feature_version=(3, 8))
    imported = {a.name.split('.')[0] for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
    imported |= {n.module.split('.')[0] for n in ast.walk(tree) if isinstance(n, ast.ImportFrom) and n.module}
    outside = imported - set(sys.stdlib_module_names)
    assert outside == {'autolab_core', 'numpy'}, outside      # frankapy's own pose library, where installed

    def minimum(path):
        run = subprocess.run([str(pathlib.Path(sys.executable).parent / 'vermin'), '--no-tips', '--violations', '-t=3.8-', str(path)],
                             capture_output=True, text=True, timeout=60)
        return run.returncode, run.stdout + run.stderr

    code, out = minimum(ROOT / ADAPTER)
    assert code == 0, out
    import tempfile
    with tempfile.TemporaryDirectory() as tmp:
        bad = pathlib.Path(tmp) / 'adapter_39.py'
        bad.write_text(source + "\nNAME = 'frankapy_adapter'.removeprefix('frankapy_')\n")
        code, out = minimum(bad)
    assert code != 0 and 'removeprefix' in out, out


def test_frankapys_errors_cross_the_link_under_their_names_and_bad_requests_are_answered(lab):
    from multiprocessing.connection import Client

    from panda_bridge.frankapy_adapter import DEFAULT_AUTHKEY, parse_address
    arm, runs = lab.arm, lab.control_pc.skills_run
    assert lab.arm.hello['franka_module'] == 'panda_lab.frankapy' and lab.arm.hello['protocol'] == 1
    with pytest.raises(ValueError, match=r'^Target pose is outside of workspace virtual walls!$'):
        arm.goto_pose(down_pose([0.8, 0.0, 0.3]), block=False)
    with pytest.raises(ValueError, match='invalid frame names'):
        arm.goto_pose(down_pose([0.4, 0.0, 0.3], from_frame='franka_tool_base'))
    with pytest.raises(ValueError, match='gripper limits'):
        arm.goto_gripper(0.09)
    with pytest.raises(TypeError, match='unexpected keyword arguments blocking'):
        arm._call('goto_pose', {'pose': {'translation': [0.4, 0, 0.3], 'rotation': np.eye(3).tolist()}, 'blocking': True})
    # a client that sends what is no request gets an answer that says so; the adapter serves on
    family, where = parse_address(lab.adapter.where())
    with Client(where, family=family, authkey=DEFAULT_AUTHKEY.encode()) as raw:
        raw.send_bytes(b'{"not json')
        assert 'not JSON' in raw.recv_bytes().decode()
        raw.send_bytes(b'{"call": "goto_joints", "kwargs": {}}')
        assert 'has no call' in raw.recv_bytes().decode()
    assert lab.control_pc.skills_run == runs and arm.is_skill_done()
    np.testing.assert_allclose(arm.get_pose().translation, lab.frankapy.get_pose().translation, atol=1e-9)


def test_a_bridge_that_drops_its_link_mid_skill_has_its_skill_stopped(lab, tmp_path):
    from panda_bridge.frankapy_adapter import Adapter
    from panda_bridge.frankapy_link import AdapterArm
    lab.world.real_time_factor = 1.0          # a 3 s motion takes 3 s
    adapter = Adapter(lab.frankapy, str(tmp_path / 'a.sock')).start()
    try:
        arm = AdapterArm(str(tmp_path / 'a.sock'), connect_timeout_s=5.0)
        home = arm.get_pose()
        arm.goto_pose(make_pose(home.rotation, home.translation + [0.15, 0.0, 0.0]), duration=3.0, block=False)
        assert not arm.is_skill_done()
        arm.close()                           # the bridge is gone
        deadline = time.monotonic() + 10.0
        while lab.control_pc.busy() and time.monotonic() < deadline:
            time.sleep(0.01)
        assert not lab.control_pc.busy(), 'the skill went on without its bridge'
        assert np.linalg.norm(lab.frankapy.get_pose().translation - (home.translation + [0.15, 0.0, 0.0])) > 0.03
    finally:
        adapter.close()


def test_the_adapter_started_as_a_lab_starts_it_serves_and_its_death_mid_skill_is_a_fault(lab, tmp_path):
    """The adapter as a process of its own (python3 frankapy_adapter.py ...), holding the lab's
    FrankaArm; killed during a pick's transit, the skill ends as a fault that names the link, and
    the adapter started again is found by the same backend."""
    import os
    import signal
    import subprocess
    import sys

    from mdecli.launcher import ROOT
    sock = str(tmp_path / 'adapter.sock')
    env = dict(os.environ, MDE_LAB_ADDRESS=lab.address, MDE_LAB_CONNECT_TIMEOUT_S='10')

    def start():
        proc = subprocess.Popen([sys.executable, str(ROOT / ADAPTER), '--franka-module', 'panda_lab.frankapy',
                                 '--listen', sock], env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        line = proc.stdout.readline()           # its first line says where it serves
        assert 'serving panda_lab.frankapy.FrankaArm on ' + sock in line, line + proc.stdout.read()
        return proc

    proc = start()
    try:
        backend = FrankaInterfaceBackend('rod_in_box', adapter=sock, connect_timeout_s=5.0)
        assert backend.arm.hello['pid'] == proc.pid
        lab.world.real_time_factor = 1.0
        state = lab.world.true_state()
        n = {'polls': 0}

        def kill_in_transit():
            n['polls'] += 1
            if n['polls'] == 20 and proc.poll() is None:    # 20 polls into the transit's motion
                proc.kill()
                proc.wait(10)
            return False

        r = backend.execute(pick_calls(state, 'rod_0')[0], state=state, should_cancel=kill_in_transit)
        assert not r.success and r.outcome == 'fault', r.message
        assert 'the link to the frankapy adapter at ' + sock + ' broke during is_skill_done' in r.message, r.message
        with pytest.raises(ConnectionError, match='no frankapy adapter answers'):
            backend.state()
        # franka-interface ends the skill it was given (the killed adapter's, not this FrankaArm's)
        deadline = time.monotonic() + 30.0
        while lab.control_pc.busy() and time.monotonic() < deadline:
            time.sleep(0.01)
        assert not lab.control_pc.busy()
        proc = start()
        deadline = time.monotonic() + 5.0     # the backend tries again half a second after a failed connect
        while True:
            try:
                again = backend.state()
                break
            except ConnectionError:
                if time.monotonic() > deadline:
                    raise
                time.sleep(0.1)
        np.testing.assert_allclose(again.ee_position, lab.frankapy.get_pose().translation, atol=1e-4)   # at rest
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(10) == 0 and 'stopped' in proc.stdout.read()
    finally:
        if proc.poll() is None:
            proc.kill()
