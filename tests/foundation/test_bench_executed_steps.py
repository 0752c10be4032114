"""bench/executed_steps.py: false holds and the goals missed with every step inside its d_max,
from an eval folder's runs and search records."""
import json


def _step(action, model, d, d_hat, d_max, ok=True):
    return {'action': action, 'model': model, 'succeeded': ok, 'deviation': d, 'd_hat': d_hat, 'd_max': d_max}


def _folder(tmp_path, runs):
    rows = []
    for i, (method, reached, steps) in enumerate(runs):
        rec = tmp_path / f'record{i}.json'
        rec.write_text(json.dumps({'execution': {'steps': steps}}))
        rows.append({'task': 'rod_in_box', 'method': method, 'seed': i, 'executed': True,
                     'goal_reached_true': reached, 'search_record': str(rec)})
    rows.append({'task': 'rod_in_box', 'method': 'one_queue', 'seed': 99, 'executed': True,
                 'goal_reached_true': False, 'search_record': 'runs/search/gone.json'})
    (tmp_path / 'runs.json').write_text(json.dumps(rows))
    return tmp_path


def test_false_holds_and_misses_inside_d_max_are_told_apart(tmp_path, bench_script):
    pick = 'pick(rod_0, [0.5, 0.1, 0.01, 0.0])'
    high = 'lift_and_drop(box, [0.5, -0.25, 0.294, 0.0])'
    low = 'lift_and_drop(box, [0.5, -0.25, 0.125, 0.0])'
    folder = _folder(tmp_path, [
        # reached, low release
        ('one_queue', True, [_step(pick, 'simulator', 0.004, 0.010, 0.03), _step(low, 'a', 0.010, 0.012, 0.08)]),
        # missed, every step inside d_max: the kind of miss a looser d_max than the task needs gives
        ('one_queue', False, [_step(pick, 'simulator', 0.005, 0.012, 0.03), _step(high, 'a', 0.070, 0.073, 0.08)]),
        # missed with a false hold on the drop (d_hat < d_max <= d): not counted as inside d_max
        ('one_queue', False, [_step(pick, 'simulator', 0.005, 0.012, 0.03), _step(high, 'a', 0.091, 0.069, 0.08)]),
        # no preconditions (random): d_hat 'nan', never a false hold
        ('random', False, [_step(pick, 'a', 0.050, 'nan', 0.03)]),
    ])
    text = bench_script('executed_steps').report(folder)
    assert '1 executed runs left out' in text
    rows = {tuple(c.strip() for c in line.split('|')[1:4]): line for line in text.splitlines() if line.startswith('| ')}
    drop = rows[('one_queue', 'rod_in_box', 'lift_and_drop / a')].split('|')
    assert [c.strip() for c in drop[4:10]] == ['3', '70', '69', '80', '1', '1']
    assert rows[('random', 'rod_in_box', 'pick / a')].split('|')[9].strip() == '-'
    miss = [line for line in text.split('## Goals missed')[1].splitlines() if line.startswith('| one_queue')]
    assert miss == ['| one_queue | rod_in_box | 1 | 3 | 0.294-0.294 (median 0.294, 1) | 0.125-0.125 (median 0.125, 1) |']
    assert not any(line.startswith('| random') for line in text.split('## Goals missed')[1].splitlines())


def test_a_folder_without_runs_is_refused_with_a_message(tmp_path, capsys, bench_script):
    assert bench_script('executed_steps').main(['--eval', str(tmp_path)]) == 2
    assert 'no runs.json' in capsys.readouterr().err
