"""The emulated Panda world: reset, state, cameras, skills and their physical effects.

Fixed seeds; thresholds are stated where they are used. Plain Python, no ROS.
"""
import math
import threading
import time

import numpy as np
import pytest

pytest.importorskip('mujoco')

from mde_core.geometry import pitch_of_axis, slerp
from mde_core.skills import drawer_calls, drop_calls, pick_calls
from mde_core.world import SkillCall, held_object
from panda_emulation.emulator import EmulatedWorld

LEVEL_DEG = 5.0    # a rod held at its centre stays within this pitch while carried
PIVOT_DEG = 15.0   # a rod held near its end pivots past this pitch


@pytest.fixture(scope='module')
def world():
    return EmulatedWorld('rod_in_box', sensor_model='none')   # exact images at the design poses: geometry checks


def rod_pitch_deg(state, name):
    return math.degrees(pitch_of_axis(state.object(name).quaternion))


# --- reset and state ------------------------------------------------------------------------

def test_reset_is_deterministic_per_seed(world):
    a = world.reset('rod_in_box', 5)
    b = world.reset('rod_in_box', 5)
    c = world.reset('rod_in_box', 6)
    for name in ('rod_0', 'rod_1'):
        np.testing.assert_array_equal(a.object(name).position, b.object(name).position)
        np.testing.assert_array_equal(a.object(name).quaternion, b.object(name).quaternion)
    assert np.linalg.norm(a.object('rod_0').position - c.object('rod_0').position) > 1e-3
    np.testing.assert_array_equal(a.ee_position, b.ee_position)


def test_reset_state_is_a_sensible_start(world):
    s = world.reset('rod_in_box', 7)
    assert s.names() == ['rod_0', 'rod_1', 'box']
    start = world.task.start
    for rod in s.rods():
        assert start['rod_x'][0] - 1e-3 <= rod.position[0] <= start['rod_x'][1] + 1e-3
        assert start['rod_y'][0] - 1e-3 <= rod.position[1] <= start['rod_y'][1] + 1e-3
        assert abs(rod.position[2] - rod.size[2] / 2) < 1e-3      # lying on the table
        assert rod_pitch_deg(s, rod.name) < 1.0
        assert not rod.held
    np.testing.assert_allclose(s.ee_position, start['ee_position'], atol=2e-3)
    assert abs(abs(s.ee_quaternion[1]) - 1.0) < 1e-3        # pointing down, yaw 0
    assert abs(s.gripper_width - 0.08) < 1e-3
    assert held_object(s) is None


def test_unknown_task_is_a_clear_value_error(world):
    with pytest.raises(ValueError, match="unknown task 'rod_in_bag'"):
        world.reset('rod_in_bag', 0)


def test_joint_state_uses_panda_names_and_convention(world):
    world.reset('rod_in_box', 1)
    names, q, dq = world.joint_state()
    assert names == [f'panda_joint{i}' for i in range(1, 8)] + ['panda_finger_joint1', 'panda_finger_joint2']
    assert q.shape == dq.shape == (9,)
    # real Panda convention: joint 6 sits near +pi/2 with the hand pointing down
    assert 1.0 < q[5] < 2.5
    np.testing.assert_allclose(q[7:], 0.04, atol=1e-3)


# --- cameras --------------------------------------------------------------------------------

def test_overhead_camera_model_projects_rods_onto_their_pixels(world):
    s = world.reset('rod_in_box', 3)
    rgb, depth = world.render('overhead_camera')
    cam = world.camera_model('overhead_camera')
    assert rgb.shape == (480, 640, 3) and rgb.dtype == np.uint8
    assert depth.shape == (480, 640) and depth.dtype == np.float32
    for name, channel in (('rod_0', 0), ('rod_1', 2)):   # red, blue
        top = s.object(name).position + np.array([0, 0, s.object(name).size[2] / 2])
        pc = cam.rotation.T @ (top - cam.position)
        u, v = cam.fx * pc[0] / pc[2] + cam.cx, cam.fy * pc[1] / pc[2] + cam.cy
        px = rgb[int(round(v)), int(round(u))].astype(int)
        assert px[channel] > 120 and px[channel] > px[1] + 60, (name, px)
        assert abs(depth[int(round(v)), int(round(u))] - pc[2]) < 0.003


