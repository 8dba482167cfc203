r"""Success-function tables of the stochastic car (paper eq. 7 with the car of eq. 15).

The car dx = v cos θ dt, dy = v sin θ dt, dθ = ω dt + σ dW becomes, in canonical units
(x = ℓ x̃, t = t̃/σ², κ = v/(σ² ℓ)), dx̃ = κ cos θ dt̃, dỹ = κ sin θ dt̃,
dθ = β dt̃ + dW̃ with β = ω/σ². Its success probability solves

.. math::

    \kappa\cos\theta\,\partial_x g + \kappa\sin\theta\,\partial_y g
    + \beta\,\partial_\theta g + \tfrac12\,\partial_{\theta\theta} g = 0
    \ \text{in } (D\setminus G)\times S^1,
    \qquad g = 1 \text{ on } \partial G \times S^1,

and g = 0 where the drift leaves D (the diffusion is degenerate). Open loop β = 0 gives
the table g; the optimal law is ω* = σ² ∂θ log g (eq. 5). With a time cost q (per
second) a leg with ``leg.mu`` = μ = q/σ² > 0 (:func:`car_mu`) solves the equation with
−μψ added, ψ = E[e^{−μτ̃}; reach G before ∂D] (Feynman–Kac with killing; the chain's
killing is in :mod:`navtool.core.pde_car_scheme`), and the law is ω* = σ² ∂θ log ψ.
Closed loop with the bounded input, β = sat_{ω_max/σ²}(∂θ log g), gives the success
probability h of the saturated controller (docs/design.md §2).

:func:`solve_car` discretises with the monotone Markov chain of
:mod:`navtool.core.pde_car_scheme` (each heading split between its two bracketing
lattice directions, 48 by default; boundary crossings at their true positions) and
solves it with :mod:`navtool.core.pde_car_solvers` (by κ: line Gauss–Seidel, multigrid
V-cycles or BiCGStab preconditioned by a V-cycle, all with line Gauss–Seidel
smoothing), by nested iteration: every grid of the hierarchy h, 2h, 4h, ... is solved to
the tolerance, coarsest first, each started from the next coarser solution.

The chain is first order in h. The returned table is, by default, the two-grid
Richardson extrapolation g* = g_h + (g_h − g_2h) (the grid 2h's solution comes free
from the nested iteration; the correction is interpolated bilinearly to the nodes the
grids do not share), limited to g_h/2 ≤ g* ≤ (1 + g_h)/2, which keeps 0 ≤ g* ≤ 1,
g* = 0 and 1 exactly where the monotone solution is, and log g* within log 2 of
log g_h. Measured against an independent Feynman–Kac estimate (tests/
car_fk_reference.py) at 20 grid-node states per case away from the goal: docs/car.md,
"Tables and solver". ``meta['error_estimate']`` is the 90th percentile over the unknown
nodes of the grid 2h of |g_h − g_2h| / (2^{1/2} − 1), the Richardson bound for an
order-½ error (conservative where the order is 1); ``error_estimate_max`` is dominated
by the discontinuities at ∂D and ∂G and is not a pointwise error.
"""

from __future__ import annotations

import time

import numpy as np
from scipy import ndimage

from navtool.core.grid import UniformGrid
from navtool.core.pde_car_kernels import copy_lines, log_derivative, prolong_add
from navtool.core.pde_car_scheme import DEFAULT_DIRECTIONS, CarScheme, assemble_car_scheme, car_grid
from navtool.core.pde_car_solvers import build_hierarchy, solve_scheme
from navtool.core.tables import CanonicalLeg, Table

__all__ = ["solve_car", "subsample_car_table", "car_control", "saturated_turn_drift",
           "scheme_text", "car_mu"]

SCHEME = ("Kushner-Dupuis upwind Markov chain: transport split between the two "
          "bracketing of 48 lattice directions, theta central, turn drift upwind, boundary "
          "crossings at true positions; two-grid Richardson table, limited to "
          "[g_h/2, (1+g_h)/2] (v2)")
