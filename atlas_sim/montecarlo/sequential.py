"""Sequential verification of a success probability: "P(success) >= P at confidence C".

Purpose
    Plans and runs the test that a verification campaign applies to each requirement,
    run by run, in run-index order:

    - ``zero_failure_runs(P, C)``: the runs a zero-failure demonstration needs,
      n0 = ceil(ln(1 - C) / ln(P)) (0.99 @ 0.90: 230; 0.9973 @ 0.95: 1,109).
    - ``SequentialPlan(P, C, budget)``: after n counted runs with f failures the
      requirement is **met** when the one-sided Clopper-Pearson lower bound of the
      success probability, at level ``alpha_met``, reaches P; **violated** when the
      one-sided upper bound, at level ``alpha_violated``, is below P; **undecided at
      budget** when neither has happened after ``budget`` runs.
    - The levels are calibrated so that the *sequential* test keeps the stated
      confidence. Looking at a fixed-level bound after every run inflates the error
      (0.99 @ 0.90 with budget 1,000 and fixed 10 % bounds: about 20 % of streams with
      p = P exactly are declared met). The exact probability that a stream with
      p = P ever crosses a boundary within the budget is computed by dynamic
      programming over the binomial lattice (``crossing_probabilities``), and each level
      is the largest (bisection) for which it stays <= 1 - C. Both errors are largest at
      p = P (the boundaries are monotone in the failure count), so
      P(met | p <= P) <= 1 - C and P(violated | p >= P) <= 1 - C for any p.

Assumptions
    Runs are independent Bernoulli trials with the same success probability; the test
    counts them in run-index order (never completion order, which may depend on the
    outcome), so the verdict is reproducible run by run from the seeds.

Limitations
    The calibration holds for the stated budget: resuming with a larger budget
    recalibrates (the levels shrink slightly). Stopping early (``--max-wall``, Ctrl-C)
    only lowers both error probabilities.

References
    Clopper, C. J. and Pearson, E. S. (1934), Biometrika 26, 404-413. Jennison, C. and
    Turnbull, B. W. (2000), *Group Sequential Methods*, ch. 12 (exact binomial boundary
    crossing probabilities by recursion). NASA-STD-7009 / ECSS-E-ST-10-03 practice for
    zero-failure reliability demonstrations, n = ln(1 - C) / ln(R).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

MET, VIOLATED, UNDECIDED, PENDING = "met", "violated", "undecided at budget", "pending"


def zero_failure_runs(p: float, c: float) -> int:
    """Runs a zero-failure demonstration of success probability ``p`` at confidence ``c`` needs.

    The smallest n with p**n <= 1 - c, i.e. ceil(ln(1 - c) / ln(p)).
    """
    _check_pc(p, c)
    n = math.ceil(math.log(1.0 - c) / math.log(p) - 1e-12)
    while p**n > 1.0 - c:  # guard the rounding of the logarithms
        n += 1
    while n > 1 and p ** (n - 1) <= 1.0 - c:
        n -= 1
    return n


def _check_pc(p: float, c: float) -> None:
    if not (0.0 < p < 1.0) or not (0.0 < c < 1.0):
        raise ValueError(f"probability and confidence must be in (0, 1), got {p!r} @ {c!r}")


def lower_bound(successes: int, n: int, confidence: float) -> float:
    """One-sided Clopper-Pearson lower bound of the success probability at ``confidence``."""
    from scipy.special import betaincinv

    if n <= 0 or successes <= 0:
        return 0.0
    return float(betaincinv(successes, n - successes + 1, 1.0 - confidence))


def upper_bound(successes: int, n: int, confidence: float) -> float:
    """One-sided Clopper-Pearson upper bound of the success probability at ``confidence``."""
    from scipy.special import betaincinv

    if n <= 0 or successes >= n:
        return 1.0
    return float(betaincinv(successes + 1, n - successes, confidence))


def met_failures(p: float, alpha: float, n_max: int) -> np.ndarray:
    """f_met[n] (n = 0..n_max): the most failures among n runs for which the lower
    Clopper-Pearson bound at level 1 - alpha reaches p (-1: none). The CP identity:
    lower bound >= p  <=>  P(F <= f | n, 1 - p) <= alpha."""
    from scipy.stats import binom

    n = np.arange(n_max + 1)
    q = 1.0 - p
    k = binom.ppf(alpha, n, q)  # smallest f with cdf(f) >= alpha
    k = np.where(np.isnan(k), 0, k).astype(np.int64)
    f = np.where(binom.cdf(k, n, q) <= alpha, k, k - 1)
    f = np.minimum(f, n - 1)  # at least one success
    f[0] = -1
    return f


def violated_failures(p: float, alpha: float, n_max: int) -> np.ndarray:
    """f_vio[n] (n = 0..n_max): the fewest failures among n runs for which the upper
    Clopper-Pearson bound at level 1 - alpha is below p (n + 1: none). The CP identity:
    upper bound < p  <=>  P(F >= f | n, 1 - p) < alpha."""
    from scipy.stats import binom

    n = np.arange(n_max + 1)
    q = 1.0 - p
    k = binom.isf(alpha, n, q)  # smallest k with sf(k) <= alpha
    k = np.where(np.isnan(k), n, k).astype(np.int64)
    # the smallest f with sf(f - 1) < alpha, searched around k + 1
    f = k + 1
    f = np.where(binom.sf(f - 2, n, q) < alpha, f - 1, f)
    f = np.where(binom.sf(f - 1, n, q) < alpha, f, f + 1)
    f = np.maximum(f, 1)
    f = np.where(f > n, n + 1, f)
    f[0] = 1
    return f


def crossing_probabilities(p_true: float, f_met: np.ndarray, f_vio: np.ndarray) -> tuple[float, float, float]:
    """Exact (P(met), P(violated), expected runs) of the sequential test with these
    boundaries for a stream of success probability ``p_true`` (dynamic programming over
    the number of failures of the paths still running)."""
    n_max = len(f_met) - 1
    q = 1.0 - p_true
    dist = np.zeros(n_max + 2)
    dist[0] = 1.0
    p_met = p_vio = 0.0
    e_n = 0.0
    for n in range(1, n_max + 1):
        alive_before = dist.sum()
        e_n += alive_before  # every live path takes run n
        new = dist * p_true
        new[1:] += dist[:-1] * q
        dist = new
        fm, fv = int(f_met[n]), int(f_vio[n])
        if fm >= 0:
            p_met += dist[: fm + 1].sum()
            dist[: fm + 1] = 0.0
        if fv <= n:
            p_vio += dist[fv:].sum()
            dist[fv:] = 0.0
        if dist.sum() < 1e-15:
            break
    return float(p_met), float(p_vio), float(e_n)


def _calibrate(side: str, p: float, alpha: float, n_max: int) -> float:
    """The largest level (bisection in log space) whose boundary alone is crossed by a
    stream with success probability p within n_max runs with probability <= alpha."""
    never = np.full(n_max + 1, -1) if side == "violated" else None

    def err(a: float) -> float:
        if side == "met":
            return crossing_probabilities(p, met_failures(p, a, n_max), np.arange(n_max + 1) + 1)[0]
        return crossing_probabilities(p, never, violated_failures(p, a, n_max))[1]

    if err(alpha) <= alpha:
        return alpha
    lo, hi = math.log(alpha / max(n_max, 2)), math.log(alpha)
    if err(math.exp(lo)) > alpha:  # (never happens: Bonferroni over n_max looks holds)
        return math.exp(lo)
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        if err(math.exp(mid)) <= alpha:
            lo = mid
        else:
            hi = mid
        if hi - lo < 1e-4:
            break
    return math.exp(lo)


@dataclass
class SequentialPlan:
    """The sequential test of one requirement: P(success) >= ``p`` at confidence ``c``,
    at most ``budget`` runs. ``alpha_met``/``alpha_violated`` are the calibrated levels."""

    p: float
    c: float
    budget: int
    alpha_met: float = field(init=False)
    alpha_violated: float = field(init=False)
    f_met: np.ndarray = field(init=False, repr=False)
    f_vio: np.ndarray = field(init=False, repr=False)

    def __post_init__(self):
        _check_pc(self.p, self.c)
        if self.budget < 1:
            raise ValueError(f"budget must be at least 1 run, got {self.budget}")
        a = 1.0 - self.c
        self.alpha_met = _calibrate("met", self.p, a, self.budget)
        self.alpha_violated = _calibrate("violated", self.p, a, self.budget)
        self.f_met = met_failures(self.p, self.alpha_met, self.budget)
        self.f_vio = violated_failures(self.p, self.alpha_violated, self.budget)

    @property
    def zero_failure_runs(self) -> int:
        """n0 of the fixed zero-failure demonstration."""
        return zero_failure_runs(self.p, self.c)

    def first_met(self, failures: int) -> int | None:
        """The run count at which the test declares met with ``failures`` failures (None: never)."""
        idx = np.nonzero(self.f_met >= failures)[0]
        return int(idx[0]) if idx.size else None

    def verdict(self, n: int, f: int) -> str:
        """met / violated / pending after n counted runs with f failures; undecided at the budget."""
        if n > self.budget:
            raise ValueError(f"{n} runs exceed the budget of {self.budget}")
        if n >= 1 and f <= self.f_met[n]:
            return MET
        if n >= 1 and f >= self.f_vio[n]:
            return VIOLATED
        return UNDECIDED if n == self.budget else PENDING

    def operating_characteristic(self, p_true: float) -> dict:
        """Exact P(met), P(violated), P(undecided) and expected runs for a true success probability."""
        pm, pv, en = crossing_probabilities(p_true, self.f_met, self.f_vio)
        return {
            "p_true": p_true,
            "p_met": pm,
            "p_violated": pv,
            "p_undecided": max(0.0, 1.0 - pm - pv),
            "expected_runs": en,
        }


class SequentialTest:
    """The running state of one requirement's test: feed outcomes in run order."""

    def __init__(self, plan: SequentialPlan):
        self.plan = plan
        self.n = self.failures = 0
        self.state = PENDING
        self.failing_runs: list[int] = []

    def add(self, run: int, success: bool) -> str:
        """Count run ``run`` (the next in run order); return the state after it."""
        if self.state != PENDING:
            return self.state
        self.n += 1
        if not success:
            self.failures += 1
            self.failing_runs.append(run)
        self.state = self.plan.verdict(self.n, self.failures)
        return self.state

    @property
    def decided(self) -> bool:
        return self.state in (MET, VIOLATED, UNDECIDED)

    def bounds(self) -> dict:
        """One-sided Clopper-Pearson bounds at the stated confidence on the counted runs."""
        s = self.n - self.failures
        return {"lower": lower_bound(s, self.n, self.plan.c), "upper": upper_bound(s, self.n, self.plan.c)}
