"""Where an expansion's time goes: accumulated phase times of the planner's model and MDE calls.

`PhaseStats` is a plain accumulator (seconds and counts per named phase).
`service_evaluator.ServiceEvaluator` fills one when it is given one (`ServiceEvaluator(node, task, stats=...)`);
without one it takes no timings. Phases, per exchange kind (`predict`: the model services,
`mde`: the deviation estimator), each summed over the search:

- `<kind>.build`: the request messages filled (ros_convert.fill_*_request);
- `<kind>.send`: `call_async` (the message converted to C and written to DDS);
- `<kind>.wait`: from the last request sent to every answer available in the planner's thread
  (the wire both ways, the server's queue and work, the response's conversion in the executor);
- `<kind>.server`: the servers' own work on each exchange's critical path: the slowest answer for
  the model services (requests to different services run at once), all answers for the MDE (one
  service answers them one after another); `<kind>.server_sum` over every answer;
- `<kind>.read`: the answers read back (ros_convert.read_*_response, Outcome objects);
- `mde.features`, `mde.networks`: the MDE service's featurisation and network evaluation (summed
  over its answers, as the service reports them).
Counts: `<kind>.exchanges` (one per evaluator call) and `<kind>.requests` (one per model).
bench/bench_expansion.py reports them per expansion.
"""
from __future__ import annotations

import dataclasses


@dataclasses.dataclass
class PhaseStats:
    seconds: dict[str, float] = dataclasses.field(default_factory=dict)
    counts: dict[str, int] = dataclasses.field(default_factory=dict)

    def add(self, phase: str, dt: float) -> None:
        self.seconds[phase] = self.seconds.get(phase, 0.0) + dt

    def count(self, what: str, n: int = 1) -> None:
        self.counts[what] = self.counts.get(what, 0) + n

    def reset(self) -> None:
        self.seconds.clear()
        self.counts.clear()

    def snapshot(self) -> dict[str, dict[str, float] | dict[str, int]]:
        return {'seconds': dict(self.seconds), 'counts': dict(self.counts)}


__all__ = ['PhaseStats']
