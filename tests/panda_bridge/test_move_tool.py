"""The bridge's tool moves (ArmBackend.move_tool, the ~/move_tool action's body): the grasp frame
to a tilted pose on the emulated arm (MujocoBackend) and through frankapy's calls
(FrankaInterfaceBackend against the simulated lab's FrankaArm and control PC, as the lab runs
them); refused before anything moves while a rod is held or the hand is closed, out of reach or
outside frankapy's virtual walls; a cancel stops the arm short of the pose."""
from __future__ import annotations

import math
import os

import numpy as np
import pytest
from mde_core.geometry import quat_from_matrix, quat_to_matrix
from mde_core.skills import pick_calls

os.environ.setdefault('MUJOCO_GL', 'egl')


def tilted(position, tilt_deg: float = 20.0, roll_deg: float = 15.0):
    """A pose of the grasp frame looking down, tilted about world x, turned about its own z."""
    down = quat_to_matrix(np.array([0.0, 1.0, 0.0, 0.0]))
    a, b = math.radians(tilt_deg), math.radians(roll_deg)
    rx = np.array([[1.0, 0.0, 0.0], [0.0, math.cos(a), -math.sin(a)], [0.0, math.sin(a), math.cos(a)]])
    rz = np.array([[math.cos(b), -math.sin(b), 0.0], [math.sin(b), math.cos(b), 0.0], [0.0, 0.0, 1.0]])
    return np.asarray(position, float), quat_from_matrix(rx @ down @ rz)


def angle_deg(q1, q2) -> float:
    r = quat_to_matrix(q1).T @ quat_to_matrix(q2)
    return math.degrees(math.acos(max(-1.0, min(1.0, (np.trace(r) - 1.0) / 2.0))))


@pytest.fixture(scope='module')
def emulated():
    from panda_bridge.backends import MujocoBackend
    backend = MujocoBackend(task='rod_in_box', sensor_model='none')
    backend.reset('rod_in_box', 4)
    yield backend
    backend.close_renderers()


@pytest.fixture(scope='module')
def franka(tmp_path_factory):
    """The franka backend on the simulated lab's FrankaArm, its control PC on a socket of its own."""
    from panda_bridge.backends import FrankaInterfaceBackend
    from panda_emulation.emulator import EmulatedWorld
    from panda_lab.control_pc import SimulatedControlPC
    from panda_lab.frankapy import FrankaArm
    from panda_lab.link import LinkServer
    world = EmulatedWorld('rod_in_box', sensor_model='none', real_time_factor=0.0)
    pc = SimulatedControlPC(world)
    world.reset('rod_in_box', 4)
    address = str(tmp_path_factory.mktemp('lab') / 'lab.sock')
    server = LinkServer(pc, address)
    old = os.environ.get('MDE_LAB_ADDRESS')
    os.environ['MDE_LAB_ADDRESS'] = address
    try:
        backend = FrankaInterfaceBackend('rod_in_box', arm=FrankaArm())
        yield backend, pc
    finally:
        if old is None:
            os.environ.pop('MDE_LAB_ADDRESS', None)
        else:
            os.environ['MDE_LAB_ADDRESS'] = old
        pc.stop_skill()
        server.close()


def backends(emulated, franka):
    return {'mujoco': emulated, 'franka': franka[0]}


@pytest.mark.parametrize('kind', ['mujoco', 'franka'])
def test_the_grasp_frame_goes_to_a_tilted_pose_with_feedback(emulated, franka, kind):
    backend = backends(emulated, franka)[kind]
    pos, quat = tilted([0.45, 0.08, 0.33])
    progress: list[float] = []
    out = backend.move_tool(pos, quat, speed=0.2, feedback=progress.append)
    assert out.success and out.outcome == '', out.message
    assert np.linalg.norm(out.final_state.ee_position - pos) < 0.003
    assert angle_deg(out.final_state.ee_quaternion, quat) < 1.0
    assert progress and progress[-1] <= 1.0 and progress == sorted(progress)


@pytest.mark.parametrize('kind', ['mujoco', 'franka'])
def test_a_pose_out_of_reach_is_refused_before_the_arm_moves(emulated, franka, kind):
    backend = backends(emulated, franka)[kind]
    before = backend.state().ee_position.copy()
    for pos, says in (([1.0, 0.0, 0.5], "beyond the arm's reach"), ([0.45, 0.0, 0.02], 'above the table')):
        out = backend.move_tool(*tilted(pos))
        assert not out.success and out.outcome == 'refused' and says in out.message, out.message
    assert np.linalg.norm(backend.state().ee_position - before) < 1e-3
    bad = backend.move_tool([0.45, 0.0, 0.3], [1.0, 1.0, 0.0, 0.0])
    assert bad.outcome == 'refused' and 'unit quaternion' in bad.message


def test_frankapys_virtual_walls_refuse_a_pose_the_arm_could_reach(franka):
    backend, _ = franka
    out = backend.move_tool(*tilted([0.76, 0.0, 0.35]))
    assert out.outcome == 'refused' and 'virtual walls' in out.message, out.message


def test_a_held_rod_is_never_moved_by_a_tool_move(emulated):
    state = emulated.state()
    call = pick_calls(state, 'rod_0', n=1)[0]
    assert emulated.execute(call).success
    out = emulated.move_tool(*tilted([0.45, 0.08, 0.33]))
    assert out.outcome == 'refused' and 'open and empty' in out.message and 'holds a rod' in out.message, out.message
    emulated.reset('rod_in_box', 4)


def test_a_closed_hand_is_refused_on_the_real_arms_path(franka):
    backend, _ = franka
    backend.arm.goto_gripper(0.02, block=True)
    try:
        out = backend.move_tool(*tilted([0.45, 0.08, 0.33]))
        assert out.outcome == 'refused' and 'open and empty' in out.message, out.message
    finally:
        backend.arm.open_gripper(block=True)


@pytest.mark.parametrize('kind', ['mujoco', 'franka'])
def test_a_cancel_stops_the_arm_short_of_the_pose(emulated, franka, kind):
    backend = backends(emulated, franka)[kind]
    start = backend.state().ee_position.copy()
    pos, quat = tilted(start + np.array([0.0, -0.25, 0.0]), tilt_deg=0.0, roll_deg=0.0)
    seen: list[float] = []
    # the control PC's arm in real time here (the franka path's progress is the wall clock's)
    world = franka[1].world
    world.real_time_factor = 1.0 if kind == 'franka' else world.real_time_factor
    try:
        out = backend.move_tool(pos, quat, speed=0.05, feedback=seen.append,
                                should_cancel=lambda: bool(seen) and seen[-1] > 0.2)
    finally:
        world.real_time_factor = 0.0
    assert out.outcome == 'canceled' and not out.success, out.message
    assert np.linalg.norm(out.final_state.ee_position - pos) > 0.05
