"""The arm's frames for /tf (panda_bridge/arm_frames.py): the same poses as the emulator's MuJoCo
bodies, the chain's end on the grasp frame, the real Panda's link convention (Franka's DH table),
the real backend's joint states through the same call, and bad input refused. Plain Python, no ROS."""
import math

import mujoco
import numpy as np
import pytest
from mde_core.geometry import quat_to_matrix
from panda_bridge.arm_frames import ARM_FRAMES, TCP_FRAME, WORLD, ArmFrames
from panda_bridge.backends import FrankaInterfaceBackend
from panda_emulation.arm import ARM_JOINTS, FINGER_JOINTS, JOINT_OFFSETS
from panda_emulation.emulator import EmulatedWorld

NAMES = ARM_JOINTS + FINGER_JOINTS
READY = np.array([0.0, -math.pi / 4, 0.0, -3 * math.pi / 4, 0.0, math.pi / 2, math.pi / 4])   # real convention
BODY_FRAMES = [f for f, (_, body) in ARM_FRAMES.items() if f == body]   # frames that are a body's own
POS_TOL = 1e-6      # m: the same MuJoCo kinematics on the same tree, only the model's meshes left out
QUAT_TOL = 1e-6


@pytest.fixture(scope='module')
def world():
    return EmulatedWorld('rod_in_box')


@pytest.fixture(scope='module')
def frames():
    return ArmFrames()


def joint_limits(model):
    return np.array([model.jnt_range[model.joint(j).id] for j in ARM_JOINTS])


def configurations(model, n=4, seed=7):
    """The ready pose and random ones inside the joint limits, with the fingers anywhere in their travel
    (real convention)."""
    lim = joint_limits(model) + JOINT_OFFSETS[:, None]
    rng = np.random.default_rng(seed)
    out = [np.concatenate([READY, [0.04, 0.04]])]
    for _ in range(n):
        out.append(np.concatenate([rng.uniform(lim[:, 0] + 0.05, lim[:, 1] - 0.05), rng.uniform(0.0, 0.04, 2)]))
    return out


def emulator_bodies(world, q_real):
    """The emulator's own model and kinematics at q_real, on a copy of its data (the world stays as it was)."""
    m = world.model
    d = mujoco.MjData(m)
    d.qpos[:] = world.data.qpos
    for j, v in zip(ARM_JOINTS, q_real[:7] - JOINT_OFFSETS):
        d.qpos[m.joint(j).qposadr[0]] = v
    for j, v in zip(FINGER_JOINTS, q_real[7:]):
        d.qpos[m.joint(j).qposadr[0]] = v
    mujoco.mj_kinematics(m, d)
    return m, d


def same_rotation(a, b, tol):
    return min(np.abs(a - b).max(), np.abs(a + b).max()) < tol


def compose(transforms, frame):
    """Walk the parent-relative transforms from `frame` up to world; returns its world pose and the chain."""
    by_child = {c: (p, pos, q) for p, c, pos, q in zip(transforms.parents, transforms.children,
                                                      transforms.positions, transforms.quaternions)}
    chain, pos, rot = [frame], np.zeros(3), np.eye(3)
    while frame != WORLD:
        parent, p, q = by_child[frame]
        r = quat_to_matrix(q)
        pos, rot = r @ pos + p, r @ rot
        frame = parent
        chain.append(frame)
        assert len(chain) < 20, f'a loop in the frame tree: {chain}'
    return pos, rot, chain


def test_frames_equal_the_emulators_bodies_and_grasp_site(world, frames):
    m = world.model
    site = m.site('grasp').id
    for q in configurations(m):
        _, d = emulator_bodies(world, q)
        pos, quat = frames.world_poses(NAMES, q)
        row = {f: i for i, f in enumerate(frames.children)}
        for f in BODY_FRAMES:
            b = m.body(f).id
            assert np.abs(pos[row[f]] - d.xpos[b]).max() < POS_TOL, (f, q)
            assert same_rotation(quat[row[f]], d.xquat[b], QUAT_TOL), (f, q)
        # the flange sits where the hand is (the hand only turns about the flange's z)
        assert np.abs(pos[row['panda_link8']] - d.xpos[m.body('panda_hand').id]).max() < POS_TOL
        assert same_rotation(quat[row['panda_link8']], d.xquat[m.body('panda_link7').id], QUAT_TOL)
        # the chain's end is the grasp site
        assert np.abs(pos[row[TCP_FRAME]] - d.site_xpos[site]).max() < POS_TOL
        assert np.abs(quat_to_matrix(quat[row[TCP_FRAME]]) - d.site_xmat[site].reshape(3, 3)).max() < QUAT_TOL


def test_the_chain_from_the_live_joint_states_ends_on_the_reported_grasp_frame(world, frames):
    for seed in (1, 2):
        world.reset('rod_in_box', seed)
        names, q, _ = world.joint_state()
        state = world.true_state()    # the arm holds still after a reset: the same instant as the joints
        t = frames.transforms(names, q)
        pos, rot, chain = compose(t, TCP_FRAME)
        assert chain == [TCP_FRAME, 'panda_hand', 'panda_link8', 'panda_link7', 'panda_link6', 'panda_link5',
                         'panda_link4', 'panda_link3', 'panda_link2', 'panda_link1', 'panda_link0', WORLD]
        # the reported grasp frame (WorldState.ee_pose, /tf's panda_grasp) comes from the same site;
        # the arm's servos still creep by micrometres between the two reads
        assert np.abs(pos - state.ee_position).max() < 1e-4, (pos, state.ee_position)
        assert np.abs(rot - quat_to_matrix(state.ee_quaternion)).max() < 1e-3


