"""The time-aware law (navtool.core.time_cost): screened tables against exact answers.

Oracles: the 1-D interval ψ = sinh(k(x+1))/sinh(k(c−ε+1)) (and its mirror), the 2-D
annulus ψ = (I₀(k)K₀(kr) − K₀(k)I₀(kr))/(I₀(k)K₀(kε) − K₀(k)I₀(kε)) and the 3-D shell
ψ = ε sinh(k(1−r))/(r sinh(k(1−ε))), k = √μ, all solving ½Δψ − ½μψ = 0 with ψ = 1 on ∂G
and 0 on ∂D; Feynman–Kac with killing (an exponential clock per path, so the estimate is
a Bernoulli proportion with its Clopper–Pearson interval); and the identity
E[energy + q·τ] = −log ψ(x₀) of the unbounded optimal law (Student-t interval).

Tolerances: Clopper–Pearson and Student-t intervals at 99.9 %, widened by the stated
step bias of the corrected Euler–Maruyama exit monitoring (first order: b = dt, plus
μ/2 · dt for the clock read at the step after the hit).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.special import i0, i0e, k0, k0e

from navtool.core.control import (
    LawSpec,
    law_cells,
    margin_leg,
    time_cost_resolution,
)
from navtool.core.feynman_kac import estimate_success
from navtool.core.models import SingleIntegrator
from navtool.core.pde_integrator import solve_integrator
from navtool.core.simulate import simulate
from navtool.core.stats import mean_interval
from navtool.core.tables import CanonicalLeg, PlacedTable
from navtool.core.time_cost import (
    canonical_mu,
    discrete_rate,
    nominal_speed,
    time_cost_from_speed,
)
from navtool.core.transforms import Similarity

CONF = 0.999


def leg_1d(mu: float, center: float = 0.3, eps: float = 0.1) -> CanonicalLeg:
    return CanonicalLeg("single-integrator", 1, (1.0,), 2.0, (center,), eps, mu=mu)


def leg_annulus(mu: float, eps: float) -> CanonicalLeg:
    return CanonicalLeg("single-integrator", 2, (1.0, 1.0), 2.0, (0.0, 0.0), eps, mu=mu)


def psi_1d(x, k, c=0.3, eps=0.1):
    x = np.asarray(x, dtype=float)
    left = np.sinh(k * (x + 1)) / np.sinh(k * (c - eps + 1))
    right = np.sinh(k * (1 - x)) / np.sinh(k * (1 - c - eps))
    return np.where(x < c - eps, left, np.where(x > c + eps, right, 1.0))


def psi_annulus(r, k, eps):
    r = np.clip(r, eps, 1.0)
    return (i0(k) * k0(k * r) - k0(k) * i0(k * r)) / (i0(k) * k0(k * eps)
                                                      - k0(k) * i0(k * eps))


def value_annulus(r, k, eps):
    """−log ψ of the annulus from the exponentially scaled Bessel functions (large k)."""
    def log_num(r):
        ratio = (k0e(k) * i0e(k * r)) / (i0e(k) * k0e(k * r)) * np.exp(-2 * k * (1 - r))
        return k * (1 - r) + np.log(i0e(k) * k0e(k * r)) + np.log1p(-ratio)
    r = np.clip(r, eps, 1.0 - 1e-12)
    return log_num(eps) - log_num(r)


def node_errors(table, exact):
    """max |ψ_h − ψ| at the nodes in D \\ G (ψ_h from the stored φ and its rate)."""
    x = table.grid.nodes().reshape(-1, table.leg.dim)
    inside = table.leg.domain().contains(x)
    off_goal = np.linalg.norm(x - np.asarray(table.leg.goal_center), axis=1) \
        > table.leg.goal_radius
    keep = inside & off_goal
    psi = np.exp(-table.value(x[keep]))
    return float(np.max(np.abs(psi - exact(x[keep]))))


# ------------------------------------------------------------------ the small helpers
def test_speed_time_cost_and_mu():
    # q = v²/(2σ²): two_disks (σ = 0.05) at 0.2 m/s pays 8 per second
    assert time_cost_from_speed(0.2, 0.05) == pytest.approx(8.0)
    assert nominal_speed(8.0, 0.05) == pytest.approx(0.2)
    assert canonical_mu(8.0, 2.0, 0.05) == pytest.approx(2 * 8.0 * 4.0 / 0.0025)
    assert canonical_mu(0.0, 2.0, 0.05) == 0.0
    # the discrete rate tends to √μ from below, second order in h
    r1, r2 = (discrete_rate(100.0, [h]) for h in (0.02, 0.01))
    assert r1 < r2 < 10.0
    assert (10.0 - r1) / (10.0 - r2) == pytest.approx(4.0, rel=0.01)
    assert discrete_rate(0.0, [0.1]) == 0.0
    with pytest.raises(ValueError):
        time_cost_from_speed(-1.0, 0.05)


def test_mu_is_serialised_only_when_set():
    plain = leg_1d(0.0)
    assert "mu" not in plain.to_json()  # q = 0 legs keep their JSON, keys and hashes
    timed = leg_1d(12.5)
    assert timed.to_json()["mu"] == 12.5
    assert CanonicalLeg.from_json(timed.to_json()) == timed
    with pytest.raises(ValueError):
        leg_1d(-1.0)
    from navtool.io.table_cache import spec_key

    assert spec_key(plain, 256) != spec_key(timed, 256)


# ------------------------------------------------------------------ exact oracles
def test_1d_closed_form_second_order():
    mu = 100.0
    errors = [node_errors(solve_integrator(leg_1d(mu), n, error_estimate=False),
                          lambda p: psi_1d(p[:, 0], 10.0)) for n in (128, 256, 512)]
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert errors[1] <= 1.5e-4  # measured 8.6e-5 at 256 cells
    assert np.all(orders >= 1.8), orders  # measured 1.88, 1.92


def test_annulus_bessel_max_error_at_129_and_order():
    mu, eps = 16.0, 0.25
    leg = leg_annulus(mu, eps)
    exact = lambda p: psi_annulus(np.hypot(p[:, 0], p[:, 1]), 4.0, eps)  # noqa: E731
    errors = [node_errors(solve_integrator(leg, n, error_estimate=False), exact)
              for n in (32, 64, 128)]
    assert errors[-1] <= 3e-4  # 129² nodes; measured 1.66e-4
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert np.all(orders >= 1.8), orders  # measured 1.93, 1.93


def test_annulus_small_goal_average_order():
    # ε = 0.1 spans 1.6–6.4 cells: the pairwise orders move with the cut pattern
    # (measured 2.44, 1.68), the order over both doublings does not (measured 2.06)
    eps = 0.1
    leg = leg_annulus(4.0, eps)
    exact = lambda p: psi_annulus(np.hypot(p[:, 0], p[:, 1]), 2.0, eps)  # noqa: E731
    e32, e128 = (node_errors(solve_integrator(leg, n, error_estimate=False), exact)
                 for n in (32, 128))
    assert math.log(e32 / e128, 4.0) >= 1.8


def test_shell_3d_converges():
    mu, eps = 4.0, 0.25
    leg = CanonicalLeg("single-integrator", 3, (1.0, 1.0, 1.0), 2.0, (0.0, 0.0, 0.0), eps,
                       mu=mu)

    def exact(p):
        r = np.clip(np.linalg.norm(p, axis=1), eps, 1.0)
        return eps * np.sinh(2.0 * (1 - r)) / (r * np.sinh(2.0 * (1 - eps)))

    e16, e32 = (node_errors(solve_integrator(leg, n, error_estimate=False), exact)
                for n in (16, 32))
    assert math.log2(e16 / e32) >= 1.7  # measured 1.81
    assert e32 <= 5e-3  # measured 3.5e-3


def test_large_mu_keeps_relative_accuracy_far_below_float32():
    # μ = 10⁴: ψ(0.5) ≈ e^{-41}, below float32's normal range and six orders below the
    # solver's tolerance relative to ψ = 1 at the goal; the scaled unknowns φ keep its
    # relative error, and the control has the free-space magnitude √μ (module notes)
    mu, eps = 1e4, 0.1
    table = solve_integrator(leg_annulus(mu, eps), 256, error_estimate=False)
    assert table.meta["value_rate"] == pytest.approx(100.0, rel=0.03)
    assert 0.0 <= table.g.min() and table.g.max() <= 1.0
    angles = np.linspace(0.0, 2 * np.pi, 16, endpoint=False)
    deficit = 1.0 - table.meta["value_rate"] / 100.0  # 2.4 % at √μ h = 0.78
    for r in (0.3, 0.5, 0.7):
        pts = r * np.column_stack([np.cos(angles), np.sin(angles)])
        v = table.value(pts)
        exact = value_annulus(r, 100.0, eps)
        # the scheme's ψ decays at ρ ≤ √μ along the axes (faster along diagonals): V is
        # low by at most that share (measured 1.0–2.4 % at r = 0.3, worst on the axes)
        assert np.all(v <= exact * 1.002), (r, v.max(), exact)
        assert np.all(v >= exact * (1.0 - deficit - 0.005)), (r, v.min(), exact)
        _, c = table.evaluate(pts)
        speed = np.linalg.norm(c, axis=1)
        assert np.all(np.abs(speed / 100.0 - 1.0) <= 0.03)  # measured 0.992 at r = 0.5
        # pointing at the goal
        assert np.all(np.sum(c * pts, axis=1) < -0.99 * speed * r)


# ------------------------------------------------------------------ Feynman–Kac, killed
def test_feynman_kac_with_killing_1d():
    mu, dt = 16.0, 1e-3
    pts = np.array([[-0.6], [0.0], [0.8]])
    exact = psi_1d(pts[:, 0], 4.0)
    ests = estimate_success(leg_1d(mu), pts, 4000, dt, np.random.default_rng(3),
                            confidence=CONF)
    bias = dt + 0.5 * mu * dt
    for est, psi in zip(ests, exact, strict=True):
        assert est.lower - bias <= psi <= est.upper + bias, (est, psi)
    # killing matters: ψ at −0.6 (0.039) is far below g = 0.31 of q = 0
    assert ests[0].upper < 0.1


def test_feynman_kac_with_killing_annulus_and_grid_agree():
    mu, eps, dt = 16.0, 0.1, 2e-3
    pts = np.array([[0.3, 0.0], [0.0, -0.5]])
    exact = psi_annulus(np.hypot(pts[:, 0], pts[:, 1]), 4.0, eps)
    ests = estimate_success(leg_annulus(mu, eps), pts, 4000, dt, np.random.default_rng(4),
                            confidence=CONF)
    table = solve_integrator(leg_annulus(mu, eps), 128, error_estimate=False)
    grid = np.exp(-table.value(pts))
    bias = dt + 0.5 * mu * dt
    for est, psi, psi_h in zip(ests, exact, grid, strict=True):
        assert est.lower - bias <= psi <= est.upper + bias, (est, psi)
        assert est.lower - bias - 1e-3 <= psi_h <= est.upper + bias + 1e-3


# ------------------------------------------------------------------ the cost identity
def _identity_case(leg, cells, starts, exact_value, dt, n=2000):
    table = solve_integrator(leg, cells, error_estimate=False)
    d = leg.dim
    placed = PlacedTable(table, Similarity.from_matrix(np.zeros(d), 1.0, np.eye(d)),
                         SingleIntegrator(d, 1.0))
    q = 0.5 * leg.mu  # σ = ℓ = 1: world = canonical, μ = 2q
    for k, x0 in enumerate(starts):
        res = simulate([placed], np.repeat(x0[None], n, axis=0), control_rate=1 / dt,
                       dt=dt, seed=20 + k, unbounded=True, time_cost=q)
        assert res.time_cost == q
        total = res.total_cost()[:, 0]
        np.testing.assert_allclose(total, res.cost[:, 0] + q * res.time[:, 0])
        _, lo, up = mean_interval(total, CONF)
        v = float(exact_value(x0[None])[0])
        # allowance: the table's own value differs from the exact one by its grid error
        gap = abs(float(table.value(x0[None])[0]) - v) + dt
        assert lo - gap <= v <= up + gap, (x0, lo, up, v)
        # and the energy alone is well below it: time is being paid for
        assert np.mean(res.cost[:, 0]) < 0.8 * v


def test_identity_energy_plus_time_cost_1d():
    starts = np.array([[-0.6], [0.0], [0.8]])
    _identity_case(leg_1d(16.0), 512, starts,
                   lambda p: -np.log(psi_1d(p[:, 0], 4.0)), dt=1e-4)


def test_identity_energy_plus_time_cost_annulus():
    starts = np.array([[0.3, 0.0], [0.0, -0.5], [0.5, 0.5]])
    _identity_case(leg_annulus(16.0, 0.1), 256, starts,
                   lambda p: -np.log(psi_annulus(np.hypot(p[:, 0], p[:, 1]), 4.0, 0.1)),
                   dt=2.5e-4)


# ------------------------------------------------------------------ the law's pieces
def test_margin_leg_and_cells_carry_mu():
    leg = CanonicalLeg("single-integrator", 2, (1.0, 0.25), 8.0, (0.55, 0.0), 0.03)
    model = SingleIntegrator(2, 0.05, 1.0)
    law, lam = margin_leg(leg, 2.5, 0.012, model, time_cost=8.0)
    assert law.mu == pytest.approx(canonical_mu(8.0, 2.5 / lam, 0.05))
    assert lam == pytest.approx(1.0 / (1.0 - 0.012 / 2.5))
    law0, lam0 = margin_leg(leg, 2.5, 0.0, model, time_cost=8.0)
    assert lam0 == 1.0 and law0.mu == pytest.approx(canonical_mu(8.0, 2.5, 0.05))
    cells = law_cells(law, 2.5 / lam, 0.05, 1.0)
    assert cells == 512  # √μ = 199: the finest 2-D grid, √μ h = 0.78
    assert time_cost_resolution(law, cells) == pytest.approx(2 * math.sqrt(law.mu) / 512)
    small = margin_leg(leg, 0.3, 0.0, model, time_cost=8.0)[0]
    assert law_cells(small, 0.3, 0.05, 1.0) == 64  # √μ = 24: 64 cells give √μ h = 0.75
    spec = LawSpec(0.01, 1.4, "test", time_cost=8.0)
    assert spec.to_json()["time_cost"] == 8.0
    assert "time_cost" not in LawSpec(0.01, 1.4, "test").to_json()
    assert not LawSpec(0.0, math.inf, "paper", time_cost=1.0).is_paper_law
