"""Where the settings live: each in one file. The two task files include common.yaml (what they
share, written once); the emulated world's physics and cameras are mde_core's world.yaml, which
the task geometry, the simulator model, the emulator and the franka backend all read."""
import importlib.resources

import pytest
import yaml
from mde_core.scene_mjcf import physics_options

from mde_core import tasks as T


def _file(pkg, *parts):
    return yaml.safe_load((importlib.resources.files(pkg).joinpath(*parts)).read_text())


def test_the_shared_parts_are_written_once_and_both_tasks_have_them():
    common = _file('mde_core', 'tasks', 'common.yaml')
    for name in T.TASK_NAMES:
        own = _file('mde_core', 'tasks', f'{name}.yaml')
        assert own['include'] == 'common.yaml'
        for key in ('workspace', 'transit_height', 'table', 'rods'):
            assert key not in own, f'{name}.yaml repeats {key}'
            assert T.load_task(name).raw[key] == common[key]
        task = T.load_task(name)
        # a mapping merges key by key: the task's own start ranges and the shared ones
        assert task.start['view_margin'] == common['start']['view_margin']
        assert task.start['rod_x'] == own['start']['rod_x']
        assert task.raw['generators']['drop']['offsets'] == own['generators']['drop']['offsets']
        assert task.raw['generators']['drop']['heights'] == common['generators']['drop']['heights']
        assert task.raw['planner']['eps'] == own['planner']['eps']
        assert task.raw['planner']['d_max'] == common['planner']['d_max']
        for key in ('physics', 'cameras'):
            assert key not in own and key not in common and key not in task.raw


def test_the_task_file_wins_over_what_it_includes_and_a_missing_include_is_named(tmp_path):
    (tmp_path / 'base.yaml').write_text('transit_height: 0.18\nstart: {a: 1, b: [1, 2]}\n')
    (tmp_path / 'mine.yaml').write_text('include: base.yaml\nstart: {b: [3]}\ntransit_height: 0.2\n')
    raw = T._read_task_file(tmp_path / 'mine.yaml')
    assert raw == {'transit_height': 0.2, 'start': {'a': 1, 'b': [3]}}
    (tmp_path / 'bad.yaml').write_text('include: nowhere.yaml\n')
    with pytest.raises(T.TaskError, match="includes 'nowhere.yaml', which does not exist"):
        T._read_task_file(tmp_path / 'bad.yaml')


def test_a_task_file_without_a_container_or_with_a_bad_rod_size_is_refused_by_name(tmp_path):
    box = T._read_task_file(T.task_dir() / 'rod_in_box.yaml')
    no_container = {k: v for k, v in box.items() if k not in ('box', 'drawer')}
    (tmp_path / 'bare.yaml').write_text(yaml.safe_dump(no_container))
    with pytest.raises(T.TaskError, match='bare.yaml has neither a box nor a drawer section'):
        T.load_task(str(tmp_path / 'bare.yaml'))
    flat = dict(box, rods=[dict(box['rods'][0], size=[0.2, 0.02])] + box['rods'][1:])
    (tmp_path / 'flat.yaml').write_text(yaml.safe_dump(flat))
    with pytest.raises(T.TaskError, match=r"flat.yaml: rod 'rod_0' has a size of 2 numbers, not 3"):
        T.load_task(str(tmp_path / 'flat.yaml'))
    assert T.load_task(str(T.task_dir() / 'rod_in_box.yaml')).box is not None   # the shipped file itself loads by path


def test_physics_and_cameras_have_one_home_the_bridge_s_world_file():
    world = _file('mde_core', 'config', 'world.yaml')
    for name in T.TASK_NAMES:
        task = T.load_task(name)
        assert task.physics == world['physics'] and task.cameras == world['cameras']
        assert physics_options(task, {'timestep': 0.005})['timestep'] == 0.005
        assert physics_options(task)['noslip_iterations'] == world['physics']['noslip_iterations']
    # the overhead view of the start distribution is the camera's
    cam = world['cameras']['overhead']
    (x0, x1), _ = T.load_task('rod_in_box').overhead_view(0.0)
    assert (x0 + x1) / 2 == pytest.approx(cam['pos'][0])


def test_the_readers_take_the_world_file_s_values(monkeypatch):
    pytest.importorskip('mujoco')
    from mde_models.models import make_model
    from panda_bridge.backends import FrankaInterfaceBackend, FrankaSkillConfig
    from panda_emulation.arm import ArmConfig, load_arm_config
    world = _file('mde_core', 'config', 'world.yaml')
    franka = _file('panda_bridge', 'config', 'franka.yaml')
    b = FrankaInterfaceBackend('rod_in_box', arm=object())
    assert b.cfg == FrankaSkillConfig(**franka['skills'], grip_force=world['physics']['grip_force'])
    assert ArmConfig.from_yaml() == ArmConfig(**load_arm_config()['model'])
    drawer = T.load_task('rod_in_drawer')
    sim = make_model('simulator', workers=1)
    scene = sim.scene(drawer)
    # the simulator's own coarse step (models.yaml), the world's wood (world.yaml): a denser wood
    # in the world file makes the simulator's drawer tray heavier (its wooden parts in proportion, the
    # handle not)
    assert scene.model.opt.timestep == pytest.approx(sim.options['timestep'])
    mass = float(scene.model.body('drawer').mass[0])
    T.world_config()
    heavier = {**T._WORLD, 'physics': {**T._WORLD['physics'], 'wood_density': 2 * world['physics']['wood_density']}}
    monkeypatch.setattr(T, '_WORLD', heavier)
    heavy = make_model('simulator', workers=1).scene(drawer)
    assert 1.5 * mass < float(heavy.model.body('drawer').mass[0]) < 2 * mass
