"""Fixtures for the perception tests: the emulated world (panda_bridge) and frame helpers. The
worlds render exact images at the cameras' design poses (`sensor_model='none'`): these tests hold
perception to its exact-image accuracy; test_perception_under_noise.py and bench_perception.py
--compare-sensor-models hold it under the D435 model."""
import os

os.environ.setdefault('MUJOCO_GL', 'egl')

import pytest

from mde_perception import Frame

OVERHEAD, HAND = 'overhead_camera', 'hand_camera'


@pytest.fixture(scope='session')
def box_world():
    from panda_emulation.emulator import EmulatedWorld
    return EmulatedWorld('rod_in_box', sensor_model='none')


@pytest.fixture(scope='session')
def drawer_world():
    from panda_emulation.emulator import EmulatedWorld
    return EmulatedWorld('rod_in_drawer', sensor_model='none')


def frame(world, camera: str) -> Frame:
    rgb, depth = world.render(camera)
    return Frame(rgb, depth, world.camera_model(camera), world.sim_time)


def perceive(pipeline, world, *, hand: bool = True):
    """One pipeline update from the world's cameras and the robot's own state."""
    s = world.true_state()
    return pipeline.update(frame(world, OVERHEAD), frame(world, HAND) if hand else None,
                           s.ee_position, s.ee_quaternion, s.gripper_width)
