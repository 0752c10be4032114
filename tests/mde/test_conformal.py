"""Preconditions with a stated risk (mde_estimators.conformal): the binomial bounds, the two
calibration rules on exchangeable synthetic data, too few rows, and the calibrated offset as the
artifacts apply it."""
import json
import shutil

import numpy as np
import pytest
from mde_estimators.conformal import binomial_interval, binomial_upper, calibrate, rows_needed


def test_clopper_pearson_bounds_match_the_beta_quantiles():
    beta = pytest.importorskip('scipy.stats').beta
    for k, n in ((0, 10), (0, 299), (3, 100), (12, 2000), (40, 41)):
        assert binomial_upper(k, n, 0.95) == pytest.approx(beta.ppf(0.95, k + 1, n - k), abs=1e-9)
        lo, hi = binomial_interval(k, n, 0.95)
        assert hi == pytest.approx(beta.ppf(0.975, k + 1, n - k), abs=1e-9)
        assert lo == (0.0 if k == 0 else pytest.approx(beta.ppf(0.025, k, n - k + 1), abs=1e-9))
    assert rows_needed(0.01, 0.95) == 299 and binomial_upper(0, 299) <= 0.01 < binomial_upper(0, 298)


def _pair(rng, n):
    """An MDE's raw estimate and the true deviation: the estimate is informative but noisy,
    under the deviation about a third of the time."""
    d_hat = rng.uniform(0.0, 0.08, n)
    d = np.maximum(d_hat + rng.normal(0.004, 0.01, n), 0.0)
    return d_hat, d


@pytest.mark.parametrize('method', ['risk', 'quantile'])
def test_the_false_hold_rate_on_fresh_rows_stays_within_alpha(method):
    """Exchangeable calibration and test rows: the test rows' false-hold rate exceeds alpha in at
    most about 1 - confidence of the draws (risk), its mean stays below alpha (quantile); without
    calibration the same estimates hold falsely several times as often."""
    rng = np.random.default_rng(7)
    d_max, alpha = 0.03, 0.02
    rates, raw_rates, held = [], [], []
    for _ in range(60):
        d_hat, d = _pair(rng, 1500)
        c = calibrate(d_hat, d, d_max, alpha=alpha, confidence=0.9, method=method)
        assert c.certified and 0.0 < c.threshold
        t_hat, t_d = _pair(rng, 20000)
        rates.append(float(np.mean((t_hat < c.threshold) & (t_d >= d_max))))
        raw_rates.append(float(np.mean((t_hat < d_max) & (t_d >= d_max))))
        held.append(float(np.mean(t_hat < c.threshold)))
    rates_a = np.array(rates)
    if method == 'risk':
        assert np.mean(rates_a > alpha) <= 0.2, rates
    assert rates_a.mean() <= alpha, rates
    assert np.mean(raw_rates) > 2 * alpha          # the raw estimates need it
    assert np.mean(held) > 0.05                     # and it still lets rows hold


def test_risk_refuses_fewer_good_rows_than_the_residual_quantile():
    rng = np.random.default_rng(3)
    d_hat, d = _pair(rng, 3000)
    risk = calibrate(d_hat, d, 0.03, alpha=0.01, method='risk')
    quantile = calibrate(d_hat, d, 0.03, alpha=0.01, method='quantile')
    assert risk.threshold > quantile.threshold and risk.holds > quantile.holds
    assert risk.bound <= 0.01


def test_a_larger_alpha_lets_more_rows_hold():
    rng = np.random.default_rng(5)
    d_hat, d = _pair(rng, 2000)
    ts = [calibrate(d_hat, d, 0.03, alpha=a).threshold for a in (0.005, 0.01, 0.03, 0.1)]
    assert ts == sorted(ts) and ts[0] < ts[-1]


def test_too_few_rows_never_hold_and_say_how_many_more_are_needed():
    rng = np.random.default_rng(1)
    d_hat, d = _pair(rng, 120)
    c = calibrate(d_hat, d, 0.03, alpha=0.01, confidence=0.95)
    assert not c.certified and c.threshold == 0.0 and c.holds == 0
    assert c.rows_needed == 299 and c.offset == pytest.approx(0.03)


def test_a_model_that_is_always_wrong_never_holds():
    d_hat = np.linspace(0.0, 0.2, 600)
    d = np.full(600, 0.1)                           # every row is off by more than d_max
    c = calibrate(d_hat, d, 0.03, alpha=0.01)
    assert c.certified and c.holds <= 1 and c.false_holds <= 1


def test_bad_arguments_are_refused_with_what_was_wrong():
    with pytest.raises(ValueError, match='unknown calibration method'):
        calibrate(np.zeros(3), np.zeros(3), 0.03, method='guess')
    with pytest.raises(ValueError, match='alpha and confidence'):
        calibrate(np.zeros(3), np.zeros(3), 0.03, alpha=1.5)
    with pytest.raises(ValueError, match='3 estimates for 2 labels'):
        calibrate(np.zeros(3), np.zeros(2), 0.03)


