"""One definition of each skill's phases (mde_core.skills.PHASES), four readers: the emulated
arm's controllers, the franka-interface backend, the simulator model and the cost. Every skill is
run through all four from the same states; they must visit the same way-points."""
import numpy as np
import pytest

pytest.importorskip('mujoco')

from mde_core.geometry import gripper_down_quat, quat_to_matrix
from mde_models.models import make_model
from mde_models.models import simulator as simmod
from panda_bridge.backends import FrankaInterfaceBackend, SimpleRigidTransform
from test_backends import FakeFrankaArm, perceived_state

from mde_core import skills as S
from panda_emulation import emulator as emu


@pytest.fixture(scope='module')
def runs():
    """Every skill executed on the emulated arm with its move targets recorded (a spy on the
    controller's straight-line move: the real move still runs)."""
    world = emu.EmulatedWorld('rod_in_box')
    recorded = []
    original = emu._Run.move

    def spy(self, phase, pos, yaw, speed, **kw):
        recorded[-1].append((phase, np.asarray(pos, float).copy()))
        return original(self, phase, pos, yaw, speed, **kw)

    emu._Run.move = spy
    out = []
    try:
        def run(state, call):
            recorded.append([])
            r = world.execute(call)
            assert r.success, r.message
            out.append((world.task, state, call, recorded[-1]))
            return r.final_state
        box = world.reset('rod_in_box', 0)
        held = run(box, S.pick_calls(box, 'rod_0')[0])
        run(held, S.drop_calls(held, world.task)[0])
        drawer = world.reset('rod_in_drawer', 0)
        run(drawer, S.drawer_calls(drawer, world.task)[0])
    finally:
        emu._Run.move = original
    return out


def _nominal(task, state, call):
    """The cost's way-points after the start, with the phase of each (the definition itself)."""
    names = [st.name for st in S.steps(call, state.ee_position, task) if st.phase.action == 'move']
    return list(zip(names, S.nominal_ee_path(state, call, task)[1:]))


def _without_unneeded_rise(task, state, call, points):
    """An executor skips the rise when the hand starts at the transit height (the corner of the
    cost's path is then on the start's vertical, within RISE_SLACK)."""
    rise = S.PHASES[call.skill][[ph.action for ph in S.PHASES[call.skill]].index('move')].rise
    return points[1:] if rise and state.ee_position[2] >= task.transit_height - S.RISE_SLACK else points


def test_every_skill_was_run(runs):
    assert sorted({c.skill for _, _, c, _ in runs}) == sorted(S.SKILLS)


def test_the_emulated_arm_drives_the_nominal_way_points(runs):
    for task, state, call, moves in runs:
        expect = _without_unneeded_rise(task, state, call, _nominal(task, state, call))
        assert [p for p, _ in moves] == [p for p, _ in expect], call
        for (_, got), (_, want) in zip(moves, expect):
            # a rise starts from where the hand is after the gripper's first action (sub-mm)
            np.testing.assert_allclose(got, want, atol=1e-3, err_msg=str(call))


def test_the_franka_backend_sends_the_nominal_way_points(runs):
    for task, state, call, _ in runs:
        arm = FakeFrankaArm()
        arm.pose = SimpleRigidTransform(quat_to_matrix(gripper_down_quat(state.ee_yaw)), state.ee_position.copy())
        arm.width = state.gripper_width
        r = FrankaInterfaceBackend(task.name, arm=arm).execute(call, state=state)
        assert r.success, r.message
        got = [c[1] for c in arm.calls if c[0] == 'goto_pose']
        expect = _without_unneeded_rise(task, state, call, _nominal(task, state, call))
        assert len(got) == len(expect), call
        for g, (_, want) in zip(got, expect):
            np.testing.assert_allclose(g, want, atol=1e-12, err_msg=str(call))


def test_the_simulator_visits_the_nominal_way_points_from_its_start(runs):
    """The simulator's documented shortcuts: an empty gripper starts at the transit way-point; a
    carried rod is released without the rise after it. Between them, every way-point in order."""
    model = make_model('simulator', workers=1)
    visited = []
    orig_set, orig_move = simmod._Scene.set_state, simmod._Scene.move

    def set_spy(self, state, *, ee_xyz, **kw):
        visited.append(np.asarray(ee_xyz, float).copy())
        return orig_set(self, state, ee_xyz=ee_xyz, **kw)

    def move_spy(self, xyz, yaw=None):
        visited.append(np.asarray(xyz, float).copy())
        return orig_move(self, xyz, yaw)

    simmod._Scene.set_state, simmod._Scene.move = set_spy, move_spy
    try:
        for task, state, call, _ in runs:
            visited.clear()
            p = model.predict_one(state, call, task)
            assert p.applicable, p.reason
            path = S.nominal_ee_path(state, call, task)
            names = ['start'] + [n for n, _ in _nominal(task, state, call)]
            if call.skill in S.STARTS_HOLDING:
                want, want_names = path[:-1], names[:-1]       # start .. the release pose
            else:
                first = names.index('transit', 2 if names[1] == 'transit' else 1)
                want, want_names = path[first:], names[first:]
            assert len(visited) == len(want), (call, want_names)
            for g, w in zip(visited, want):
                np.testing.assert_allclose(g, w, atol=1e-12, err_msg=str(call))
    finally:
        simmod._Scene.set_state, simmod._Scene.move = orig_set, orig_move


def test_the_batch_cost_walks_the_same_way_points(runs):
    # the batch form serves pick and lift_and_drop with one table: their paths must be alike
    for a, b in zip(S._path_table('pick'), S._path_table('lift_and_drop')):
        np.testing.assert_array_equal(a, b)
    for task, state, call, _ in runs:
        path = np.array(S.nominal_ee_path(state, call, task))
        params = np.full((1, 5), np.nan)
        params[0, :len(call.params)] = call.params
        batch = S.nominal_ee_paths(state.ee_position[None], np.array([call.skill == 'open_drawer']), params, task)[0]
        np.testing.assert_allclose(batch[:len(path)], path, atol=1e-12)
        np.testing.assert_allclose(batch[len(path):], np.repeat(path[-1:], len(batch) - len(path), 0), atol=1e-12)
        assert S.skill_costs(state.ee_position[None], np.array([call.skill == 'open_drawer']), params, task)[0] \
            == pytest.approx(S.skill_cost(state, call, task), abs=1e-12)


def test_a_phase_table_change_reaches_every_reader(monkeypatch):
    """The phases are read, not copied: a pick whose lift stops at the grasp height (a made-up
    variant) changes the cost, the franka plan and the nominal path alike."""
    from mde_core.tasks import load_task
    task = load_task('rod_in_box')
    arm = FakeFrankaArm()
    state = perceived_state(arm)
    call = S.pick_calls(state, 'rod_0')[0]
    before = S.skill_cost(state, call, task)
    phases = list(S.PHASES['pick'])
    phases[-1] = S.Phase('lift', 'move', ('x', 'y', 'z'), speed='lift')
    monkeypatch.setitem(S.PHASES, 'pick', tuple(phases))
    after = S.skill_cost(state, call, task)
    assert after == pytest.approx(before - (task.transit_height - call.params[2]), abs=1e-9)
    r = FrankaInterfaceBackend('rod_in_box', arm=arm).execute(call, state=state)
    assert r.success, r.message
    np.testing.assert_allclose([c[1] for c in arm.calls if c[0] == 'goto_pose'][-1], call.params[:3], atol=1e-12)