def test_hand_camera_moves_with_the_hand(world):
    world.reset('rod_in_box', 3)
    before = world.camera_model('hand_camera')
    s = world.true_state()
    # looks along the grasp frame's approach axis (straight down at home)
    np.testing.assert_allclose(before.rotation[:, 2], [0, 0, -1], atol=1e-3)
    assert before.position[2] > s.ee_position[2]
    call = pick_calls(s, 'rod_0')[0]
    world.execute(call)
    after = world.camera_model('hand_camera')
    s2 = world.true_state()
    np.testing.assert_allclose(after.position[:2], s2.ee_position[:2], atol=2e-3)
    assert np.linalg.norm(after.position - before.position) > 0.1
    rgb, depth = world.render('hand_camera')
    # the held rod lies across the view just below the camera: the centre pixel sees its top
    rod = s2.object('rod_0')
    assert rgb.shape == (480, 640, 3)
    assert abs(depth[240, 320] - (after.position[2] - rod.position[2] - rod.size[2] / 2)) < 0.004


def test_unknown_camera(world):
    with pytest.raises(ValueError, match='unknown camera'):
        world.render('side_camera')


# --- bad input: no motion, a message naming the problem ---------------------------------------

@pytest.mark.parametrize('skill,target,params,expect', [
    ('grasp', 'rod_0', [0.5, 0.1, 0.01, 0.0], 'unknown skill'),
    ('pick', 'rod_9', [0.5, 0.1, 0.01, 0.0], 'unknown target'),
    ('pick', 'rod_0', [0.5, 0.1, 0.01], 'takes 4 params'),
    ('pick', 'rod_0', [0.5, float('nan'), 0.01, 0.0], 'NaN or infinite values: y'),
    ('pick', 'rod_0', [0.5, 0.1, float('inf'), 0.0], 'NaN or infinite values: z'),
    ('pick', 'rod_0', [1.5, 0.1, 0.01, 0.0], 'x=1.500 is outside the workspace'),
    ('pick', 'box', [0.5, -0.27, 0.05, 0.0], 'cannot act on'),
    ('lift_and_drop', 'box', [0.5, -0.27, 0.16, 0.0], 'needs a rod between the fingers'),
    ('pick', 'rod_0', [0.30, -0.40, 0.01, 0.0], 'not on rod_0'),
])
def test_bad_calls_fail_without_motion(world, skill, target, params, expect):
    s = world.reset('rod_in_box', 2)
    t0 = world.sim_time
    r = world.execute(SkillCall(skill, target, params))
    assert not r.success and not r.canceled
    assert expect in r.message, r.message
    assert world.sim_time == t0 and r.duration_s == 0.0
    np.testing.assert_array_equal(world.true_state().ee_position, s.ee_position)


# --- skills and their physical effects ---------------------------------------------------------

def test_centre_pick_carries_level_and_drop_lands_in_box(world):
    s = world.reset('rod_in_box', 3)
    phases = []
    r = world.execute(pick_calls(s, 'rod_0')[0], feedback=lambda p, x: phases.append((p, x)))
    assert r.success, r.message
    names = list(dict.fromkeys(p for p, _ in phases))
    assert names == ['open', 'transit', 'descend', 'grasp', 'lift']
    assert all(0.0 <= x <= 1.0 for _, x in phases)
    rod = r.final_state.object('rod_0')
    assert rod.held and held_object(r.final_state).name == 'rod_0'
    assert rod.position[2] > 0.15                           # lifted to about the transit height
    assert rod_pitch_deg(r.final_state, 'rod_0') < LEVEL_DEG
    r2 = world.execute(drop_calls(r.final_state, world.task)[0])
    assert r2.success, r2.message
    assert world.task.in_container(r2.final_state, 'rod_0')
    assert not r2.final_state.object('rod_0').held
    assert rod_pitch_deg(r2.final_state, 'rod_0') < LEVEL_DEG   # lies flat on the box floor
    assert abs(r2.final_state.gripper_width - 0.035) < 2e-3


