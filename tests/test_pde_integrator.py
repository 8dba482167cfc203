"""Tests of the single-integrator PDE solver against exact solutions and a slow reference.

Tolerances come from the method: the scheme is exact for linear (1-D) functions, second
order for Laplace (observed orders on nested grids), first order with upwind drift; the
iterative solvers' residual bounds the solution error through ‖A⁻¹‖∞ = ‖A⁻¹·1‖∞ (A is an
M-matrix, so A⁻¹ ≥ 0).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.sparse.linalg as spla

from navtool.core.cutcell import MIN_ARM_FRACTION, assemble, build_geometry
from navtool.core.pde_integrator import grid_cells, solve_integrator, solve_system
from navtool.core.tables import CanonicalLeg
from navtool.errors import InputError

LU_ROUNDING = 1e-12  # SuperLU on these well-scaled M-matrices (entries O(1), n ≤ 1e4)


def integrator_leg(semi_axes, exponent, center, radius) -> CanonicalLeg:
    return CanonicalLeg("single-integrator", len(semi_axes), tuple(semi_axes), exponent,
                        tuple(center), radius)


def annulus_exact(points: np.ndarray, eps: float) -> np.ndarray:
    r = np.linalg.norm(points, axis=-1)
    with np.errstate(divide="ignore"):
        g = np.log(1.0 / r) / np.log(1.0 / eps)
    return np.where(r <= eps, 1.0, np.clip(g, 0.0, None))


def shell_exact(points: np.ndarray, eps: float) -> np.ndarray:
    r = np.linalg.norm(points, axis=-1)
    with np.errstate(divide="ignore"):
        g = (1.0 / r - 1.0) / (1.0 / eps - 1.0)
    return np.where(r <= eps, 1.0, np.clip(g, 0.0, None))


def max_node_error(table, exact) -> float:
    return float(np.max(np.abs(table.g - exact(table.grid.nodes()))))


def inf_norm_inverse(A) -> float:
    """‖A⁻¹‖∞ of a nonsingular M-matrix: A⁻¹ ≥ 0, so it is max(A⁻¹ 1)."""
    return float(np.max(spla.splu(A.tocsc()).solve(np.ones(A.shape[0]))))


# ----------------------------------------------------------------------------- 1-D


@pytest.mark.parametrize(("cells", "center", "radius"), [
    (8, 0.3, 0.15), (37, 0.3, 0.15), (50, -0.41, 0.113), (64, 0.25, 0.125),
])
def test_1d_exactly_linear_on_each_side(cells, center, radius):
    # Δg = 0 in 1-D: g is linear on each side; the 3-point cut-cell scheme is exact for
    # quadratics, so only rounding remains (LAPACK banded solve, O(n u κ) with κ ≲ cells²).
    leg = integrator_leg((1.0,), 2.0, (center,), radius)
    table = solve_integrator(leg, cells)
    x = table.grid.axis(0)
    lo, hi = center - radius, center + radius
    exact = np.where(x < lo, (x + 1) / (lo + 1), np.where(x > hi, (1 - x) / (1 - hi), 1.0))
    exact = np.clip(exact, 0.0, 1.0)
    assert np.max(np.abs(table.g - exact)) <= 1e-12
    assert table.meta["solver"].startswith("tridiagonal")
    # ∇log g = g'/g exactly at nodes not next to ∂D (the wall layer is extrapolated)
    inner = (x > -1 + 1.5 * table.grid.spacing[0]) & (x < lo) & (x + table.grid.spacing[0] < lo)
    inner_right = (x < 1 - 1.5 * table.grid.spacing[0]) & (x > hi + table.grid.spacing[0])
    assert np.allclose(table.control[0][inner], 1.0 / (x[inner] + 1), rtol=1e-10)
    assert np.allclose(table.control[0][inner_right], -1.0 / (1 - x[inner_right]), rtol=1e-10)


def _scale_function_exact(x, beta, lo, hi):
    """h for ½h'' + β h' = 0 on (−1, 1) \\ [lo, hi], h = 1 on the goal, 0 at ±1."""
    def s(t):
        return -np.exp(-2.0 * beta * t) / (2.0 * beta)
    left = (s(x) - s(-1.0)) / (s(lo) - s(-1.0))
    right = (s(1.0) - s(x)) / (s(1.0) - s(hi))
    return np.clip(np.where(x < lo, left, np.where(x > hi, right, 1.0)), 0.0, 1.0)


