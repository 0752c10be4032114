"""bench/figure4.py: which model evaluated what, from an eval folder's runs and the records
`./mde eval` kept of them (mdecli.eval.keep_record), or the live search records of older runs."""
import gzip
import json

import numpy as np
import pytest
from mde_core.tasks import load_task
from mde_models.models import make_model
from mde_planner.execution import Execution, StepReport
from mde_planner.problem import InProcessEvaluator, RodTaskProblem, RuleOracle, plan_request
from mde_planner.record import SearchLog, execution_record, search_graph
from mde_planner.search import MultiModelSearch

from mdecli.eval import keep_record, kept_fields, kept_name, load_records

TASK = 'rod_in_drawer'
MODELS = ['analytical_pick_place', 'analytical_drawer']


@pytest.fixture(scope='module')
def planned():
    """A search record as the planner node writes one (SearchLog's document, the graph, the execution
    record), of a real multi_queue search in process; the execution's numbers are made up."""
    start = load_task(TASK).start_state(np.random.default_rng(3))
    req = plan_request(task=TASK, method='multi_queue', models=MODELS, seed=3, rods=[r.name for r in start.rods()],
                       timeout_s=60.0)
    log = SearchLog({'task': TASK, 'method': 'multi_queue', 'target_rod': req.target_rod, 'seed': 3, 'models': MODELS})
    search = MultiModelSearch(RodTaskProblem(req.task, start, req.target_rod),
                              InProcessEvaluator({m: make_model(m) for m in MODELS}, TASK, RuleOracle()), req.config,
                              record=log)
    found = search.run()
    assert found.plan_found
    doc = log.document(found, models=MODELS, extra={'graph': search_graph(search)})
    reports = [StepReport(k + 1, s.action, s.model, True, 0.01 * (k + 1), 0.08, 0.02, 'done') for k, s in enumerate(found.steps)]
    doc['execution'] = execution_record(Execution(goal_reached=True, reports=reports), open_loop=False)
    return doc


def _folder(path, doc, *, kept):
    """An eval folder of two start states, open and closed loop, each run's record kept through
    eval.py's own writer (kept) or only live at its search_record (not kept), and one run with neither."""
    path.mkdir()
    live = path / 'live.json'
    live.write_text(json.dumps(doc))
    runs = []
    for seed in (10000, 10001):
        for label, open_loop in (('multi_queue', True), ('multi_queue+closed_loop', False)):
            runs.append({'task': TASK, 'seed': seed, 'method': label, 'open_loop': open_loop, 'executed': True,
                         'goal_reached_true': True, 'plan_time_s': 0.1 + seed % 2, 'evaluations': doc['result']['evaluations'],
                         'search_record': 'runs/search/gone-in-a-clone.json' if kept else str(live),
                         'kept_record': keep_record(path, kept_name(TASK, seed, label), doc) if kept else None})
    runs.append({**runs[0], 'seed': 10002, 'search_record': 'runs/search/gone.json', 'kept_record': None})
    (path / 'runs.json').write_text(json.dumps(runs))
    return path


def test_the_kept_record_holds_what_the_readers_read_and_little_else(planned, tmp_path):
    name = keep_record(tmp_path, kept_name(TASK, 10000, 'multi_queue+closed_loop'), planned)
    assert name == 'records/rod_in_drawer_10000_multi_queue-closed_loop.json.gz'
    kept = json.loads(gzip.decompress((tmp_path / name).read_bytes()))
    assert kept == kept_fields(planned)
    # figure4: the models, each expansion's queue, which model evaluated each action (None: left out)
    assert kept['models'] == planned['models']
    assert [e['queue'] for e in kept['expansions']] == [e['queue'] for e in planned['expansions']]
    assert ([[a['model'] for a in e['actions']] for e in kept['expansions']]
            == [[a['model'] for a in e.get('actions', [])] for e in planned['expansions']])
    assert {e['queue'] for e in kept['expansions']} == {0, 1}
    assert any(a['model'] is None for e in kept['expansions'] for a in e['actions'])
    # executed_steps and figure4: every executed step's action, model, outcome, d, d_hat and d_max
    fields = ('action', 'model', 'succeeded', 'deviation', 'd_hat', 'd_max')
    assert kept['execution']['steps'] == [{k: s[k] for k in fields} for s in planned['execution']['steps']]
    # the node states (graph) and the rest stay in the live record: a small file for git
    whole = len(gzip.compress(json.dumps(planned).encode()))
    assert (tmp_path / name).stat().st_size < min(1000, whole / 4), ((tmp_path / name).stat().st_size, whole)
    # the same record gives the same bytes (no time in the gzip header): a rerun leaves git nothing to commit
    before = (tmp_path / name).read_bytes()
    keep_record(tmp_path, name, planned)
    assert (tmp_path / name).read_bytes() == before


def test_the_table_comes_from_the_kept_records_as_from_the_live_ones(planned, tmp_path, bench_script):
    figure4 = bench_script('figure4')
    kept, live = _folder(tmp_path / 'kept', planned, kept=True), _folder(tmp_path / 'live', planned, kept=False)
    runs = json.loads((kept / 'runs.json').read_text())
    _, sources = load_records(kept, runs, root=tmp_path)
    assert (len(sources['kept']), len(sources['live']), len(sources['neither'])) == (4, 0, 1)
    tables = {}
    for folder in (kept, live):
        assert figure4.main(['--eval', str(folder), '--closed']) == 0
        text = (folder / 'figure4.md').read_text()
        assert (folder / 'figure4.png').stat().st_size > 5000
        tables[folder.name] = text.split('\n', 3)[3].replace(str(folder), 'DIR')   # after the header
        header = text.splitlines()[2]
        assert '5 runs' in header and f'1 with neither ({TASK} multi_queue seed 10002)' in header
    assert tables['kept'] == tables['live']
    assert '4 from the records the evaluation kept, 0 from live' in (kept / 'figure4.md').read_text()
    assert '0 from the records the evaluation kept, 4 from live' in (live / 'figure4.md').read_text()
    # the expansions by queue and the unevaluated actions are the record's, per plan with a record
    queues = [e['queue'] for e in planned['expansions']]
    unevaluated = sum(a['model'] is None for e in planned['expansions'] for a in e.get('actions', []))
    row, = [line for line in tables['kept'].splitlines() if line.startswith('| multi_queue | 3 |')]
    assert f'anchor {queues.count(0):.1f}, {MODELS[1]} {queues.count(1):.1f} | {unevaluated:.1f} |' in row
    # the closed-loop runs' executed steps by the model that planned them
    steps = planned['execution']['steps']
    closed, = [line for line in tables['kept'].splitlines() if '| multi_queue+closed_loop |' in line]
    assert f'| {TASK} | multi_queue+closed_loop | {2 * len(steps)} | 0 |' in closed