def test_settle_runs_the_world_on_until_the_dropped_rod_is_at_rest(world):
    s = world.reset('rod_in_box', 3)
    r = world.execute(pick_calls(s, 'rod_0')[0])
    assert r.success, r.message
    dropped = world.execute(drop_calls(r.final_state, world.task)[0])
    assert dropped.success, dropped.message
    # the skill ended with the arm at rest; the rod, just dropped, need not be (a rod dropped from
    # 0.3 m is still in its impact), and at rest it stops at once (two windows)
    rested = world.settle(3.0, still_speed=0.01)
    ran = rested.sim_time - dropped.final_state.sim_time
    assert 0.1 <= ran < 3.0, f'settled after {ran:.2f} s'
    assert np.linalg.norm(rested.ee_position - dropped.final_state.ee_position) < 0.002, 'the arm held still'
    # without a speed it runs the whole duration; at rest, the rod stays put
    later = world.settle(0.2)
    assert later.sim_time - rested.sim_time == pytest.approx(0.2, abs=2 * world.model.opt.timestep)
    moved = np.linalg.norm(later.object('rod_0').position - rested.object('rod_0').position)
    assert moved < 0.002, f'the rod moved {moved * 1000:.1f} mm after it came to rest'
    assert world.task.in_container(rested, 'rod_0')


def test_the_slip_disturbance_loses_the_first_drop_of_a_scene_and_only_that_one(world):
    """Emulation only, to evaluate closed loop: with first_drop_slips, the first lift_and_drop after
    a reset opens the fingers a quarter of the way through its transit. The arm says the rod was lost and the rod
    lies outside the box; later drops of that scene are not disturbed; `none` turns it off."""
    from panda_emulation.emulator import check_disturbance
    with pytest.raises(ValueError, match='unknown disturbance'):
        check_disturbance('earthquake')
    world.disturbance = 'first_drop_slips'
    try:
        s = world.reset('rod_in_box', 3)
        r = world.execute(pick_calls(s, 'rod_0')[0])
        assert r.success, r.message
        lost = world.execute(drop_calls(r.final_state, world.task)[0])
        assert not lost.success and 'lost from the fingers during transit' in lost.message, lost.message
        assert not world.task.in_container(lost.final_state, 'rod_0') and held_object(lost.final_state) is None
        assert not world._slip_pending       # spent: the scene's next drop goes as commanded
    finally:
        world.disturbance = 'none'
    s = world.reset('rod_in_box', 3)
    assert not world._slip_pending
    r = world.execute(pick_calls(s, 'rod_0')[0])
    r2 = world.execute(drop_calls(r.final_state, world.task)[0])
    assert r2.success and world.task.in_container(r2.final_state, 'rod_0'), r2.message


def test_end_grasp_pivots_in_the_fingers(world):
    s = world.reset('rod_in_box', 3)
    r = world.execute(pick_calls(s, 'rod_0')[1])           # offset +(L/2 - 0.01) along the rod
    assert r.success, r.message
    assert r.final_state.object('rod_0').held
    assert rod_pitch_deg(r.final_state, 'rod_0') > PIVOT_DEG


def test_cancel_stops_the_arm_and_holds(world):
    s = world.reset('rod_in_box', 4)
    polls = {'n': 0}

    def cancel_soon():
        polls['n'] += 1
        return polls['n'] > 60          # polled every 5 control steps: about 0.6 s into the transit

    r = world.execute(pick_calls(s, 'rod_1')[0], should_cancel=cancel_soon)
    assert r.canceled and not r.success
    assert 'canceled' in r.message and 'transit' in r.message
    assert np.linalg.norm(world.ee_velocity()) < 0.01                  # at rest after the hold
    _, _, dq = world.joint_state()
    assert np.max(np.abs(dq[:7])) < 0.02
    moved = np.linalg.norm(r.final_state.ee_position - s.ee_position)
    assert moved > 0.01                                                # it had started moving