def test_every_frame_has_its_parent_and_the_tree_reaches_world(frames):
    t = frames.transforms(NAMES, configurations(frames.model)[1])
    assert set(t.children) == set(ARM_FRAMES)
    for child in t.children:
        _, _, chain = compose(t, child)
        assert chain[-1] == WORLD and chain[-2] == 'panda_link0'
    assert np.all(t.quaternions[:, 0] >= 0) and np.allclose(np.linalg.norm(t.quaternions, axis=1), 1.0, atol=1e-9)
    # fixed parts are fixed: the flange 0.107 m along link7's z, the TCP 0.1034 m along the hand's
    row = {f: i for i, f in enumerate(t.children)}
    assert np.allclose(t.positions[row['panda_link8']], [0, 0, 0.107], atol=1e-12)
    assert np.allclose(t.positions[row[TCP_FRAME]], [0, 0, 0.1034], atol=1e-12)


def dh_frames(q):
    """Franka's published (modified, Craig) DH parameters of the Panda: link1..7, flange, hand.
    Independent of the MuJoCo model."""
    a = [0.0, 0.0, 0.0, 0.0825, -0.0825, 0.0, 0.088]
    d = [0.333, 0.0, 0.316, 0.0, 0.384, 0.0, 0.0]
    alpha = [0.0, -math.pi / 2, math.pi / 2, math.pi / 2, -math.pi / 2, math.pi / 2, math.pi / 2]

    def link(al, ai, th, di):
        ca, sa, ct, st = math.cos(al), math.sin(al), math.cos(th), math.sin(th)
        return np.array([[ct, -st, 0, ai], [st * ca, ct * ca, -sa, -di * sa], [st * sa, ct * sa, ca, di * ca], [0, 0, 0, 1]])
    out, t = {}, np.eye(4)
    for i in range(7):
        t = t @ link(alpha[i], a[i], q[i], d[i])
        out[f'panda_link{i + 1}'] = t
    out['panda_link8'] = t @ link(0.0, 0.0, 0.0, 0.107)
    out['panda_hand'] = out['panda_link8'] @ link(0.0, 0.0, -math.pi / 4, 0.0)
    return out


def test_links_follow_the_real_pandas_convention(frames):
    """A URDF of the real Panda (franka_description) lines up with these frames: positions within
    0.5 mm and rotations within 3 mrad; the kitchen model's bodies round pi/2 to 1.57, which moves
    the hand about 0.2 mm."""
    for q in configurations(frames.model, n=5, seed=3):
        pos, quat = frames.world_poses(NAMES, q)
        row = {f: i for i, f in enumerate(frames.children)}
        for f, t in dh_frames(q[:7]).items():
            assert np.abs(pos[row[f]] - t[:3, 3]).max() < 5e-4, (f, pos[row[f]], t[:3, 3])
            r = quat_to_matrix(quat[row[f]]).T @ t[:3, :3]
            angle = math.acos(max(-1.0, min(1.0, (np.trace(r) - 1) / 2)))
            assert angle < 3e-3, (f, angle)


class JointsOnlyArm:
    """The real arm's joint read-out as frankapy gives it (no motion needed here)."""

    def get_joints(self):
        return READY.copy()

    def get_joint_velocities(self):
        return np.zeros(7)

    def get_gripper_width(self):
        return 0.06


def test_the_real_backends_joint_states_go_through_the_same_kinematics(frames):
    backend = FrankaInterfaceBackend('rod_in_box', arm=JointsOnlyArm())
    names, q, _ = backend.joint_state()
    pos, rot, _ = compose(frames.transforms(names, q), TCP_FRAME)
    # the real ready pose: the grasp frame at (0.307, 0, 0.487), pointing down, closing along world y
    assert np.abs(pos - [0.307, 0.0, 0.487]).max() < 2e-3, pos
    assert rot[2, 2] < -0.999 and abs(rot[1, 1]) > 0.999
    world_pos, _ = frames.world_poses(names, q)
    row = {f: i for i, f in enumerate(frames.children)}
    # fingers at half the width each, along the hand's y
    assert np.linalg.norm(world_pos[row['panda_leftfinger']] - world_pos[row['panda_rightfinger']]) == pytest.approx(0.06, abs=1e-9)


@pytest.mark.parametrize('names, q, expect', [
    (ARM_JOINTS[:6], [0.0] * 6, 'lack'),
    (NAMES, [0.0] * 8, 'finite joint positions'),
    (NAMES, [0.0] * 6 + [float('nan'), 0.0, 0.0], 'finite joint positions'),
])
def test_bad_joint_states_are_refused_clearly(frames, names, q, expect):
    with pytest.raises(ValueError, match=expect):
        frames.transforms(names, q)
    frames.transforms(NAMES, np.concatenate([READY, [0.04, 0.04]]))   # and it still works after


def test_arm_joints_without_fingers_still_give_the_links(frames):
    t = frames.transforms(ARM_JOINTS, READY)
    pos, _, _ = compose(t, TCP_FRAME)
    assert np.abs(pos - [0.307, 0.0, 0.487]).max() < 2e-3
