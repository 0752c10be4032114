"""Message conversion: geometry_msgs orders quaternions (x, y, z, w), the world state (w, x, y, z);
every field survives a round trip, and an unset prediction comes back as None."""
import numpy as np
import pytest
from mde_core.geometry import gripper_down_quat, quat_from_matrix, quat_to_matrix
from mde_core.tasks import load_task
from mde_core.world import ObjectState, SkillCall, Transition, WorldState


def random_quat(rng):
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    return q if q[0] >= 0 else -q


def test_quaternion_matrix_round_trip_for_any_rotation():
    rng = np.random.default_rng(4)
    for q in [gripper_down_quat(0.3), gripper_down_quat(-2.0), *[random_quat(rng) for _ in range(50)]]:
        back = quat_from_matrix(quat_to_matrix(q))
        assert min(np.linalg.norm(back - q), np.linalg.norm(back + q)) < 1e-9


def test_pose_message_uses_xyzw_order():
    from mde_core import ros_convert
    p = ros_convert.pose_to_msg([1, 2, 3], [0.1, 0.2, 0.3, 0.9])
    assert (p.orientation.x, p.orientation.y, p.orientation.z, p.orientation.w) == (0.2, 0.3, 0.9, 0.1)
    pos, quat = ros_convert.pose_from_msg(p)
    assert list(pos) == [1, 2, 3] and list(quat) == [0.1, 0.2, 0.3, 0.9]


def test_world_state_and_transition_round_trip():
    from mde_core import ros_convert
    rng = np.random.default_rng(1)
    task = load_task('rod_in_drawer')
    rods = [ObjectState(r.name, 'rod', rng.uniform(0, 1, 3), random_quat(rng), r.size, confidence=0.6, held=i == 0)
            for i, r in enumerate(task.rods)]
    state = WorldState([0.4, 0.1, 0.2], gripper_down_quat(0.7), 0.021, rods + [task.drawer_object(0.12)])
    back = ros_convert.state_from_msg(ros_convert.state_to_msg(state))
    assert back.ee_position == pytest.approx(state.ee_position) and back.ee_quaternion == pytest.approx(state.ee_quaternion)
    assert back.gripper_width == pytest.approx(0.021)
    for a, b in zip(state.objects, back.objects):
        assert (a.name, a.kind, a.held) == (b.name, b.kind, b.held)
        assert b.position == pytest.approx(a.position) and b.quaternion == pytest.approx(a.quaternion)
        assert b.size == pytest.approx(a.size) and b.joint_position == pytest.approx(a.joint_position)
        assert b.confidence == pytest.approx(a.confidence)

    call = SkillCall('open_drawer', 'drawer', [0.5, -0.16, 0.09, 0.0, -0.01])
    t = Transition(state, call, back, model='analytical_drawer', task='rod_in_drawer', episode_id='e1', step=3)
    t2 = ros_convert.transition_from_msg(ros_convert.transition_to_msg(t))
    assert t2.predicted_next_state is None
    assert (t2.model, t2.task, t2.episode_id, t2.step, t2.skill.skill) == ('analytical_drawer', 'rod_in_drawer', 'e1', 3, 'open_drawer')
    assert list(t2.skill.params) == pytest.approx(list(call.params))
    t.predicted_next_state = state
    t3 = ros_convert.transition_from_msg(ros_convert.transition_to_msg(t))
    assert t3.predicted_next_state is not None and t3.predicted_next_state.object('rod_0').held


def test_a_camera_model_becomes_the_camera_info_a_driver_sends():
    from mde_core.camera import CameraModel
    from mde_core.ros_convert import camera_info_to_msg
    m = CameraModel(640, 480, 579.4, 579.4, 319.5, 239.5, [0, 0, 1.0], [[1, 0, 0], [0, 1, 0], [0, 0, 1]])
    info = camera_info_to_msg(m)
    assert (info.width, info.height) == (640, 480)
    assert list(info.k) == [579.4, 0.0, 319.5, 0.0, 579.4, 239.5, 0.0, 0.0, 1.0]
    assert list(info.p)[:3] == [579.4, 0.0, 319.5] and list(info.d) == [0.0] * 5
