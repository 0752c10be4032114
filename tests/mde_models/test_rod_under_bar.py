"""rod_under_bar, the task in which the fast model is not enough: on the emulated arm an end grasp
pivots the rod and the drop drags it over the box's near rim; the simulator (with the task's
model_options) predicts both steps within d_max, Analytical (Pick & Place) does not predict the
pick, and the bar blocks a grasp at the rod's centre."""
import math

import pytest
from mde_core.geometry import pitch_of_axis
from mde_core.skills import drop_calls, pick_calls
from mde_core.tasks import d_max_by_skill, grasp_blocked, load_task
from mde_estimators.deviation import state_deviation
from mde_models.models import make_model
from panda_emulation.emulator import EmulatedWorld

TASK = load_task('rod_under_bar')
SEED = 79990   # task_design range, outside the seeds its design was chosen and reported on (70000-70423)


@pytest.fixture(scope='module')
def episode():
    """The designed plan on the arm: the end grasp nearest the box, then the first generated drop."""
    world = EmulatedWorld(sensor_model='none')
    s0 = world.reset('rod_under_bar', SEED)
    rod = f'rod_{SEED % 2}'
    pick = pick_calls(s0, rod, task=world.task, keep_blocked=True)[1]
    r1 = world.execute(pick)
    drop = drop_calls(r1.final_state, world.task)[0]
    r2 = world.execute(drop)
    final = world.settle(1.0)
    return {'rod': rod, 's0': s0, 'pick': pick, 'r1': r1, 'drop': drop, 'r2': r2, 'final': final, 'world': world}


def test_the_task_s_scene_has_the_bar_and_its_simulator_the_finer_set():
    assert [o['name'] for o in TASK.raw['obstacles']] == ['bar']
    sim = make_model('simulator', workers=1)
    m = sim.scene(TASK).model
    assert m.geom('obstacle_bar') is not None
    assert m.opt.timestep == pytest.approx(0.002) and m.opt.noslip_iterations == 20


def test_on_the_arm_the_end_grasp_pivots_and_the_drop_reaches_the_box(episode):
    assert episode['r1'].success, episode['r1'].message
    held = episode['r1'].final_state.object(episode['rod'])
    assert math.degrees(pitch_of_axis(held.quaternion)) > 30      # pivoted in the fingers, resting on the table
    assert episode['r2'].success, episode['r2'].message
    assert TASK.goal_problem(episode['final'], episode['rod']) == ''


def test_the_simulator_predicts_both_steps_within_d_max_and_the_analytical_model_not_the_pick(episode):
    d_max = d_max_by_skill()
    sim = make_model('simulator', workers=1)
    fast = make_model('analytical_pick_place')
    pick_sim = sim.predict_one(episode['s0'], episode['pick'], TASK).next_state
    pick_fast = fast.predict_one(episode['s0'], episode['pick'], TASK).next_state
    after_pick = episode['r1'].final_state
    assert state_deviation(pick_sim, after_pick) < d_max['pick']
    assert state_deviation(pick_fast, after_pick) > d_max['pick']     # it holds the rod level and rigid
    drop_sim = sim.predict_one(after_pick, episode['drop'], TASK).next_state
    assert state_deviation(drop_sim, episode['r2'].final_state) < d_max['lift_and_drop']


def test_the_bar_blocks_a_grasp_at_the_rod_s_centre_and_the_generator_leaves_such_grasps_out(episode):
    world = episode['world']
    s0 = world.reset('rod_under_bar', SEED)
    every = pick_calls(s0, episode['rod'], task=world.task, keep_blocked=True)
    r = world.execute(every[0])                      # the centre, under the bar
    assert not r.success and 'not between the fingers' in r.message, r.message
    # the task's generator offers only the grasps the hand can come down to: the two ends
    offered = pick_calls(s0, episode['rod'], task=world.task)
    assert [list(c.params) for c in offered] == [list(every[1].params), list(every[2].params)]
    assert "meets the fixed obstacle 'bar'" in grasp_blocked(TASK, *every[0].params)
    assert grasp_blocked(TASK, *every[1].params) == ''
