"""Binomial statistics: exact values, coverage, and the certificate's rules' error rates.

The rule tests simulate the decision rules on synthetic Bernoulli streams with known p.
Each error rate must be ≤ α; with R replications the observed count of errors exceeds
the Bin(R, α) quantile at 1 − 1e-6 with probability < 1e-6 when the rule is right, so
the thresholds below are binomial bounds on the sample size used, and the seeds fix the
outcome.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats as st

from navtool.core.simulate import BLOCK
from navtool.core.stats import (
    DEFAULT_MIXTURE,
    BetaMixture,
    ProportionEstimate,
    clopper_pearson,
    clopper_pearson_lower,
    clopper_pearson_upper,
    composable_bound,
    confidence_sequence,
    histogram_quantiles,
    log_histogram_bins,
    log_mixture_martingale,
    mean_interval,
    moments_interval,
    sequence_decision,
)


def test_edge_cases_closed_form():
    n, c = 50, 0.95
    a = 1 - c
    lo, up = clopper_pearson(0, n, c)
    assert lo == 0.0 and up == pytest.approx(1 - (a / 2) ** (1 / n), rel=1e-12)
    lo, up = clopper_pearson(n, n, c)
    assert up == 1.0 and lo == pytest.approx((a / 2) ** (1 / n), rel=1e-12)
    assert clopper_pearson_lower(n, n, c) == pytest.approx(a ** (1 / n), rel=1e-12)
    assert clopper_pearson_upper(0, n, c) == pytest.approx(1 - a ** (1 / n), rel=1e-12)


def test_known_value_and_vectorised():
    lo, up = clopper_pearson(5, 10, 0.95)  # textbook: (0.187086, 0.812914)
    assert lo == pytest.approx(0.187086, abs=1e-6) and up == pytest.approx(0.812914, abs=1e-6)
    k = np.array([0, 3, 10])
    lo, up = clopper_pearson(k, np.array([10, 10, 10]), 0.9)
    assert lo.shape == up.shape == (3,)
    assert np.all(lo <= k / 10) and np.all(k / 10 <= up)
    with pytest.raises(ValueError):
        clopper_pearson(11, 10, 0.95)


@pytest.mark.parametrize("confidence", [0.8, 0.95, 0.999])
def test_clopper_pearson_matches_scipy_binomtest(confidence):
    for n in (1, 2, 7, 40, 333, 4096):
        for k in sorted({0, 1, n // 3, n // 2, n - 1, n}):
            ci = st.binomtest(k, n).proportion_ci(confidence_level=confidence,
                                                  method="exact")
            lo, up = clopper_pearson(k, n, confidence)
            assert lo == pytest.approx(ci.low, abs=1e-12, rel=1e-10)
            assert up == pytest.approx(ci.high, abs=1e-12, rel=1e-10)


@pytest.mark.parametrize("n", [7, 40])
def test_exact_coverage_at_least_nominal(n):
    # coverage Σ_k Bin(k; n, p) 1{p ∈ CI(k)} computed exactly on a grid of p
    k = np.arange(n + 1)
    lo, up = clopper_pearson(k, n, 0.9)
    low1 = clopper_pearson_lower(k, n, 0.9)
    for p in np.linspace(0.001, 0.999, 199):
        pmf = st.binom.pmf(k, n, p)
        assert np.sum(pmf * ((lo <= p) & (p <= up))) >= 0.9 - 1e-12
        assert np.sum(pmf * (low1 <= p)) >= 0.9 - 1e-12


def test_proportion_estimate_json():
    e = ProportionEstimate.from_counts(30, 40, 0.95, timeouts=2)
    j = e.to_json()
    assert j["estimate"] == 0.75 and j["timeouts"] == 2 and j["lower"] < 0.75 < j["upper"]
    a = ProportionEstimate.anytime(30, 40, 0.95)
    assert a.lower < e.lower and a.upper > e.upper  # valid at every n costs width
    assert "confidence sequence" in a.to_json()["interval"]


def test_mixture_martingale_closed_form_and_prior_checks():
    # one component Beta(1, 1): M_n(p) = B(1 + S, 1 + F) / (p^S (1 − p)^F)
    uniform = BetaMixture((1.0,), (1.0,), (1.0,))
    s, n, p = 7, 10, 0.3
    exact = math.exp(math.lgamma(1 + s) + math.lgamma(1 + n - s) - math.lgamma(2 + n))
    exact /= p**s * (1 - p) ** (n - s)
    assert math.exp(log_mixture_martingale(p, s, n, uniform)) == pytest.approx(exact,
                                                                                rel=1e-12)
    assert log_mixture_martingale(0.5, 0, 0) == pytest.approx(0.0, abs=1e-12)  # M_0 = 1
    with pytest.raises(ValueError):
        BetaMixture((1.0,), (1.0,), (0.5,))
    assert BetaMixture.from_json(DEFAULT_MIXTURE.to_json()) == DEFAULT_MIXTURE


def test_confidence_sequence_ends_are_on_the_outside():
    rng = np.random.default_rng(7)
    n = rng.integers(1, 5000, 300)
    k = rng.binomial(n, rng.uniform(0, 1, 300))
    thr = -math.log(1 - 0.95)
    lo, up = confidence_sequence(k, n, 0.95)
    phat = k / n
    assert np.all(lo <= phat) and np.all(phat <= up)
    m_lo = log_mixture_martingale(lo, k, n)
    m_up = log_mixture_martingale(up, k, n)
    assert np.all((m_lo >= thr) | (k == 0)) and np.all((m_up >= thr) | (k == n))
    # a hair inside each end is inside the set (the ends are tight to ~1e-12)
    inside_lo = lo + 1e-9 * (phat - lo)
    inside_up = up - 1e-9 * (up - phat)
    assert np.all(log_mixture_martingale(inside_lo, k, n)[(k > 0) & (phat - lo > 1e-6)] < thr)
    assert np.all(log_mixture_martingale(inside_up, k, n)[(k < n) & (up - phat > 1e-6)] < thr)
    assert confidence_sequence(0, 10, 0.95)[0] == 0.0
    assert confidence_sequence(10, 10, 0.95)[1] == 1.0


def test_decision_agrees_with_the_bounds():
    rng = np.random.default_rng(8)
    n = rng.integers(1, 20000, 400)
    k = rng.binomial(n, 0.99)
    d = sequence_decision(k, n, 0.985, 0.95)
    lo, up = confidence_sequence(k, n, 0.95)
    assert np.array_equal(d == "PASS", lo >= 0.985)
    assert np.array_equal(d == "FAIL", up < 0.985)
    assert sequence_decision(9910, 10000, 0.99, 0.95) == "CONTINUE"


def _streams(p, reps, looks, block, rng):
    """Cumulative successes of ``reps`` Bernoulli(p) streams at every look (block ends)."""
    inc = rng.binomial(block, p, size=(reps, looks))
    return np.cumsum(inc, axis=1), block * np.arange(1, looks + 1)


def _first_decisions(cum, n, required, confidence):
    d = sequence_decision(cum, np.broadcast_to(n, cum.shape), required, confidence,
                          BetaMixture.for_requirement(required))
    decided = d != "CONTINUE"
    first = np.where(decided.any(axis=1), decided.argmax(axis=1), -1)
    out = np.where(first >= 0, d[np.arange(len(d)), np.maximum(first, 0)], "UNDECIDED")
    return out, first


def _rule_error_rates(reps, looks, seed):
    # p = P: a PASS is wrong (p is not ≥ P + anything) only for p < P, and a FAIL is
    # wrong for p ≥ P; at p = P the FAIL error is at its supremum, and the PASS error
    # at p ↑ P is its limit at p = P. Both at confidence 0.9 (α = 0.1) and 0.95.
    rng = np.random.default_rng(seed)
    for required, confidence in ((0.99, 0.95), (0.9, 0.9), (0.5, 0.95)):
        alpha = 1 - confidence
        limit = st.binom.ppf(1 - 1e-6, reps, alpha)
        cum, n = _streams(required, reps, looks, BLOCK, rng)
        verdict, _ = _first_decisions(cum, n, required, confidence)
        assert np.count_nonzero(verdict == "FAIL") <= limit
        below = required - 0.2 / math.sqrt(looks * BLOCK)  # just below: PASS is wrong
        cum, n = _streams(below, reps, looks, BLOCK, rng)
        verdict, _ = _first_decisions(cum, n, required, confidence)
        assert np.count_nonzero(verdict == "PASS") <= limit
        # anytime coverage: the true p leaves the sequence at some look with prob ≤ α
        cum, n = _streams(0.97, reps, looks, BLOCK, rng)
        for prior in (DEFAULT_MIXTURE, BetaMixture.for_requirement(required)):
            m = log_mixture_martingale(0.97, cum, n, prior)
            escaped = (m >= -math.log(1 - confidence)).any(axis=1)
            assert np.count_nonzero(escaped) <= limit


def test_rule_error_rates_reduced():
    _rule_error_rates(reps=1500, looks=40, seed=11)


@pytest.mark.heavy
def test_rule_error_rates_full():
    _rule_error_rates(reps=10000, looks=160, seed=12)


def test_rule_decides_when_clear_and_on_the_right_side():
    rng = np.random.default_rng(13)
    cum, n = _streams(0.995, 200, 80, BLOCK, rng)
    verdict, first = _first_decisions(cum, n, 0.99, 0.95)
    # with p = 0.995 the 0.99 requirement is decided PASS, never FAIL; the median
    # stop costs at most 2.5 times the paths a fixed-size one-sided Clopper–Pearson
    # test needs at a typical outcome (k = 0.995 n): the price of looking at every
    # block (measured 2.2 with this seed)
    n_fixed = next(m for m in range(BLOCK, 100 * BLOCK, BLOCK)
                   if clopper_pearson_lower(round(0.995 * m), m, 0.95) >= 0.99)
    assert np.all(verdict == "PASS") and np.median(n[first]) <= 2.5 * n_fixed
    cum, n = _streams(0.98, 200, 80, BLOCK, rng)
    verdict, _ = _first_decisions(cum, n, 0.99, 0.95)
    assert np.all(verdict == "FAIL")


def _composable_error_rate(reps, seed, bad=0.98, good=0.995, m=16, trials=2048):
    # the audit's synthetic leg: one candidate at 0.98 among 15 at 0.995; the
    # composable rule bounds every candidate at level α/m and takes the least bound:
    # an error is a bound above the true minimum
    rng = np.random.default_rng(seed)
    p = np.full(m, good)
    p[rng.integers(m)] = bad
    k = rng.binomial(trials, p, size=(reps, m))
    alpha = 0.05
    lows, _ = confidence_sequence(k, np.full_like(k, trials), 1 - alpha / m)
    bound = lows.min(axis=1)
    wrong = np.count_nonzero(bound > bad)
    assert wrong <= st.binom.ppf(1 - 1e-6, reps, alpha)
    # and the bound is useful: within 0.03 of the worst candidate in most runs
    assert np.median(bad - bound) < 0.03
    # the product over legs is the product of the per-leg minima
    assert composable_bound([lows[0], lows[1]]) == pytest.approx(lows[0].min() * lows[1].min())


def test_composable_rule_reduced():
    _composable_error_rate(reps=2000, seed=21)


@pytest.mark.heavy
def test_composable_rule_full():
    _composable_error_rate(reps=10000, seed=22)


def test_histogram_quantiles_within_half_a_percent():
    rng = np.random.default_rng(3)
    t = rng.lognormal(2.0, 1.0, 20000)
    keys, counts = np.unique(log_histogram_bins(t), return_counts=True)
    hist = dict(zip(keys.tolist(), counts.tolist(), strict=True))
    q = histogram_quantiles(hist, (0.5, 0.9, 0.99))
    exact = np.quantile(t, (0.5, 0.9, 0.99), method="inverted_cdf")
    np.testing.assert_allclose(q, exact, rtol=0.0051)
    assert histogram_quantiles({}, (0.5,)) == [None]


def test_mean_interval_and_moments():
    x = np.random.default_rng(0).normal(2.0, 1.0, 400)
    m, lo, up = mean_interval(x, 0.99)
    half = st.t.ppf(0.995, 399) * x.std(ddof=1) / 20
    assert up - lo == pytest.approx(2 * half)
    assert mean_interval([1.0])[1] == -np.inf
    m2, lo2, up2 = moments_interval(400, float(x.sum()), float((x * x).sum()), 0.99)
    assert (m2, lo2, up2) == pytest.approx((m, lo, up), rel=1e-9)
