"""The franky backend against franky-sim: the real protocol (libfranka 0.21.2 in franky's wheel, TCP
commands and the 1 kHz UDP state), no ROS. The world is the franky lab's (panda_lab.franky_world): the
task's scene on franky-sim's MuJoCo FR3. Skills run as the bridge runs them; faults come back over
the protocol as a real arm sends them (a reflex ends the motion with libfranka's status), and the
arm takes nothing until the operator recovers it."""
import threading
import time

import numpy as np
import pytest
from mde_core.tasks import load_task
from mde_core.world import SkillCall

from mde_core import skills

# a 1 kHz loop in Python: beside another graph on two cores its world slows (and the reflex and
# rest checks wait on it)
pytestmark = [pytest.mark.slow, pytest.mark.alone]


def at_rest(lab, *, tol: float = 0.001, gap_s: float = 0.2, timeout_s: float = 30.0):
    """The lab's true state once the arm has stopped: its grasp frame moved less than `tol` over
    `gap_s` of simulated time (the world may run slower than the clock on a loaded machine)."""
    prev, deadline = lab.true_state(), time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        while lab.sim_time < prev.sim_time + gap_s and time.monotonic() < deadline:
            time.sleep(0.01)
        cur = lab.true_state()
        if np.linalg.norm(cur.ee_position - prev.ee_position) < tol:
            return cur
        prev = cur
    raise AssertionError(f'the arm did not come to rest within {timeout_s:g} s')


@pytest.fixture(scope='module')
def lab():
    from panda_lab.franky_world import FrankySimWorld
    world = FrankySimWorld('rod_in_box', sensor_model='none', camera_width=320, camera_height=240)
    yield world
    world.close()


@pytest.fixture(scope='module')
def arm(lab):
    from panda_bridge.franky_backend import FrankyBackend
    return FrankyBackend('rod_in_box', address=lab.address)


def test_a_pick_and_a_drop_put_the_rod_in_the_box(lab, arm):
    task = load_task('rod_in_box')
    start = lab.reset(6)
    phases = []
    out = arm.execute(skills.pick_calls(start, 'rod_1')[0], state=start, feedback=lambda ph, _p: phases.append(ph))
    assert out.success, out.message
    assert phases[:3] == ['open', 'transit', 'descend'] and 'grasp' in phases and phases[-1] == 'lift'
    truth = lab.true_state()
    assert truth.object('rod_1').held and truth.object('rod_1').position[2] > 0.1
    # the bridge's own state is the arm's, read over the protocol: the grasp frame where the lab
    # has it, once the impedance-controlled arm has caught up with the motion's end (it lags by
    # millimetres under the rod's weight)
    truth = at_rest(lab)
    own = arm.state()
    assert np.linalg.norm(own.ee_position - truth.ee_position) < 0.003
    assert abs(own.gripper_width - truth.gripper_width) < 0.002
    out = arm.execute(skills.drop_calls(truth, task)[0], state=truth)
    assert out.success, out.message
    # carried to the box and let go there: in it, or (the FR3's hand lets a rod turn more than the
    # emulated one) come to rest over its footprint, on a rim or a wall
    deadline = time.monotonic() + 10.0
    while time.monotonic() < deadline and not task.in_container(lab.true_state(), 'rod_1'):
        time.sleep(0.1)
    rod = lab.true_state().object('rod_1')
    (cx, cy), (sx, sy, _) = task.box['center'], task.box['size']
    over_box = abs(rod.position[0] - cx) <= sx / 2 + 0.02 and abs(rod.position[1] - cy) <= sy / 2 + 0.02
    assert not rod.held and (task.in_container(lab.true_state(), 'rod_1') or over_box), \
        f'rod_1 at {rod.position.round(3).tolist()}, not at the box {task.box["center"]}'
    names, q, dq = arm.joint_state()
    assert len(names) == 9 and np.all(np.isfinite(q)) and np.all(np.isfinite(dq))


def test_a_reflex_ends_the_skill_as_a_fault_and_nothing_runs_until_recovered(lab, arm):
    start = lab.reset(3)
    call = skills.pick_calls(start, 'rod_0')[0]
    lab.inject_reflex(0.2)
    out = arm.execute(call, state=start)
    assert not out.success and out.outcome == 'fault'
    assert 'reflex' in out.message.lower(), out.message      # libfranka's own words
    refused = arm.execute(call, state=arm.state())
    assert refused.outcome == 'unavailable' and 'recovered' in refused.message, refused.message
    assert lab.real_time().reflexes >= 1
    assert arm.recover() == ''
    start = lab.reset(3)
    out = arm.execute(call, state=start)
    assert out.success, out.message


def test_a_contact_over_the_collision_threshold_stops_the_arm_with_a_reflex(lab, arm):
    import franky
    lab.reset(0)
    assert lab.server.force_threshold is not None      # the backend set its collision behaviour
    here = arm.state().ee_position
    # straight down into the table, far from the rods
    target = franky.Affine([float(here[0]), float(here[1]), -0.05], [1.0, 0.0, 0.0, 0.0])
    # asynchronous, joined in slices: a reflex that never came fails the test instead of hanging it
    arm.robot.move(franky.CartesianMotion(target, franky.ReferenceType.Absolute, relative_dynamics_factor=0.05),
                   asynchronous=True)
    deadline = time.monotonic() + 60.0
    with pytest.raises(franky.ControlException, match='(?i)reflex'):
        while not arm.robot.join_motion(0.05):
            assert time.monotonic() < deadline, 'no reflex within 60 s of pressing into the table'
        pytest.fail('the motion into the table ended without a reflex')
    assert arm.robot.recover_from_errors()
    assert arm.recover() == ''