def test_the_artifact_serves_the_calibrated_estimate(tmp_path, small_bags):
    """An offset in metadata.json moves every d_hat of its pair (clipped at 0 first), and only its
    pair; a malformed one is refused naming the file."""
    from mde_estimators.artifacts import default_artifact_dir
    from mde_estimators.bags import read_transitions
    from mde_estimators.errors import ArtifactError
    from mde_estimators.inference import DeviationEstimator
    src = default_artifact_dir()
    dst = tmp_path / 'calibrated'
    shutil.copytree(src, dst)
    meta = json.loads((dst / 'metadata.json').read_text())
    for e in meta['estimators']:
        if (e['skill'], e['model']) == ('pick', 'simulator'):
            e['precondition'] = {'offset': 0.012, 'alpha': 0.01}
    (dst / 'metadata.json').write_text(json.dumps(meta))
    records = [r.transition for r in read_transitions([small_bags[1]])]
    picks = [t for t in records if t.skill.skill == 'pick'][:8]
    assert picks
    raw, cal = DeviationEstimator.load(src), DeviationEstimator.load(dst)
    states, calls = [t.state for t in picks], [t.skill for t in picks]
    a = raw.predict('simulator', states, calls, 'rod_in_box')
    b = cal.predict('simulator', states, calls, 'rod_in_box')
    assert np.allclose(b, np.maximum(a, 0.0) + 0.012)
    assert np.allclose(raw.predict('analytical_pick_place', states, calls, 'rod_in_box'),
                       cal.predict('analytical_pick_place', states, calls, 'rod_in_box'))
    assert cal.calibration('pick', 'simulator') == {'offset': 0.012, 'alpha': 0.01}
    # the shipped MDEs keep their thresholds, their risk stated (./mde conformal --method none)
    shipped = raw.calibration('pick', 'simulator')
    assert shipped['method'] == 'none' and shipped['offset'] == 0.0 and 0.0 < shipped['bound'] < 1.0
    e = next(e for e in meta['estimators'] if e.get('precondition'))
    e['precondition']['offset'] = 'a lot'
    (dst / 'metadata.json').write_text(json.dumps(meta))
    with pytest.raises(ArtifactError, match='precondition.offset must be a finite number'):
        DeviationEstimator.load(dst)


def test_the_command_calibrates_an_artifact_on_the_calibration_split_only(tmp_path, small_bags, capsys):
    """`./mde conformal` on a small bag of the calibration range: too few rows to prove 1 %, so every
    pair never holds and says how many rows it needs; at a loose risk the same rows prove
    thresholds, the service's estimator serves them, and the test table puts false holds beside
    alpha. Bags of another range, and a malformed alpha, are refused with what was wrong."""
    from mde_estimators.bags import read_transitions
    from mde_estimators.inference import DeviationEstimator

    from mdecli.conformal import conformal
    cal = str(small_bags[0].parent / 'box_cal_small')
    assert conformal(None, [str(small_bags[0])], str(tmp_path / 'wrong')) == 2
    assert 'calibration range [60000, 69999]' in capsys.readouterr().err
    assert conformal(None, [cal], str(tmp_path / 'bad'), alpha=1.5) == 2
    assert '--alpha must lie in' in capsys.readouterr().err

    strict = tmp_path / 'strict'
    assert conformal(None, [cal], str(strict), test_bags=[str(small_bags[1])]) == 0
    est = DeviationEstimator.load(strict)
    meta = json.loads((strict / 'metadata.json').read_text())
    assert meta['precondition_calibration']['alpha'] == 0.01 and meta['precondition_calibration']['calibration_bags'] == ['box_cal_small']
    pick = est.calibration('pick', 'simulator')
    assert not pick['certified'] and pick['rows_needed'] == 299 and pick['n'] < 299
    assert f"no: {299 - pick['n']} more rows needed" in (strict / 'preconditions.md').read_text()
    rows = [r.transition for r in read_transitions([small_bags[1]])]
    picks = [t for t in rows if t.skill.skill == 'pick']
    d_hat = est.predict('simulator', [t.state for t in picks], [t.skill for t in picks], 'rod_in_box')
    assert (d_hat >= est.d_max('pick', 'simulator')).all()       # never holds
    assert 'within alpha (95 % upper bound)' in (strict / 'accuracy.md').read_text()

    loose = tmp_path / 'loose'
    assert conformal(None, [cal], str(loose), alpha=0.2, confidence=0.5) == 0
    est = DeviationEstimator.load(loose)
    pick = est.calibration('pick', 'analytical_pick_place')
    assert pick['certified'] and pick['threshold'] > 0.0
    assert pick['bound'] <= 0.2 + 1e-9
    d_hat = est.predict('analytical_pick_place', [t.state for t in picks], [t.skill for t in picks], 'rod_in_box')
    raw = DeviationEstimator.load().predict('analytical_pick_place', [t.state for t in picks], [t.skill for t in picks],
                                            'rod_in_box')
    assert np.allclose(d_hat, np.maximum(np.maximum(raw, 0.0) + pick['offset'], 0.0))
