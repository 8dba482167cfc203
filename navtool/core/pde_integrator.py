r"""Success-function tables of the single integrator: Laplace and its closed loop.

For the uncontrolled single integrator (b = 0, G = I, Σ = σI) the success function
(paper eq. 7–8) solves ½σ²Δg = 0 in D \ G, g = 1 on ∂G, g = 0 on ∂D; σ drops out, so
the canonical problem is Δg = 0. The closed-loop variant, used to compute the success
probability of the bounded-input law on the grid, is

.. math::

    \tfrac12 \Delta h + \beta \cdot \nabla h = 0 \quad \text{in } D \setminus G,
    \qquad h = 1 \text{ on } \partial G, \; h = 0 \text{ on } \partial D,

with a canonical drift β (for certification β = sat_{Bℓ/σ²}(∇log g)).

With a time cost (``leg.mu`` = μ > 0, :mod:`navtool.core.time_cost`) the open-loop
problem is the screened ½Δψ − ½μψ = 0 with the same boundary values; the table then
holds the scaled φ = ψ e^{ρ d_G} (solved as such, so ψ keeps its relative accuracy where
it is far below the solver tolerance) and the control ∇log ψ from differences of log ψ
(:func:`_log_control`); q = 0 tables are computed exactly as before.

Discretisation (:mod:`navtool.core.cutcell`): central diffusion with Shortley–Weller
cut cells at the true crossings of ∂D and ∂G, upwind drift; an M-matrix, so the
discrete solution obeys the maximum principle and 0 ≤ g ≤ 1. Second order for Laplace,
first order with drift.

Solvers, chosen by structure (``solver="auto"``): 1-D, the tridiagonal system solved
exactly (LAPACK banded); 2-D/3-D with at most :data:`DIRECT_LIMIT` unknowns, SuperLU;
larger, classical (Ruge–Stüben) AMG: V-cycles alone first (they converge fast on these
M-matrices), then AMG as a preconditioner of BiCGSTAB and of GMRES (the Shortley–Weller
matrix is not symmetric, so CG is not used), then SuperLU if the tolerance is still not
reached. The relative residual ‖Au − b‖/‖b‖ actually reached is recorded in
``meta['residual']``. With the error estimate on (the default), the half-resolution solve
runs first and its interpolant starts the fine AMG solve (nested iteration: 7 instead
of 12 V-cycles at 513²).

Control field (``Table.control`` = ∇log g, canonical units). At unknown nodes
∇g comes from the three-point formula on the cut arms (exact for quadratics, using the
true boundary values) and is divided by the node's g. Near ∂D, ∇log g ≈ n/d blows up: a
first-layer node (one with an arm cut by ∂D) may sit 1e-8 h from the wall, where n/d is
1e8/h. The first layer is therefore *not* stored with its own ∇g/g but, like the nodes
outside D and inside G, extended from the nodes further in: two layers of linear
extrapolation along the grid axes (2c₁ − c₂), then a nearest-inside copy for the rest
of the box. The stored field stays of order 1/h; at points two or more cells from ∂D
the interpolated control is as accurate as with the first layer's own values
(measured), and next to the wall it stays large and points inward, which is all the
saturated law uses there. (A domain so thin that every unknown node is in the first
layer keeps the first layer's own values.) g itself is 0 at nodes outside D and 1 at nodes in G.

Accuracy of the interpolated control (annulus, ``Table.evaluate``): the error is
dominated by multilinear interpolation of the n/d profile, relative error ≈ (h/d)²/4
along the normal; measured maxima 7.1 % at d ≥ 2h, 2.9 % at d ≥ 3h, 1.0 % at d ≥ 5h
(the same at 64–256 cells), and second order in a fixed region away from ∂D.
Interpolating ∇g and g separately and dividing would be exact for the n/d profile
(measured 0.8 % at d ≥ 2h, 128 cells), but ``Table`` interpolates the stored control.

Error estimate (``meta['error_estimate']``): Richardson. The leg is solved again with
half the cells per axis and ``max |g_h − g_{2h}| / (2^q − 1)`` is taken over the coarse
unknown nodes (q = 2 for Laplace, q = 1 with upwind drift); it estimates max |g − g_h|.
On the annulus (goal radius 0.1 and 0.25, 64–256 cells) it was 0.78–1.54 times the
true maximum error.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from scipy.linalg import solve_banded
from scipy.ndimage import distance_transform_edt

from navtool.core.cutcell import CutCellGeometry, assemble, build_geometry, gradient
from navtool.core.grid import UniformGrid, interpolate
from navtool.core.tables import CanonicalLeg, Table
from navtool.core.time_cost import discrete_rate, goal_distance
from navtool.errors import InputError, SolverError

__all__ = ["solve_integrator", "solve_system", "grid_cells", "DIRECT_LIMIT", "SCHEME"]

#: Largest number of unknowns solved by SuperLU under ``solver="auto"``, per dimension
#: (fill-in makes SuperLU slow early in 3-D: 6 s at 17k unknowns, AMG 0.5 s).
DIRECT_LIMIT = {2: 20_000, 3: 1_500}

#: Ruge–Stüben coarsening with direct interpolation and forward/backward Gauss–Seidel.
#: Measured side by side at 513² (CPU s, setup + V-cycles to 1e-10): 0.30 + 0.71 against
#: 0.41 + 0.57 with classical interpolation (12 and 11 cycles), 0.35 + 0.95 for
#: symmetric Gauss–Seidel with CG; the lower setup pays off when the error estimate's
#: coarse solution starts the cycles (7 cycles).
AMG_OPTIONS = {
    "interpolation": "direct",
    "presmoother": ("gauss_seidel", {"sweep": "forward"}),
    "postsmoother": ("gauss_seidel", {"sweep": "backward"}),
}

SCHEME = "shortley-weller cut cells, central diffusion, upwind drift (monotone M-matrix)"
#: What a time-cost table (μ > 0) stores as g (:mod:`navtool.core.time_cost`).
VALUE_SCALING = "g = psi * exp(value_rate * max(0, |y - goal_center| - goal_radius))"

Drift = Callable[[np.ndarray], np.ndarray] | np.ndarray | None


def grid_cells(leg: CanonicalLeg, cells: int) -> tuple[int, ...]:
    """Cells per axis: ``cells`` on x (h = 2/cells), the nearest whole number on the others.

    Axis k spans [−a_k, a_k] with n_k = max(2, round(2 a_k / h)) cells.
    """
    h = 2.0 * leg.semi_axes[0] / cells
    return (int(cells),) + tuple(max(2, int(round(2.0 * a / h))) for a in leg.semi_axes[1:])


def _drift_at_nodes(drift: Drift, geom: CutCellGeometry,
                    source: UniformGrid | None = None) -> np.ndarray | None:
    """The drift β as node arrays ``(d, *shape)`` on ``geom``'s grid."""
    if drift is None:
        return None
    d = geom.grid.ndim
    pts = np.stack([c.ravel() for c in geom.coords], axis=1)
    if callable(drift):
        vals = np.asarray(drift(pts), dtype=float)
        if vals.shape != pts.shape:
            raise InputError(f"drift returned shape {vals.shape}, expected {pts.shape}")
        return np.ascontiguousarray(vals.T.reshape(d, *geom.grid.shape))
    arr = np.asarray(drift, dtype=float)
    if source is None:
        if arr.shape != (d, *geom.grid.shape):
            raise InputError(
                f"drift node array has shape {arr.shape}, expected {(d, *geom.grid.shape)}"
            )
        return arr
    vals = interpolate(source, arr, pts)
    return np.ascontiguousarray(vals.T.reshape(d, *geom.grid.shape))


