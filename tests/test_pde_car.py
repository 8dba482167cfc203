"""Tests of the stochastic-car PDE solver (navtool.core.pde_car).

Oracles: a direct sparse solve of the same matrix (solver), an obvious Monte Carlo of
the car written here (scheme), the discrete maximum principle (closed loop).
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse.linalg as spla
from scipy.stats import beta as beta_dist

from navtool.core.pde_car import (
    saturated_turn_drift,
    solve_car,
    subsample_car_table,
)
from navtool.core.pde_car_scheme import (
    assemble_car_scheme,
    car_grid,
    heading_stencil,
    scheme_matrix,
    transition_probabilities,
)
from navtool.core.pde_car_solvers import solve_scheme
from navtool.core.tables import CanonicalLeg

ORDER_HALF = 1.0 / (np.sqrt(2.0) - 1.0)


def leg_of(kappa, b=0.6, p=4.0, goal=(0.6, 0.0), r=0.15):
    return CanonicalLeg("dubins", 2, (1.0, b), p, goal, r, kappa)


def clopper_pearson(k, n, alpha):
    lo = 0.0 if k == 0 else beta_dist.ppf(alpha / 2, k, n - k + 1)
    hi = 1.0 if k == n else beta_dist.ppf(1 - alpha / 2, k + 1, n - k)
    return lo, hi


def monte_carlo_car(leg, starts, n, dt, rng, t_max):
    """Euler–Maruyama of dx = κ cos θ dt, dy = κ sin θ dt, dθ = dW (canonical car).

    Within a step the heading is frozen, so the spatial path is a segment: the goal is
    hit when the segment meets the closed disk (exact, by the quadratic), the wall when
    the segment's end leaves the convex domain; when both happen in one step the
    earlier crossing (bisection on the segment for the wall) decides. Returns the hit
    counts and the counts of paths still running at ``t_max`` per start.
    """
    a, b = leg.semi_axes
    p = leg.exponent
    cx, cy = leg.goal_center
    r2 = leg.goal_radius**2
    kappa = leg.kappa
    q = np.repeat(np.asarray(starts, dtype=float), n, axis=0)
    owner = np.repeat(np.arange(len(starts)), n)
    x, y, th = q[:, 0].copy(), q[:, 1].copy(), q[:, 2].copy()
    hit = np.zeros(q.shape[0], dtype=bool)
    idx = np.arange(q.shape[0])
    level = lambda u, v: np.abs(u / a) ** p + np.abs(v / b) ** p  # noqa: E731
    t = 0.0
    while idx.size and t < t_max:
        x0, y0, t0 = x[idx], y[idx], th[idx]
        dx, dy = kappa * dt * np.cos(t0), kappa * dt * np.sin(t0)
        wx, wy = x0 - cx, y0 - cy
        qa = dx * dx + dy * dy
        qb = 2.0 * (wx * dx + wy * dy)
        qc = wx * wx + wy * wy - r2
        disc = qb * qb - 4.0 * qa * qc
        tg = np.where(disc >= 0, (-qb - np.sqrt(np.maximum(disc, 0.0))) / (2.0 * qa), np.inf)
        goal = (disc >= 0) & (tg >= 0.0) & (tg <= 1.0)
        out = level(x0 + dx, y0 + dy) >= 1.0
        tw = np.full(idx.size, np.inf)
        both = out & goal
        if both.any():
            lo, hi = np.zeros(both.sum()), np.ones(both.sum())
            for _ in range(40):
                mid = 0.5 * (lo + hi)
                inside = level(x0[both] + mid * dx[both], y0[both] + mid * dy[both]) < 1.0
                lo, hi = np.where(inside, mid, lo), np.where(inside, hi, mid)
            tw[both] = hi
        reached = goal & (tg <= tw)
        hit[idx[reached]] = True
        keep = ~(reached | out)
        idx = idx[keep]
        x[idx] = x0[keep] + dx[keep]
        y[idx] = y0[keep] + dy[keep]
        th[idx] = t0[keep] + np.sqrt(dt) * rng.standard_normal(idx.size)
        t += dt
    running = np.zeros(q.shape[0], dtype=bool)
    running[idx] = True
    k = np.bincount(owner, weights=hit, minlength=len(starts)).astype(int)
    u = np.bincount(owner, weights=running, minlength=len(starts)).astype(int)
    return k, u


# --- solver against a direct solve -------------------------------------------------


@pytest.mark.parametrize(("method", "kappa"), [
    ("gauss-seidel", 0.1), ("gauss-seidel", 5.0), ("multigrid", 0.1), ("multigrid", 1.0),
    ("bicgstab", 1.0), ("bicgstab", 5.0),
])
def test_iterative_solvers_match_direct_solve(method, kappa):
    leg = leg_of(kappa, b=0.5, r=0.2)
    grid = car_grid(leg, 32, 12)
    rng = np.random.default_rng(3)
    beta = rng.uniform(-2.0, 2.0, grid.shape)  # closed-loop rows too
    for drift in (None, beta):
        s = assemble_car_scheme(leg, grid, drift)
        A, b, index = scheme_matrix(s)
        exact = spla.spsolve(A.tocsc(), b)
        res = solve_scheme(leg, s, turn_drift=drift, tol=1e-11, method=method)
        x = res.g.reshape(-1)[index]
        # ‖x − x*‖∞ ≤ ‖(I − P)⁻¹‖∞ ‖r‖∞, and ‖(I − P)⁻¹‖∞ = max expected steps τ
        tau = spla.spsolve(A.tocsc(), np.ones(index.size))
        r = b - A @ x
        bound = tau.max() * np.abs(r).max() + 1e-12
        assert res.residual <= 1e-11
        assert np.abs(x - exact).max() <= bound


def test_cyclic_line_solve_matches_dense_solve():
    # the periodic tridiagonal solve of each heading line (Sherman–Morrison + Thomas),
    # with random rows x_k − lo_k x_{k−1} − up_k x_{k+1} = r_k (lo_k + up_k < 1), and the
    # shared factorisation of the regular lines, against a dense solve
    from navtool.core.pde_car_kernels import _factor, _solve_factored, regular_line_factor

    rng = np.random.default_rng(5)
    for n in (4, 7, 64):
        lo = rng.uniform(0.0, 0.5, n)
        up = rng.uniform(0.0, 0.5, n) * (1.0 - lo) / 0.5 * 0.999
        rhs = rng.standard_normal(n)
        M = np.eye(n)
        for k in range(n):
            M[k, (k - 1) % n] -= lo[k]
            M[k, (k + 1) % n] -= up[k]
        cp, inv_den, z, out = (np.empty(n) for _ in range(4))
        a0, den = _factor(lo, up, cp, inv_den, z)
        _solve_factored(lo, cp, inv_den, z, a0, den, rhs, out)
        assert np.abs(out - np.linalg.solve(M, rhs)).max() <= 1e-12
    leg = leg_of(1.0, b=0.5, r=0.2)
    s = assemble_car_scheme(leg, car_grid(leg, 32, 10), directions=16)
    F, a0, den = regular_line_factor(s.heading_rate, s.theta_rate)
    tp = transition_probabilities(s)
    i, j = np.argwhere(s.regular)[0]
    n = s.shape[2]
    M = np.eye(n)
    for k in range(n):
        M[k, (k - 1) % n] -= tp["pm"][i, j, k]
        M[k, (k + 1) % n] -= tp["pp"][i, j, k]
    rhs = rng.standard_normal(n)
    out = np.empty(n)
    _solve_factored(F[2], F[3], F[4], F[5], a0, den, rhs, out)
    assert np.abs(out - np.linalg.solve(M, rhs)).max() <= 1e-12
    assert np.abs(F[0] - tp["p1"][i, j]).max() <= 1e-15
    assert np.abs(F[1] - tp["p2"][i, j]).max() <= 1e-15


@pytest.mark.parametrize("directions", [4, 8, 16, 32])
def test_heading_stencil_is_consistent(directions):
    # e_θ = α v₁ + β v₂ with α, β ≥ 0: the chain's mean displacement per unit time is
    # κ e_θ exactly (consistency of the drift), for every heading node
    theta = 2 * np.pi * np.arange(72) / 72
    v1, v2, a, b = heading_stencil(theta, directions)
    e = a[:, None] * v1 + b[:, None] * v2
    assert np.all(a >= 0) and np.all(b >= 0)
    assert np.abs(e - np.column_stack([np.cos(theta), np.sin(theta)])).max() <= 1e-14


# --- properties of the monotone scheme ---------------------------------------------


@pytest.fixture(scope="module")
def table_k1():
    return solve_car(leg_of(1.0), 64, 32)


def test_bounds_goal_and_meta(table_k1):
    t = table_k1
    assert t.g.min() >= 0.0 and t.g.max() <= 1.0
    nodes = t.grid.nodes()[:, :, 0, :2]
    in_goal = np.linalg.norm(nodes - np.array(t.leg.goal_center), axis=-1) <= t.leg.goal_radius
    assert np.all(t.g[in_goal] == 1.0)
    assert t.control.shape == (1, *t.grid.shape)
    assert np.all(np.isfinite(t.control))
    for key in ("scheme", "solver", "residual", "iterations", "cells", "heading_cells",
                "kappa", "error_estimate", "seconds", "closed_loop"):
        assert key in t.meta
    assert t.meta["residual"] <= 1e-8 and t.meta["closed_loop"] is False


def test_sanity_ordering(table_k1):
    # 0.1 from the left wall: facing the wall the car leaves D at time ~0.1/κ unless
    # its heading turns by ~π/2 first (probability ~ P(|W_0.1| > π/2) < 1e-6); facing
    # the goal it drives straight at it
    facing_wall, _ = table_k1.evaluate(np.array([[-0.9, 0.0, np.pi]]))
    facing_goal, _ = table_k1.evaluate(np.array([[-0.9, 0.0, 0.0]]))
    assert facing_wall[0] < 0.1 * facing_goal[0]
    # and the table's control turns the car towards the goal from a sideways heading
    _, c_up = table_k1.evaluate(np.array([[0.0, 0.0, np.pi / 2]]))
    _, c_down = table_k1.evaluate(np.array([[0.0, 0.0, -np.pi / 2]]))
    assert c_up[0, 0] < 0.0 < c_down[0, 0]


# --- against Monte Carlo (Feynman–Kac) ---------------------------------------------

MC_STARTS = np.array([
    [-0.6, 0.0, 0.0], [-0.6, 0.0, np.pi], [-0.6, 0.0, np.pi / 2], [-0.3, 0.25, 0.0],
    [-0.3, 0.25, -np.pi / 4], [0.0, 0.0, 0.0], [0.0, 0.0, np.pi / 2], [0.0, 0.0, np.pi],
    [0.25, 0.25, -np.pi / 4], [0.25, -0.25, np.pi / 4], [0.6, 0.3, -np.pi / 2],
    [0.6, -0.3, np.pi / 2], [0.6, 0.3, np.pi / 2], [0.9, 0.0, np.pi], [0.9, 0.0, 0.0],
    [-0.9, 0.0, 0.0], [-0.9, 0.0, 3 * np.pi / 4], [0.3, 0.0, np.pi], [0.0, -0.4, 0.0],
    [0.0, 0.45, 0.0], [-0.5, -0.3, np.pi / 4], [0.75, 0.4, np.pi / 4],
])  # towards, across and away from the goal; near the walls (b = 0.6)


def test_grid_matches_monte_carlo():
    kappa = 2.0
    leg = leg_of(kappa)
    fine = solve_car(leg, 64, 32)
    coarse = solve_car(leg, 32, 32)
    n, dt, alpha = 3000, 1e-3, 1e-3
    k, u = monte_carlo_car(leg, MC_STARTS, n, dt, np.random.default_rng(20261213), 20.0)
    g_f = fine.evaluate(MC_STARTS)[0]
    g_c = coarse.evaluate(MC_STARTS)[0]
    # grid error: two-grid Richardson bound for the observed order 1/2 (module docs),
    # plus the Euler bias of the Monte Carlo, O(κ dt) per unit of g
    grid_err = ORDER_HALF * np.abs(g_f - g_c) + kappa * dt
    for i in range(len(MC_STARTS)):
        lo, _ = clopper_pearson(k[i], n, alpha / len(MC_STARTS))
        _, hi = clopper_pearson(k[i] + u[i], n, alpha / len(MC_STARTS))
        assert lo - grid_err[i] <= g_f[i] <= hi + grid_err[i], (i, MC_STARTS[i], g_f[i], lo, hi)


# --- observed order on the NOTES case ----------------------------------------------


@pytest.mark.slow
def test_observed_order_of_convergence():
    # a start 0.3 from the goal's centre, heading straight at it (g ≈ 0.94): the
    # 16-direction chain is consistent of first order in h there, so the observed order
    # p = log2((g_h − g_2h)/(g_2h − g_4h)) on grids 64, 128, 256 must be near 1 and the
    # approach monotone (the chain underestimates: heading noise is smeared in time)
    leg = leg_of(1.0)
    start = np.array([[0.6, 0.3, -np.pi / 2]])
    vals = [solve_car(leg, c, 32, directions=16, extrapolate=False).evaluate(start)[0][0]
            for c in (64, 128, 256)]
    d1, d2 = vals[1] - vals[0], vals[2] - vals[1]
    assert d1 > 0 and d2 > 0
    order = np.log2(d1 / d2)
    assert 0.7 <= order <= 1.3, (vals, order)


def test_reference_case_against_monte_carlo():
    # a reference case measured by Monte Carlo in this project's early trials (the car's
    # degenerate diffusion, docs/design.md §4): v = 1, Σ = 1 (κ = 1), domain [−1, 1]²
    # (here p = 50), goal r = 0.15 at (0.5, 0), start (−0.5, 0, 0): 0.2286 ± 0.004. The
    # grid value at 64²×32 must lie within its own two-grid error estimate (order ½
    # bound) of it.
    leg = CanonicalLeg("dubins", 2, (1.0, 1.0), 50.0, (0.5, 0.0), 0.15, 1.0)
    start = np.array([[-0.5, 0.0, 0.0]])
    fine, coarse = solve_car(leg, 64, 32), solve_car(leg, 32, 32)
    g_f, g_c = fine.evaluate(start)[0][0], coarse.evaluate(start)[0][0]
    assert abs(g_f - 0.2286) <= ORDER_HALF * abs(g_f - g_c) + 0.004


# --- closed loop ------------------------------------------------------------------


def _upwind_steering(g, bound, ht):
    """β = ±bound towards the heading neighbour with the larger g (0 at a maximum).

    Then β·(upwind difference of g) ≥ 0 node by node, so the open-loop g is a discrete
    subsolution of the closed-loop chain and the maximum principle gives h ≥ g.
    """
    up = np.roll(g, -1, axis=2) - g
    down = np.roll(g, 1, axis=2) - g
    return np.where((up > 0) & (up >= down), bound, np.where(down > 0, -bound, 0.0))


def test_closed_loop_steering_helps_and_tends_to_open_loop():
    leg = leg_of(1.0)
    cells, nt = 32, 16
    g = solve_car(leg, cells, nt, tol=1e-11, extrapolate=False)
    s = assemble_car_scheme(leg, g.grid)
    ht = g.grid.spacing[2]
    gg = np.where(s.unknown[:, :, None], g.g, s.initial())
    beta = _upwind_steering(gg, 2.0, ht)
    h = solve_car(leg, cells, nt, turn_drift=beta, tol=1e-11, extrapolate=False)
    assert h.meta["closed_loop"] is True
    # solver error ≤ (max expected steps) × residual: well below 1e-6 here
    assert np.all(h.g[s.unknown] >= g.g[s.unknown] - 1e-6)
    assert h.g[s.unknown].mean() > g.g[s.unknown].mean() + 0.01
    # the saturated optimal law: h_B → g linearly as the bound B → 0
    gaps = []
    for bound in (0.02, 0.01):
        hb = solve_car(leg, cells, nt, turn_drift=saturated_turn_drift(g, bound), tol=1e-11,
                       extrapolate=False)
        gaps.append(np.abs(hb.g - g.g)[s.unknown].max())
    assert 0.0 < gaps[1] < gaps[0] < 0.05
    assert abs(gaps[1] / gaps[0] - 0.5) <= 0.1  # h_B − g = B·w + O(B²)


def test_callable_turn_drift_equals_node_array():
    leg = leg_of(1.0)
    grid = car_grid(leg, 32, 16)

    def steer(q):
        return 0.5 * np.sin(q[:, 2])

    a = solve_car(leg, 32, 16, turn_drift=steer)
    b = solve_car(leg, 32, 16, turn_drift=steer(grid.nodes().reshape(-1, 3)).reshape(grid.shape))
    assert np.abs(a.g - b.g).max() <= 1e-7


def test_extrapolated_table_is_valid_and_limited():
    # g* = g_h + (g_h − g_2h), limited to [g_h/2, (1 + g_h)/2]: 0 ≤ g* ≤ 1, g* = 1 in Ḡ,
    # exactly 2 g_h − g_2h at the shared nodes where the limiter is inactive
    leg = leg_of(1.0)
    ex = solve_car(leg, 64, 16)
    plain = solve_car(leg, 64, 16, extrapolate=False)
    coarse = solve_car(leg, 32, 16, extrapolate=False)
    assert ex.meta["extrapolated"] is True and plain.meta["extrapolated"] is False
    assert ex.g.min() >= 0.0 and ex.g.max() <= 1.0 and np.all(np.isfinite(ex.control))
    s = assemble_car_scheme(leg, ex.grid)
    u = s.unknown
    assert np.all(ex.g[u] >= 0.5 * plain.g[u] - 1e-15)
    assert np.all(ex.g[u] <= 0.5 * (1.0 + plain.g[u]) + 1e-15)
    assert np.all(ex.g[~u & (s.fixed == 1.0)] == 1.0)
    shared = u[::2, ::2]
    gh, g2h, gs = plain.g[::2, ::2][shared], coarse.g[shared], ex.g[::2, ::2][shared]
    rich = 2.0 * gh - g2h
    free = (rich > 0.5 * gh) & (rich < 0.5 * (1.0 + gh))
    # the limiter binds at few nodes (11 % here, docs/car.md), mostly where g ≈ 0
    # (facing a wall: 98 % of them with g_h < 0.05)
    assert free.mean() > 0.8
    assert np.mean(gh[~free] < 0.05) > 0.9
    assert np.abs(gs[free] - rich[free]).max() <= 1e-7


def test_subsampled_table_keeps_fine_node_values(table_k1):
    t = subsample_car_table(table_k1, 2, 2)
    assert t.grid.shape == ((table_k1.grid.shape[0] - 1) // 2 + 1,
                            (table_k1.grid.shape[1] - 1) // 2 + 1, table_k1.grid.shape[2] // 2)
    nodes = t.grid.nodes().reshape(-1, 3)
    g_fine, c_fine = table_k1.evaluate(nodes)
    g_sub, c_sub = t.evaluate(nodes)
    assert np.abs(g_fine - g_sub).max() <= 1e-12
    assert np.abs(c_fine - c_sub).max() <= 1e-9


# --- the time cost: the chain with killing at rate μ (leg.mu) ---------------------------


def test_car_mu_is_q_over_sigma_squared_and_scale_free():
    from navtool.core.models import car_kappa
    from navtool.core.pde_car import car_mu

    q, v, sigma, ell = 0.01, 0.02, 0.25, 0.4
    mu, kappa = car_mu(q, sigma), car_kappa(v, sigma, ell)
    assert mu == pytest.approx(q / sigma**2)
    # killing along a straight canonical run d = (real distance)/ℓ at canonical speed κ
    # costs μ d/κ = q × real time (distance / v)
    d_real = 1.3
    assert mu * (d_real / ell) / kappa == pytest.approx(q * d_real / v)
    with pytest.raises(ValueError):
        car_mu(-1.0, sigma)


def test_killed_chain_at_mu_zero_is_the_paper_chain():
    from dataclasses import replace

    from navtool.core.pde_car import SCHEME

    leg = leg_of(0.5)
    a = solve_car(leg, 32, 16)
    b = solve_car(replace(leg, mu=0.0), 32, 16)
    assert np.array_equal(a.g, b.g) and np.array_equal(a.control, b.control)
    assert a.meta["scheme"] == SCHEME and "mu" not in a.meta
    # μ → 0: ψ_μ → g (the chain's resolvent is continuous, |ψ_μ − g| ≤ μ E[τ])
    c = solve_car(replace(leg, mu=1e-9), 32, 16, method="direct", extrapolate=False)
    d = solve_car(leg, 32, 16, method="direct", extrapolate=False)
    assert np.abs(c.g - d.g).max() <= 1e-7
    assert c.meta["mu"] == 1e-9 and c.meta["scheme"] != SCHEME


@pytest.mark.parametrize("kappa", [0.05, 0.5, 5.0])
def test_killed_chain_is_monotone_in_mu_and_converges_as_fast(kappa):
    from dataclasses import replace

    leg = leg_of(kappa)
    for method in ("gauss-seidel", "multigrid", "bicgstab"):
        prev, prev_it = None, None
        for mu in (0.0, 0.1, 1.0, 10.0):
            t = solve_car(replace(leg, mu=mu), 32, 16, method=method, extrapolate=False)
            assert t.g.min() >= 0.0 and t.g.max() <= 1.0
            if prev is not None:
                # ψ decreases in μ (0 ≤ ψ ≤ g); the solver tolerance 1e-8 is relative
                assert np.all(t.g <= prev + 1e-7), (method, mu, (t.g - prev).max())
                assert t.meta["iterations"] <= prev_it, (method, mu)
            prev, prev_it = t.g, t.meta["iterations"]


def test_killed_chain_kernels_match_the_sparse_matrix():
    from dataclasses import replace

    leg = replace(leg_of(0.5), mu=2.0)
    s = assemble_car_scheme(leg, car_grid(leg, 32, 12))
    tp = transition_probabilities(s)
    mask = np.broadcast_to(s.unknown[:, :, None], s.shape)
    # the cemetery takes μ/d of every unknown node's jumps (d includes μ)
    out = tp["p1"] + tp["p2"] + tp["pp"] + tp["pm"]
    assert np.all(out[mask] <= 1.0 - 2.0 / tp["diag"][mask] + 1e-12)
    A, rhs, index = scheme_matrix(s)
    x = spla.spsolve(A.tocsc(), rhs)
    g = solve_scheme(leg, s, method="bicgstab", tol=1e-11).g
    assert np.abs(g.reshape(-1)[index] - x).max() <= 1e-9
