"""MDE ensembles (`./mde ensemble`): members of several training seeds as one artifact whose
estimate is their mean plus kappa times their spread, kappa chosen on validation bags."""
import json

import numpy as np
import pytest

torch = pytest.importorskip('torch')


@pytest.fixture(scope='module')
def members(tmp_path_factory, small_bags):
    """Two artifact sets from the same small bag, training seeds 0 and 1 (briefly trained)."""
    from mde_estimators.network import TrainConfig

    from mdecli.train import train
    out = []
    for seed in (0, 1):
        d = tmp_path_factory.mktemp('member') / f'seed{seed}'
        assert train([str(small_bags[0])], str(d), quiet=True, models=['analytical_pick_place', 'simulator'],
                     config=TrainConfig(max_epochs=40, patience=10, seed=seed)) == 0
        out.append(d)
    return out


def test_kappa_is_the_lowest_score_on_the_grid_and_the_smaller_on_a_tie():
    from mdecli.ensemble import choose_kappa
    d_max = 0.029
    # two members; row 0: a true violation (d 0.05) the mean lets through (0.025) but not with half
    # its spread (0.01) added; row 1: a true hold (d 0.01, mean 0.015, spread 0.005) refused at kappa 3
    ys = np.array([[0.015, 0.010], [0.035, 0.020]])
    d = np.array([0.05, 0.01])
    kappa, rows = choose_kappa(ys, d, d_max)
    by = {r['kappa']: r for r in rows}
    assert by[0.0]['false_holds'] == 1 and by[0.0]['false_refusals'] == 0
    assert by[0.5]['false_holds'] == 0 and by[0.5]['false_refusals'] == 0
    assert kappa == 0.5          # the smallest kappa of the zero-score ones
    assert by[3.0]['false_refusals'] == 1


def test_an_ensemble_artifact_loads_and_estimates_mean_plus_kappa_spread(members, small_bags, tmp_path):
    from mde_estimators.artifacts import load_artifacts, save_ensemble
    from mde_estimators.bags import read_transitions
    from mde_estimators.errors import MdeError
    from mde_estimators.features import features
    from mde_estimators.inference import DeviationEstimator
    a, b = (DeviationEstimator.load(m) for m in members)
    kappas = {('pick', 'simulator'): 1.5}
    out = save_ensemble(tmp_path / 'ens', members, kappas, chosen_on={'validation_bags': ['v']})
    ens = DeviationEstimator.load(out)
    meta = json.loads((out / 'metadata.json').read_text())
    assert [m['seed'] for m in meta['ensemble']['members']] == [0, 1]
    recs = [r for r in read_transitions([small_bags[1]]) if r.transition.skill.skill == 'pick'][:8]
    states, calls = [r.transition.state for r in recs], [r.transition.skill for r in recs]
    raw = [load_artifacts(m).nets for m in members]
    idx, x = features(states, calls, 'rod_in_box')['pick']
    for model, kappa in (('simulator', 1.5), ('analytical_pick_place', 0.0)):
        ya, yb = a.predict(model, states, calls, 'rod_in_box'), b.predict(model, states, calls, 'rod_in_box')
        # each member's own estimate before its clip at 0, then their mean and spread, then the clip
        ra, rb = (np.empty(len(recs)) for _ in range(2))
        with torch.no_grad():
            ra[idx], rb[idx] = raw[0][('pick', model)].forward(x), raw[1][('pick', model)].forward(x)
        np.testing.assert_allclose(np.maximum(ra, 0.0), ya, atol=1e-6)   # the members' own predictions
        np.testing.assert_allclose(np.maximum(rb, 0.0), yb, atol=1e-6)
        want = np.maximum((ra + rb) / 2 + kappa * np.abs(ra - rb) / 2, 0.0)
        got = ens.predict(model, states, calls, 'rod_in_box')
        assert got.shape == (len(recs),) and got.any()
        np.testing.assert_allclose(got, want, atol=1e-5)   # float32 matrix products either way
    # an ensemble of one, or of an ensemble, is refused with a message
    with pytest.raises(MdeError, match='at least 2'):
        save_ensemble(tmp_path / 'x', members[:1], {})
    with pytest.raises(MdeError, match='ensemble already'):
        save_ensemble(tmp_path / 'y', [out, members[0]], {})


def test_the_command_refuses_evaluation_seeds_for_its_choice(members, small_bags, tmp_path, capsys):
    from mdecli.ensemble import ensemble
    # the small bags hold training seeds: accepted, and the table says what was chosen
    assert ensemble([str(m) for m in members], [str(small_bags[1])], str(tmp_path / 'e'), quiet=True) == 0
    table = json.loads((tmp_path / 'e' / 'ensemble.json').read_text())
    assert {(r['skill'], r['model']) for r in table} >= {('pick', 'simulator')}
    assert all(r['chosen']['score'] <= r['plain']['score'] for r in table)
    assert ensemble([str(members[0])], [str(small_bags[1])], str(tmp_path / 'f'), quiet=True) == 2
    assert 'at least 2' in capsys.readouterr().err