def _solve_tridiagonal(A: sp.csr_matrix, b: np.ndarray) -> np.ndarray:
    """Exact solve of a tridiagonal system (LAPACK gbsv)."""
    n = A.shape[0]
    ab = np.zeros((3, n))
    ab[1] = A.diagonal(0)
    if n > 1:
        ab[0, 1:] = A.diagonal(1)
        ab[2, :-1] = A.diagonal(-1)
    return solve_banded((1, 1), ab, b)


def _relative_residual(A: sp.csr_matrix, x: np.ndarray, b: np.ndarray) -> float:
    nb = float(np.linalg.norm(b))
    return float(np.linalg.norm(A @ x - b) / nb) if nb > 0 else float(np.linalg.norm(A @ x))


def solve_system(A: sp.csr_matrix, b: np.ndarray, dim: int, solver: str = "auto",
                 tol: float = 1e-10, x0: np.ndarray | None = None
                 ) -> tuple[np.ndarray, str, int]:
    """Solve A x = b with the solver chosen for the structure (module docstring).

    Parameters
    ----------
    A, b
        The system from :func:`navtool.core.cutcell.assemble`.
    dim
        Spatial dimension (1-D systems are tridiagonal).
    solver
        ``"auto"``, ``"tridiagonal"``, ``"superlu"`` or ``"amg"``.
    tol
        Relative residual ‖Ax − b‖/‖b‖ for AMG.
    x0
        Initial guess for AMG (direct solvers ignore it).

    Returns
    -------
    x : numpy.ndarray
        The solution.
    name : str
        The solver that produced it.
    iterations : int
        V-cycles or Krylov iterations (0 for direct solvers).
    """
    n = A.shape[0]
    if solver == "auto":
        solver = "tridiagonal" if dim == 1 else ("superlu" if n <= DIRECT_LIMIT[dim] else "amg")
    if solver == "tridiagonal":
        if dim != 1:
            raise InputError("solver 'tridiagonal' is for 1-D legs only", field="solver")
        return _solve_tridiagonal(A, b), "tridiagonal (LAPACK gbsv)", 0
    if solver == "superlu":
        return spla.splu(A.tocsc()).solve(b), "superlu", 0
    if solver != "amg":
        raise InputError(
            f"unknown solver {solver!r}; expected auto, tridiagonal, superlu or amg",
            field="solver",
        )
    import pyamg

    ml = pyamg.ruge_stuben_solver(A, **AMG_OPTIONS)
    x = np.zeros(n) if x0 is None else np.array(x0, dtype=float)
    total = 0
    for accel, maxiter in ((None, 40), ("bicgstab", 100), ("gmres", 200)):
        res: list[float] = []
        x = ml.solve(b, x0=x, tol=tol, maxiter=maxiter, accel=accel, residuals=res)
        total += max(len(res) - 1, 0)
        if _relative_residual(A, x, b) <= tol:
            how = "v-cycles" if accel is None else f"{accel}"
            return x, f"amg (pyamg ruge-stuben, direct interpolation) + {how}", total
    return spla.splu(A.tocsc()).solve(b), "superlu (amg did not converge)", total