def test_1d_constant_drift_scale_function_first_order():
    beta, center, radius = 2.0, 0.3, 0.15
    leg = integrator_leg((1.0,), 2.0, (center,), radius)
    errors = []
    for cells in (64, 128, 256):
        table = solve_integrator(leg, cells, drift=lambda p: np.full_like(p, beta))
        x = table.grid.axis(0)
        exact = _scale_function_exact(x, beta, center - radius, center + radius)
        errors.append(np.max(np.abs(table.g - exact)))
        assert table.meta["closed_loop"] is True
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    # Upwind drift: error C₁h + O(h²), so the observed order tends to 1 from below
    # (measured 0.96, 0.98); it must be first order, not worse and not secretly higher.
    assert np.all(orders >= 0.9) and np.all(orders <= 1.1), orders
    # and the constant is that of a first-order scheme, e ≈ C₁ h with C₁ = O(1)
    # (measured 5.3e-3 = 0.67 h at 256 cells)
    assert errors[-1] <= 2.0 * (2.0 / 256)


def test_drift_callable_and_node_array_agree():
    leg = integrator_leg((1.0, 0.8), 4.0, (0.5, 0.0), 0.12)

    def beta(p):
        return np.column_stack([3.0 * np.cos(2 * p[:, 1]), -2.0 * p[:, 0]])

    t_call = solve_integrator(leg, 40, drift=beta, error_estimate=False)
    nodes = t_call.grid.nodes().reshape(-1, 2)
    arr = beta(nodes).T.reshape(2, *t_call.grid.shape)
    t_arr = solve_integrator(leg, 40, drift=arr, error_estimate=False)
    # node coordinates a(2j/n − 1) and −a + j h differ by an ulp: β changes by ~1e-16
    assert np.max(np.abs(t_call.g - t_arr.g)) <= 1e-12
    with pytest.raises(InputError):
        solve_integrator(leg, 40, drift=arr[:, :-1])


# ----------------------------------------------------------------------------- 2-D


def test_annulus_max_error_at_129():
    eps = 0.1
    table = solve_integrator(integrator_leg((1.0, 1.0), 2.0, (0.0, 0.0), eps), 128)
    err = max_node_error(table, lambda p: annulus_exact(p, eps))
    assert err <= 3e-4  # measured 2.40e-4
    meta = table.meta
    for key in ("scheme", "solver", "residual", "iterations", "cells", "error_estimate",
                "seconds", "closed_loop"):
        assert key in meta
    assert meta["cells"] == 128 and meta["closed_loop"] is False
    assert meta["residual"] <= 1e-10


def test_annulus_small_goal_average_order():
    # ε = 0.1 spans only 1.6–6.4 cells on 33²–129² grids: the max-norm error constant
    # moves with the cut pattern (pairwise orders measured 2.48, 1.65), so the order is
    # taken over the two doublings together: log4(e_32/e_128) (measured 2.07).
    eps = 0.1
    leg = integrator_leg((1.0, 1.0), 2.0, (0.0, 0.0), eps)
    e32, e128 = (max_node_error(solve_integrator(leg, n, error_estimate=False),
                                lambda p: annulus_exact(p, eps)) for n in (32, 128))
    assert math.log(e32 / e128, 4.0) >= 1.8


def test_annulus_second_order():
    # Goal radius 0.25 so that the goal spans ≥ 4 cells on the coarsest grid; with a small
    # goal (ε/h ≈ 3) the max-norm error constant fluctuates ±20 % with the cut pattern.
    eps = 0.25
    leg = integrator_leg((1.0, 1.0), 2.0, (0.0, 0.0), eps)
    errors = [max_node_error(solve_integrator(leg, n, error_estimate=False),
                             lambda p: annulus_exact(p, eps)) for n in (32, 64, 128)]
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert np.all(orders >= 1.8), orders  # measured 1.92, 2.00


def test_richardson_error_estimate_is_honest():
    eps = 0.25
    table = solve_integrator(integrator_leg((1.0, 1.0), 2.0, (0.0, 0.0), eps), 128)
    true = max_node_error(table, lambda p: annulus_exact(p, eps))
    # (e_2h − e_h)/3 = e_h when e = C h² exactly; allow the constant to drift by 2×
    assert 0.5 * true <= table.meta["error_estimate"] <= 2.0 * true  # measured ratio 1.00


