"""A precondition with a stated risk: per (skill, model), the d_hat threshold below which the
precondition holds, calibrated on transitions of their own split so that

    P(d >= d_max and the precondition holds) <= alpha

holds with a stated confidence (probability over the calibration draw), on exchangeable data.
Two rules, both per (skill, model) pair (Mondrian: each pair is its own group):

- `risk` (the default): a false hold is a loss that only grows with the threshold t (a row holds
  where d_hat < t). Thresholds are tested from the most cautious outward, each by the exact
  binomial test of "its false-hold rate exceeds alpha" at level 1 - confidence, and the last one
  rejected is kept (fixed-sequence testing after Learn-then-Test, Angelopoulos et al. 2021; the
  bound is Clopper-Pearson's). It bounds the event the planner cares about and nothing else.
- `quantile`: split conformal regression of the residual d - d_hat (the ceil((n + 1)(1 - alpha))-th
  smallest residual q): the precondition holds where d_hat + q < d_max. It bounds P(d > d_hat + q),
  every row's under-estimate, not only those across d_max, so it refuses more (it is the
  `crepes` package's standard conformal regressor on one bin, one-sided).

- `none`: the thresholds as the networks give them (t = d_max), their risk stated: the false holds
  at d_max on the calibration rows and their upper bound at the confidence.

A calibrated threshold never exceeds d_max: calibration only makes a precondition stricter than the
networks' own. (Above d_max, the rule would let a model that is nearly always wrong hold on a few
rows, every one of them a false hold, as long as they stay under alpha of all its rows.)

Where a pair's calibration rows are too few for even a precondition that never holds to be proved
(n rows with no false hold bound alpha only once n >= log(1 - confidence) / log(1 - alpha), 299
rows for 1 % at 95 %), the pair never holds and `rows_needed` says how many it would take.

The calibrated threshold is applied as an offset: d_hat' = max(d_hat, 0) + (d_max - t), so that the
precondition stays "d_hat' < d_max" for every reader (planner, MDE service, records). Plain numpy.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

METHODS = ('risk', 'quantile', 'none')


def _log_binom_cdf(k: int, n: int, p: float) -> float:
    """log P(Binomial(n, p) <= k)."""
    if p <= 0.0:
        return 0.0
    if p >= 1.0:
        return 0.0 if k >= n else -math.inf
    lp, lq = math.log(p), math.log1p(-p)
    terms = [math.lgamma(n + 1) - math.lgamma(i + 1) - math.lgamma(n - i + 1) + i * lp + (n - i) * lq
             for i in range(0, min(k, n) + 1)]
    top = max(terms)
    return top + math.log(sum(math.exp(t - top) for t in terms))


def binomial_upper(k: int, n: int, confidence: float = 0.95) -> float:
    """Clopper-Pearson's one-sided upper bound on a rate seen k times in n: the p at which
    P(Binomial(n, p) <= k) = 1 - confidence (1.0 where n is 0)."""
    if n <= 0:
        return 1.0
    if k >= n:
        return 1.0
    target = math.log(1.0 - confidence)
    lo, hi = k / n, 1.0
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        if _log_binom_cdf(k, n, mid) > target:
            lo = mid
        else:
            hi = mid
    return hi


def binomial_interval(k: int, n: int, confidence: float = 0.95) -> tuple[float, float]:
    """Clopper-Pearson's two-sided interval for a rate seen k times in n."""
    if n <= 0:
        return 0.0, 1.0
    tail = 0.5 * (1.0 + confidence)        # each side at (1 - confidence) / 2
    upper = binomial_upper(k, n, tail)
    lower = 0.0 if k == 0 else 1.0 - binomial_upper(n - k, n, tail)
    return lower, upper


def rows_needed(alpha: float, confidence: float) -> int:
    """The fewest rows with no false hold that bound the rate by alpha at this confidence."""
    return int(math.ceil(math.log(1.0 - confidence) / math.log(1.0 - alpha)))


