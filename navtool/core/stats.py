"""Binomial statistics: exact Clopper–Pearson bounds, anytime-valid confidence sequences.

Everything Monte Carlo in navtool reports a proportion with an exact or anytime-valid
interval (docs/certificate-format.md):

* the **Clopper–Pearson** interval inverts the binomial tail, so its coverage is at
  least the nominal confidence for every true p — at a sample size fixed in advance;
* the **beta-binomial mixture confidence sequence** (Robbins' mixture martingale; see
  Howard, Ramdas, McAuliffe & Sekhon, *Time-uniform, nonparametric, nonasymptotic
  confidence sequences*, Ann. Statist. 2021) holds *simultaneously for every sample
  size*: a user may look after every block, stop when the answer is clear, or extend a
  finished run, and the stated confidence still holds. The certificate's verdict and
  bounds use it.

Mission statements (docs/certificate-format.md): the verdict is about the end-to-end
success from the mission start, one Bernoulli stream. The *composable* bound —
whatever state leg i−1 hands over on ∂G_{i−1} — is Π_i min_j L_ij by the strong Markov
property of the switched closed loop (paper §IV), with every candidate start j of every
leg i bounded at level α / (Σ_i M_i) (Bonferroni over all candidates), so all hold
together with probability ≥ 1 − α and the minimum over candidates needs no selection
step.

Pure functions on counts; no random state.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import special as _sp
from scipy import stats as _st

__all__ = [
    "clopper_pearson",
    "clopper_pearson_lower",
    "clopper_pearson_upper",
    "ProportionEstimate",
    "BetaMixture",
    "DEFAULT_MIXTURE",
    "log_mixture_martingale",
    "confidence_sequence",
    "sequence_decision",
    "composable_bound",
    "mean_interval",
    "moments_interval",
    "log_histogram_bins",
    "histogram_quantiles",
    "HISTOGRAM_RATIO",
]

Decision = str  # "PASS", "FAIL" or "CONTINUE"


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
    r"""One-sided exact lower bound L with P[p ≥ L] ≥ ``confidence`` (fixed n).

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
    r"""One-sided exact upper bound U with P[p ≤ U] ≥ ``confidence`` (fixed n).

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
    """A Monte Carlo proportion with an interval.

    Parameters
    ----------
    estimate
        k/n (NaN when n = 0).
    lower, upper
        The interval's ends at ``confidence``.
    successes, trials
        The counts.
    confidence
        Coverage of [lower, upper].
    timeouts
        Paths stopped by the time cap (counted as failures, never as successes).
    interval
        How [lower, upper] was computed.
    """

    estimate: float
    lower: float
    upper: float
    successes: int
    trials: int
    confidence: float
    timeouts: int = 0
    interval: str = "clopper-pearson (two-sided, exact at a fixed sample size)"

    @classmethod
    def from_counts(cls, successes: int, trials: int, confidence: float = 0.95,
                    timeouts: int = 0) -> ProportionEstimate:
        """Build from counts with the exact two-sided Clopper–Pearson interval."""
        lo, up = clopper_pearson(successes, trials, confidence)
        est = successes / trials if trials > 0 else float("nan")
        return cls(float(est), float(lo), float(up), int(successes), int(trials),
                   float(confidence), int(timeouts))

    @classmethod
    def anytime(cls, successes: int, trials: int, confidence: float = 0.95,
                timeouts: int = 0, mixture: BetaMixture | None = None
                ) -> ProportionEstimate:
        """Build from counts with the anytime-valid :func:`confidence_sequence`."""
        lo, up = confidence_sequence(successes, trials, confidence, mixture)
        est = successes / trials if trials > 0 else float("nan")
        return cls(float(est), float(lo), float(up), int(successes), int(trials),
                   float(confidence), int(timeouts),
                   "beta-binomial mixture confidence sequence (anytime-valid)")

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
            "interval": self.interval,
        }


@dataclass(frozen=True)
class BetaMixture:
    r"""Prior of the mixture martingale: Σ_k w_k Beta(a_k, b_k).

    Any prior fixed before sampling gives a valid confidence sequence; the prior only
    decides where it is tight. :data:`DEFAULT_MIXTURE` (used when no requirement is
    given) puts equal weight on Jeffreys' Beta(½, ½) and on four components
    Beta(½ m/(1 − m), ½) with means m = 0.9, 0.99, 0.999, 0.9999 (half a failure of
    prior weight each), since mission success probabilities are usually close to 1.
    With a requirement P, :meth:`for_requirement` centres one component at P, which is
    where the verdict needs the sequence tight: with p = 0.995 and P = 0.99 it decides
    after a median 2,800 paths, against 3,300 for the default mixture and 1,280 for a
    fixed-size one-sided Clopper–Pearson test at a typical outcome (tests/test_stats.py).
    """

    a: tuple[float, ...]
    b: tuple[float, ...]
    weights: tuple[float, ...]

    def __post_init__(self) -> None:
        if not (len(self.a) == len(self.b) == len(self.weights) >= 1):
            raise ValueError("a, b and weights need one entry per component")
        if min(self.a) <= 0 or min(self.b) <= 0 or min(self.weights) <= 0:
            raise ValueError("a, b and weights must be > 0")
        if not math.isclose(sum(self.weights), 1.0, rel_tol=1e-12):
            raise ValueError("weights must sum to 1")

    @classmethod
    def centred(cls, means: tuple[float, ...], tail: float = 0.5) -> BetaMixture:
        """Equal-weight components with the given means and b = ``tail`` (m = ½: Jeffreys)."""
        a = tuple(tail if m == 0.5 else tail * m / (1.0 - m) for m in means)
        return cls(a, tuple(tail for _ in means), tuple(1.0 / len(means) for _ in means))

    @classmethod
    def for_requirement(cls, required: float | None) -> BetaMixture:
        """Beta(½ P/(1 − P), ½) centred at the requirement P, else :data:`DEFAULT_MIXTURE`."""
        if required is None or not 0.0 < required < 1.0:
            return DEFAULT_MIXTURE
        return cls.centred((min(float(required), 0.9999),))

    def to_json(self) -> dict:
        """JSON-ready form."""
        return {"a": list(self.a), "b": list(self.b), "weights": list(self.weights)}

    @classmethod
    def from_json(cls, data: dict) -> BetaMixture:
        """Inverse of :meth:`to_json`."""
        return cls(tuple(map(float, data["a"])), tuple(map(float, data["b"])),
                   tuple(map(float, data["weights"])))


DEFAULT_MIXTURE = BetaMixture.centred((0.5, 0.9, 0.99, 0.999, 0.9999))


def log_mixture_martingale(p, successes, trials, mixture: BetaMixture | None = None):
    r"""Log M_n(p), the mixture likelihood ratio against the point p (vectorised).

    .. math:: M_n(p) = \sum_k w_k \frac{B(a_k + S,\ b_k + F)}{B(a_k, b_k)}
              \Big/ \big(p^S (1 - p)^F\big)

    with S successes and F = n − S failures. For the true p it is a nonnegative
    martingale with M_0 = 1, so by Ville's inequality P[∃ n: M_n(p) ≥ 1/α] ≤ α.
    """
    mix = mixture or DEFAULT_MIXTURE
    s = np.asarray(successes, dtype=float)
    f = np.asarray(trials, dtype=float) - s
    pp = np.asarray(p, dtype=float)
    a = np.asarray(mix.a)
    b = np.asarray(mix.b)
    w = np.log(np.asarray(mix.weights))
    terms = (w + _sp.betaln(a + s[..., None], b + f[..., None]) - _sp.betaln(a, b))
    with np.errstate(divide="ignore", invalid="ignore"):
        return (_sp.logsumexp(terms, axis=-1) - _sp.xlogy(s, pp)
                - _sp.xlog1py(f, -pp))


def confidence_sequence(successes, trials, confidence: float,
                        mixture: BetaMixture | None = None, iterations: int = 64):
    r"""Anytime-valid bounds (L_n, U_n): P[∀ n: L_n ≤ p ≤ U_n] ≥ ``confidence``.

    .. math:: C_n = \{p : M_n(p) < 1/\alpha\} \subset [L_n, U_n]

    (:func:`log_mixture_martingale`). log M_n(p) is convex in p (a constant minus
    S log p + F log(1 − p)) and M_n(S/n) ≤ 1, so C_n is an interval around S/n; its ends
    are found by bisection, each returned on the *outside* (M_n ≥ 1/α there), so the
    bounds are conservative to the last bit. L_n = 0 when S = 0, U_n = 1 when F = 0.
    Vectorised over successes and trials.
    """
    c = _check_confidence(confidence)
    k, n = _check_counts(successes, trials)
    thr = -math.log(1.0 - c)
    phat = np.where(n > 0, k / np.maximum(n, 1.0), 0.5)

    def outside(p):
        return log_mixture_martingale(p, k, n, mixture) >= thr

    # lower end: outside at 0 (when S > 0), inside at p̂
    lo_out = np.zeros_like(phat)
    lo_in = phat.copy()
    # upper end: inside at p̂, outside at 1 (when F > 0)
    up_in = phat.copy()
    up_out = np.ones_like(phat)
    for _ in range(iterations):
        mid = 0.5 * (lo_out + lo_in)
        out = outside(mid)
        lo_out = np.where(out, mid, lo_out)
        lo_in = np.where(out, lo_in, mid)
        mid = 0.5 * (up_in + up_out)
        out = outside(mid)
        up_out = np.where(out, mid, up_out)
        up_in = np.where(out, up_in, mid)
    lower = np.where((k <= 0) | (n <= 0), 0.0, lo_out)
    upper = np.where((k >= n) | (n <= 0), 1.0, up_out)
    if np.ndim(lower) == 0:
        return float(lower), float(upper)
    return lower, upper


def sequence_decision(successes, trials, required: float, confidence: float,
                      mixture: BetaMixture | None = None):
    r"""The certificate's verdict on "p ≥ P" from a confidence sequence (vectorised).

    PASS when L_n ≥ P, FAIL when U_n < P, else CONTINUE (sample more, or stop: the
    answer is then "undecided"). Equivalently, without root finding: PASS when
    S/n > P and M_n(P) ≥ 1/α, FAIL when S/n < P and M_n(P) ≥ 1/α.

    Error guarantee, at every look and under any stopping rule: if p < P, a PASS at
    any n needs L_n > p, i.e. M_n(p) ≥ 1/α for the true p; if p ≥ P, a FAIL needs
    U_n < p; both lie in the event {∃ n: M_n(p) ≥ 1/α} of probability ≤ α (Ville).

    Returns an array (or scalar) of ``"PASS"``, ``"FAIL"``, ``"CONTINUE"``.
    """
    c = _check_confidence(confidence)
    if not 0.0 < required <= 1.0:
        raise ValueError("required must be in (0, 1]")
    k, n = _check_counts(successes, trials)
    thr = -math.log(1.0 - c)
    crossed = log_mixture_martingale(required, k, n, mixture) >= thr
    phat = np.where(n > 0, k / np.maximum(n, 1.0), required)
    out = np.where(crossed & (phat > required), "PASS",
                   np.where(crossed & (phat < required), "FAIL", "CONTINUE"))
    return str(out) if np.ndim(out) == 0 else out


def composable_bound(lower_bounds) -> float:
    r"""The composable mission bound Π_i min_j L_ij from per-candidate lower bounds.

    .. math:: P^{q}[\text{mission}] \ge \prod_i \min_{j} p_i(x_{ij})
              \ge \prod_i \min_j L_{ij}

    ``lower_bounds`` is a sequence over legs of sequences over candidate starts. The
    first inequality holds for the sampled candidates x_ij of every ∂G_{i−1} (strong
    Markov property; the whole set ∂G_{i−1} is represented by them); the second when
    every L_ij holds, which Bonferroni over all candidates gives at the stated
    confidence.
    """
    mins = [float(np.min(np.asarray(lows, dtype=float))) for lows in lower_bounds]
    if not mins:
        raise ValueError("need at least one leg")
    return float(np.prod(mins))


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


def moments_interval(count: int, total: float, total_sq: float, confidence: float = 0.95
                     ) -> tuple[float, float, float]:
    """:func:`mean_interval` from running sums (n, Σx, Σx²), as accumulated block by block."""
    if count <= 0:
        return float("nan"), float("-inf"), float("inf")
    m = total / count
    if count < 2:
        return m, float("-inf"), float("inf")
    var = max(0.0, (total_sq - count * m * m) / (count - 1))
    half = float(_st.t.ppf(0.5 + confidence / 2.0, count - 1) * math.sqrt(var / count))
    return m, m - half, m + half


#: Ratio between consecutive bins of the time histograms (0.5 % either side of a bin's
#: geometric midpoint).
HISTOGRAM_RATIO = 1.01
_HIST_ORIGIN = 1e-6


def log_histogram_bins(values: np.ndarray) -> np.ndarray:
    r"""Bin indices k = ⌊log(t/t₀)/log r⌋ of positive values (t₀ = 1 µs, r = 1.01).

    Values ≤ t₀ go to bin −1. Such histograms add exactly, so quantiles of times can
    be accumulated block by block (and resumed) without keeping every path's time.
    """
    t = np.asarray(values, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        k = np.floor(np.log(np.maximum(t, _HIST_ORIGIN) / _HIST_ORIGIN)
                     / math.log(HISTOGRAM_RATIO))
    return np.where(t > _HIST_ORIGIN, k, -1).astype(np.int64)


def histogram_quantiles(counts: dict[int, int], qs) -> list[float | None]:
    r"""Quantiles from a :func:`log_histogram_bins` histogram: the bin's midpoint.

    .. math:: t_q \approx t_0\, r^{k_q + 1/2}

    where k_q is the bin holding the ⌈q n⌉-th smallest value (relative error ≤ 0.5 %).
    """
    n = sum(counts.values())
    if n == 0:
        return [None for _ in qs]
    keys = sorted(counts)
    cum = np.cumsum([counts[k] for k in keys])
    out: list[float | None] = []
    for q in qs:
        rank = max(1, math.ceil(q * n))
        k = keys[int(np.searchsorted(cum, rank))]
        out.append(0.0 if k < 0 else _HIST_ORIGIN * HISTOGRAM_RATIO ** (k + 0.5))
    return out
