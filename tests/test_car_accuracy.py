"""Accuracy of the car tables against an independent Feynman–Kac estimate.

The reference is tests/car_fk_reference.py (its own Strang-split path integrator, no
code shared with the PDE solver or the simulator). States: the rule of
:func:`car_fk_reference.lattice_states` (grid nodes ≥ 3 goal radii from the goal
centre, g neither ≈ 0 nor ≈ 1), so the tables are compared at their nodes.

* make test: the 64²×32 table (the default scheme: 48 directions, two-grid
  Richardson) at 10 states per case (the first 10 of the benchmark's 20), 20 000
  paths. The threshold per state is the error measured for that grid by the benchmark
  (benchmarks/results/pde_car.json, 10⁶ paths at the same states, max over 20 states)
  plus that measurement's Clopper–Pearson half-width (≤ 0.001), widened by this run's
  own exact interval (Bonferroni over the states, α = 1e-3 per case).
* heavy: 20 states, 250 000 paths (95 % half-width ≤ 0.002), the grids of docs/car.md
  that meet 0.003: g within 0.003 of this run's exact interval (Bonferroni over the
  states, α = 1e-3 per case). At κ = 5 on b = 0.3 that grid is 2048²×256 (0.0012 against
  the benchmark's 10⁶ paths; 512²×128 and 1024²×256 miss, 0.0063 and 0.0055); its solve
  peaks at about 14 GB and takes about 3 minutes here.
  The interval, not the point estimate, is what is compared: at 250 000 paths the
  estimate alone moves by up to its half-width (the point error of the b = 1,
  κ = 0.05 table at 256²×64 is 0.0034 against this test's 250 000-path estimate,
  0.0014 against the benchmark's 10⁶ paths).
"""

from __future__ import annotations

import numpy as np
import pytest
from car_fk_reference import fk_counts, lattice_states
from scipy.stats import beta as beta_dist

from navtool.core.pde_car import solve_car
from navtool.core.tables import CanonicalLeg

ALPHA = 1e-3

#: max |g − p̂| of the 64²×32 table at the 20 benchmark states (benchmarks/results/
#: pde_car.json of 2026-12-15, accuracy, grid "64x32", rounded up), per (b, κ).
MEASURED_64 = {(1.0, 0.05): 0.0028, (0.3, 0.05): 0.0213, (1.0, 5.0): 0.0309,
               (0.3, 5.0): 0.0580}
#: the benchmark's largest Clopper–Pearson 95 % half-width (fk_halfwidth_max, 10⁶ paths)
MEASURED_HALFWIDTH = 0.001

#: heavy: (cells, heading cells, extrapolate, bound) per (b, κ)
FINE = {(1.0, 0.05): (256, 64, True, 0.003), (0.3, 0.05): (256, 64, True, 0.003),
        (1.0, 5.0): (512, 128, False, 0.003), (0.3, 5.0): (2048, 256, True, 0.003)}


def leg_of(b: float, kappa: float) -> CanonicalLeg:
    return CanonicalLeg("dubins", 2, (1.0, b), 4.0, (0.55, 0.0), 0.15 * b, kappa)


def state_seed(b: float, kappa: float) -> int:
    return int(round(1000 * b + 10 * kappa))  # as benchmarks/bench_pde_car.py


def fk_seed(b: float, kappa: float) -> int:
    return 99 + int(round(100 * b)) + int(round(10 * kappa))  # as the benchmark


def clopper_pearson(k: np.ndarray, n: int, alpha: float):
    lo = np.where(k > 0, beta_dist.ppf(alpha / 2, k, n - k + 1), 0.0)
    hi = np.where(k < n, beta_dist.ppf(1 - alpha / 2, k + 1, n - k), 1.0)
    return lo, hi


