"""`./mde eval`: its tables and plots from runs, and one short run across the real graph."""
from __future__ import annotations

import json
import os
import pathlib
import subprocess

import pytest
from mde_core.tasks import load_task

from mdecli.eval import methods_for, plot, summarize_runs, write_tables

ROOT = pathlib.Path(__file__).resolve().parents[2]


def run(method, seed, t, found=True, goal=True, true=True, evals=None, status='goal'):
    return {'task': 'rod_in_box', 'seed': seed, 'method': method, 'status': status, 'plan_found': found,
            'plan_time_s': t, 'expansions': 3, 'evaluations': evals or {'simulator': 10},
            'evaluations_by_skill': {'pick/simulator': 6, 'lift_and_drop/simulator': 4}, 'overhead_s': 0.001,
            'executed': found, 'goal_reached': goal, 'goal_reached_true': true if found else None}


def test_methods_expand_single_model_to_each_model_of_the_task():
    methods = methods_for(load_task('rod_in_drawer'), None)
    assert [m[0] for m in methods] == ['multi_queue', 'one_queue', 'random', 'single_model (simulator)',
                                       'single_model (analytical_pick_place)', 'single_model (analytical_drawer)',
                                       'multi_queue+closed_loop']
    # the paper's methods run open loop; the closed-loop variant beside them on the same seeds
    assert [m[3] for m in methods] == [True] * 6 + [False]
    assert methods_for(load_task('rod_in_box'), ['single_model:simulator']) == [
        ('single_model (simulator)', 'single_model', ['simulator'], True)]
    assert methods_for(load_task('rod_in_box'), ['single_model:simulator+closed_loop']) == [
        ('single_model (simulator)+closed_loop', 'single_model', ['simulator'], False)]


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
    assert [p.name for p in plot(runs, table, tmp_path)] == [
        'evaluations_by_skill_and_model.png', 'plans_and_goals.png', 'plan_time.png']
    assert all((tmp_path / n).stat().st_size > 5000 for n in ('plans_and_goals.png', 'plan_time.png'))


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
    assert 'not executed' in (tmp_path / 'results.md').read_text()
