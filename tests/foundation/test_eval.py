"""`./mde eval`: its tables and plots from runs, and one short run across the real graph."""
from __future__ import annotations

import json
import math
import os
import pathlib
import statistics
import subprocess

import pytest
from mde_core.tasks import load_task

from mdecli.eval import methods_for, plan_order, plot, summarize_runs, write_tables

ROOT = pathlib.Path(__file__).resolve().parents[2]


def run(method, seed, t, found=True, goal=True, true=True, evals=None, status='goal', load=(1.0, 1.5)):
    r = {'task': 'rod_in_box', 'seed': seed, 'method': method, 'status': status, 'plan_found': found,
         'plan_time_s': t, 'expansions': 3, 'evaluations': evals or {'simulator': 10},
         'evaluations_by_skill': {'pick/simulator': 6, 'lift_and_drop/simulator': 4}, 'overhead_s': 0.001,
         'executed': found, 'goal_reached': goal, 'goal_reached_true': true if found else None}
    if load is not None:
        r['load_start'], r['load_end'] = load
    return r


def test_methods_expand_single_model_to_each_model_of_the_task():
    methods = methods_for(load_task('rod_in_drawer'), None)
    paper = ['multi_queue', 'one_queue', 'random', 'single_model (simulator)',
             'single_model (analytical_pick_place)', 'single_model (analytical_drawer)']
    # the paper's methods run open loop (its execution); each of them closed loop beside them on
    # the same seeds, where a cheap model alone recovers by retrying
    assert [m[0] for m in methods] == paper + [m + '+closed_loop' for m in paper]
    assert [m[3] for m in methods] == [True] * 6 + [False] * 6
    assert methods_for(load_task('rod_in_box'), ['single_model:simulator']) == [
        ('single_model (simulator)', 'single_model', ['simulator'], True)]
    assert methods_for(load_task('rod_in_box'), ['single_model:simulator+closed_loop']) == [
        ('single_model (simulator)+closed_loop', 'single_model', ['simulator'], False)]


def _steps(*ds):
    """Executed steps with these deviations (None: not comparable), each with d_max 0.03."""
    return [{'skill': 'pick', 'model': 'simulator', 'd': d, 'd_max': 0.03, 'd_hat': 0.01} for d in ds]


def test_steps_that_went_wrong_are_counted_per_goal_and_the_closed_loop_methods_compared(tmp_path):
    runs = [dict(run('multi_queue+closed_loop', 0, 0.1), steps=_steps(0.01, 0.02), replans=0),
            dict(run('multi_queue+closed_loop', 1, 0.1), steps=_steps(0.01, 0.05, 0.01), replans=1),
            dict(run('single_model (analytical_pick_place)+closed_loop', 0, 0.1), steps=_steps(0.2, None, 0.01, 0.01), replans=2),
            dict(run('single_model (analytical_pick_place)+closed_loop', 1, 0.1, goal=False), steps=_steps(0.2, 0.3), replans=5),
            dict(run('one_queue+closed_loop', 0, 0.1, found=False), steps=[])]
    table = summarize_runs(runs)['rod_in_box']
    mq, an = table['multi_queue+closed_loop'], table['single_model (analytical_pick_place)+closed_loop']
    # a step is wrong where d is over d_max or cannot be judged (None); runs not executed count none
    assert (mq['wrong_steps'], mq['steps_executed'], mq['goals_perceived']) == (1, 5, 2)
    assert (an['wrong_steps'], an['goals_perceived']) == (4, 1)
    text = write_tables(summarize_runs(runs), tmp_path, ['# t'])
    assert '| 1 | 1 | 0.50 |' in text        # multi_queue: 1 replan, 1 wrong step, 0.5 per goal reached
    assert '| 7 | 4 | 4.00 |' in text        # analytical alone: 7 replans, 4 wrong steps, 1 goal
    assert ('Closed loop, steps over d_max per goal reached (fewest first): multi_queue 0.50 (1 step, 2/2 goals, '
            '1 replan); single_model (analytical_pick_place) 4.00 (4 steps, 1/2 goals, 7 replans). '
            'multi_queue has the fewest.') in text
    assert 'multi_queue does not have the fewest' not in text
    worse = [dict(r, steps=_steps(*[0.5] * 5)) if r['method'] == 'multi_queue+closed_loop' else r for r in runs]
    assert ('multi_queue does not have the fewest: single_model (analytical_pick_place) has 4.00 per goal against its '
            '5.00.') in write_tables(summarize_runs(worse), tmp_path, ['# t'])


