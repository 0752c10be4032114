"""Conversions between the plain-Python vocabulary (mde_core.world) and mde_interfaces messages.

The only module of mde_models that imports ROS message types; the nodes use it, the algorithms
never do. geometry_msgs quaternions are (x, y, z, w); ours are (w, x, y, z).

Stamps: `WorldState.stamp` is the ROS time (seconds) of the observation; it travels as
`header.stamp` both ways (0 where unknown). The emulator's simulated time (`WorldState.sim_time`)
is not sent.

The model and MDE services' requests, for their clients and servers (packed form: one float64[]
per batch, the layout in PredictTransitions.srv and models/batch.py):

    fill_predict_request(req, states, calls, task) -> req        # client of /models/<m>/predict
    read_predict_response(res) -> list[Prediction]               # one per input; ServiceError if success is false
    read_predict_request(req) -> (task, states, calls, packed)   # the model service
    fill_predict_response(res, result, *, packed)                # the model service

    fill_deviation_request(req, model, states, calls, task) -> req   # client of /mde/estimate_deviation
    read_deviation_request(req) -> (model, task, states, calls)      # the MDE service
    read_deviation_batch(req) -> (model, task, StateBatch, CallBatch)  # the same, as arrays
    fill_deviation_response(res, deviations)                         # the MDE service
    read_deviation_response(res) -> numpy array                      # client; ServiceError if success is false

A request with an empty task is answered with the task inferred from each state (a drawer in the
state: rod_in_drawer), which is deprecated: name the task.
"""
from __future__ import annotations

import array
import math
from collections.abc import Sequence

import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import Pose
from mde_interfaces.msg import ObjectState as ObjectStateMsg
from mde_interfaces.msg import SkillCall as SkillCallMsg
from mde_interfaces.msg import Transition as TransitionMsg
from mde_interfaces.msg import WorldState as WorldStateMsg
from sensor_msgs.msg import CameraInfo

from .batch import CallBatch, LayoutError, StateBatch
from .prediction import BatchPrediction, Prediction
from .world import ObjectState, SkillCall, Transition, WorldState


class ServiceError(RuntimeError):
    """A model or MDE service answered success false (its message is the exception's)."""


def time_to_msg(seconds: float) -> Time:
    """Seconds (ROS time) as builtin_interfaces/Time; non-positive or non-finite: zero (unset)."""
    t = Time()
    if math.isfinite(seconds) and seconds > 0.0:
        sec = math.floor(seconds)
        ns = int(round((seconds - sec) * 1e9))   # the fraction alone: seconds * 1e9 loses nanoseconds
        if ns >= 1_000_000_000:
            sec, ns = sec + 1, ns - 1_000_000_000
        t.sec, t.nanosec = int(sec), ns
    return t


def camera_info_to_msg(model) -> CameraInfo:
    """A pinhole camera model (mde_core.camera.CameraModel: width, height, fx, fy, cx, cy) as the
    CameraInfo a driver sends with rectified images: no distortion, identity rectification."""
    info = CameraInfo(height=int(model.height), width=int(model.width), distortion_model='plumb_bob')
    info.k = [model.fx, 0.0, model.cx, 0.0, model.fy, model.cy, 0.0, 0.0, 1.0]
    info.p = [model.fx, 0.0, model.cx, 0.0, 0.0, model.fy, model.cy, 0.0, 0.0, 0.0, 1.0, 0.0]
    info.r = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
    info.d = [0.0] * 5
    return info


def time_from_msg(t: Time) -> float:
    return t.sec + 1e-9 * t.nanosec


def time_or_none(t: Time) -> float | None:
    """A stamp in seconds; None for an unset (zero) stamp."""
    return time_from_msg(t) if (t.sec or t.nanosec) else None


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
    # the observation's own time unless the caller stamps it (a node publishing what it reads now)
    m.header.stamp = stamp if stamp is not None else time_to_msg(s.stamp)
    m.ee_pose = pose_to_msg(s.ee_position, s.ee_quaternion)
    m.gripper_width = float(s.gripper_width)
    m.objects = [object_to_msg(o) for o in s.objects]
    return m


