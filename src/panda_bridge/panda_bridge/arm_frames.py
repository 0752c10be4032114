"""The Panda's link frames from its joint positions: forward kinematics for /tf.

Plain Python, no ROS. One implementation for both backends: MuJoCo's forward kinematics
(`mj_kinematics`) on the Panda that panda_emulation.arm builds, alone (no scene), with the joint
positions set as /joint_states reports them (the real Panda's convention; JOINT_OFFSETS are taken
off here).
The emulated arm and the real one (franka-interface) publish the same joint names, so the same
call gives their frames.

The model's bodies already sit in the real Panda's link frames (panda_link0..7 as in
franka_description; checked against Franka's DH table in tests/panda_bridge/test_arm_frames.py,
within the kitchen model's rounding of pi/2 to 1.57). Frames that are not bodies are a body plus
a fixed offset: `panda_link8` (the flange, FLANGE_Z along link7's z) and `panda_hand_tcp` (the
`grasp` site: the grasp frame between the fingertips).
"""
from __future__ import annotations

import xml.etree.ElementTree as ET
from collections.abc import Sequence
from dataclasses import dataclass

import mujoco
import numpy as np
from panda_emulation.arm import ARM_JOINTS, FINGER_JOINTS, FLANGE_Z, GRASP_SITE, JOINT_OFFSETS, panda_parts

WORLD = 'world'

# ROS frame -> (its parent frame, the MuJoCo body it rides on). The one table of names: a frame
# whose body is not its own name is that body plus a fixed offset (FIXED_OFFSETS).
ARM_FRAMES: dict[str, tuple[str, str]] = {
    'panda_link0': (WORLD, 'panda_link0'),
    **{f'panda_link{i}': (f'panda_link{i - 1}', f'panda_link{i}') for i in range(1, 8)},
    'panda_link8': ('panda_link7', 'panda_link7'),
    'panda_hand': ('panda_link8', 'panda_hand'),
    'panda_leftfinger': ('panda_hand', 'panda_leftfinger'),
    'panda_rightfinger': ('panda_hand', 'panda_rightfinger'),
    'panda_hand_tcp': ('panda_hand', 'panda_hand'),
}
TCP_FRAME = 'panda_hand_tcp'


@dataclass
class ArmTransforms:
    """Parent-relative transforms, one row per frame (the order of `children`); quaternions w, x, y, z."""
    parents: list[str]
    children: list[str]
    positions: np.ndarray     # (N, 3)
    quaternions: np.ndarray   # (N, 4)


def kinematic_model_xml() -> str:
    """The Panda of arm.py alone, meshes left out: they cost seconds to load and move no frame
    (body frames come from the bodies' pos/quat, which stay as they are). Bodies left without
    geoms get a token mass (boundmass): masses move no frame either."""
    parts = panda_parts(grip_force=1.0, pad_friction=(1.0, 0.005, 0.0001))
    root = ET.fromstring(f'<worldbody>{parts.worldbody}</worldbody>')
    for body in root.iter('body'):
        for geom in [g for g in body if g.tag == 'geom' and g.get('mesh')]:
            body.remove(geom)
    bodies = ''.join(ET.tostring(b, encoding='unicode') for b in root)
    return (f'<mujoco model="panda_kinematics"><compiler angle="radian" autolimits="true" boundmass="0.001" boundinertia="1e-6"/>'
            f'<default>{parts.default}</default>'
            f'<worldbody>{bodies}</worldbody></mujoco>')