class _PlannerFailing:
    """franky's Robot whose own trajectory generator (ruckig) fails for the next `n` moves, with
    franky's words; everything else is the real Robot's (the fault is franky's, in the client: the
    protocol carries nothing of it, so it is injected at franky's API)."""

    def __init__(self, robot, n: int) -> None:
        self._robot, self.n = robot, n

    def move(self, motion, asynchronous: bool = False):
        if self.n > 0:
            self.n -= 1
            raise RuntimeError('Motion planner failed with error code -111')
        return self._robot.move(motion, asynchronous=asynchronous)

    def __getattr__(self, name):
        return getattr(self._robot, name)


def test_a_move_franky_found_no_trajectory_for_is_sent_once_more_then_a_fault(lab, arm):
    start = lab.reset(6)
    call = skills.pick_calls(start, 'rod_1')[0]
    real, before = arm.robot, arm.replanned_moves
    try:
        arm.robot = _PlannerFailing(real, 1)
        out = arm.execute(call, state=start)
        assert out.success, out.message
        assert arm.replanned_moves == before + 1
        assert 'sent again' in out.message, out.message      # the operator's log says so
        assert lab.true_state().object('rod_1').held
        # twice in a row: the skill ends as a fault with both errors, and the arm (which raised
        # nothing itself) takes the next skill without a recovery
        start = lab.reset(6)
        arm.robot = _PlannerFailing(real, 2)
        out = arm.execute(call, state=start)
        assert not out.success and out.outcome == 'fault', out.message
        assert out.message.count('Motion planner failed') == 2 and 'twice' in out.message, out.message
    finally:
        arm.robot = real
    assert arm.refusal() == ''
    start = lab.reset(6)
    out = arm.execute(call, state=start)
    assert out.success and 'sent again' not in out.message, out.message


def when_the_hand_has_descended(lab, start_z: float, then) -> None:
    """Call `then` (in a thread of its own) once the lab's grasp frame is 2 cm below `start_z`:
    mid-motion, whatever the world's pace."""
    def watch() -> None:
        deadline = time.monotonic() + 60.0
        while lab.true_state().ee_position[2] > start_z - 0.02 and time.monotonic() < deadline:
            time.sleep(0.01)
        then()
    threading.Thread(target=watch, daemon=True).start()


def test_a_cancel_mid_skill_stops_the_arm_where_it_is(lab, arm):
    start = lab.reset(6)
    cancel = threading.Event()
    seen = []

    def feedback(phase, _p):
        seen.append(phase)
        if phase == 'descend' and not cancel.is_set() and seen.count('descend') == 1:
            when_the_hand_has_descended(lab, lab.true_state().ee_position[2], cancel.set)
    out = arm.execute(skills.pick_calls(start, 'rod_1')[0], state=start, feedback=feedback,
                      should_cancel=cancel.is_set)
    assert out.canceled and not out.success, out.message
    # Robot.stop holds the last commanded pose: the impedance-controlled arm, a centimetre behind
    # it mid-descent, comes to rest there, and stays
    rest = at_rest(lab)
    later = at_rest(lab, gap_s=0.5)
    assert np.linalg.norm(later.ee_position - rest.ee_position) < 0.002, 'the arm kept moving after the cancel'
    assert later.ee_position[2] > start.object('rod_1').position[2] + 0.02, 'the cancel did not stop the descent'


def test_a_server_that_stops_mid_skill_ends_it_as_a_fault_naming_the_address():
    from panda_bridge.franky_backend import FrankyBackend
    from panda_lab.franky_world import FrankySimWorld
    world = FrankySimWorld('rod_in_box', sensor_model='none', camera_width=320, camera_height=240)
    try:
        arm = FrankyBackend('rod_in_box', address=world.address)
        start = world.reset(6)

        descending = []

        def feedback(phase, _p):
            if phase == 'descend' and not descending:   # the arm's server goes away mid-motion
                descending.append(phase)
                when_the_hand_has_descended(world, world.true_state().ee_position[2], world.close)
        t0 = time.monotonic()
        out = arm.execute(skills.pick_calls(start, 'rod_1')[0], state=start, feedback=feedback)
        assert not out.success and out.outcome == 'fault', out.message
        assert world.address in out.message, out.message
        assert time.monotonic() - t0 < 20.0
        # the bridge goes on reporting, never acting: the next skill is refused without moving
        refused = arm.execute(skills.pick_calls(start, 'rod_1')[0], state=start)
        assert refused.outcome == 'unavailable' and 'recover' in refused.message, refused.message
        with pytest.raises(RuntimeError, match=world.address):
            arm.state()
    finally:
        world.close()


def test_no_arm_at_the_address_leaves_a_backend_that_says_so_and_records_nothing():
    from panda_bridge.franky_backend import FrankyBackend
    t0 = time.monotonic()
    arm = FrankyBackend('rod_in_box', address='127.0.250.250', connect_timeout_s=3.0)
    assert time.monotonic() - t0 < 10.0
    # the bridge keeps serving: every skill is refused (unavailable: no transition), naming the address
    out = arm.execute(SkillCall('pick', 'rod_0', [0.5, 0.1, 0.01, 0.0]))
    assert not out.success and out.outcome == 'unavailable' and '127.0.250.250' in out.message, out.message
    assert 'recover' in out.message
    with pytest.raises(RuntimeError, match='127.0.250.250'):
        arm.state()
    assert '127.0.250.250' in arm.recover()      # still nothing there: recovery says why
    with pytest.raises(RuntimeError, match='franky_address'):
        FrankyBackend('rod_in_box', address='')
