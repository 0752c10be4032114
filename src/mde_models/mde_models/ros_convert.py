"""Conversions between the plain-Python vocabulary (mde_models.world) and mde_interfaces messages.

The only module of mde_models that imports ROS message types; the nodes use it, the algorithms
never do. geometry_msgs quaternions are (x, y, z, w); ours are (w, x, y, z).
"""
from __future__ import annotations

import numpy as np
from geometry_msgs.msg import Pose
from mde_interfaces.msg import ObjectState as ObjectStateMsg
from mde_interfaces.msg import SkillCall as SkillCallMsg
from mde_interfaces.msg import Transition as TransitionMsg
from mde_interfaces.msg import WorldState as WorldStateMsg

from .world import ObjectState, SkillCall, Transition, WorldState


def pose_to_msg(position, quaternion) -> Pose:
    p = Pose()
    p.position.x, p.position.y, p.position.z = (float(v) for v in position)
    w, x, y, z = (float(v) for v in quaternion)
    p.orientation.w, p.orientation.x, p.orientation.y, p.orientation.z = w, x, y, z
    return p


def pose_from_msg(p: Pose) -> tuple[np.ndarray, np.ndarray]:
    pos = np.array([p.position.x, p.position.y, p.position.z])
    quat = np.array([p.orientation.w, p.orientation.x, p.orientation.y, p.orientation.z])
    if not np.any(quat):
        # An unset geometry_msgs Pose has a zero quaternion; read it as identity.
        quat = np.array([1.0, 0.0, 0.0, 0.0])
    return pos, quat


def object_to_msg(o: ObjectState) -> ObjectStateMsg:
    m = ObjectStateMsg()
    m.name, m.kind = o.name, o.kind
    m.pose = pose_to_msg(o.position, o.quaternion)
    m.size.x, m.size.y, m.size.z = (float(v) for v in o.size)
    m.joint_position = float(o.joint_position)
    m.confidence = float(o.confidence)
    m.held = bool(o.held)
    return m


def object_from_msg(m: ObjectStateMsg) -> ObjectState:
    pos, quat = pose_from_msg(m.pose)
    return ObjectState(m.name, m.kind, pos, quat, [m.size.x, m.size.y, m.size.z],
                       joint_position=m.joint_position, confidence=m.confidence, held=m.held)


def state_to_msg(s: WorldState, *, stamp=None, frame_id: str = 'world') -> WorldStateMsg:
    m = WorldStateMsg()
    m.header.frame_id = frame_id
    if stamp is not None:
        m.header.stamp = stamp
    m.ee_pose = pose_to_msg(s.ee_position, s.ee_quaternion)
    m.gripper_width = float(s.gripper_width)
    m.objects = [object_to_msg(o) for o in s.objects]
    return m


def state_from_msg(m: WorldStateMsg) -> WorldState:
    pos, quat = pose_from_msg(m.ee_pose)
    stamp = m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec
    return WorldState(pos, quat, m.gripper_width, [object_from_msg(o) for o in m.objects], stamp)


def skill_to_msg(c: SkillCall) -> SkillCallMsg:
    m = SkillCallMsg()
    m.skill, m.target = c.skill, c.target
    m.params = [float(v) for v in c.params]
    return m


def skill_from_msg(m: SkillCallMsg) -> SkillCall:
    return SkillCall(m.skill, m.target, np.asarray(m.params, dtype=float))


def transition_to_msg(t: Transition, *, stamp=None) -> TransitionMsg:
    m = TransitionMsg()
    if stamp is not None:
        m.header.stamp = stamp
    m.header.frame_id = 'world'
    m.episode_id, m.step, m.task = t.episode_id, int(t.step), t.task
    m.state = state_to_msg(t.state)
    m.skill = skill_to_msg(t.skill)
    m.next_state = state_to_msg(t.next_state)
    m.model = t.model
    if t.predicted_next_state is not None:
        m.predicted_next_state = state_to_msg(t.predicted_next_state, stamp=stamp)
    m.skill_succeeded = bool(t.skill_succeeded)
    return m


def transition_from_msg(m: TransitionMsg) -> Transition:
    p = m.predicted_next_state
    # an unset prediction (no objects, no stamp) comes back as None, as it went in
    predicted = None if not p.objects and p.header.stamp.sec == 0 and p.header.stamp.nanosec == 0 else state_from_msg(p)
    return Transition(state_from_msg(m.state), skill_from_msg(m.skill), state_from_msg(m.next_state),
                      model=m.model, predicted_next_state=predicted,
                      skill_succeeded=m.skill_succeeded, task=m.task, episode_id=m.episode_id, step=m.step)