class ArmFrames:
    """Joint positions (names and values as on /joint_states) -> the Panda's frames.

    Not thread-safe (one scratch MjData): one caller at a time, as the bridge's state timer is.
    """

    def __init__(self, frames: Sequence[str] | None = None) -> None:
        self.model = mujoco.MjModel.from_xml_string(kinematic_model_xml())
        self.data = mujoco.MjData(self.model)
        m = self.model
        self.children = list(frames if frames is not None else ARM_FRAMES)
        unknown = [f for f in self.children if f not in ARM_FRAMES]
        if unknown:
            raise ValueError(f'unknown arm frames {unknown}: expected some of {list(ARM_FRAMES)}')
        self.parents = [ARM_FRAMES[f][0] for f in self.children]
        self._body = np.array([m.body(ARM_FRAMES[f][1]).id for f in self.children])
        # fixed offsets in the body's frame; zero / identity for a body's own frame
        self._offset_pos = np.zeros((len(self.children), 3))
        self._offset_quat = np.tile([1.0, 0.0, 0.0, 0.0], (len(self.children), 1))
        site = m.site(GRASP_SITE)
        for i, f in enumerate(self.children):
            if f == 'panda_link8':
                self._offset_pos[i] = (0.0, 0.0, FLANGE_Z)
            elif f == TCP_FRAME:
                if site.bodyid[0] != m.body('panda_hand').id:
                    raise RuntimeError(f'the {GRASP_SITE} site is not on panda_hand')
                self._offset_pos[i], self._offset_quat[i] = site.pos, site.quat
        # each frame's parent must be in the list too (its world pose is what the child is relative to)
        self._parent_row = [self.children.index(p) if p in self.children else -1 for p in self.parents]
        missing = [p for p, r in zip(self.parents, self._parent_row) if r < 0 and p != WORLD]
        if missing:
            raise ValueError(f'frames {self.children} need their parents {missing} too')
        self._arm_qadr = np.array([m.joint(j).qposadr[0] for j in ARM_JOINTS])
        self._finger_qadr = np.array([m.joint(j).qposadr[0] for j in FINGER_JOINTS])
        self._pos = np.zeros((len(self.children), 3))
        self._quat = np.zeros((len(self.children), 4))
        self._rows = [(self._pos[i], self._quat[i], self.data.xpos[b], self.data.xquat[b],
                       self._offset_pos[i], self._offset_quat[i]) for i, b in enumerate(self._body)]
        self._rel_pos = np.zeros((len(self.children), 3))
        self._rel_quat = np.zeros((len(self.children), 4))
        self._inv, self._delta = np.zeros(4), np.zeros(3)
        self._rel_rows = [(self._rel_pos[i], self._rel_quat[i], self._pos[i], self._quat[i],
                           self._pos[r] if r >= 0 else None, self._quat[r] if r >= 0 else None)
                          for i, r in enumerate(self._parent_row)]
        self._names: tuple[str, ...] | None = None
        self._arm_idx = np.zeros(7, dtype=int)
        self._finger_idx: np.ndarray | None = None

    def _index(self, names: Sequence[str]) -> None:
        names = tuple(names)
        if names == self._names:
            return
        where = {n: i for i, n in enumerate(names)}
        missing = [j for j in ARM_JOINTS if j not in where]
        if missing:
            raise ValueError(f'joint positions lack {missing}: need {ARM_JOINTS}')
        self._arm_idx = np.array([where[j] for j in ARM_JOINTS])
        # fingers are optional (an arm without the gripper's state): they then stay where they were
        self._finger_idx = np.array([where[j] for j in FINGER_JOINTS]) if all(j in where for j in FINGER_JOINTS) else None
        self._names = names

    def set_joints(self, names: Sequence[str], positions: Sequence[float] | np.ndarray) -> None:
        """Pose the model: `positions` in the real Panda's convention (as /joint_states)."""
        self._index(names)
        q = np.asarray(positions, dtype=float)
        if q.shape != (len(self._names or ()),) or not np.all(np.isfinite(q)):
            raise ValueError(f'need {len(self._names or ())} finite joint positions, got {q.tolist()}')
        self.data.qpos[self._arm_qadr] = q[self._arm_idx] - JOINT_OFFSETS
        if self._finger_idx is not None:
            self.data.qpos[self._finger_qadr] = q[self._finger_idx]
        mujoco.mj_kinematics(self.model, self.data)

    def world_poses(self, names: Sequence[str], positions: Sequence[float] | np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Each frame's position (N, 3) and quaternion (N, 4, w first) in `world` (this object's
        buffers: the next call overwrites them)."""
        self.set_joints(names, positions)
        # per-frame MuJoCo helpers on row views made once: on 13 frames they beat numpy's
        # vectorised small-array calls several times over
        for p, q, xp, xq, op, oq in self._rows:
            mujoco.mju_rotVecQuat(p, op, xq)
            p += xp
            mujoco.mju_mulQuat(q, xq, oq)
        return self._pos, self._quat

    def transforms(self, names: Sequence[str], positions: Sequence[float] | np.ndarray) -> ArmTransforms:
        """Each frame relative to its parent (the /tf tree), world-rooted at panda_link0."""
        self.world_poses(names, positions)
        inv, delta = self._inv, self._delta
        for rp, rq, p, q, pp, pq in self._rel_rows:
            if pp is None:    # a child of world
                rp[:], rq[:] = p, q
            else:
                mujoco.mju_negQuat(inv, pq)
                mujoco.mju_sub3(delta, p, pp)
                mujoco.mju_rotVecQuat(rp, delta, inv)
                mujoco.mju_mulQuat(rq, inv, q)
        rel_quat = self._rel_quat * np.where(self._rel_quat[:, :1] < 0, -1.0, 1.0)   # w >= 0: one sign per rotation
        return ArmTransforms(list(self.parents), list(self.children), self._rel_pos.copy(), rel_quat)


__all__ = ['ARM_FRAMES', 'TCP_FRAME', 'WORLD', 'ArmFrames', 'ArmTransforms', 'kinematic_model_xml']
