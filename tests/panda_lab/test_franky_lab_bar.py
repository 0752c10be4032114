"""The franky lab builds rod_under_bar's scene (config/stack/franky_lab_bar.yaml): the bar stands in
franky-sim's world where the task file puts it, the start states are the task's, and the FR3's
hand meets the bar from above, as the emulated Panda's does (so only end grasps reach the rods there
too). In process, no ROS."""
import numpy as np
import pytest
from mde_core.tasks import load_task, obstacles_of

from mdecli.launcher import load_stack

pytestmark = [pytest.mark.slow, pytest.mark.alone]


def test_the_bar_lab_stack_names_the_task():
    stack = load_stack('config/stack/franky_lab_bar.yaml', check_executables=False)
    lab = next(n for n in stack.nodes if n.name == 'lab')
    assert lab.parameters['task'] == 'rod_under_bar'


def test_the_franky_world_has_the_bar_and_the_task_start_states():
    from panda_lab.franky_world import FrankySimWorld
    task = load_task('rod_under_bar')
    world = FrankySimWorld('rod_under_bar', sensor_model='none', camera_width=320, camera_height=240)
    try:
        m = world.sim.model
        (bar,) = obstacles_of(task)
        g = m.geom(f'obstacle_{bar.name}')
        np.testing.assert_allclose(world.sim.data.geom_xpos[g.id], bar.center, atol=1e-9)
        np.testing.assert_allclose(m.geom_size[g.id], np.asarray(bar.size) / 2.0, atol=1e-9)
        assert m.geom_contype[g.id] or m.geom_conaffinity[g.id], 'the bar must collide'
        start = world.reset(79991)
        want = task.start_state(np.random.default_rng(79991))
        for rod in ('rod_0', 'rod_1'):
            np.testing.assert_allclose(start.object(rod).position, want.object(rod).position, atol=2e-3)
        # the FR3's hand and fingers collide with the bar (the emulated Panda's do): a centre grasp
        # meets it on the way down
        from panda_lab.franky_world import HAND_BODY
        hand = {m.body(HAND_BODY).id, *world._finger_bodies}
        meets = [i for i in range(m.ngeom) if m.geom_bodyid[i] in hand
                 and (m.geom_contype[i] & m.geom_conaffinity[g.id] or m.geom_contype[g.id] & m.geom_conaffinity[i])]
        assert meets, 'no geom of the hand collides with the bar'
    finally:
        world.close()
