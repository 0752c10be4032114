"""bench/executed_steps.py: false holds and the goals missed with every step inside its d_max,
from an eval folder's runs and the records `./mde eval` kept of them (mdecli.eval.keep_record), or
the live search records of older runs."""
import json

from mdecli.eval import keep_record, kept_name

PICK = 'pick(rod_0, [0.5, 0.1, 0.01, 0.0])'
HIGH = 'lift_and_drop(box, [0.5, -0.25, 0.294, 0.0])'
LOW = 'lift_and_drop(box, [0.5, -0.25, 0.125, 0.0])'


def _step(action, model, d, d_hat, d_max, ok=True):
    return {'step': 1, 'action': action, 'model': model, 'succeeded': ok, 'deviation': d, 'd_hat': d_hat,
            'd_max': d_max, 'exceeded': d > d_max if isinstance(d, float) else False, 'arm': 'done'}


def _record(steps):
    """A search record's fields around the execution (what the kept record leaves out among them)."""
    return {'goal': {'task': 'rod_in_box'}, 'models': ['simulator', 'a'], 'graph': {'nodes': [{'id': 0, 'state': {}}]},
            'expansions': [{'queue': 0, 'node': 0, 'g': 0.0, 'actions': [{'action': PICK, 'model': 'a', 'result': 'new'}]}],
            'result': {'plan_found': True}, 'execution': {'open_loop': True, 'notes': [], 'steps': steps, 'replans': []}}


def _folder(tmp_path, runs, *, kept=False):
    """An eval folder: each run's record live at its search_record, or (kept) only in the folder,
    through eval.py's own writer, its search_record gone as in a clone; one run with neither."""
    rows = []
    for i, (method, reached, steps) in enumerate(runs):
        rec = tmp_path / f'record{i}.json'
        if not kept:
            rec.write_text(json.dumps(_record(steps)))
        rows.append({'task': 'rod_in_box', 'method': method, 'seed': i, 'executed': True,
                     'goal_reached_true': reached, 'search_record': str(rec),
                     'kept_record': keep_record(tmp_path, kept_name('rod_in_box', i, method), _record(steps)) if kept else None})
    rows.append({'task': 'rod_in_box', 'method': 'one_queue', 'seed': 99, 'executed': True,
                 'goal_reached_true': False, 'search_record': 'runs/search/gone.json'})
    (tmp_path / 'runs.json').write_text(json.dumps(rows))
    return tmp_path


def _runs():
    return [
        # reached, low release
        ('one_queue', True, [_step(PICK, 'simulator', 0.004, 0.010, 0.03), _step(LOW, 'a', 0.010, 0.012, 0.08)]),
        # missed, every step inside d_max: the kind of miss a looser d_max than the task needs gives
        ('one_queue', False, [_step(PICK, 'simulator', 0.005, 0.012, 0.03), _step(HIGH, 'a', 0.070, 0.073, 0.08)]),
        # missed with a false hold on the drop (d_hat < d_max <= d): not counted as inside d_max
        ('one_queue', False, [_step(PICK, 'simulator', 0.005, 0.012, 0.03), _step(HIGH, 'a', 0.091, 0.069, 0.08)]),
        # no preconditions (random): d_hat 'nan', never a false hold
        ('random', False, [_step(PICK, 'a', 0.050, 'nan', 0.03)]),
    ]


def test_false_holds_and_misses_inside_d_max_are_told_apart(tmp_path, bench_script):
    folder = _folder(tmp_path, _runs())
    text = bench_script('executed_steps').report(folder)
    assert '1 executed runs left out' in text and 'rod_in_box one_queue seed 99' in text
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


def test_the_table_comes_from_the_records_the_eval_kept(tmp_path, bench_script):
    """A clone has none of the live search records: the kept ones make the same table."""
    script = bench_script('executed_steps')
    (tmp_path / 'live').mkdir()
    (tmp_path / 'kept').mkdir()
    live = script.report(_folder(tmp_path / 'live', _runs()))
    kept_folder = _folder(tmp_path / 'kept', _runs(), kept=True)
    assert not list(kept_folder.glob('record*.json'))
    assert sorted(p.name for p in (kept_folder / 'records').iterdir()) == [
        'rod_in_box_0_one_queue.json.gz', 'rod_in_box_1_one_queue.json.gz', 'rod_in_box_2_one_queue.json.gz',
        'rod_in_box_3_random.json.gz']
    kept = script.report(kept_folder)
    assert '7 executed steps of 5 runs; 1 executed runs left out' in kept and 'rod_in_box one_queue seed 99' in kept
    assert kept.split('\n', 4)[4] == live.split('\n', 4)[4]   # all but the lines that name the folder
    assert script.main(['--eval', str(kept_folder)]) == 0
    assert (kept_folder / 'executed_steps.md').read_text() == kept