def _node_field(geom: CutCellGeometry, x: np.ndarray) -> np.ndarray:
    """Node values: the solution at unknown nodes, 1 in G, 0 elsewhere (outside D)."""
    g = np.zeros(geom.grid.shape)
    g[geom.goal] = 1.0
    g[geom.unknown] = x
    return g


def _extend(field: np.ndarray, known: np.ndarray, layers: int = 2) -> np.ndarray:
    """Fill the nodes where ``known`` is False from the known ones.

    ``layers`` rounds of linear extrapolation along the grid axes (the mean over the
    directions with two known nodes of 2c₁ − c₂; with only one, a copy of c₁), then the
    value of the nearest known node (Euclidean distance transform).

    Parameters
    ----------
    field
        Shape ``(m, *shape)``.
    known
        Shape ``shape``.
    """
    out = field.copy()
    known = known.copy()
    d = known.ndim
    for _ in range(layers):
        lin_sum = np.zeros_like(out)
        lin_cnt = np.zeros(known.shape)
        cp_sum = np.zeros_like(out)
        cp_cnt = np.zeros(known.shape)
        for k in range(d):
            for s in (-1, 1):
                k1 = np.roll(known, -s, axis=k)
                k2 = np.roll(known, -2 * s, axis=k)
                # rolled values wrap around the box: exclude the wrapped slabs
                valid = np.ones(known.shape, dtype=bool)
                sl = [slice(None)] * d
                sl[k] = slice(-2, None) if s > 0 else slice(0, 2)
                valid[tuple(sl)] = False
                c1 = np.roll(out, -s, axis=k + 1)
                c2 = np.roll(out, -2 * s, axis=k + 1)
                both = valid & k1 & k2
                one = valid & k1 & ~k2
                lin_sum += np.where(both, 2.0 * c1 - c2, 0.0)
                lin_cnt += both
                cp_sum += np.where(one, c1, 0.0)
                cp_cnt += one
        new = ~known & ((lin_cnt > 0) | (cp_cnt > 0))
        if not new.any():
            break
        with np.errstate(invalid="ignore", divide="ignore"):
            val = np.where(lin_cnt > 0, lin_sum / np.maximum(lin_cnt, 1),
                           cp_sum / np.maximum(cp_cnt, 1))
        out[:, new] = val[:, new]
        known = known | new
    if not known.all() and known.any():
        _, idx = distance_transform_edt(~known, return_indices=True)
        out = out[(slice(None), *idx)]
    elif not known.any():
        out[:] = 0.0
    return out