def test_state_can_be_read_while_a_skill_runs(world):
    s = world.reset('rod_in_box', 4)
    stop = threading.Event()
    result = {}

    def run():
        result['r'] = world.execute(pick_calls(s, 'rod_1')[0], should_cancel=stop.is_set)

    t = threading.Thread(target=run)
    t.start()
    stamps = []
    # canceled once the readers have seen the simulation advance, not after a wall-clock while:
    # on an idle machine the emulator, faster than real time, finished the pick (6.6 s simulated)
    # inside the 0.3 s this test used to read for (a clean-clone CI run)
    deadline = time.monotonic() + 30.0
    while t.is_alive() and time.monotonic() < deadline and not (len(stamps) >= 5 and stamps[-1] - stamps[0] >= 0.05):
        stamps.append(world.true_state().sim_time)   # simulated seconds (stamp is the ROS time)
        time.sleep(0.002)
    stop.set()
    t.join(timeout=30)
    assert result['r'].canceled
    assert len(stamps) >= 5 and stamps == sorted(stamps)
    assert stamps[-1] > stamps[0]                   # the readers saw the simulation advance


def test_renderers_are_built_without_holding_the_physics_lock():
    """Building a renderer takes hundreds of milliseconds; done under the physics lock it stalled
    the state publisher for a third of a second after each task switch (a CI failure)."""
    world = EmulatedWorld('rod_in_box', camera_width=64, camera_height=48)
    built = []
    make = world.cameras._make_renderer

    def watched(model):
        built.append(world._lock.locked())
        return make(model)
    world.cameras._make_renderer = watched
    try:
        world.capture()
        world.reset('rod_in_drawer', 1)
        world.capture()
        world.reset('rod_in_box', 1)
        world.capture()                      # back to the first scene: its renderers are kept
        assert built == [False] * 4, built   # two cameras, two scenes, each built once, unlocked
        state, frames = world.capture()
        assert state.object('box') is not None and frames['overhead_camera'][0].shape == (48, 64, 3)
    finally:
        world.close_renderers()


@pytest.mark.slow
def test_open_drawer_opens_only_when_the_handle_is_caught():
    world = EmulatedWorld('rod_in_drawer')
    s = world.reset('rod_in_drawer', 2)
    before = s.object('drawer').joint_position
    call = drawer_calls(s, world.task)[0]
    r = world.execute(call)
    assert r.success, r.message
    assert r.final_state.object('drawer').joint_position - before > 0.1
    assert r.final_state.gripper_width > 0.075         # released and opened again
    # the same pull 12 cm beside the handle's end: the fingers close on air, the drawer stays
    s = world.reset('rod_in_drawer', 2)
    miss = SkillCall('open_drawer', 'drawer', [call.params[0] + 0.12, *call.params[1:]])
    r = world.execute(miss)
    assert r.success
    assert abs(r.final_state.object('drawer').joint_position - before) < 0.005


def test_real_time_factor_paces_the_simulation(world):
    """At r x real time all through a skill: never ahead (the pacing sleeps), never far behind (it
    sleeps only while ahead). At 2.5x the pacing must hold the arm back: a pick (6.6 simulated s)
    runs free in 0.65 s on the 2-core machine, 2 s ahead of the pace at its end. Measured: 0.04 s
    behind at worst with two busy loops beside; a fixed sleep per step instead (blind to the
    compute time) ends 1 s behind, 1.8 s with the busy loops."""
    rtf = 2.5
    s = world.reset('rod_in_box', 3)
    seen: list[tuple[float, float]] = []    # (wall s, simulated s) since the start, at each feedback

    def feedback(phase: str, progress: float) -> None:
        seen.append((time.perf_counter() - t0, world.sim_time - sim0))

    world.real_time_factor = rtf
    try:
        sim0, t0 = world.sim_time, time.perf_counter()
        r = world.execute(pick_calls(s, 'rod_0')[0], feedback=feedback)
        wall = time.perf_counter() - t0
    finally:
        world.real_time_factor = 0.0
    assert r.success, r.message
    paced = r.duration_s / rtf
    assert 0.9 * paced <= wall <= paced + 0.5, f'{wall:.2f} s of wall time for {paced:.2f} s at {rtf}x'
    ahead = max(sim / rtf - w for w, sim in seen)     # 5 steps (0.004 s at 2.5x) between sleeps
    behind = max(w - sim / rtf for w, sim in seen)
    assert len(seen) > 50 and ahead < 0.05 and behind < 0.5, f'{ahead:.3f} s ahead, {behind:.3f} s behind at worst'


