"""A picked rod, hidden from the overhead camera by the arm, stays in the gripper in the state."""
import numpy as np
import pytest
from conftest import perceive
from mde_core.tasks import load_task
from mde_core.world import held_object

from mde_core import skills
from mde_perception import PerceptionPipeline


def _run(world, call, pipeline, log, hand=True):
    """Execute a skill, perceiving once at the start of every phase (render is cheap enough)."""
    last = [None]

    def feedback(phase, progress):
        if phase != last[0]:
            last[0] = phase
            log.append((phase, perceive(pipeline, world, hand=hand), world.true_state()))
    world.execute(call, feedback=feedback)
    log.append(('done', perceive(pipeline, world, hand=hand), world.true_state()))


@pytest.mark.parametrize('hand', [True, False], ids=['hand_camera', 'gripper_geometry'])
def test_pick_then_drop_into_box(box_world, hand):
    task = load_task('rod_in_box')
    start = box_world.reset('rod_in_box', 0)
    p = PerceptionPipeline(task)
    log = []
    perceive(p, box_world, hand=hand)
    _run(box_world, skills.pick_calls(start, 'rod_0')[0], p, log, hand)

    _, r, truth = log[-1]
    assert truth.object('rod_0').held                          # the emulator really holds it
    rod = r.state.object('rod_0')
    # placed from the cameras where they see one end of it, else relative to the gripper
    assert rod.held and r.sources['rod_0'] in ('gripper_relative', 'overhead_partial')
    assert held_object(r.state) is rod
    assert rod.confidence < 0.9
    assert np.linalg.norm(rod.position - truth.object('rod_0').position) < 0.004
    assert np.linalg.norm(rod.position - r.state.ee_position) < 0.03
    # the other rod, partly under the arm, is still where it lies
    assert np.linalg.norm(r.state.object('rod_1').position - truth.object('rod_1').position) < 0.002

    # carry it to the box: it moves with the gripper, and is seen again after the drop
    _run(box_world, skills.drop_calls(box_world.true_state(), task)[0], p, log, hand)
    for phase, r, truth in log:
        if truth.object('rod_0').held and r.state.object('rod_0').held:
            assert np.linalg.norm(r.state.object('rod_0').position - truth.object('rod_0').position) < 0.005, phase
    _, r, truth = log[-1]
    rod = r.state.object('rod_0')
    assert not rod.held and r.sources['rod_0'].startswith('overhead')
    assert np.linalg.norm(rod.position - truth.object('rod_0').position) < 0.005
    assert bool(task.in_container(r.state, 'rod_0')) and bool(task.in_container(truth, 'rod_0'))