#: Cap on |∇log g| in units of 1/h (see :func:`_control`).
CONTROL_CAP_CELLS = 4.0


def _control(geom: CutCellGeometry, g: np.ndarray) -> np.ndarray:
    """∇log g at the nodes, extended past ∂D and into G (module docstring).

    At every unknown node with g > 0 — including the layer next to ∂D, whose cut arms
    give ∇g/g ≈ n/d — the field is computed from the discrete solution, then its norm is
    capped at CONTROL_CAP_CELLS/h (a node closer than h/4 to the wall would otherwise
    store up to 1e8/h), and extended outward (linear extrapolation, then the nearest
    value, capped again). So the interpolated control keeps growing towards the wall
    like 1/d down to h/4 instead of flattening a cell early: with bounded inputs the law
    reaches its bound before the wall whenever h_world ≤ 4σ²/B.
    """
    grad = gradient(geom, g)
    known = geom.unknown & (g > 0.0)
    ctrl = np.zeros_like(grad)
    with np.errstate(invalid="ignore", divide="ignore"):
        ctrl[:, known] = grad[:, known] / g[known]
    cap = CONTROL_CAP_CELLS / min(geom.grid.spacing)

    def capped(field: np.ndarray) -> np.ndarray:
        norm = np.sqrt(np.sum(field * field, axis=0))
        return field * np.minimum(1.0, cap / np.maximum(norm, 1e-300))

    return capped(_extend(capped(ctrl), known))


@dataclass(frozen=True, eq=False)
class _Solved:
    """One grid's solution: g (φ for μ > 0), log ψ at the nodes, solver facts."""

    geom: CutCellGeometry
    g: np.ndarray
    log_psi: np.ndarray | None
    rate: float
    name: str
    iterations: int
    residual: float
    violation: float
    value_excess: float

    def psi(self) -> np.ndarray:
        """ψ at the nodes (g itself for μ = 0; underflows to 0 far from the goal)."""
        if self.log_psi is None:
            return self.g
        return np.exp(self.log_psi)


def _goal_distance_nodes(geom: CutCellGeometry, leg: CanonicalLeg) -> np.ndarray:
    pts = np.stack([c.ravel() for c in geom.coords], axis=1)
    return goal_distance(leg.goal_center, leg.goal_radius, pts).reshape(geom.grid.shape)


