"""Exact binomial statistics: Clopper–Pearson bounds, a sequential test, the mission bound.

Everything Monte Carlo in navtool reports a proportion with an exact interval
(docs/design.md §4): the Clopper–Pearson interval inverts the binomial tail, so its coverage
is at least the nominal confidence for every true p and every sample size.

The mission certificate (docs/design.md §2) is the product over legs of each leg's worst-start
success lower bound: by the strong Markov property of the switched closed loop (paper
§IV), P[mission] ≥ Π_i min_{q ∈ ∂G_{i−1}} P^q[leg i succeeds]. With each leg's bound
at confidence 1 − α/N, the union bound (Bonferroni over the N legs) makes the product a
lower bound at confidence ≥ 1 − α.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import stats as _st

__all__ = [
    "clopper_pearson",
    "clopper_pearson_lower",
    "clopper_pearson_upper",
    "ProportionEstimate",
    "SequentialTest",
    "Decision",
    "geometric_looks",
    "per_leg_confidence",
    "mission_lower_bound",
    "mean_interval",
]

Decision = str  # "PASS", "FAIL" or "UNDECIDED"


def _check_counts(successes, trials) -> tuple[np.ndarray, np.ndarray]:
    k = np.asarray(successes)
    n = np.asarray(trials)
    if np.any(n < 0) or np.any(k < 0) or np.any(k > n):
        raise ValueError("need 0 <= successes <= trials")
    return k.astype(float), n.astype(float)


def _check_confidence(confidence: float) -> float:
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence must be in (0, 1), got {confidence}")
    return float(confidence)


def clopper_pearson_lower(successes, trials, confidence: float):
    r"""One-sided exact lower bound L with P[p ≥ L] ≥ ``confidence``.

    .. math:: L = B^{-1}(\alpha;\ k,\ n - k + 1), \qquad L = 0 \text{ if } k = 0,

    with α = 1 − confidence and B⁻¹ the beta quantile. Vectorised over k and n.
    With n = 0 the bound is 0 (no information).
    """
    c = _check_confidence(confidence)
    k, n = _check_counts(successes, trials)
    alpha = 1.0 - c
    with np.errstate(invalid="ignore"):
        low = _st.beta.ppf(alpha, k, n - k + 1.0)
    low = np.where(k <= 0, 0.0, low)
    low = np.where(n <= 0, 0.0, low)
    return low[()] if np.ndim(low) == 0 else low


def clopper_pearson_upper(successes, trials, confidence: float):
    r"""One-sided exact upper bound U with P[p ≤ U] ≥ ``confidence``.

    .. math:: U = B^{-1}(1 - \alpha;\ k + 1,\ n - k), \qquad U = 1 \text{ if } k = n.
    """
    c = _check_confidence(confidence)
    k, n = _check_counts(successes, trials)
    alpha = 1.0 - c
    with np.errstate(invalid="ignore"):
        up = _st.beta.ppf(1.0 - alpha, k + 1.0, n - k)
    up = np.where(k >= n, 1.0, up)
    return up[()] if np.ndim(up) == 0 else up


def clopper_pearson(successes, trials, confidence: float = 0.95):
    r"""Two-sided exact (Clopper–Pearson) interval for a binomial proportion.

    Parameters
    ----------
    successes, trials
        Counts k ≤ n (scalars or arrays of one shape).
    confidence
        Coverage 1 − α; each tail gets α/2.

    Returns
    -------
    lower, upper
        .. math:: [B^{-1}(\alpha/2; k, n-k+1),\ B^{-1}(1-\alpha/2; k+1, n-k)]

        with lower = 0 when k = 0 and upper = 1 when k = n; so for k = 0 the upper end is
        1 − (α/2)^{1/n} and for k = n the lower end is (α/2)^{1/n}.
    """
    c = _check_confidence(confidence)
    tail = 1.0 - (1.0 - c) / 2.0
    return clopper_pearson_lower(successes, trials, tail), clopper_pearson_upper(
        successes, trials, tail
    )


@dataclass(frozen=True)
class ProportionEstimate:
    """A Monte Carlo proportion with its exact two-sided interval.

    Parameters
    ----------
    estimate
        k/n (NaN when n = 0).
    lower, upper
        Clopper–Pearson bounds at ``confidence``.
    successes, trials
        The counts.
    confidence
        Coverage of [lower, upper].
    timeouts
        Paths stopped by the time cap (counted as failures, never as successes).
    """

    estimate: float
    lower: float
    upper: float
    successes: int
    trials: int
    confidence: float
    timeouts: int = 0

    @classmethod
    def from_counts(cls, successes: int, trials: int, confidence: float = 0.95,
                    timeouts: int = 0) -> ProportionEstimate:
        """Build from counts with the exact two-sided interval."""
        lo, up = clopper_pearson(successes, trials, confidence)
        est = successes / trials if trials > 0 else float("nan")
        return cls(float(est), float(lo), float(up), int(successes), int(trials),
                   float(confidence), int(timeouts))

    def to_json(self) -> dict:
        """JSON-ready form."""
        return {
            "estimate": None if np.isnan(self.estimate) else self.estimate,
            "lower": self.lower,
            "upper": self.upper,
            "successes": self.successes,
            "trials": self.trials,
            "confidence": self.confidence,
            "timeouts": self.timeouts,
            "interval": "clopper-pearson (two-sided, exact)",
        }


def geometric_looks(max_trials: int, n_looks: int, quantum: int = 1) -> tuple[int, ...]:
    """Cumulative sample sizes of a group-sequential plan: doubling up to ``max_trials``.

    Look k (k = 1..K) is at ⌈max_trials · 2^{k−K} / quantum⌉ · quantum (capped at
    ``max_trials``), so the total work is at most twice the last look's; duplicates
    are dropped.
    """
    if max_trials < 1 or n_looks < 1:
        raise ValueError("max_trials and n_looks must be >= 1")
    out: list[int] = []
    for k in range(1, n_looks + 1):
        n = max_trials * 2.0 ** (k - n_looks)
        n = int(min(max_trials, max(quantum, np.ceil(n / quantum) * quantum)))
        if not out or n > out[-1]:
            out.append(n)
    out[-1] = max_trials
    return tuple(out)


@dataclass(frozen=True)
class SequentialTest:
    r"""Group-sequential exact test of "p ≥ p_req" at confidence C (Bonferroni over looks).

    At look k of K (after n_k samples, k_s successes) compute the one-sided
    Clopper–Pearson bounds at level α/K, α = 1 − C:

    * PASS if L_k ≥ p_req (p is at least p_req);
    * FAIL if U_k < p_req (p is below p_req);
    * otherwise continue; after the last look the answer is UNDECIDED (the budget did
      not suffice, which a certificate reads as "not certified").

    Error guarantee (any p, any stopping): if p < p_req, P[PASS] ≤ Σ_k P[L_k > p] ≤
    K · α/K = α; if p ≥ p_req, P[FAIL] ≤ Σ_k P[U_k < p] ≤ α. The looks must be fixed in
    advance (they are: ``looks``); stopping early only removes looks, which keeps both
    bounds.

    The same rule applies to a product of independent legs' proportions (the mission
    bound): with the per-look level further split over the legs (and over any
    candidates whose minimum is taken), the product of the lower bounds is a lower
    bound of the product of the true values with the same guarantee; see
    :meth:`decide_bounds`.

    Parameters
    ----------
    required
        p_req.
    confidence
        C; each error probability is at most 1 − C.
    looks
        Cumulative sample sizes n_1 < … < n_K.
    """

    required: float
    confidence: float
    looks: tuple[int, ...]

    def __post_init__(self) -> None:
        _check_confidence(self.confidence)
        if not 0.0 < self.required <= 1.0:
            raise ValueError("required must be in (0, 1]")
        if not self.looks or any(b <= a for a, b in zip(self.looks, self.looks[1:],
                                                            strict=False)):
            raise ValueError("looks must be strictly increasing")

    @property
    def alpha_per_look(self) -> float:
        """α/K: the one-sided level each look spends (per bound)."""
        return (1.0 - self.confidence) / len(self.looks)

    def decide_bounds(self, lower: float, upper: float, look: int) -> Decision:
        """Decision from bounds already computed at level ``alpha_per_look``."""
        if lower >= self.required:
            return "PASS"
        if upper < self.required:
            return "FAIL"
        return "UNDECIDED" if look >= len(self.looks) - 1 else "CONTINUE"

    def decide(self, successes: int, trials: int, look: int) -> Decision:
        """Decision at look index ``look`` (0-based) for one proportion.

        Returns ``"PASS"``, ``"FAIL"``, ``"CONTINUE"`` (sample to the next look) or,
        at the last look, ``"UNDECIDED"``.
        """
        level = 1.0 - self.alpha_per_look
        lo = float(clopper_pearson_lower(successes, trials, level))
        up = float(clopper_pearson_upper(successes, trials, level))
        return self.decide_bounds(lo, up, look)


def per_leg_confidence(mission_confidence: float, n_legs: int) -> float:
    """Per-leg confidence 1 − α/N so that N legs' bounds hold jointly at ≥ 1 − α."""
    c = _check_confidence(mission_confidence)
    if n_legs < 1:
        raise ValueError("n_legs must be >= 1")
    return 1.0 - (1.0 - c) / n_legs


