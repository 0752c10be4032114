"""The search's Evaluator over the graph: model predictions from `/models/<model>/predict`
(PredictTransitions), predicted deviations (the models' preconditions) from
`/mde/estimate_deviation` (EstimateDeviation), one request per model and expansion, the requests to
different services in flight at once. The planner node (node.PlannerNode) owns the clients and
hands itself in; the search (search.MultiModelSearch) sees only the Evaluator protocol.
"""
from __future__ import annotations

import re
import threading
import time
from typing import Any, Protocol

import numpy as np
from mde_core.world import SkillCall, WorldState
from mde_interfaces.srv import EstimateDeviation, PredictTransitions

from mde_core import ros_convert

from .problem import outcome_of
from .search import ModelFailure, Outcome
from .timing import PhaseStats


def wait_all(futures: dict[Any, Any], timeout: float) -> dict[Any, Any]:
    """The results of futures that complete in the executor's other threads; None for a future with
    no answer by the deadline."""
    done = threading.Event()
    pending = [len(futures)]
    lock = threading.Lock()

    def one_done(_f: Any) -> None:
        with lock:
            pending[0] -= 1
            if pending[0] <= 0:
                done.set()
    for f in futures.values():
        f.add_done_callback(one_done)
    done.wait(timeout)
    return {k: (f.result() if f.done() else None) for k, f in futures.items()}


class ServiceClients(Protocol):
    """What ServiceEvaluator uses of the planner node: its clients, the call timeout, what one
    prediction has cost each model's server, and the oracle that answers deviations in process
    (None: the MDE service does)."""
    model_clients: dict[str, Any]     # PredictTransitions clients by model
    mde_client: Any                   # the EstimateDeviation client
    model_timeout: float              # s, for each exchange
    model_cost_s: dict[str, float]    # per model: its server's least time per prediction seen (filled here)
    speculate_below_s: float
    oracle: Any