def _log_control(geom: CutCellGeometry, log_psi: np.ndarray) -> np.ndarray:
    r"""∇log ψ at the nodes from log ψ itself (time-cost tables), extended as :func:`_control`.

    ψ decays like e^{−√μ d}, up to e^{−2} per cell on the legs navtool solves; the
    three-point formula on ψ divided by ψ₀ then overstates the rate (by
    √(1 + (ρh)²/4), 35 % at ρh = 1.8). Along an axis whose two arms end at nodes or on
    ∂G the three-point formula is applied to log ψ (exact for e^{−ρx}, second order for
    smooth log ψ). Where an arm ends on ∂D (ψ = 0, log ψ = −∞) it is applied to
    ψ/ψ₀ = e^{log ψ − log ψ₀}, as for q = 0 (the wall layer's n/d). Capped at
    :data:`CONTROL_CAP_CELLS`/h and extended past ∂D and into G as :func:`_control`.
    """
    d = geom.grid.ndim
    unk = geom.unknown
    known = unk & np.isfinite(log_psi)
    grad = np.zeros((d, *geom.grid.shape))
    l0 = log_psi[known]
    with np.errstate(invalid="ignore", over="ignore"):
        for k in range(d):
            hm = geom.arm[k, 0][known]
            hp = geom.arm[k, 1][known]
            ends = []
            for side, s in enumerate((-1, 1)):
                cut = geom.cut[k, side][known]
                at_cut = np.where(geom.arm_value[k, side][known] > 0, 0.0, -np.inf)
                ends.append(np.where(cut, at_cut, np.roll(log_psi, -s, axis=k)[known]))
            lm, lp = ends
            finite = np.isfinite(lm) & np.isfinite(lp)
            den = hp * hm * (hp + hm)
            on_log = (hm * hm * (lp - l0) + hp * hp * (l0 - lm)) / den
            rm, rp = np.exp(lm - l0), np.exp(lp - l0)  # ψ/ψ₀: 0 on ∂D
            on_ratio = (hm * hm * (rp - 1.0) + hp * hp * (1.0 - rm)) / den
            grad[k][known] = np.where(finite, on_log, on_ratio)
    cap = CONTROL_CAP_CELLS / min(geom.grid.spacing)

    def capped(field: np.ndarray) -> np.ndarray:
        norm = np.sqrt(np.sum(field * field, axis=0))
        return field * np.minimum(1.0, cap / np.maximum(norm, 1e-300))

    return capped(_extend(capped(grad), known))


def _solve_once(leg: CanonicalLeg, cells: tuple[int, ...], drift: Drift, tol: float,
                solver: str, source: UniformGrid | None = None,
                guess: _Solved | None = None) -> _Solved:
    """One solve on one grid; ``guess`` a coarser solution (AMG's initial iterate).

    With μ > 0 the unknowns are φ = ψ e^{ρ d_G} (:mod:`navtool.core.time_cost`): with
    S = diag(e^{ρ d_G}) the system (S A S⁻¹) φ = S b is solved, entry (i, j) of A
    multiplied by e^{ρ(d_i − d_j)} (S itself is never formed: it overflows far from the
    goal; b is non-zero only next to ∂G, where d_G < h).
    """
    geom = build_geometry(leg.semi_axes, leg.exponent, leg.goal_center, leg.goal_radius, cells)
    if geom.n_unknown == 0:
        raise InputError("the grid has no node in D \\ G; use more cells", field="cells")
    beta = _drift_at_nodes(drift, geom, source)
    A, b = assemble(geom, beta, leg.mu)
    rate = discrete_rate(leg.mu, geom.grid.spacing)
    dist = _goal_distance_nodes(geom, leg) if rate > 0 else None
    if rate > 0:
        w = rate * dist[geom.unknown]
        A = A.tocoo()
        A = sp.csr_matrix((A.data * np.exp(w[A.row] - w[A.col]), (A.row, A.col)),
                          shape=A.shape)
        b = np.where(b > 0, b * np.exp(np.minimum(w, 700.0)), 0.0)
    x0 = None
    if guess is not None:  # nested iteration: start AMG from the coarse solution
        pts = np.stack([c[geom.unknown] for c in geom.coords], axis=1)
        x0 = interpolate(guess.geom.grid, guess.g, pts)
        if rate > 0:  # the coarse φ uses the coarse grid's own rate
            x0 = np.minimum(1.0, x0 * np.exp(np.minimum((rate - guess.rate)
                                                        * dist[geom.unknown], 50.0)))
    x, name, iters = solve_system(A, b, leg.dim, solver, tol, x0)
    residual = _relative_residual(A, x, b)
    raw = _node_field(geom, x)
    violation = float(max(0.0, -raw.min(), 0.0 if rate > 0 else raw.max() - 1.0))
    log_psi = None
    excess = 0.0
    if rate > 0:
        excess = float(max(0.0, raw.max() - 1.0))
        log_psi = np.full(geom.grid.shape, -np.inf)
        log_psi[geom.goal] = 0.0
        phi = raw[geom.unknown]
        with np.errstate(divide="ignore"):
            log_psi[geom.unknown] = np.log(np.maximum(phi, 0.0)) - rate * dist[geom.unknown]
    return _Solved(geom, np.clip(raw, 0.0, 1.0), log_psi, rate, name, iters, residual,
                   violation, excess)