def mission_lower_bound(leg_lower_bounds, leg_confidence: float | None = None
                        ) -> tuple[float, float | None]:
    r"""The rigorous mission bound Π_i L_i and the confidence it holds at.

    .. math:: P[\text{mission}] \ge \prod_i \min_{q \in \partial G_{i-1}} p_i(q)
              \ge \prod_i L_i

    The first inequality is the strong Markov property (docs/design.md §2), the second
    holds when every L_i ≤ min_q p_i(q); if each holds with probability ≥ 1 − α/N,
    all hold together with probability ≥ 1 − α (Bonferroni).

    Parameters
    ----------
    leg_lower_bounds
        L_i, each a one-sided lower bound on leg i's worst-start success.
    leg_confidence
        Confidence of each L_i (the same for all legs), if known.

    Returns
    -------
    bound, confidence
        Π L_i and 1 − N(1 − leg_confidence) (``None`` if ``leg_confidence`` is).
    """
    lows = np.asarray(leg_lower_bounds, dtype=float)
    if lows.size == 0:
        raise ValueError("need at least one leg")
    bound = float(np.prod(lows))
    if leg_confidence is None:
        return bound, None
    return bound, max(0.0, 1.0 - lows.size * (1.0 - float(leg_confidence)))


def mean_interval(samples: np.ndarray, confidence: float = 0.95) -> tuple[float, float, float]:
    """Sample mean and its Student-t interval (CLT; for costs and times, not exact).

    Returns (mean, lower, upper); with fewer than two samples the interval is
    (−inf, inf).
    """
    x = np.asarray(samples, dtype=float)
    x = x[np.isfinite(x)]
    if x.size == 0:
        return float("nan"), float("-inf"), float("inf")
    m = float(np.mean(x))
    if x.size < 2:
        return m, float("-inf"), float("inf")
    half = float(_st.t.ppf(0.5 + confidence / 2.0, x.size - 1) * np.std(x, ddof=1)
                 / np.sqrt(x.size))
    return m, m - half, m + half