class ServiceEvaluator:
    """The search's Evaluator over the model services and the MDE service, in the packed wire
    format (ros_convert.fill_predict_request and friends). With `stats` (timing.PhaseStats) it
    accumulates where each call's time goes: requests built, sent, waited for, served, read back."""

    def __init__(self, node: ServiceClients, task: str, *, stats: PhaseStats | None = None) -> None:
        self.node = node
        self.task = task
        self.stats = stats

    # --- sending and reading, apart: one exchange may carry both kinds of request ---------------
    def _send_predict(self, batches: dict[str, tuple[list[WorldState], list[SkillCall]]]) -> tuple[dict[str, Any], float, float]:
        futures = {}
        t_build = t_send = 0.0
        for model, (states, calls) in batches.items():
            client = self.node.model_clients[model]
            if not client.service_is_ready():
                raise ModelFailure(model, f'the model service {client.srv_name} is not available')
            t0 = time.perf_counter()
            req = ros_convert.fill_predict_request(PredictTransitions.Request(), states, calls, self.task)
            t1 = time.perf_counter()
            futures[model] = client.call_async(req)
            t_build += t1 - t0
            t_send += time.perf_counter() - t1
        return futures, t_build, t_send

    def _read_predict(self, answers: dict[str, Any], batches: dict[str, tuple[list[WorldState], list[SkillCall]]]
                      ) -> dict[str, list[Outcome]]:
        out = {}
        for model, res in answers.items():
            name = self.node.model_clients[model].srv_name
            if res is None:
                raise ModelFailure(model, f'{name} did not answer within {self.node.model_timeout:g} s')
            try:
                predictions = ros_convert.read_predict_response(res)
            except ros_convert.ServiceError as exc:
                raise ModelFailure(model, f'{name} refused the request: {exc}') from None
            out[model] = [outcome_of(p) for p in predictions]
            n = len(batches[model][1])
            if n:   # what one prediction costs this model's server: decides whether to speculate it
                # the least seen: a loaded machine's slow answer says more of the load than of the
                # model (an analytical model read as "1.3 ms a prediction" on a busy core was no
                # longer sent with the deviations, and its expansions waited for two round trips)
                cost = float(res.compute_time_s) / n
                seen = self.node.model_cost_s.get(model)
                self.node.model_cost_s[model] = cost if seen is None else min(seen, cost)
        return out

    def _send_deviations(self, batches: dict[str, tuple[list[WorldState], list[SkillCall]]]) -> tuple[dict[str, Any], float, float]:
        client = self.node.mde_client
        if not client.service_is_ready():
            raise ModelFailure('mde', f'the deviation estimator {client.srv_name} is not available')
        futures = {}
        t_build = t_send = 0.0
        for model, (states, calls) in batches.items():
            t0 = time.perf_counter()
            req = ros_convert.fill_deviation_request(EstimateDeviation.Request(), model, states, calls, self.task)
            t1 = time.perf_counter()
            futures[model] = client.call_async(req)
            t_build += t1 - t0
            t_send += time.perf_counter() - t1
        return futures, t_build, t_send

    def _read_deviations(self, answers: dict[str, Any]) -> dict[str, np.ndarray]:
        client = self.node.mde_client
        out = {}
        for model, res in answers.items():
            if res is None:
                raise ModelFailure('mde', f'{client.srv_name} did not answer within {self.node.model_timeout:g} s')
            try:
                out[model] = ros_convert.read_deviation_response(res)
            except ros_convert.ServiceError as exc:
                raise ModelFailure('mde', f'{client.srv_name} refused the request for {model}: {exc}') from None
        return out

    def _account_mde(self, st: PhaseStats, answers: dict[str, Any], build: float, send: float, wait: float,
                     read: float) -> None:
        served = []
        for res in answers.values():
            split = mde_timing(res.message) if res is not None else None
            if split is not None:
                served.append(split[0])
                st.add('mde.features', split[1])
                st.add('mde.networks', split[2])
        # one service answers them one after another: its work on all of them is the critical path
        self._account(st, 'mde', len(answers), build, send, wait, read, served, serial=True)

    # --- the Evaluator ---------------------------------------------------------------------------
    def predict(self, batches: dict[str, tuple[list[WorldState], list[SkillCall]]]) -> dict[str, list[Outcome]]:
        futures, t_build, t_send = self._send_predict(batches)
        t0 = time.perf_counter()
        answers = wait_all(futures, self.node.model_timeout)
        t_read = time.perf_counter()
        out = self._read_predict(answers, batches)
        st = self.stats
        if st is not None:
            served = [float(r.compute_time_s) for r in answers.values()]
            self._account(st, 'predict', len(futures), t_build, t_send, t_read - t0,
                          time.perf_counter() - t_read, served)
        return out

    def deviations(self, batches: dict[str, tuple[list[WorldState], list[SkillCall]]]) -> dict[str, np.ndarray]:
        oracle = self.node.oracle
        if oracle is not None:
            return {m: oracle.deviations(m, s, c, self.task) for m, (s, c) in batches.items()}
        futures, t_build, t_send = self._send_deviations(batches)
        t0 = time.perf_counter()
        answers = wait_all(futures, self.node.model_timeout)
        t_read = time.perf_counter()
        out = self._read_deviations(answers)
        if self.stats is not None:
            self._account_mde(self.stats, answers, t_build, t_send, t_read - t0, time.perf_counter() - t_read)
        return out

    def speculable(self, model: str) -> bool:
        """Whether a model's predictions may ride along with a deviation exchange: the deviations
        come from the MDE service (in process they cost no round trip to hide) and one prediction
        of the model has cost its server less than `speculate_below_s` (the analytical models,
        microseconds; never the simulator). Unknown until the model has answered once."""
        cost = self.node.model_cost_s.get(model)
        return (self.node.oracle is None and cost is not None and cost < self.node.speculate_below_s)

    def deviations_and_predictions(self, deviation_batches: dict[str, tuple[list[WorldState], list[SkillCall]]],
                                   predict_batches: dict[str, tuple[list[WorldState], list[SkillCall]]]
                                   ) -> tuple[dict[str, np.ndarray], dict[str, list[Outcome]]]:
        """The deviation requests and the predictions of cheap models sent before any answer is
        awaited: one wait for both (the model services and the MDE service serve them side by side)."""
        if self.node.oracle is not None:
            return self.deviations(deviation_batches), self.predict(predict_batches)
        d_fut, d_build, d_send = self._send_deviations(deviation_batches)
        p_fut, p_build, p_send = self._send_predict(predict_batches)
        both = {('mde', m): f for m, f in d_fut.items()} | {('model', m): f for m, f in p_fut.items()}
        t0 = time.perf_counter()
        answers = wait_all(both, self.node.model_timeout)
        t_read = time.perf_counter()
        d_ans = {m: answers[('mde', m)] for m in d_fut}
        p_ans = {m: answers[('model', m)] for m in p_fut}
        devs = self._read_deviations(d_ans)
        t_mid = time.perf_counter()
        preds = self._read_predict(p_ans, predict_batches)
        st = self.stats
        if st is not None:
            wait = t_read - t0
            st.count('combined.exchanges')
            st.add('combined.wait', wait)
            self._account_mde(st, d_ans, d_build, d_send, wait, t_mid - t_read)
            served = [float(r.compute_time_s) for r in p_ans.values()]
            self._account(st, 'predict', len(p_fut), p_build, p_send, 0.0, time.perf_counter() - t_mid, served)
        return devs, preds

    @staticmethod
    def _account(st: PhaseStats, kind: str, requests: int, build: float, send: float, wait: float, read: float,
                 served: list[float], *, serial: bool = False) -> None:
        st.count(f'{kind}.exchanges')
        st.count(f'{kind}.requests', requests)
        st.add(f'{kind}.build', build)
        st.add(f'{kind}.send', send)
        st.add(f'{kind}.wait', wait)
        st.add(f'{kind}.read', read)
        if served:
            st.add(f'{kind}.server', sum(served) if serial else max(served))
            st.add(f'{kind}.server_sum', sum(served))


_MDE_TIMING = re.compile(r' in ([0-9.]+) ms \(features ([0-9.]+) ms, networks ([0-9.]+) ms\)')


def mde_timing(message: str) -> tuple[float, float, float] | None:
    """(total, featurisation, networks) in seconds from an EstimateDeviation answer's message
    (the MDE service reports them there: the response has no field for them); None where absent."""
    m = _MDE_TIMING.search(message)
    return None if m is None else (1e-3 * float(m[1]), 1e-3 * float(m[2]), 1e-3 * float(m[3]))


__all__ = ['ServiceClients', 'ServiceEvaluator', 'mde_timing', 'wait_all']