def _compare(geom: CutCellGeometry, g: np.ndarray, cgeom: CutCellGeometry,
             cg: np.ndarray) -> float:
    """Maximum |g_h − g_2h| over the coarse unknown nodes.

    Nested grids (every fine cell count even): the coarse nodes are fine nodes, compared
    directly. Otherwise the fine g is interpolated, only at coarse nodes whose fine cell
    has all its corners unknown (interpolating across ∂G or ∂D, where g has a kink,
    would add an O(h) error that is not the solver's).
    """
    fine_counts = np.asarray(geom.grid.count) - 1
    coarse_counts = np.asarray(cgeom.grid.count) - 1
    if np.all(fine_counts == 2 * coarse_counts):
        sub = tuple(slice(None, None, 2) for _ in fine_counts)
        return float(np.max(np.abs(g[sub] - cg)[cgeom.unknown], initial=0.0))
    pts = np.stack([c[cgeom.unknown] for c in cgeom.coords], axis=1)
    lower = np.asarray(geom.grid.lower)
    spacing = np.asarray(geom.grid.spacing)
    base = np.clip(np.floor((pts - lower) / spacing).astype(int), 0, fine_counts - 1)
    ok = np.ones(pts.shape[0], dtype=bool)
    for corner in range(1 << geom.grid.ndim):
        offs = np.array([(corner >> k) & 1 for k in range(geom.grid.ndim)])
        ok &= geom.unknown[tuple((base + offs).T)]
    fine = interpolate(geom.grid, g, pts[ok])
    return float(np.max(np.abs(fine - cg[cgeom.unknown][ok]), initial=0.0))