#: Appended to SCHEME for a time-cost table (μ > 0): the chain with killing.
KILLING = "; killing at rate mu added to every node's total rate (time cost)"
_ORDER_HALF = 1.0 / (np.sqrt(2.0) - 1.0)  # Richardson factor for an order-½ error
_TINY = 1e-300


def scheme_text(mu: float = 0.0) -> str:
    """The scheme's description: :data:`SCHEME`, with :data:`KILLING` when μ > 0."""
    return SCHEME + (KILLING if mu > 0 else "")


def car_mu(time_cost: float, sigma: float) -> float:
    r"""The car's canonical killing rate μ = q/σ² for a time cost q (cost per second).

    Canonical time is t̃ = σ²t (κ = v/(σ²ℓ) is the canonical speed), so e^{−qt} =
    e^{−(q/σ²)t̃}; μ does not depend on the leg's scale ℓ (unlike the integrator's
    μ = 2qℓ²/σ²). Along a straight run of canonical length d the car spends d/κ
    canonical time, so the killing costs μd/κ = q·(ℓd/v): q times the real time.

    .. math:: \mu_{\mathrm{car}} = q / \sigma^2
    """
    if not (np.isfinite(time_cost) and time_cost >= 0 and sigma > 0):
        raise ValueError("time_cost must be a finite number >= 0 and sigma > 0")
    return float(time_cost) / (float(sigma) ** 2)


def _check_leg(leg: CanonicalLeg) -> None:
    if leg.model != "dubins" or leg.dim != 2:
        raise ValueError("solve_car needs a 2-D car leg (model 'dubins')")


def car_control(grid: UniformGrid, g: np.ndarray) -> np.ndarray:
    """∂θ log g on the nodes by central differences of log g (periodic θ).

    (log g_{k+1} − log g_{k−1}) / (2 h_θ): second order where g is smooth and
    well defined where g is tiny (g is floored at 1e-300). Shape ``(1, *grid.shape)``.
    """
    out = np.empty((1, *g.shape))
    log_derivative(np.ascontiguousarray(g, dtype=float), 0.5 / grid.spacing[2], _TINY, out[0])
    return out


def _extend(scheme: CarScheme, g: np.ndarray, control: np.ndarray):
    r"""Extend g outside D and the control outside D \ Ḡ from the nearest unknown node.

    g keeps 1 in Ḡ (exact); outside D it takes the nearest inside value, so
    interpolation between a node inside and one outside stays accurate up to ∂D (g is
    not 0 there for headings that point into D). The control takes the nearest
    unknown node's value at every fixed node (per heading). In place.
    """
    unknown = scheme.unknown
    if not unknown.any():
        return g, control
    _, (ii, jj) = ndimage.distance_transform_edt(~unknown, return_indices=True)
    outside = (~unknown) & (scheme.fixed == 0.0)
    copy_lines(g, ii, jj, outside)
    copy_lines(control[0], ii, jj, ~unknown)
    return g, control


def saturated_turn_drift(table: Table, bound: float) -> np.ndarray:
    """Node array β = sat_bound(∂θ log g) for a closed-loop solve on ``table.grid``.

    ``bound`` is the canonical bound ω_max/σ² (canonical time is σ² t).
    """
    return np.clip(table.control[0], -bound, bound)


def _richardson(scheme: CarScheme, g: np.ndarray, coarse: np.ndarray,
                coarse_unknown: np.ndarray) -> np.ndarray:
    """Two-grid Richardson extrapolation for a first-order error, limited (in place).

    c = g_h − g_2h at the nodes the grids share (0 at the coarse grid's fixed nodes),
    interpolated bilinearly to the other nodes, g* = g_h + c. The correction is limited
    to g* ∈ [g_h/2, (1 + g_h)/2]: 0 ≤ g* ≤ 1, g* = 0 and 1 exactly where g_h is, and
    log g* within log 2 of log g_h (so ∂θ log g stays finite).
    """
    corr = np.where(coarse_unknown[:, :, None], g[::2, ::2, :] - coarse, 0.0)
    full = np.zeros(scheme.shape)
    prolong_add(corr, scheme.unknown, full)
    del corr
    full += g
    np.clip(full, 0.5 * g, 0.5 * (1.0 + g), out=full)
    return full


