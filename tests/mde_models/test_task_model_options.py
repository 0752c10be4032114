"""A task file's `model_options`: the options it gives a model over models.yaml, for that task only
(a contact-rich step that needs a finer simulation in one task leaves the others' predictions as
they were)."""
import mujoco
import numpy as np
import pytest
from helpers import call, rod, scene
from mde_models.models import make_model

from mde_core import tasks as T

FINE = ('{simulator: {timestep: 0.002, cone: elliptic, impratio: 10, noslip_iterations: 20, '
        'pad_condim: 4, ee_speed: 0.16}}')


def _task(tmp_path, name: str, model_options: str) -> T.Task:
    """rod_in_box under another name, with the given `model_options:` value."""
    path = tmp_path / f'{name}.yaml'
    path.write_text(f'include: {T.task_dir() / "rod_in_box.yaml"}\nname: {name}\nmodel_options: {model_options}\n')
    return T.load_task(str(path))


def _pick(task: T.Task):
    s = scene(task, [rod(task, 'rod_0', 0.50, 0.10, 0.3), rod(task, 'rod_1', 0.42, 0.22, 0.0)])
    r = s.object('rod_0')
    return s, call('pick', 'rod_0', r.position[0], r.position[1], r.position[2], 0.3)


def test_the_paper_tasks_give_no_model_options_and_their_simulator_is_the_default_one():
    sim = make_model('simulator', workers=1)
    for name in T.PAPER_TASKS:
        task = T.load_task(name)
        assert task.model_options('simulator') == {}
        assert sim.options_for(task) == sim.options
        m = sim.scene(task).model
        assert m.opt.timestep == pytest.approx(0.005)
        assert m.opt.cone == mujoco.mjtCone.mjCONE_PYRAMIDAL
        assert m.opt.noslip_iterations == 0
        assert m.geom('sim_finger_l_pad').condim == 3


def test_a_task_s_model_options_build_its_simulator_scene_and_no_other(tmp_path):
    fine = _task(tmp_path, 'fine_carry', FINE)
    sim = make_model('simulator', workers=1)
    m = sim.scene(fine).model
    assert m.opt.timestep == pytest.approx(0.002)
    assert m.opt.cone == mujoco.mjtCone.mjCONE_ELLIPTIC
    assert m.opt.impratio == pytest.approx(10)
    assert m.opt.noslip_iterations == 20
    assert m.geom('sim_finger_l_pad').condim == 4 and m.geom('sim_finger_r_pad').condim == 4
    assert sim.scene(fine).opt['ee_speed'] == pytest.approx(0.16)
    # the same model instance keeps the default set for a task that gives none
    box = T.load_task('rod_in_box')
    assert sim.scene(box).model.opt.timestep == pytest.approx(0.005)
    assert sim.options['ee_speed'] == pytest.approx(0.5)


def test_the_options_change_the_prediction_only_in_their_task(tmp_path):
    fine = _task(tmp_path, 'fine_pick', FINE)
    box = T.load_task('rod_in_box')
    sim = make_model('simulator', workers=1)
    s, c = _pick(box)
    default = sim.predict_one(s, c, box).next_state
    again = make_model('simulator', workers=1).predict_one(s, c, box).next_state
    finer = sim.predict_one(s, c, fine).next_state
    # rod_in_box's prediction is what a model without any task options gives, to the bit
    np.testing.assert_array_equal(default.object('rod_0').position, again.object('rod_0').position)
    # the finer set is a different simulation of the same pick (both lift the rod to the transit height)
    a, b = default.object('rod_0').position, finer.object('rod_0').position
    assert not np.array_equal(a, b)
    assert abs(a[2] - box.transit_height) < 0.01 and abs(b[2] - box.transit_height) < 0.01


def test_an_option_the_model_does_not_know_is_refused_with_the_task_and_the_name(tmp_path):
    bad = _task(tmp_path, 'bad_option', '{simulator: {timestepp: 0.002}}')
    sim = make_model('simulator', workers=1)
    said = r"task bad_option: model_options\.simulator has unknown option\(s\) \['timestepp'\]"
    with pytest.raises(ValueError, match=said):
        sim.options_for(bad)
    # a prediction in that task fails with the same words, and the model goes on serving others
    s, c = _pick(bad)
    p = sim.predict_one(s, c, bad)
    assert not p.applicable and p.model_error
    assert "model_options.simulator has unknown option(s) ['timestepp']" in p.reason
    box = T.load_task('rod_in_box')
    assert sim.predict_one(*_pick(box), box).applicable


@pytest.mark.parametrize('value, where', [('[simulator]', 'model_options must map'),
                                          ('{simulator: 3}', 'model_options.simulator must map')])
def test_a_model_options_section_of_the_wrong_shape_is_refused(tmp_path, value, where):
    task = _task(tmp_path, 'bad_shape', value)
    with pytest.raises(T.TaskError, match=where):
        task.model_options('simulator')