def solve_integrator(leg: CanonicalLeg, cells: int, *, drift: Drift = None,
                     tol: float = 1e-10, solver: str = "auto",
                     error_estimate: bool = True) -> Table:
    r"""Solve the success function of a canonical single-integrator leg on a grid.

    Open loop (``drift=None``): Δg = 0 in D \ G, g = 1 on ∂G, g = 0 on ∂D (paper
    eq. 7–8 with b = 0, G = I, Σ = σI, in canonical units). Closed loop: ½Δh + β·∇h = 0
    with the same boundary values (the success probability under the drift β).

    Parameters
    ----------
    leg
        A ``"single-integrator"`` leg in 1, 2 or 3 dimensions.
    cells
        Cells along x (h = 2/cells); the other axes get the nearest whole number of
        cells of about the same size (:func:`grid_cells`).
    drift
        Canonical drift β: a callable on canonical points ``(N, d) -> (N, d)``, or node
        values of shape ``(d, *grid.shape)`` on this leg's grid. None: open loop.
    tol
        Relative residual ‖Au − b‖/‖b‖ required of iterative solvers.
    solver
        ``"auto"``, ``"tridiagonal"`` (1-D), ``"superlu"`` or ``"amg"``.
    error_estimate
        Solve also on the grid with half the cells and record the Richardson estimate
        of max |g − g_h| in ``meta['error_estimate']`` (else None).

    Returns
    -------
    Table
        g on the nodes (0 outside D, 1 in G), the control field ∇log g (shape
        ``(d, *grid.shape)``) and ``meta`` with ``scheme``, ``solver``, ``residual``,
        ``iterations``, ``cells``, ``error_estimate``, ``error_estimate_method``,
        ``seconds`` (the whole call), ``error_estimate_seconds`` (the coarse solve's
        share of it), ``closed_loop``,
        ``unknowns``, ``cells_per_axis`` and ``bounds_violation`` (how far the iterative
        solution left [0, 1] before it was clipped to the bounds the exact discrete
        solution satisfies; of the order of the solver tolerance).

    Raises
    ------
    InputError
        A leg of another model or dimension, too few cells, a bad drift or solver name.
    SolverError
        The linear system was not solved to ``tol`` (``100 tol`` for direct solvers).
    """
    if leg.model != "single-integrator" or leg.dim not in (1, 2, 3):
        raise InputError(
            f"solve_integrator needs a 1-, 2- or 3-D single-integrator leg, got "
            f"{leg.model!r} in {leg.dim}-D", field="model"
        )
    if int(cells) < 4:
        raise InputError(f"cells must be >= 4, got {cells}", field="cells")
    start = time.perf_counter()
    per_axis = grid_cells(leg, int(cells))
    order = 1 if drift is not None else 2
    coarse = None
    if error_estimate:  # the coarse solve first: it is also the fine solve's initial guess
        fine_grid = build_geometry(leg.semi_axes, leg.exponent, leg.goal_center,
                                   leg.goal_radius, per_axis).grid
        source = None if (drift is None or callable(drift)) else fine_grid
        coarse_cells = tuple(max(2, n // 2) for n in per_axis)
        coarse = _solve_once(leg, coarse_cells, drift, tol, solver, source)
    estimate_seconds = time.perf_counter() - start
    fine = _solve_once(leg, per_axis, drift, tol, solver, guess=coarse)
    geom, g, name, residual = fine.geom, fine.g, fine.name, fine.residual
    limit = tol if name.startswith("amg") else max(100.0 * tol, 1e-12)
    if not residual <= limit:
        raise SolverError(f"{name} reached relative residual {residual:.3e} > {limit:.1e}")
    control = _control(geom, g) if fine.log_psi is None else _log_control(geom, fine.log_psi)
    estimate = None
    if coarse is not None:  # on ψ itself (the scaled φ of each grid has its own rate)
        estimate = _compare(geom, fine.psi(), coarse.geom, coarse.psi()) / (2.0**order - 1.0)
    seconds = time.perf_counter() - start
    meta = {
        "scheme": SCHEME,
        "solver": name,
        "residual": residual,
        "iterations": int(fine.iterations),
        "cells": int(cells),
        "cells_per_axis": list(per_axis),
        "unknowns": geom.n_unknown,
        "error_estimate": estimate,
        "error_estimate_method": (
            f"richardson: max|g_h - g_2h|/(2^{order}-1) at the coarse unknown nodes"
            if error_estimate else None
        ),
        "bounds_violation": fine.violation,
        "seconds": seconds,
        "error_estimate_seconds": estimate_seconds,
        "closed_loop": drift is not None,
    }
    if fine.rate > 0:
        meta.update({"value_rate": fine.rate, "value_excess": fine.value_excess,
                     "value_scaling": VALUE_SCALING})
    return Table(leg, geom.grid, g, control, meta)
