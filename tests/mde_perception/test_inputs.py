"""Perception's inputs as a real cell sends them, without a graph: pairing by nearest stamp, the robot
state at a frame's instant, camera poses through static transforms, and the checks that keep a frame
out of the world state."""
import math

import numpy as np
import pytest
from mde_core.geometry import gripper_down_quat, quat_from_matrix, quat_to_matrix, slerp
from mde_core.world import WorldState
from mde_perception.calibration import Calibration
from mde_perception.calibration_publisher import calibration_transforms
from mde_perception.inputs import (
    PartPairer,
    StampedBuffer,
    StaticTransforms,
    Transform,
    frame_input_problems,
    interpolate_robot,
)


def test_nearest_within_tolerance_and_settled():
    b = StampedBuffer(4)
    for t in (1.0, 1.5, 2.0):
        b.add(t, f'f{t}')
    assert b.items[b.nearest(1.6, 0.2)] == 'f1.5'
    assert b.nearest(1.75, 0.2) is None           # 0.25 from either
    assert b.items[b.nearest(2.0, 0.0)] == 'f2.0'  # an exact stamp is the nearest
    assert b.settled(1.9, 0.2) and not b.settled(2.1, 0.2)
    for t in (2.5, 3.0):
        b.add(t, f'f{t}')
    assert b.stamps == [1.5, 2.0, 2.5, 3.0]       # the oldest dropped


def test_out_of_order_arrival_stays_sorted():
    b = StampedBuffer(8)
    for t in (2.0, 1.0, 3.0, 1.5):
        b.add(t, t)
    assert b.stamps == [1.0, 1.5, 2.0, 3.0] and b.items == b.stamps


def test_image_and_depth_pair_by_nearest_stamp():
    p = PartPairer(tolerance=0.01, needs_pose=False)
    assert p.add('image', 10.000, 'img_a') == []
    assert p.add('depth', 10.004, 'depth_a') == [(10.000, 'img_a', 'depth_a', None)]
    assert p.add('depth', 10.5, 'depth_b') == []           # its image has not come
    assert p.add('image', 10.7, 'img_c') == []             # 0.2 s from that depth: not its pair
    assert p.add('image', 10.5, 'img_b') == [(10.5, 'img_b', 'depth_b', None)]
    assert p.add('depth', 10.7, 'depth_c') == [(10.7, 'img_c', 'depth_c', None)]


def test_emulation_exact_stamps_with_poses_still_pair():
    p = PartPairer(tolerance=0.02, needs_pose=True)
    assert p.add('pose', 5.0, 'pose') == [] and p.add('depth', 5.0, 'depth') == []
    assert p.add('image', 5.0, 'img') == [(5.0, 'img', 'depth', 'pose')]
    colour_only = PartPairer(needs_depth=False, needs_pose=False)
    assert colour_only.add('image', 1.0, 'img') == [(1.0, 'img', None, None)]


def _robot(t, x, yaw, width=0.08):
    return WorldState([x, 0.0, 0.2], gripper_down_quat(yaw), width, [], t)


def test_robot_state_interpolated_between_the_two_around_a_frame():
    stamps = [1.0, 1.1, 1.2]
    states = [_robot(1.0, 0.40, 0.0), _robot(1.1, 0.41, 0.2, 0.06), _robot(1.2, 0.42, 0.4)]
    at = interpolate_robot(stamps, states, 1.125)
    assert at.ee_position[0] == pytest.approx(0.4125)
    assert at.gripper_width == pytest.approx(0.065)
    # yaw interpolated on the rotation: the grasp axis turned a quarter of the way from 0.2 to 0.4
    x_axis = quat_to_matrix(at.ee_quaternion)[:, 0]
    assert math.atan2(x_axis[1], x_axis[0]) == pytest.approx(math.atan2(*reversed(quat_to_matrix(
        gripper_down_quat(0.25))[:2, 0])), abs=1e-6)
    assert interpolate_robot(stamps, states, 1.1) is states[1]           # the exact one as it is
    assert interpolate_robot(stamps, states, 0.5) is states[0]           # before all: the first
    assert interpolate_robot(stamps, states, 9.0) is states[-1]          # after all: the newest
    assert interpolate_robot([1.0, 3.0], [states[0], states[2]], 1.2) is states[0]   # a gap: the nearest
    assert interpolate_robot([], [], 1.0) is None


def test_slerp_takes_the_short_way():
    q = slerp([1, 0, 0, 0], [-math.cos(0.1), 0, 0, -math.sin(0.1)], 0.5)   # the same as +0.2 rad about z
    assert np.allclose(q, [math.cos(0.05), 0, 0, math.sin(0.05)])


