"""Where an expansion's time goes: the planner's phase accounting (timing.PhaseStats) and the MDE
service's timing line that the planner reads back."""
from __future__ import annotations

import numpy as np
import pytest
from mde_core.skills import generate_calls
from mde_core.tasks import load_task
from mde_estimators.inference import DeviationEstimator
from mde_estimators.mde_service import timing_message
from mde_planner.service_evaluator import ServiceEvaluator, mde_timing
from mde_planner.timing import PhaseStats


def test_the_planner_reads_the_mde_services_timing_line():
    msg = timing_message(12, 'simulator', 0.0021, (0.0012, 0.0007))
    assert msg.startswith('12 estimated for simulator in 2.100 ms')
    total, feats, nets = mde_timing(msg)
    assert (total, feats, nets) == pytest.approx((0.0021, 0.0012, 0.0007))
    # an answer of another MDE service (an older one says only the total): no split, no error
    assert mde_timing('12 estimated for simulator in 2.1 ms') is None


def test_phase_accounting_takes_the_critical_path_of_each_exchange():
    st = PhaseStats()
    # three model services at once: the slowest answer is the critical path
    ServiceEvaluator._account(st, 'predict', 3, 1e-4, 2e-4, 5e-3, 1e-4, [1e-3, 3e-3, 2e-3])
    # the MDE answers its requests one after another: all of them are
    ServiceEvaluator._account(st, 'mde', 2, 1e-4, 2e-4, 4e-3, 1e-4, [1e-3, 2e-3], serial=True)
    assert st.seconds['predict.server'] == pytest.approx(3e-3) and st.seconds['predict.server_sum'] == pytest.approx(6e-3)
    assert st.seconds['mde.server'] == pytest.approx(3e-3)
    assert st.counts == {'predict.exchanges': 1, 'predict.requests': 3, 'mde.exchanges': 1, 'mde.requests': 2}
    st.reset()
    assert st.snapshot() == {'seconds': {}, 'counts': {}}


def test_the_estimator_splits_featurisation_from_the_networks():
    est = DeviationEstimator.load(None)
    task = load_task('rod_in_box')
    start = task.start_state(np.random.default_rng(20000))
    calls = generate_calls(start, task)
    est.predict('simulator', [start] * len(calls), calls, task)
    feats, nets = est.last_split
    assert feats > 0 and nets > 0