@dataclass
class Calibration:
    """One pair's calibrated precondition: it holds where the raw d_hat < threshold (m)."""
    method: str
    alpha: float
    confidence: float
    d_max: float
    n: int                    # calibration rows
    threshold: float          # on the raw d_hat; 0: never holds
    false_holds: int          # on the calibration rows, at the threshold
    holds: int
    bound: float              # the upper confidence bound on the false-hold rate there
    certified: bool           # False: too few rows for any threshold; the pair never holds
    rows_needed: int
    as_given_false_holds: int = 0     # at d_max, the networks' own threshold, on the same rows
    as_given_bound: float = 1.0

    @property
    def offset(self) -> float:
        return self.d_max - self.threshold

    def record(self) -> dict:
        return {**asdict(self), 'offset': self.offset}


def calibrate(d_hat: np.ndarray, d: np.ndarray, d_max: float, *, alpha: float = 0.01,
              confidence: float = 0.95, method: str = 'risk') -> Calibration:
    """The threshold for one pair from its calibration rows: raw estimates `d_hat` (clipped at
    0 as served) and labels `d`."""
    if method not in METHODS:
        raise ValueError(f'unknown calibration method {method!r}: one of {", ".join(METHODS)}')
    if not (0.0 < alpha < 1.0 and 0.0 < confidence < 1.0):
        raise ValueError(f'alpha and confidence must lie in (0, 1), got {alpha} and {confidence}')
    d_hat = np.maximum(np.asarray(d_hat, float), 0.0)
    d = np.asarray(d, float)
    if d_hat.shape != d.shape:
        raise ValueError(f'{d_hat.shape[0]} estimates for {d.shape[0]} labels')
    n = int(d.size)
    need = rows_needed(alpha, confidence)
    bad = d >= d_max
    certified = n >= need
    if method == 'none':
        t = d_max
    elif not certified:
        t = 0.0
    elif method == 'risk':
        t = min(d_max, _risk_threshold(d_hat, bad, alpha, confidence))
    else:
        t = min(d_max, _quantile_threshold(d_hat, d, d_max, alpha))
    as_given = int((bad & (d_hat < d_max)).sum())
    k_at = int((bad & (d_hat < t)).sum())
    holds = int((d_hat < t).sum())
    bound = binomial_upper(k_at, n, confidence)
    return Calibration(method, float(alpha), float(confidence), float(d_max), n, float(t), int(k_at), holds,
                       float(bound), bool(certified), need, as_given, binomial_upper(as_given, n, confidence))


def _risk_threshold(d_hat: np.ndarray, bad: np.ndarray, alpha: float, confidence: float) -> float:
    """Fixed-sequence testing over the thresholds between the sorted estimates, most cautious first:
    the largest t whose false holds k(t) keep Clopper-Pearson's bound <= alpha (and every smaller
    t's too: k only grows with t). 0: not even the first false hold is allowed before any row."""
    n = int(d_hat.size)
    k_max = -1          # the most false holds a bound <= alpha allows among n rows
    while k_max + 1 < n and binomial_upper(k_max + 1, n, confidence) <= alpha:
        k_max += 1
    if k_max < 0 or n == 0:
        return 0.0
    values = np.unique(d_hat)                       # sorted; a threshold between two of them
    bad_at = np.array([int(bad[d_hat == v].sum()) for v in values])
    k = np.cumsum(bad_at)                           # false holds once every row <= values[i] holds
    over = np.nonzero(k > k_max)[0]
    if over.size == 0:
        return float(values[-1] * 1.05 + 1e-4)      # no row stops it: a little past the largest
    i = int(over[0])                                # rows of values[i] may not hold
    return float(0.5 * (values[i - 1] + values[i])) if i else float(values[0])


def _quantile_threshold(d_hat: np.ndarray, d: np.ndarray, d_max: float, alpha: float) -> float:
    n = int(d.size)
    rank = int(math.ceil((n + 1) * (1.0 - alpha)))
    if rank > n:
        return 0.0
    q = float(np.sort(d - d_hat)[rank - 1])
    return max(0.0, d_max - q)