# --- honest results: a skill whose rod is not where it should be says so -----------------------

def test_pick_that_closes_on_nothing_says_so(world):
    s = world.reset('rod_in_box', 3)
    centre = pick_calls(s, 'rod_0')[0]
    above = SkillCall('pick', 'rod_0', [*centre.params[:2], 0.07, centre.params[3]])   # pads 4 cm over the rod
    r = world.execute(above)
    assert not r.success and not r.canceled and r.outcome == 'missed'
    assert 'closed on nothing' in r.message and 'rod_0' in r.message, r.message
    assert r.duration_s > 1.0                                 # every phase ran: the arm is back up
    assert r.final_state.ee_position[2] > world.task.transit_height - 0.01
    assert not r.final_state.object('rod_0').held
    assert r.final_state.gripper_width < 0.005                 # closed on air
    from mde_core.world import Transition
    t = Transition(s, above, r.final_state, skill_succeeded=r.success)
    assert not t.skill_succeeded


def test_rod_knocked_out_of_the_fingers_during_the_transit_is_reported_lost(world):
    s = world.reset('rod_in_box', 3)
    r = world.execute(pick_calls(s, 'rod_0')[0])
    assert r.success and r.outcome == ''
    drop = drop_calls(r.final_state, world.task)[0]
    body = world.model.body('rod_0').id
    knocked = {'steps': 0}

    def knock(phase, _progress):
        # a disturbance from outside (as if the rod hit something): 150 N down on the rod for
        # 0.1 s of the transit, far above what 2 x 20 N of grip with friction 1 holds
        if phase == 'transit' and knocked['steps'] < 10:
            world.data.xfrc_applied[body, 2] = -150.0
            knocked['steps'] += 1
        else:
            world.data.xfrc_applied[body, :] = 0.0
    try:
        r2 = world.execute(drop, feedback=knock)
    finally:
        world.data.xfrc_applied[body, :] = 0.0
    assert knocked['steps'] == 10
    assert not r2.success and r2.outcome == 'lost', r2.message
    assert 'rod_0 was lost from the fingers during transit' in r2.message
    assert not world.task.in_container(r2.final_state, 'rod_0')


def test_hand_footprint_of_the_task_files_covers_the_arm_model():
    """The start distribution keeps the hand's footprint (task file) clear of the container: it
    must cover the hand and the open fingers of the arm model, seen from above."""
    import mujoco
    from mde_core.tasks import load_task
    w = EmulatedWorld('rod_in_box', camera_width=64, camera_height=48)
    w.reset('rod_in_box', 0)
    m, d = w.model, w.data
    site = m.site('grasp').id
    R, p = d.site_xmat[site].reshape(3, 3), d.site_xpos[site]
    lo, hi = np.full(3, np.inf), np.full(3, -np.inf)
    for body in ('panda_hand', 'panda_leftfinger', 'panda_rightfinger'):
        b = m.body(body).id
        for g in np.flatnonzero((m.geom_bodyid == b) & (m.geom_contype > 0)):
            gx, gp = d.geom_xmat[g].reshape(3, 3), d.geom_xpos[g]
            if m.geom_type[g] == mujoco.mjtGeom.mjGEOM_MESH:
                mid = m.geom_dataid[g]
                local = m.mesh_vert[m.mesh_vertadr[mid]:m.mesh_vertadr[mid] + m.mesh_vertnum[mid]]
            else:
                local = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * m.geom_size[g]
            pts = (R.T @ ((gx @ local.T).T + gp - p).T).T      # in the grasp frame: x along the rod, y across
            lo, hi = np.minimum(lo, pts.min(0)), np.maximum(hi, pts.max(0))
    for name in ('rod_in_box', 'rod_in_drawer'):
        along, across = load_task(name).start['hand_footprint']
        assert along >= hi[0] - lo[0] and across >= hi[1] - lo[1]
        assert along - (hi[0] - lo[0]) < 0.005 and across - (hi[1] - lo[1]) < 0.005   # and not much more


