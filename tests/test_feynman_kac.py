"""Feynman–Kac estimates of g (paper eq. 8–9) against closed-form success functions.

Each check: the exact g lies in the two-sided 99.9 % Clopper–Pearson interval widened by
a stated residual bias bound b of the corrected exit-time monitoring. The corrected
schemes are first order, b = dt in canonical units (σ = 1, unit domain); the naive
scheme's bias ≈ 0.5826·|∂g/∂n|·√dt is an order larger, and the annulus test shows it.
"""

from __future__ import annotations

import numpy as np
import pytest

from navtool.core.feynman_kac import estimate_success
from navtool.core.tables import CanonicalLeg

CONF = 0.999


def _holds(est, exact, bias):
    return est.lower - bias <= exact <= est.upper + bias


@pytest.mark.parametrize("boundary", ["bridge", "shift"])
def test_annulus_bias_corrected(boundary):
    leg = CanonicalLeg("single-integrator", 2, (1.0, 1.0), 2.0, (0.0, 0.0), 0.1)
    exact = np.log(2.0) / np.log(10.0)  # g(r) = ln(R/r)/ln(R/ε) at r = 0.5
    dt, n = 1e-2, 20_000
    est = estimate_success(leg, [[0.5, 0.0]], n, dt, np.random.default_rng(1),
                           confidence=CONF, boundary=boundary)[0]
    assert _holds(est, exact, bias=dt)
    naive = estimate_success(leg, [[0.0, 0.5]], n, dt, np.random.default_rng(2),
                             confidence=CONF, boundary="none")[0]
    # the naive estimate is clearly biased: even its upper bound plus b is below exact
    assert naive.upper + dt < exact
    assert est.trials == n and est.timeouts == 0


def test_interval_linear_g():
    leg = CanonicalLeg("single-integrator", 1, (1.0,), 2.0, (0.4,), 0.1)
    pts = np.array([[-0.6], [0.0], [0.8]])
    exact = np.array([(0.4) / 1.3, 1.0 / 1.3, 0.2 / 0.5])
    dt = 1e-3
    ests = estimate_success(leg, pts, 3000, dt, np.random.default_rng(3), confidence=CONF)
    for est, g in zip(ests, exact, strict=True):
        assert _holds(est, g, bias=dt)


def test_three_dimensional_shell():
    leg = CanonicalLeg("single-integrator", 3, (1.0, 1.0, 1.0), 2.0, (0.0, 0.0, 0.0), 0.2)
    # g(r) = (1/r − 1/R)/(1/ε − 1/R)
    pts = np.array([[0.5, 0.0, 0.0], [0.0, 0.0, -0.3]])
    exact = (1 / np.array([0.5, 0.3]) - 1.0) / (1 / 0.2 - 1.0)
    dt = 4e-3
    ests = estimate_success(leg, pts, 4000, dt, np.random.default_rng(4), confidence=CONF)
    for est, g in zip(ests, exact, strict=True):
        assert _holds(est, g, bias=dt)


def test_car_crossing_inside_the_step():
    # no closed form: the estimate must not depend on the step beyond the exact
    # intervals (the crossing is located inside each step), and the goal straight
    # ahead is reached surely when the heading noise cannot turn the car in time
    leg = CanonicalLeg("dubins", 2, (1.0, 1.0), 8.0, (0.5, 0.0), 0.15, kappa=1.0)
    q = [[-0.5, 0.0, 0.0]]
    a = estimate_success(leg, q, 4000, 2e-2, np.random.default_rng(5), confidence=CONF)[0]
    b = estimate_success(leg, q, 4000, 1e-3, np.random.default_rng(6), confidence=CONF)[0]
    assert a.lower <= b.upper and b.lower <= a.upper
    fast = CanonicalLeg("dubins", 2, (1.0, 1.0), 8.0, (0.5, 0.0), 0.15, kappa=200.0)
    # steps of 0.4 canonical length (dt = 2e-3) put the car at x = −0.1, 0.3, 0.7: never
    # inside the goal [0.35, 0.65] at a step, so only the crossing test inside the step
    # finds it. Heading sd after 3 steps √0.006 = 0.08 rad: the chord from x = −0.1
    # misses the disk only if |θ| > asin(0.15/0.6) = 0.25 rad, a 3-sd event
    # (P < 0.003); Bin(2000, 0.003) exceeds 20 failures with probability < 1e-3.
    c = estimate_success(fast, q, 2000, 2e-3, np.random.default_rng(7), confidence=CONF)[0]
    assert c.successes >= 1980


def test_same_generator_state_same_estimate():
    leg = CanonicalLeg("single-integrator", 2, (1.0, 0.5), 4.0, (0.5, 0.0), 0.1)
    one = estimate_success(leg, [[-0.5, 0.0]], 600, 1e-3, np.random.default_rng(9), workers=1)
    two = estimate_success(leg, [[-0.5, 0.0]], 600, 1e-3, np.random.default_rng(9), workers=2)
    assert one == two