def test_tables_rates_ratios_and_disagreements(tmp_path):
    runs = [run('single_model (simulator)', 0, 2.0), run('single_model (simulator)', 1, 4.0, goal=False, true=False),
            run('multi_queue', 0, 0.1, evals={'simulator': 1, 'analytical_pick_place': 19}),
            run('multi_queue', 1, 0.3, goal=True, true=False),
            run('one_queue', 0, 1.0, found=False, status='time_limit')]
    table = summarize_runs(runs)
    sim, mq, oq = (table['rod_in_box'][k] for k in ('single_model (simulator)', 'multi_queue', 'one_queue'))
    assert sim['median_plan_time_s'] == pytest.approx(3.0) and sim['goals_perceived'] == 1
    assert sim['evaluations_per_s'] == pytest.approx(20 / 6.0)
    assert mq['disagreements'] == [1] and mq['goals_true'] == 1
    assert oq['plans_found'] == 0 and oq['timeouts'] == 1
    text = write_tables(table, tmp_path, ['# t'])
    assert 'multi_queue plans 15.0x faster than simulator-only' in text
    assert 'disagree on seeds: multi_queue: [1]' in text
    # every method's row says how loaded the machine was over its runs: median [min-max] of the
    # 1-minute load average at each run's start and end
    assert sim['median_load'] == pytest.approx(1.25) and (sim['min_load'], sim['max_load']) == (1.0, 1.5)
    assert '| 1.25 [1.00-1.50] |' in text
    assert 'load average over these runs 1.25 [1.00-1.50] for multi_queue' in text
    assert [p.name for p in plot(runs, table, tmp_path)] == [
        'evaluations_by_skill_and_model.png', 'plans_and_goals.png', 'plan_time.png']
    assert all((tmp_path / n).stat().st_size > 5000 for n in ('plans_and_goals.png', 'plan_time.png'))


def test_runs_go_start_state_by_start_state():
    order = plan_order(['rod_in_box', 'rod_in_drawer'], range(10000, 10002), lambda t: ['multi_queue', f'sim {t}'])
    # every method of a start state before the next start state: a change of load touches them alike
    assert order == [('rod_in_box', 10000, 'multi_queue'), ('rod_in_box', 10000, 'sim rod_in_box'),
                     ('rod_in_box', 10001, 'multi_queue'), ('rod_in_box', 10001, 'sim rod_in_box'),
                     ('rod_in_drawer', 10000, 'multi_queue'), ('rod_in_drawer', 10000, 'sim rod_in_drawer'),
                     ('rod_in_drawer', 10001, 'multi_queue'), ('rod_in_drawer', 10001, 'sim rod_in_drawer')]


def test_runs_recorded_without_a_load_still_make_tables(tmp_path):
    # a runs.json of an earlier version has no load average: its rows say so with a dash
    table = summarize_runs([run('multi_queue', 0, 0.1, load=None), run('single_model (simulator)', 0, 2.0, load=None)])
    text = write_tables(table, tmp_path, ['# t'])
    assert table['rod_in_box']['multi_queue']['median_load'] != table['rod_in_box']['multi_queue']['median_load']
    assert ' | - |' in text and 'multi_queue plans 20.0x faster than simulator-only (median plan time).' in text


@pytest.mark.graph
@pytest.mark.slow
def test_a_short_eval_runs_through_the_graph(tmp_path):
    r = subprocess.run([str(ROOT / 'mde'), 'eval', '--tasks', 'rod_in_box', '--methods', 'single_model:analytical_pick_place',
                        'random', '--seeds', '1', '--no-execute', '--out', str(tmp_path)], cwd=ROOT,
                       capture_output=True, text=True, timeout=300, env=dict(os.environ))
    assert r.returncode == 0, r.stdout + r.stderr
    runs = json.loads((tmp_path / 'runs.json').read_text())
    assert [x['method'] for x in runs] == ['single_model (analytical_pick_place)', 'random']
    assert all(x['plan_found'] and x['seed'] == 10000 and sum(x['evaluations'].values()) > 0 for x in runs)
    # each run's load average is recorded, and the table reports exactly those: median [min-max]
    loads = [x[k] for x in runs for k in ('load_start', 'load_end')]
    assert all(isinstance(v, float) and math.isfinite(v) for v in loads), loads
    results = (tmp_path / 'results.md').read_text()
    for x in runs:
        own = [x['load_start'], x['load_end']]
        assert f'{statistics.median(own):.2f} [{min(own):.2f}-{max(own):.2f}]' in results, (own, results)
    assert 'not executed' in results
    # each run's record kept in the folder (runs/search/ is not in git), readable as the benches read it
    from mdecli.eval import load_records
    records, sources = load_records(tmp_path, runs, root=ROOT)
    assert all((tmp_path / x['kept_record']).is_file() for x in runs) and sources['kept'] == runs
    assert all(rec['expansions'] and rec['models'] and rec['execution'] is None for rec in records), records
