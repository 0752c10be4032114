"""bench/bench_models.py's accuracy table: d per skill and model."""

import pytest
from helpers import call, rod, scene
from mde_core.tasks import load_task
from mde_core.world import Transition
from mde_models.models import make_model


def test_accuracy_table_is_zero_for_the_model_that_produced_the_observations(bench_script):
    bench = bench_script('bench_models')
    task = load_task('rod_in_box')
    s = scene(task, [rod(task, 'rod_0', 0.50, 0.10, 0.0), rod(task, 'rod_1', 0.45, 0.25, 0.0)])
    c = call('pick', 'rod_0', 0.50, 0.10, 0.01, 0.0)
    observed = make_model('analytical_pick_place').predict_one(s, c, task).next_state
    bad = call('pick', 'rod_0', 0.50, 0.30, 0.01, 0.0)  # not on the rod: no model predicts it
    rows = bench.accuracy_table([Transition(s, c, observed, task='rod_in_box'),
                                 Transition(s, bad, s, task='rod_in_box')],
                                models=['analytical_pick_place', 'analytical_drawer'])
    by_model = {r['model']: r for r in rows}
    assert by_model['analytical_pick_place']['mean_d'] == pytest.approx(0.0)
    assert by_model['analytical_pick_place']['n'] == 1 and by_model['analytical_pick_place']['not_applicable'] == 1
    # the drawer model leaves the rod on the table: half the lift counts
    assert by_model['analytical_drawer']['mean_d'] == pytest.approx(0.5 * (task.transit_height - 0.01))
    assert '| pick | analytical_drawer | 1 | 1 |' in bench.accuracy_markdown(rows)
