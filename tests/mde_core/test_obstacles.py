"""Static obstacles a task file declares (`obstacles:`): scene_mjcf builds them into the scene that
the emulated world and the simulator model share, and a task without them keeps its scene."""
import math
import pathlib

import mujoco
import numpy as np
import pytest
from mde_core.scene_mjcf import SCENE_CONAFFINITY, SCENE_CONTYPE, build_scene_xml

from mde_core import tasks as T

ROOT = pathlib.Path(__file__).resolve().parents[2]
BAR = '{name: bar, center: [0.50, 0.12, 0.14], size: [0.06, 0.36, 0.02], yaw: 0.3, color: green}'


def _task(tmp_path, obstacles: str) -> T.Task:
    """rod_in_box with the given `obstacles:` value, from a task file of its own."""
    path = tmp_path / 'with_obstacles.yaml'
    path.write_text(f'include: {T.task_dir() / "rod_in_box.yaml"}\nname: with_obstacles\nobstacles: {obstacles}\n')
    return T.load_task(str(path))


def test_the_paper_tasks_have_no_obstacles_and_an_empty_list_changes_nothing(tmp_path):
    for name in T.PAPER_TASKS:
        assert 'obstacle' not in build_scene_xml(T.load_task(name))
    empty = _task(tmp_path, '[]')
    assert build_scene_xml(empty) == build_scene_xml(T.load_task('rod_in_box')).replace(
        'model="rod_in_box"', 'model="with_obstacles"')


def test_an_obstacle_is_a_static_box_of_the_scene_where_the_task_file_puts_it(tmp_path):
    m = mujoco.MjModel.from_xml_string(build_scene_xml(_task(tmp_path, f'[{BAR}]')))
    g = m.geom('obstacle_bar')
    assert m.geom_bodyid[g.id] == 0                      # the world body: static
    assert (m.geom_contype[g.id], m.geom_conaffinity[g.id]) == (SCENE_CONTYPE, SCENE_CONAFFINITY)
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    np.testing.assert_allclose(d.geom_xpos[g.id], [0.50, 0.12, 0.14], atol=1e-9)
    np.testing.assert_allclose(m.geom_size[g.id], [0.03, 0.18, 0.01], atol=1e-9)
    x_axis = d.geom_xmat[g.id].reshape(3, 3)[:, 0]
    assert math.atan2(x_axis[1], x_axis[0]) == pytest.approx(0.3)


def test_the_simulator_model_sees_the_obstacle_too(tmp_path):
    from mde_models.models.simulator import SimulatorModel
    sim = SimulatorModel(workers=1)
    try:
        assert sim.scene(_task(tmp_path, f'[{BAR}]')).model.geom('obstacle_bar').id >= 0
    finally:
        sim.close()


@pytest.mark.parametrize('bad, says', [('[{name: x, size: [1, 1, 1]}]', 'needs a center'),
                                       ('[{name: x, center: [0, 0, 0], size: [1, 0, 1]}]', 'positive size'),
                                       ('[{name: x, center: [0, 0, 0], size: [1, 1, 1], color: mauve}]', 'color')])
def test_a_malformed_obstacle_is_named(tmp_path, bad, says):
    with pytest.raises(ValueError, match=f"obstacle 'x'.*{says}|{says}.*"):
        build_scene_xml(_task(tmp_path, bad))


def test_the_design_candidates_load_and_compile():
    for path in sorted((ROOT / 'bench' / 'task_candidates').glob('*.yaml')):
        task = T.load_task(str(path))
        mujoco.MjModel.from_xml_string(build_scene_xml(task))
        assert task.raw['planner']['d_max'] == T.load_task('rod_in_box').raw['planner']['d_max']


def _named(tmp_path, name: str, obstacles: str) -> T.Task:
    """rod_in_box with these obstacles, in a file (and a task) of its own name: load_task keeps a
    task by its file's path."""
    path = tmp_path / f'{name}.yaml'
    path.write_text(f'include: {T.task_dir() / "rod_in_box.yaml"}\nname: {name}\nobstacles: {obstacles}\n')
    return T.load_task(str(path))


def test_the_task_reads_its_obstacles_and_refuses_a_malformed_one(tmp_path):
    task = _task(tmp_path, f'[{BAR}]')
    [bar] = T.obstacles_of(task)
    assert bar.name == 'bar' and bar.center == (0.50, 0.12, 0.14) and bar.size == (0.06, 0.36, 0.02)
    assert bar.yaw == pytest.approx(0.3) and bar.bottom == pytest.approx(0.13)
    assert T.obstacles_of(T.load_task('rod_in_box')) == []
    with pytest.raises(T.TaskError, match="obstacle 'post' needs a center and a positive size"):
        T.obstacles_of(_named(tmp_path, 'post', '[{name: post, center: [0.5, 0.1, 0.1], size: [0.1, 0.0, 0.1]}]'))


def test_rectangles_overlap_turned_or_not():
    square = T._rectangle(0.0, 0.0, 1.0, 1.0, 0.0)
    assert T._polygons_overlap(square, T._rectangle(0.9, 0.0, 1.0, 1.0, 0.0))
    assert not T._polygons_overlap(square, T._rectangle(1.1, 0.0, 1.0, 1.0, 0.0))
    # a diamond whose corner reaches in past the square's corner region only along the diagonal
    assert not T._polygons_overlap(square, T._rectangle(1.2, 1.2, 1.0, 1.0, math.pi / 4))
    assert T._polygons_overlap(square, T._rectangle(1.1, 0.0, 1.0, 1.0, math.pi / 4))


def test_a_grasp_is_blocked_by_an_obstacle_in_the_hand_s_way_down_and_by_no_other(tmp_path):
    # the hand's footprint (start.hand_footprint): 0.064 along the rod (x at yaw 0), 0.208 across it
    over = _named(tmp_path, 'over', '[{name: bar, center: [0.50, 0.10, 0.14], size: [0.36, 0.06, 0.02]}]')
    assert "meets the fixed obstacle 'bar'" in T.grasp_blocked(over, 0.50, 0.10, 0.01, 0.0)
    assert "meets the fixed obstacle 'bar'" in T.grasp_blocked(over, 0.50, 0.10 + 0.104 + 0.029, 0.01, 0.0)
    assert T.grasp_blocked(over, 0.50, 0.10 + 0.104 + 0.031, 0.01, 0.0) == ''   # the footprint ends short of it
    assert T.grasp_blocked(over, 0.72, 0.10, 0.01, 0.0) == ''                   # beyond the bar's end
    high = _named(tmp_path, 'high', '[{name: shelf, center: [0.50, 0.10, 0.25], size: [0.36, 0.06, 0.02]}]')
    assert T.grasp_blocked(high, 0.50, 0.10, 0.01, 0.0) == ''                   # above the transit height (0.18)
    low = _named(tmp_path, 'low', '[{name: kerb, center: [0.50, 0.10, 0.005], size: [0.36, 0.06, 0.01]}]')
    assert T.grasp_blocked(low, 0.50, 0.10, 0.03, 0.0) == ''                    # below the grasp