def state_from_msg(m: WorldStateMsg) -> WorldState:
    pos, quat = pose_from_msg(m.ee_pose)
    return WorldState(pos, quat, m.gripper_width, [object_from_msg(o) for o in m.objects], time_from_msg(m.header.stamp))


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


# --- batches of the model and MDE services ---------------------------------------------------

def _doubles(values: np.ndarray) -> array.array:
    # rclpy takes array.array('d') as it is; a list or numpy array is checked element by element
    out = array.array('d')
    out.frombytes(np.ascontiguousarray(values, dtype=float).tobytes())
    return out


def _fill_batch(req, states: Sequence[WorldState], calls: Sequence[SkillCall], task: str) -> None:
    if len(states) != len(calls):
        raise ValueError(f'{len(states)} states but {len(calls)} skill calls: the lists must have the same length')
    req.task = task
    try:
        batch = StateBatch.from_states(states)
    except ValueError:
        # states holding different objects cannot share one packed layout: send them nested
        req.states = [state_to_msg(s) for s in states]
        req.skills = [skill_to_msg(c) for c in calls]
        return
    call_batch = CallBatch.from_calls(calls)
    req.object_names, req.object_kinds = list(batch.names), list(batch.kinds)
    req.packed_states = _doubles(batch.rows)
    req.skill_names, req.skill_targets = call_batch.skills, call_batch.targets
    req.packed_params = _doubles(call_batch.rows)


def _array(field) -> np.ndarray:
    """A float64[] field as a numpy array without a copy (rclpy hands array.array('d'))."""
    return np.frombuffer(field, dtype=float) if len(field) else np.zeros(0)


def _is_packed(req) -> bool:
    packed = bool(len(req.skill_names) or len(req.packed_states) or len(req.object_names))
    if packed and (len(req.states) or len(req.skills)):
        raise ValueError('the request holds both the nested (states, skills) and the packed form: send one')
    return packed


def _read_batch(req) -> tuple[StateBatch | list[WorldState], CallBatch | list[SkillCall], bool]:
    if _is_packed(req):
        n = len(req.skill_names)
        try:
            states = StateBatch.from_packed(_array(req.packed_states), req.object_names, req.object_kinds, n)
            calls = CallBatch.from_packed(req.skill_names, req.skill_targets, _array(req.packed_params))
        except LayoutError as exc:
            raise ValueError(f'malformed packed batch: {exc}') from None
        return states, calls, True
    if len(req.states) != len(req.skills):
        raise ValueError(f'{len(req.states)} states but {len(req.skills)} skills: the arrays must have the same length')
    return [state_from_msg(m) for m in req.states], [skill_from_msg(m) for m in req.skills], False


def fill_predict_request(req, states: Sequence[WorldState], calls: Sequence[SkillCall], task: str):
    """A PredictTransitions request for states[i] with calls[i] in `task`, in the packed form
    (nested where the states hold different objects). Returns req."""
    _fill_batch(req, states, calls, task)
    return req


def read_predict_request(req) -> tuple[str, StateBatch | list[WorldState], CallBatch | list[SkillCall], bool]:
    """(task, states, calls, packed): a StateBatch and CallBatch when packed, lists when nested.
    ValueError (with the message to answer) when malformed."""
    states, calls, packed = _read_batch(req)
    return req.task, states, calls, packed


