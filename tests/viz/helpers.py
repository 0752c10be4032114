"""A real search record, made in process: the rod task as a problem, the transition models and the
rule oracle as preconditions, the planner's own SearchLog plus the graph viz draws."""
from __future__ import annotations

import numpy as np
from mde_core.tasks import load_task
from mde_models.models import make_model
from mde_planner.problem import InProcessEvaluator, RodTaskProblem, RuleOracle, plan_request
from mde_planner.record import SearchLog, search_graph
from mde_planner.search import MultiModelSearch


def record(task='rod_in_drawer', seed=3, models=('simulator', 'analytical_pick_place', 'analytical_drawer'),
           method='multi_queue'):
    t = load_task(task)
    start = t.start_state(np.random.default_rng(seed))
    req = plan_request(task=task, method=method, models=list(models), seed=seed,
                       rods=[r.name for r in start.rods()], timeout_s=120.0)
    evaluator = InProcessEvaluator({m: make_model(m) for m in req.config.models}, task, RuleOracle())
    log = SearchLog({'task': task, 'method': method, 'target_rod': req.target_rod, 'seed': seed,
                     'models': list(req.config.models)})
    search = MultiModelSearch(RodTaskProblem(req.task, start, req.target_rod), evaluator, req.config, record=log)
    found = search.run()
    doc = log.document(found, models=list(req.config.models), extra={'graph': search_graph(search)})
    return doc, found, start