def _control_errors(table, eps, rng, inner, outer, n=20_000):
    r = np.sqrt(rng.uniform(inner**2, outer**2, n))
    th = rng.uniform(0.0, 2 * np.pi, n)
    pts = np.column_stack([r * np.cos(th), r * np.sin(th)])
    _, c = table.evaluate(pts)
    exact = -(1.0 / (r * np.log(1.0 / r)))[:, None] * pts / r[:, None]
    return np.linalg.norm(c - exact, axis=1) / np.linalg.norm(exact, axis=1)


def test_annulus_control_accuracy_and_rate():
    eps = 0.1
    leg = integrator_leg((1.0, 1.0), 2.0, (0.0, 0.0), eps)
    rng = np.random.default_rng(20261213)
    fixed = []
    for cells in (64, 128):
        h = 2.0 / cells
        table = solve_integrator(leg, cells, error_estimate=False)
        # ≥ 2 cells from ∂D, ≥ 1 cell from ∂G: dominated by multilinear interpolation of
        # the n/d profile, relative error ≈ (h/d)²/4 = 1/16 at d = 2h along the normal;
        # a cell oblique to the wall brings a corner √2 h closer: allow 2 × 1/16.
        rel = _control_errors(table, eps, rng, eps + h, 1.0 - 2 * h)
        assert rel.max() <= 0.125, rel.max()  # measured 0.071
        # a fixed physical region: second order (interpolation and the O(h²) gradient)
        fixed.append(_control_errors(table, eps, rng, 0.2, 0.8).max())
    order = math.log2(fixed[0] / fixed[1])
    assert order >= 1.8, (fixed, order)


def test_superellipse_p4_converges_second_order():
    # No closed form: differences between successive nested grids shrink at order 2.
    leg = integrator_leg((1.0, 0.5), 4.0, (0.5, 0.0), 0.2)
    tables = {n: solve_integrator(leg, n, error_estimate=False) for n in (64, 128, 256)}
    diffs = []
    for fine, coarse in ((128, 64), (256, 128)):
        gf, gc = tables[fine].g, tables[coarse].g
        assert grid_cells(leg, fine) == tuple(2 * c for c in grid_cells(leg, coarse))
        diffs.append(np.max(np.abs(gf[::2, ::2] - gc)))
    order = math.log2(diffs[0] / diffs[1])
    assert order >= 1.8, (diffs, order)  # measured 2.06
    assert 0.0 <= tables[256].g.min() and tables[256].g.max() <= 1.0


def test_closed_loop_with_unbounded_optimal_drift_succeeds_almost_surely():
    # Under the unbounded optimal law u* = ∇log g (canonical, eq. 5) the leg succeeds with
    # probability one (paper eq. 10), so h ≡ 1 in D \ G; the upwind scheme approaches it
    # at first order (measured 1 − h(start) = 0.203, 0.111, 0.057: orders 0.87, 0.95).
    leg = integrator_leg((1.0, 0.6), 4.0, (0.5, 0.0), 0.1)
    start = np.array([[-0.5, 0.0]])
    gaps = []
    for cells in (32, 64, 128):
        table = solve_integrator(leg, cells, error_estimate=False)
        closed = solve_integrator(leg, cells, drift=table.grad_log_g, error_estimate=False)
        gaps.append(1.0 - closed.evaluate(start)[0][0])
        assert closed.evaluate(start)[0][0] > 5 * table.evaluate(start)[0][0]
    orders = np.log2(np.array(gaps[:-1]) / np.array(gaps[1:]))
    assert np.all(np.array(gaps) > 0) and np.all(orders >= 0.8), (gaps, orders)


# ------------------------------------------------------------------ monotonicity


def _strong_drift(p):
    # rotation plus a push towards the wall, |β| up to ~250 (cell Péclet number ≫ 1)
    return np.column_stack([-200.0 * p[:, 1] + 50.0 * p[:, 0],
                            200.0 * p[:, 0] + 50.0 * p[:, 1]])