CALIBRATION = 'config/calibration/emulated.yaml'


def _static(calibration):
    st = StaticTransforms()
    st.add(Transform(parent, child, np.array(pos), quat_to_matrix(np.array(quat)))
           for parent, child, pos, quat in calibration_transforms(calibration))
    return st


def test_camera_poses_through_static_transforms_match_the_calibration():
    cal = Calibration.load(CALIBRATION)
    st = _static(cal)
    assert set(st.by_child) == {'overhead_camera_color_optical_frame', 'hand_camera_color_optical_frame'}
    pos, rot = st.camera_pose('overhead_camera_color_optical_frame', None)
    want_p, want_r = cal.mount('overhead_camera').pose()
    assert np.allclose(pos, want_p) and np.allclose(rot, want_r)
    robot = _robot(0.0, 0.45, 0.7, 0.03)
    pos, rot = st.camera_pose('hand_camera_color_optical_frame', robot)
    want_p, want_r = cal.mount('hand_camera').pose(robot.ee_position, robot.ee_quaternion)
    assert np.allclose(pos, want_p) and np.allclose(rot, want_r, atol=1e-9)


def test_a_driver_chain_of_static_transforms_composes():
    """realsense2_camera publishes <cam>_link -> ..._color_frame -> ..._color_optical_frame itself;
    the cell's calibration then places <cam>_link."""
    st = StaticTransforms()
    optical = np.array([[0, 0, 1], [-1, 0, 0], [0, -1, 0]], float)   # optical axes in the link frame
    down = quat_to_matrix([0.70710678, 0.0, 0.70710678, 0.0])          # the link's x (its view) down
    st.add([Transform('world', 'cam_link', np.array([0.5, 0.0, 1.0]), down),
            Transform('cam_link', 'cam_color_frame', np.array([0.0, 0.015, 0.0]), np.eye(3)),
            Transform('cam_color_frame', 'cam_color_optical_frame', np.zeros(3), optical)])
    pos, rot = st.camera_pose('cam_color_optical_frame', None)
    assert np.allclose(pos, [0.5, 0.015, 1.0])
    assert np.allclose(rot @ [0, 0, 1], [0, 0, -1], atol=1e-6)          # looks down
    assert np.allclose(quat_to_matrix(quat_from_matrix(rot)), rot, atol=1e-6)


def test_missing_transforms_say_what_is_awaited():
    st = StaticTransforms()
    assert 'no transform to overhead_camera_color_optical_frame' in st.camera_pose('overhead_camera_color_optical_frame', None)
    st.add([Transform('cam_link', 'cam_optical', np.zeros(3), np.eye(3))])
    assert 'hangs from cam_link' in st.camera_pose('cam_optical', None)
    assert 'no frame_id' in st.camera_pose('', None)
    st.add([Transform('panda_hand_tcp', 'hand_optical', np.zeros(3), np.eye(3))])
    assert 'no robot state' in st.camera_pose('hand_optical', None)
    st.add([Transform('a', 'b', np.zeros(3), np.eye(3)), Transform('b', 'a', np.zeros(3), np.eye(3))])
    assert 'loop' in st.camera_pose('a', None)


def test_frame_input_checks():
    ok = np.full((4, 6), 900, np.uint16)
    assert frame_input_problems('overhead', image_size=(6, 4), info_size=(6, 4), depth=ok, stamp=10.0,
                                newest_robot=10.5) == []
    [p] = frame_input_problems('overhead', image_size=(6, 4), info_size=(6, 4), depth=np.zeros((4, 6), np.uint16))
    assert p.startswith('overhead: every depth pixel is invalid')
    [p] = frame_input_problems('overhead', image_size=(6, 4), info_size=(6, 4), depth=np.full((4, 6), np.nan, np.float32))
    assert 'every depth pixel is invalid' in p
    # a colour-only camera has no depth to check
    assert frame_input_problems('hand', image_size=(6, 4), info_size=(6, 4), depth=None, needs_depth=False) == []
    [p] = frame_input_problems('overhead', image_size=(640, 480), info_size=(1280, 720), depth=None)
    assert 'camera_info is 1280x720 but the image is 640x480' in p
    [p] = frame_input_problems('overhead', image_size=(6, 4), info_size=(6, 4), depth=ok, stamp=10.0,
                               newest_robot=12.5, max_age=1.0)
    assert 'frame taken 2.50 s before the newest robot state' in p