def _reference(b, kappa, count, paths):
    leg = leg_of(b, kappa)
    states = lattice_states(leg, count, state_seed(b, kappa))
    assert len(states) == count
    k, running = fk_counts(leg, states, paths, fk_seed(b, kappa))
    assert running.sum() == 0  # no path stopped by the time cap
    return states, k


@pytest.mark.parametrize(("b", "kappa"), list(MEASURED_64))
def test_reduced_grid_within_measured_error(b, kappa):
    states, k = _reference(b, kappa, 10, 20_000)
    g = solve_car(leg_of(b, kappa), 64, 32).evaluate(states)[0]
    bound = MEASURED_64[(b, kappa)] + MEASURED_HALFWIDTH
    lo, hi = clopper_pearson(k, 20_000, ALPHA / len(states))
    for i in range(len(states)):
        assert lo[i] - bound <= g[i] <= hi[i] + bound, (i, states[i], g[i], k[i] / 20_000)


@pytest.mark.heavy
@pytest.mark.parametrize(("b", "kappa"), list(FINE))
def test_fine_grid_within_0p003_of_feynman_kac(b, kappa):
    cells, nt, extrapolate, bound = FINE[(b, kappa)]
    paths = 250_000
    states, k = _reference(b, kappa, 20, paths)
    lo, hi = clopper_pearson(k, paths, 0.05)
    assert np.max((hi - lo) / 2) <= 0.002  # the reference is as precise as required
    g = solve_car(leg_of(b, kappa), cells, nt, extrapolate=extrapolate).evaluate(states)[0]
    lo, hi = clopper_pearson(k, paths, ALPHA / len(states))
    for i in range(len(states)):
        assert lo[i] - bound <= g[i] <= hi[i] + bound, (i, states[i], g[i], k[i] / paths)


#: Time cost: killing rate μ per κ (benchmarks/bench_pde_car.py TIME_COST_MU), and the
#: max |ψ − p̂| of the 64²×32 ψ table at the 20 benchmark states measured against the
#: reference with killing (benchmarks/results/pde_car.json, accuracy_time_cost, 100 000 paths,
#: grid "64x32"), per (b, κ); that run's largest Clopper–Pearson half-width (95 %).
TIME_COST_MU = {0.05: 0.01, 5.0: 1.0}
MEASURED_64_MU = {(1.0, 0.05): 0.0122, (0.3, 0.05): 0.0233, (1.0, 5.0): 0.0280,
                  (0.3, 5.0): 0.0537}
MEASURED_HALFWIDTH_MU = 0.0031


@pytest.mark.parametrize(("b", "kappa"), list(MEASURED_64_MU))
def test_time_cost_table_within_measured_error_of_feynman_kac_with_killing(b, kappa):
    """ψ = E[e^{−μτ}; reach G before ∂D]: the killed chain against the killed reference.

    The reference counts a hit as a success with probability e^{−μτ} (its own uniform),
    so its counts are Bernoulli(ψ) and the Clopper–Pearson bound applies.
    """
    from dataclasses import replace

    mu = TIME_COST_MU[kappa]
    leg = leg_of(b, kappa)
    states = lattice_states(leg, 6, state_seed(b, kappa))
    paths = 20_000
    k, running = fk_counts(leg, states, paths, fk_seed(b, kappa), mu=mu)
    assert running.sum() == 0
    k0, _ = fk_counts(leg, states, paths, fk_seed(b, kappa))
    psi = solve_car(replace(leg, mu=mu), 64, 32).evaluate(states)[0]
    bound = MEASURED_64_MU[(b, kappa)] + MEASURED_HALFWIDTH_MU
    lo, hi = clopper_pearson(k, paths, ALPHA / len(states))
    for i in range(len(states)):
        assert lo[i] - bound <= psi[i] <= hi[i] + bound, (i, states[i], psi[i], k[i] / paths)
    # the killing is felt: ψ below g by ≥ 0.02 somewhere (far beyond both intervals)
    assert np.max(k0 - k) / paths >= 0.02