@pytest.mark.parametrize("drift", [None, _strong_drift], ids=["laplace", "strong-drift"])
def test_m_matrix_and_discrete_maximum_principle(drift):
    leg = integrator_leg((1.0, 0.6), 4.0, (0.45, 0.1), 0.13)
    cells = grid_cells(leg, 48)
    geom = build_geometry(leg.semi_axes, leg.exponent, leg.goal_center, leg.goal_radius, cells)
    nodes = np.stack([c.ravel() for c in geom.coords], axis=1)
    beta = None if drift is None else drift(nodes).T.reshape(2, *geom.grid.shape)
    A, b = assemble(geom, beta)
    off = A.copy()
    off.setdiag(0.0)
    assert off.data.max(initial=0.0) <= 0.0
    assert A.diagonal().min() > 0.0
    rowsum = np.asarray(A.sum(axis=1)).ravel()
    assert rowsum.min() >= -1e-12 * A.diagonal().max()
    # 1 is a supersolution (A·1 ≥ b); the row sum cancels, so its rounding is ~u·diag
    assert b.min() >= 0.0 and np.all(b <= rowsum + 1e-12 * A.diagonal())
    assert np.all(geom.arm[geom.cut] >= MIN_ARM_FRACTION * min(geom.grid.spacing) * 0.999)
    x, _, _ = solve_system(A, b, 2, "superlu")
    assert x.min() > 0.0 and x.max() < 1.0
    # each value is a convex combination of its stencil values (Markov chain step)
    diag = A.diagonal()
    stencil_min = np.full(x.size, np.inf)
    stencil_max = np.full(x.size, -np.inf)
    coo = off.tocoo()
    np.minimum.at(stencil_min, coo.row, x[coo.col])
    np.maximum.at(stencil_max, coo.row, x[coo.col])
    has_cut = b > 0.0
    stencil_max[has_cut] = np.maximum(stencil_max[has_cut], 1.0)
    any_wall = rowsum > 1e-12 * diag
    stencil_min[any_wall | has_cut] = np.minimum(stencil_min[any_wall | has_cut], 0.0)
    assert np.all(x >= stencil_min - 1e-12) and np.all(x <= stencil_max + 1e-12)
    table = solve_integrator(leg, 48, drift=drift, solver="amg", error_estimate=False)
    assert table.g.min() >= 0.0 and table.g.max() <= 1.0
    assert table.meta["bounds_violation"] <= 1e-8


# ----------------------------------------------------------------------------- 3-D


def test_spherical_shell_second_order():
    eps = 0.3
    leg = integrator_leg((1.0, 1.0, 1.0), 2.0, (0.0, 0.0, 0.0), eps)
    errors = []
    for cells in (8, 16, 32):
        table = solve_integrator(leg, cells, error_estimate=False)
        errors.append(max_node_error(table, lambda p: shell_exact(p, eps)))
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert np.all(orders >= 1.8), orders  # measured 2.14, 2.05
    assert errors[-1] <= 2.5e-3  # measured 1.90e-3
    assert table.control.shape == (3, 33, 33, 33)


# ------------------------------------------------------------ fast against slow


def _slow_reference(leg, cells, drift):
    """Dense Shortley–Weller + upwind matrix by loops and bisection; np.linalg.solve."""
    a = np.asarray(leg.semi_axes)
    p, c, eps = leg.exponent, np.asarray(leg.goal_center), leg.goal_radius
    n = grid_cells(leg, cells)
    hs = 2.0 * a / np.asarray(n)
    xs = [-a[k] + hs[k] * np.arange(n[k] + 1) for k in range(2)]

    def in_domain(q):
        return np.sum(np.abs(q / a) ** p) < 1.0

    def in_goal(q):
        return np.linalg.norm(q - c) <= eps

    def bisect(stop, start, direction, lo, hi):  # first t with stop(start + t direction)
        for _ in range(200):
            mid = 0.5 * (lo + hi)
            if stop(start + mid * direction):
                hi = mid
            else:
                lo = mid
        return hi

    index = {}
    for i in range(n[0] + 1):
        for j in range(n[1] + 1):
            q = np.array([xs[0][i], xs[1][j]])
            if 0 < i < n[0] and 0 < j < n[1] and in_domain(q) and not in_goal(q):
                index[(i, j)] = len(index)
    A = np.zeros((len(index), len(index)))
    b = np.zeros(len(index))
    for (i, j), row in index.items():
        q = np.array([xs[0][i], xs[1][j]])
        beta = drift(q[None])[0] if drift is not None else np.zeros(2)
        for k in range(2):
            e = np.eye(2)[k]
            arms, ends = {}, {}
            for s in (-1, 1):
                h = hs[k]
                nb = (i + s, j) if k == 0 else (i, j + s)
                t_dom = h
                if not in_domain(q + s * h * e):
                    t_dom = bisect(lambda y: not in_domain(y), q, s * e, 0.0, h)
                t_goal = np.inf
                # closest approach of the segment to the goal centre
                t_star = np.clip(np.dot(c - q, s * e), 0.0, h)
                if in_goal(q + s * t_star * e):
                    t_goal = bisect(in_goal, q, s * e, 0.0, t_star)
                if t_goal <= t_dom and t_goal < np.inf:
                    arms[s], ends[s] = max(t_goal, MIN_ARM_FRACTION * h), 1.0
                elif t_dom < h or nb not in index:
                    arms[s], ends[s] = max(t_dom, MIN_ARM_FRACTION * h), 0.0
                else:
                    arms[s], ends[s] = h, nb
            for s in (-1, 1):
                coef = 2.0 / (arms[s] * (arms[-1] + arms[1]))
                coef += 2.0 * max(s * beta[k], 0.0) / arms[s]
                A[row, row] += coef
                if isinstance(ends[s], tuple):
                    A[row, index[ends[s]]] -= coef
                else:
                    b[row] += coef * ends[s]
    x = np.linalg.solve(A, b)
    g = np.zeros((n[0] + 1, n[1] + 1))
    for i in range(n[0] + 1):
        for j in range(n[1] + 1):
            q = np.array([xs[0][i], xs[1][j]])
            if (i, j) in index:
                g[i, j] = x[index[(i, j)]]
            elif in_goal(q):
                g[i, j] = 1.0
    return g, A, b