def test_state_and_joints_are_one_instant(world):
    """true_state() and joint_state() in one hold of the lock: the same as reading each at rest."""
    world.reset('rod_in_box', 4)
    state, (names, pos, vel) = world.state_and_joints()
    n2, p2, _ = world.joint_state()
    assert names == n2 and np.allclose(pos, p2, atol=1e-6)
    assert np.allclose(state.ee_position, world.true_state().ee_position, atol=1e-6)


def test_the_ik_step_is_the_damped_least_squares_step_with_the_exact_null_space_projector(world):
    """The one-SVD form of the IK step gives what its definition says (the damped step
    J^T (J J^T + lambda^2 I)^-1 e plus the posture pull through I - pinv(J) J), to rounding, at
    configurations across the arm's range and next to a singularity (the wrist straight)."""
    import mujoco

    from panda_emulation import controllers
    kin = world._scene.kin
    rest = world._scene.q_home
    rng = np.random.default_rng(3)
    configs = [rest + rng.uniform(-0.6, 0.6, 7) for _ in range(40)]
    straight = rest.copy()
    straight[5] = 0.0   # joint 6 at zero: the wrist near its singularity
    configs.append(straight)
    for q in configs:
        q = np.clip(q, kin.lo + 0.01, kin.hi - 0.01)
        target_p, target_q = kin.fk(q + rng.normal(0, 0.01, 7))
        q_new, _, _ = kin.ik_step(q, target_p, target_q, q_rest=rest, damping=0.03, null_gain=0.05, max_step=10.0)
        p, qc = kin.fk(q)
        e = np.concatenate([target_p - p, controllers.quat_error(target_q, qc)])
        jp, jr = np.zeros((3, kin.m.nv)), np.zeros((3, kin.m.nv))
        mujoco.mj_jacSite(kin.m, kin.d, jp, jr, kin.site)
        J = np.vstack([jp[:, kin.dadr], jr[:, kin.dadr]])
        dq = J.T @ np.linalg.solve(J @ J.T + 0.03 ** 2 * np.eye(6), e)
        dq += (np.eye(7) - np.linalg.pinv(J, rcond=1e-4) @ J) @ (0.05 * (rest - q))
        expected = np.clip(q + dq, kin.lo + 1e-3, kin.hi - 1e-3)
        assert np.abs(q_new - expected).max() < 1e-10, q


def test_the_control_steps_fast_paths_give_the_plain_forms_numbers_bit_for_bit():
    """The IK's SVD without numpy's wrapper, the slerp with its ends' terms worked out once and the
    wrapper-free norm are the same arithmetic: equal bit for bit, so the emulated world (and every
    evaluation seed's outcome) does not move with them."""
    from panda_emulation import controllers
    rng = np.random.default_rng(11)
    mats = [rng.normal(size=(6, 7)) for _ in range(30)]
    rank5 = rng.normal(size=(6, 7))
    rank5[5] = rank5[4]
    mats.append(rank5)
    for a in mats:
        for x, y in zip(controllers._svd(a), np.linalg.svd(a, full_matrices=False)):
            assert np.array_equal(x, y)
    for _ in range(30):
        v = rng.normal(size=rng.integers(3, 7))
        assert controllers._norm(v) == float(np.linalg.norm(v))
    pairs = [(rng.normal(size=4), rng.normal(size=4)) for _ in range(20)]
    q = np.array([0.0, 1.0, 0.0, 0.0])
    pairs += [(q, q + 1e-4), (q, -q - 1e-4)]       # the near-linear branch, and the short way round
    for q0, q1 in pairs:
        q0, q1 = q0 / np.linalg.norm(q0), q1 / np.linalg.norm(q1)
        traj = controllers.CartesianTrajectory(rng.normal(size=3), q0, rng.normal(size=3), q1, 1.3)
        for t in np.linspace(0.0, 1.5, 16):
            s = controllers.min_jerk(t / 1.3)
            p, qt = traj.at(t)
            assert np.array_equal(qt, slerp(q0, q1, s))
            assert np.array_equal(p, traj.p0 + s * (traj.p1 - traj.p0))