def _solve_nested(leg, levels, beta, tol, method):
    """Solve every level to ``tol``, coarsest first (nested iteration).

    Each level starts from the interpolated solution of the next coarser one. Returns
    the finest result and the solution on the grid 2h (None on a single level).
    """
    prev = None
    coarse = None
    result = None
    for n in range(len(levels) - 1, -1, -1):
        x0 = None
        if prev is not None:
            x0 = np.zeros(levels[n].shape)
            prolong_add(prev, levels[n].scheme.unknown, x0)
        result = solve_scheme(leg, levels[n].scheme, turn_drift=beta if n == 0 else None,
                              tol=tol, method=method, x0=x0, levels=levels[n:],
                              overwrite_x0=True)
        coarse, prev = prev, result.g
    for lv in levels:
        lv.release()
    return result, coarse


def solve_car(
    leg: CanonicalLeg,
    cells: int,
    heading_cells: int,
    *,
    turn_drift=None,
    tol: float = 1e-8,
    method: str = "auto",
    directions: int = DEFAULT_DIRECTIONS,
    extrapolate: bool = True,
) -> Table:
    """Solve the car's success PDE on a canonical leg and return the table.

    Parameters
    ----------
    leg
        Canonical car leg: ``model == "dubins"``, κ = ``leg.kappa``, superellipse domain
        with semi-axes (1, b), goal disk ``goal_center``, ``goal_radius``; time cost
        μ = ``leg.mu`` ≥ 0 (the killing rate in canonical time, :func:`car_mu`; 0, the
        default, is the paper's table, bit for bit).
    cells
        Cells on x over [−1, 1] (even; multiples of 16 make the multigrid deepest).
        y gets the same spacing (the least even number of cells covering [−b, b]).
    heading_cells
        Heading nodes n_θ at j·2π/n_θ (periodic).
    turn_drift
        Closed loop: canonical turn-rate drift β (callable on canonical states
        ``(N, 3) -> (N,)`` or an array of the grid's shape), e.g.
        :func:`saturated_turn_drift`. ``None``: the uncontrolled car (the table g).
    tol
        Relative residual ‖b − (I − P) g‖₂/‖b‖₂ of the normalised system.
    method
        ``"auto"`` (by κ: Gauss–Seidel for κ ≥ 1, multigrid for κ ≥ 0.25, else
        BiCGStab, falling back to BiCGStab), ``"bicgstab"``, ``"multigrid"``,
        ``"mr-multigrid"``, ``"gauss-seidel"`` or ``"direct"``.
    directions
        Transport directions of the chain (4: the classical axis upwind scheme; 48, the
        default: each heading split between its two bracketing lattice directions of
        max-norm ≤ 4, which cuts the crosswind numerical diffusion; 8, 16, 32, 80, 96,
        144, 176 also; see :func:`navtool.core.pde_car_scheme.lattice_directions`).
    extrapolate
        Return the two-grid Richardson table g* = g_h + (g_h − g_2h) (limited, see
        :func:`_richardson`) from the nested solve's grid 2h, at no extra cost.

    Returns
    -------
    Table
        ``g`` (0 ≤ g ≤ 1; 1 in Ḡ; outside D extended from inside), ``control`` of shape
        ``(1, nx, ny, nθ)`` = ∂θ log g (canonical; ω* = σ² ∂θ log g), and ``meta`` with
        scheme, solver, residual, iterations, sweeps, cells, heading_cells, kappa,
        directions, extrapolated, error_estimate (order-½ two-grid bound, see the
        module docstring), error_estimate_method, seconds, closed_loop, and ``mu``
        when μ > 0 (then ``g`` is ψ and ``scheme`` ends with :data:`KILLING`).

    Raises
    ------
    SolverError
        If the solver does not reach ``tol``.
    """
    _check_leg(leg)
    t0 = time.perf_counter()
    grid = car_grid(leg, cells, heading_cells)
    beta = turn_drift
    if beta is not None and not callable(beta):
        beta = np.asarray(beta, dtype=float)
    scheme = assemble_car_scheme(leg, grid, beta, directions=directions)
    levels = build_hierarchy(leg, scheme, beta)
    result, coarse = _solve_nested(leg, levels, beta, tol, method)
    g = np.clip(result.g, 0.0, 1.0, out=result.g)
    error = {"max": float("nan"), "p90": float("nan"), "median": float("nan")}
    if coarse is not None:
        coarse_unknown = levels[1].scheme.unknown
        diff = np.abs(g[::2, ::2, :] - coarse)[coarse_unknown]
        error = {k: float(_ORDER_HALF * f(diff)) for k, f in
                 (("max", np.max), ("p90", lambda a: np.quantile(a, 0.9)),
                  ("median", np.median))}
        if extrapolate:
            g = _richardson(scheme, g, coarse, coarse_unknown)
    del levels, coarse
    control = car_control(grid, g)
    g, control = _extend(scheme, g, control)
    meta = {
        "scheme": scheme_text(leg.mu),
        "solver": result.solver,
        "method": method,
        "residual": float(result.residual),
        "tol": float(tol),
        "iterations": int(result.iterations),
        "sweeps": int(result.sweeps),
        "cells": int(cells),
        "heading_cells": int(heading_cells),
        "kappa": float(leg.kappa),
        "directions": int(directions),
        "error_estimate": error["p90"],
        "error_estimate_max": error["max"],
        "error_estimate_median": error["median"],
        "error_estimate_method": (
            "|g_h - g_2h| / (sqrt(2) - 1) over the unknown nodes of the grid 2h (90th "
            "percentile; max and median also given): Richardson bound for the order 1/2"),
        "extrapolated": bool(extrapolate and np.isfinite(error["p90"])),
        "seconds": time.perf_counter() - t0,
        "closed_loop": turn_drift is not None,
    }
    if leg.mu > 0:
        meta["mu"] = float(leg.mu)
    return Table(leg, grid, g, control, meta)