@pytest.mark.parametrize("drift", [None, lambda p: np.column_stack(
    [8.0 - 20.0 * p[:, 1], 30.0 * p[:, 0] * p[:, 1]])], ids=["laplace", "drift"])
@pytest.mark.parametrize("solver", ["superlu", "amg"])
def test_fast_matches_slow_dense_reference(drift, solver):
    leg = integrator_leg((1.0, 0.7), 4.0, (0.4, 0.05), 0.17)
    g_slow, A, b = _slow_reference(leg, 14, drift)
    tol = 1e-12
    table = solve_integrator(leg, 14, drift=drift, solver=solver, tol=tol,
                             error_estimate=False)
    # same matrix ⇒ ‖g_fast − g_slow‖∞ ≤ ‖A⁻¹‖∞ ‖r‖∞ ≤ ‖A⁻¹‖∞ · residual · ‖b‖₂
    inv_norm = float(np.max(np.linalg.solve(A, np.ones(A.shape[0]))))
    bound = inv_norm * max(table.meta["residual"], LU_ROUNDING) * np.linalg.norm(b)
    assert np.max(np.abs(table.g - g_slow)) <= bound + 1e-13
    assert table.meta["residual"] <= (tol if solver == "amg" else 100 * tol)


def test_amg_matches_superlu_within_residual_bound():
    leg = integrator_leg((1.0, 0.8), 2.0, (0.5, 0.0), 0.1)
    geom = build_geometry(leg.semi_axes, leg.exponent, leg.goal_center, leg.goal_radius,
                          grid_cells(leg, 96))
    A, b = assemble(geom)
    tol = 1e-10
    x_amg, name, iters = solve_system(A, b, 2, "amg", tol)
    x_lu, _, _ = solve_system(A, b, 2, "superlu")
    assert name.startswith("amg") and iters > 0
    residual = np.linalg.norm(A @ x_amg - b) / np.linalg.norm(b)
    assert residual <= tol
    bound = inf_norm_inverse(A) * (residual + LU_ROUNDING) * np.linalg.norm(b)
    assert np.max(np.abs(x_amg - x_lu)) <= bound


# ----------------------------------------------------------------------- inputs


def test_thin_domain_still_has_a_control_field():
    # semi-axis 0.06 with h = 0.0625: every unknown node touches ∂D
    leg = integrator_leg((1.0, 0.06), 2.0, (0.5, 0.0), 0.05)
    table = solve_integrator(leg, 32, error_estimate=False)
    assert np.isfinite(table.control).all() and np.abs(table.control).max() > 0
    assert 0.0 <= table.g.min() and table.g.max() <= 1.0


def test_rejects_other_models_and_bad_options():
    car = CanonicalLeg("dubins", 2, (1.0, 1.0), 2.0, (0.5, 0.0), 0.1, kappa=1.0)
    with pytest.raises(InputError):
        solve_integrator(car, 32)
    leg = integrator_leg((1.0, 1.0), 2.0, (0.5, 0.0), 0.1)
    with pytest.raises(InputError):
        solve_integrator(leg, 32, solver="magic")
    with pytest.raises(InputError):
        solve_integrator(leg, 2)
    with pytest.raises(InputError):
        solve_integrator(leg, 32, solver="tridiagonal")