def fill_predict_response(res, result: BatchPrediction | Sequence[Prediction], *, packed: bool, stamp=None):
    """Answer a PredictTransitions request: the packed form for a packed request. `result` is
    a BatchPrediction (packed) or one Prediction per entry. Returns res."""
    ok: np.ndarray | list[bool]
    failed: np.ndarray | list[bool]
    if isinstance(result, BatchPrediction):
        cost, ok, failed, reasons = result.cost, result.applicable, result.model_failed, result.reasons
        if packed:
            res.object_names, res.object_kinds = list(result.next.names), list(result.next.kinds)
            res.packed_next_states = _doubles(result.next.rows)
        else:
            res.next_states = [state_to_msg(s, stamp=stamp) for s in result.next.states()]
    else:
        cost = np.array([p.cost for p in result], dtype=float)
        ok = [p.applicable for p in result]
        failed = [bool(p.model_error) for p in result]
        reasons = [p.reason for p in result]
        if packed:
            batch = StateBatch.from_states([p.next_state for p in result])
            res.object_names, res.object_kinds = list(batch.names), list(batch.kinds)
            res.packed_next_states = _doubles(batch.rows)
        else:
            res.next_states = [state_to_msg(p.next_state, stamp=stamp) for p in result]
    res.costs = _doubles(cost)
    res.applicable = [bool(v) for v in ok]
    res.model_failed = [bool(v) for v in failed]
    res.reasons = list(reasons)
    res.success = True
    n, bad, broken = len(reasons), int(len(reasons) - sum(bool(v) for v in ok)), int(sum(bool(v) for v in failed))
    res.message = f'{n} predicted' + (f', {bad - broken} not applicable' if bad > broken else '') + \
        (f', {broken} failed inside the model' if broken else '')
    return res


def read_predict_response(res) -> list[Prediction]:
    """One Prediction per entry of the request (next_state, cost, applicable, reason,
    model_error). ServiceError when the service answered success false."""
    if not res.success:
        raise ServiceError(res.message)
    n = len(res.costs)
    if len(res.packed_next_states) or len(res.object_names):
        batch = StateBatch.from_packed(_array(res.packed_next_states), res.object_names, res.object_kinds, n)
        states = batch.states()
    else:
        states = [state_from_msg(m) for m in res.next_states]
    if not (len(states) == n == len(res.applicable) == len(res.reasons)):
        raise ServiceError(f'malformed response: {len(states)} states, {n} costs, {len(res.applicable)} applicable, '
                           f'{len(res.reasons)} reasons')
    failed = list(res.model_failed) if len(res.model_failed) == n else [False] * n
    return [Prediction(s, float(c), bool(a), r, r if f else '')
            for s, c, a, r, f in zip(states, res.costs, res.applicable, res.reasons, failed)]


def fill_deviation_request(req, model: str, states: Sequence[WorldState], calls: Sequence[SkillCall], task: str):
    """An EstimateDeviation request for `model` on states[i] with calls[i] in `task` (packed
    form; nested where the states hold different objects). Returns req."""
    req.model = model
    _fill_batch(req, states, calls, task)
    return req


def read_deviation_request(req) -> tuple[str, str, list[WorldState], list[SkillCall]]:
    """(model, task, states, calls) of an EstimateDeviation request, either form. ValueError when
    malformed."""
    states, calls, _ = _read_batch(req)
    if isinstance(states, StateBatch):
        states = states.states()
    if isinstance(calls, CallBatch):
        calls = [calls.call(i) for i in range(len(calls))]
    return req.model, req.task, states, calls


def read_deviation_batch(req) -> tuple[str, str, StateBatch, CallBatch]:
    """(model, task, states, calls) as arrays (models/batch.py), for a vectorised MDE. A nested
    request whose states hold different objects: ValueError."""
    states, calls, _ = _read_batch(req)
    if not isinstance(states, StateBatch):
        states = StateBatch.from_states(states)
    if not isinstance(calls, CallBatch):
        calls = CallBatch.from_calls(calls)
    return req.model, req.task, states, calls


def fill_deviation_response(res, deviations) -> object:
    """Answer an EstimateDeviation request with one predicted d per entry (success true)."""
    res.deviations = _doubles(np.asarray(deviations, dtype=float).reshape(-1))
    res.success = True
    res.message = f'{len(res.deviations)} deviations'
    return res


def read_deviation_response(res) -> np.ndarray:
    """The predicted deviations (metres), one per entry. ServiceError when success is false."""
    if not res.success:
        raise ServiceError(res.message)
    return _array(res.deviations).copy()
