"""Exact binomial statistics: known values, exact coverage, the sequential rule's errors."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats as st

from navtool.core.stats import (
    ProportionEstimate,
    SequentialTest,
    clopper_pearson,
    clopper_pearson_lower,
    clopper_pearson_upper,
    geometric_looks,
    mean_interval,
    mission_lower_bound,
    per_leg_confidence,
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


def test_geometric_looks():
    assert geometric_looks(1000, 4) == (125, 250, 500, 1000)
    looks = geometric_looks(3000, 5, quantum=256)
    assert looks[-1] == 3000 and all(v % 256 == 0 for v in looks[:-1])
    assert all(b > a for a, b in zip(looks, looks[1:], strict=False))


def _simulate_rule(test: SequentialTest, p: float, reps: int, rng) -> dict:
    counts = {"PASS": 0, "FAIL": 0, "UNDECIDED": 0}
    looks = np.asarray(test.looks)
    inc = rng.binomial(np.diff(looks, prepend=0), p, size=(reps, looks.size))
    cum = np.cumsum(inc, axis=1)
    level = 1.0 - test.alpha_per_look
    lows = clopper_pearson_lower(cum, looks[None, :], level)
    ups = clopper_pearson_upper(cum, looks[None, :], level)
    stops = []
    for r in range(reps):
        for i in range(looks.size):
            d = test.decide_bounds(lows[r, i], ups[r, i], i)
            if r < 20:  # the scalar entry point gives the same decisions
                assert d == test.decide(int(cum[r, i]), int(looks[i]), i)
            if d != "CONTINUE":
                counts[d] += 1
                stops.append(i)
                break
    counts["mean_stop"] = float(np.mean(stops))
    return counts


def test_sequential_error_rates_bounded():
    # At p = p_req both errors are at their supremum: PASS is the error for p ↑ p_req,
    # FAIL for p = p_req. Each must be ≤ α; with R replications the observed count
    # exceeds the Bin(R, α) quantile at 1 − 1e-6 with probability < 1e-6.
    test = SequentialTest(0.9, 0.9, (50, 100, 200, 400, 800))
    reps = 3000
    out = _simulate_rule(test, 0.9, reps, np.random.default_rng(12))
    limit = st.binom.ppf(1 - 1e-6, reps, 0.1)
    assert out["PASS"] <= limit and out["FAIL"] <= limit


def test_sequential_stops_early_when_clear():
    test = SequentialTest(0.8, 0.95, (50, 100, 200, 400, 800))
    clear = _simulate_rule(test, 0.97, 300, np.random.default_rng(13))
    # p = 0.97: at 200 samples the one-sided bound at level 0.01 is ≥ 0.93 unless
    # k < 188, an event of probability < 1e-4 per replication
    assert clear["PASS"] == 300 and clear["mean_stop"] <= 2.0
    bad = _simulate_rule(test, 0.6, 300, np.random.default_rng(14))
    assert bad["FAIL"] == 300


def test_mission_bound_and_bonferroni():
    conf = per_leg_confidence(0.95, 4)
    assert conf == pytest.approx(0.9875)
    bound, c = mission_lower_bound([0.9, 0.95, 0.99, 1.0], conf)
    assert bound == pytest.approx(0.9 * 0.95 * 0.99) and c == pytest.approx(0.95)
    assert mission_lower_bound([0.5], None) == (0.5, None)


def test_mean_interval():
    x = np.random.default_rng(0).normal(2.0, 1.0, 400)
    m, lo, up = mean_interval(x, 0.99)
    half = st.t.ppf(0.995, 399) * x.std(ddof=1) / 20
    assert up - lo == pytest.approx(2 * half)
    assert mean_interval([1.0])[1] == -np.inf