def subsample_car_table(table: Table, factor: int = 2, heading_factor: int = 1) -> Table:
    """The table on the nested coarser grid (every ``factor``-th node in x, y).

    Solve fine, ship coarse: node values (g and ∂θ log g) are the fine solution's, so
    the stored nodes keep the fine grid's accuracy and only the multilinear
    interpolation between nodes is coarser. ``heading_factor`` keeps every k-th
    heading (n_θ must be divisible by it).
    """
    grid = table.grid
    nx, ny, nt = grid.shape
    if (nx - 1) % factor or (ny - 1) % factor or nt % heading_factor:
        raise ValueError("the grid is not divisible by the subsampling factors")
    coarse = UniformGrid(
        lower=grid.lower,
        spacing=(grid.spacing[0] * factor, grid.spacing[1] * factor,
                 grid.spacing[2] * heading_factor),
        count=((nx - 1) // factor + 1, (ny - 1) // factor + 1, nt // heading_factor),
        periodic=grid.periodic,
    )
    sl = (slice(None, None, factor), slice(None, None, factor),
          slice(None, None, heading_factor))
    meta = dict(table.meta)
    meta.update({
        "cells": int((nx - 1) // factor),
        "heading_cells": int(nt // heading_factor),
        "solve_cells": int(table.meta.get("cells", nx - 1)),
        "solve_heading_cells": int(table.meta.get("heading_cells", nt)),
        "subsampled": [int(factor), int(heading_factor)],
    })
    return Table(table.leg, coarse, np.ascontiguousarray(table.g[sl]),
                 np.ascontiguousarray(table.control[(slice(None), *sl)]), meta)
