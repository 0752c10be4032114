"""`./mde collect --direct`: over worker processes the bag is the one a single process writes, and
with `--perceive` its states are perception's of the D435-class frames (calibrated camera poses),
with the emulator's true states beside them."""
import numpy as np
import pytest

pytestmark = pytest.mark.slow


def _rows(path):
    from mde_estimators.bags import read_transitions
    return read_transitions([path])


def test_perceived_direct_collection_is_the_same_over_two_workers_and_records_perception(tmp_path):
    from mdecli.collect import collect_direct
    one, two = tmp_path / 'one', tmp_path / 'two'
    # training seeds (config/seeds.yaml); two short box episodes
    assert collect_direct('rod_in_box', 2, str(one), seed=61, quiet=True, perceive=True, workers=1) == 0
    assert collect_direct('rod_in_box', 2, str(two), seed=61, quiet=True, perceive=True, workers=2) == 0
    a, b = _rows(one), _rows(two)
    assert len(a) >= 4 and len(a) == len(b)
    for x, y in zip(a, b):
        assert x.transition.episode_id == y.transition.episode_id and x.transition.step == y.transition.step
        assert str(x.transition.skill) == str(y.transition.skill)
        for s, t in ((x.transition.state, y.transition.state), (x.transition.next_state, y.transition.next_state)):
            for o in s.rods():
                np.testing.assert_allclose(o.position, t.object(o.name).position, atol=1e-9)
    # perceived, not true: every rod reported, off its true pose by perception's error (not zero,
    # within the flat and held rods' bounds of bench/results/perception_sensor_model.md)
    errors = []
    for r in a:
        for seen, truth in ((r.transition.state, r.true_state), (r.transition.next_state, r.true_next_state)):
            assert truth is not None
            assert {o.name for o in seen.rods()} == {o.name for o in truth.rods()}
            for o in truth.rods():
                errors.append(float(np.linalg.norm(seen.object(o.name).position - o.position)))
                assert seen.object(o.name).held == o.held
    assert 0.0 < np.median(errors) < 0.005, errors
    assert max(errors) < 0.05, errors


def test_direct_collection_refuses_a_worker_count_below_one(tmp_path, capsys):
    from mdecli.collect import collect_direct
    assert collect_direct('rod_in_box', 1, str(tmp_path / 'x'), workers=0, quiet=True) == 2
    assert '--workers must be at least 1' in capsys.readouterr().err
    assert not (tmp_path / 'x').exists()


def test_a_direct_episode_in_rod_under_bar_draws_no_grasp_under_the_bar(tmp_path):
    """The planner is offered no blocked grasp (the pick generator leaves them out), so the
    collection draws none either: every pick of an episode is one the hand can come down to."""
    from mde_core.tasks import grasp_blocked, load_task

    from mdecli.collect import collect_direct
    task = load_task('rod_under_bar')
    out = tmp_path / 'bar'
    assert collect_direct('rod_under_bar', 2, str(out), seed=62, quiet=True, workers=1) == 0
    picks = [r.transition.skill for r in _rows(out) if r.transition.skill.skill == 'pick']
    assert picks
    for call in picks:
        assert grasp_blocked(task, *(float(v) for v in call.params[:4])) == '', call
