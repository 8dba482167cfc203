"""Solvers for the car's Markov chain system (I − P) g = b (see pde_car_scheme).

* ``"gauss-seidel"`` — line Gauss–Seidel (each heading line solved exactly), sweeping
  (x, y) in the four alternating upwind orders. Fast where transport dominates (κ ≳ 1),
  slow where heading diffusion dominates (small κ): there the chain is, over many
  steps, a spatial diffusion with coefficient ~κ², and Gauss–Seidel converges like it
  does for a Laplacian (sweeps ∝ cells²).
* ``"multigrid"`` — V-cycles of geometric multigrid in (x, y) (θ kept), the line sweeps
  as smoother, coarse operators rediscretised by the same scheme on nested grids 2h,
  4h, ... (the boundary crossings are placed at their true positions on every grid),
  the coarsest solved by a sparse LU.
* ``"bicgstab"`` — BiCGStab preconditioned by one V-cycle: the Krylov method absorbs
  what the rediscretised coarse grids miss; the most robust, fastest at small κ.
* ``"auto"`` — by κ, as measured by benchmarks/bench_pde_car.py: Gauss–Seidel for
  κ ≥ 1, multigrid for 0.25 ≤ κ < 1, BiCGStab below (and BiCGStab from the iterate
  whenever the first choice stalls).
* ``"direct"`` — scipy's sparse LU on the assembled matrix (small grids, tests).

Convergence is measured by the relative residual ‖b − (I − P) g‖₂ / ‖b‖₂ over the
unknowns of the normalised system (rows scaled to unit diagonal).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse.linalg as spla

from navtool.core.grid import UniformGrid
from navtool.core.pde_car_kernels import (
    apply_operator,
    line_sweep,
    prolong_add,
    residual,
    restrict,
)
from navtool.core.pde_car_scheme import CarScheme, assemble_car_scheme, scheme_matrix
from navtool.core.tables import CanonicalLeg
from navtool.errors import SolverError

_log = logging.getLogger(__name__)

__all__ = ["SolveResult", "solve_scheme", "coarsen_grid", "build_hierarchy", "METHODS"]

METHODS = ("auto", "bicgstab", "multigrid", "gauss-seidel", "direct")
_ORDERS = ((1, 1), (-1, -1), (1, -1), (-1, 1))
_MIN_COARSE_CELLS = 8
_MAX_LU_UNKNOWNS = 40000
_AUTO_GS_KAPPA = 1.0
_AUTO_MG_KAPPA = 0.25
_AUTO_GS_CYCLES = 40  # 160 sweeps before handing over to BiCGStab
_AUTO_MG_CYCLES = 30
_COARSE_CYCLES = 8


@dataclass
class SolveResult:
    """Solution and solver facts."""

    g: np.ndarray
    residual: float
    iterations: int
    sweeps: int
    solver: str
    history: list[float] = field(default_factory=list)


def _sweep(s: CarScheme, g: np.ndarray, rhs: np.ndarray, order: tuple[int, int]) -> None:
    line_sweep(g, rhs, s.p1, s.p2, s.pm, s.pp, s.off1, s.off2, s.unknown, order[0], order[1])


def _residual(s: CarScheme, g: np.ndarray, rhs: np.ndarray, out: np.ndarray) -> np.ndarray:
    residual(g, rhs, s.p1, s.p2, s.pm, s.pp, s.off1, s.off2, s.unknown, out)
    return out


def _masked_rhs(s: CarScheme) -> np.ndarray:
    return np.where(s.unknown[:, :, None], s.b, 0.0)


def coarsen_grid(grid: UniformGrid) -> UniformGrid | None:
    """The nested grid with spacing 2h in (x, y), or None if it cannot be coarsened."""
    nx, ny, nt = grid.shape
    cx, cy = nx - 1, ny - 1
    if cx % 2 or cy % 2 or cx // 2 < _MIN_COARSE_CELLS or cy // 2 < 2:
        return None
    h = 2.0 * grid.spacing[0]
    return UniformGrid(
        lower=grid.lower,
        spacing=(h, h, grid.spacing[2]),
        count=(cx // 2 + 1, cy // 2 + 1, nt),
        periodic=grid.periodic,
    )


def build_hierarchy(
    leg: CanonicalLeg, scheme: CarScheme, turn_drift=None, max_levels: int = 12
) -> list[CarScheme]:
    """Schemes on the grids h, 2h, 4h, ... (finest first), rediscretised.

    A node-array ``turn_drift`` is sampled at the nested coarse nodes; a callable is
    evaluated there.
    """
    levels = [scheme]
    beta = turn_drift
    while len(levels) < max_levels:
        coarse = coarsen_grid(levels[-1].grid)
        if coarse is None:
            break
        if beta is not None and not callable(beta):
            beta = np.asarray(beta)[::2, ::2, :]
        levels.append(assemble_car_scheme(leg, coarse, beta, directions=scheme.directions))
    return levels


class _Multigrid:
    """V-cycle (pre- and post-smoothing by line sweeps) for (I − P) e = r from e = 0."""

    def __init__(self, levels: list[CarScheme], pre: int = 2, post: int = 2):
        self.levels = levels
        self.pre = pre
        self.post = post
        self.sweeps = 0
        coarsest = levels[-1]
        self._lu = None
        if coarsest.n_unknowns <= _MAX_LU_UNKNOWNS:
            A, _, index = scheme_matrix(coarsest)
            self._lu = spla.splu(A.tocsc())
            self._coarse_index = index
        self._work = [
            (np.zeros(s.shape), np.zeros(s.shape), np.zeros(s.shape)) for s in levels
        ]

    def _cycle(self, level: int, rhs: np.ndarray) -> np.ndarray:
        s = self.levels[level]
        e, r, _ = self._work[level]
        e[...] = 0.0
        if level == len(self.levels) - 1:
            if self._lu is None:  # coarsest grid too big to factor: fixed sweeps
                for n in range(4 * _COARSE_CYCLES):
                    _sweep(s, e, rhs, _ORDERS[n % 4])
                self.sweeps += 4 * _COARSE_CYCLES
                return e
            flat = e.reshape(-1)
            flat[self._coarse_index] = self._lu.solve(rhs.reshape(-1)[self._coarse_index])
            return e
        for n in range(self.pre):
            _sweep(s, e, rhs, _ORDERS[n % 4])
        _residual(s, e, rhs, r)
        c = self.levels[level + 1]
        rc = self._work[level + 1][2]
        restrict(r, s.diag, c.diag, c.unknown, rc)
        ec = self._cycle(level + 1, rc)
        prolong_add(ec, s.unknown, e)
        for n in range(self.post):
            _sweep(s, e, rhs, _ORDERS[(n + 2) % 4])
        self.sweeps += self.pre + self.post
        return e

    def apply(self, rhs: np.ndarray) -> np.ndarray:
        """Approximate (I − P)⁻¹ rhs by one V-cycle (a fixed linear map)."""
        return self._cycle(0, rhs).copy()


def _norm(s: CarScheme, v: np.ndarray) -> float:
    return float(np.sqrt(np.sum(np.where(s.unknown[:, :, None], v, 0.0) ** 2)))


def _finish(s: CarScheme, e: np.ndarray) -> np.ndarray:
    g = s.initial()
    g[s.unknown] = e[s.unknown]
    return g


def _solve_gauss_seidel(s, rhs, bnorm, tol, max_iter, x0):
    g = np.zeros(s.shape) if x0 is None else np.where(s.unknown[:, :, None], x0, 0.0)
    r = np.empty(s.shape)
    hist = []
    sweeps = 0
    for it in range(1, max_iter + 1):
        for order in _ORDERS:
            _sweep(s, g, rhs, order)
        sweeps += 4
        res = _norm(s, _residual(s, g, rhs, r)) / bnorm
        hist.append(res)
        if res <= tol:
            return g, res, it, sweeps, hist
    return g, res, max_iter, sweeps, hist


def _solve_multigrid(s, levels, rhs, bnorm, tol, max_iter, x0):
    mg = _Multigrid(levels)
    g = np.zeros(s.shape) if x0 is None else np.where(s.unknown[:, :, None], x0, 0.0)
    r = np.empty(s.shape)
    hist = []
    res = _norm(s, _residual(s, g, rhs, r)) / bnorm
    for it in range(1, max_iter + 1):
        g += mg.apply(r)
        res = _norm(s, _residual(s, g, rhs, r)) / bnorm
        hist.append(res)
        if res <= tol:
            return g, res, it, mg.sweeps, hist
    return g, res, max_iter, mg.sweeps, hist


def _solve_bicgstab(s, levels, rhs, bnorm, tol, max_iter, x0):
    mg = _Multigrid(levels)
    shape = s.shape
    n = int(np.prod(shape))
    out = np.empty(shape)

    def matvec(v):
        apply_operator(v.reshape(shape), s.p1, s.p2, s.pm, s.pp, s.off1, s.off2, s.unknown, out)
        return out.reshape(-1).copy()

    def precond(v):
        return mg.apply(v.reshape(shape)).reshape(-1)

    A = spla.LinearOperator((n, n), matvec=matvec, dtype=float)
    M = spla.LinearOperator((n, n), matvec=precond, dtype=float)
    hist: list[float] = []
    count = [0]

    def callback(xk):
        count[0] += 1

    x = None if x0 is None else np.where(s.unknown[:, :, None], x0, 0.0).reshape(-1)
    r = np.empty(shape)
    res = np.inf
    # bicgstab's rtol is relative to ‖b‖ with b masked to the unknowns: our measure. Its
    # recursive residual can drift from the true one, so restart (at most twice) from
    # the iterate until the true residual meets the tolerance.
    for _ in range(3):
        x, info = spla.bicgstab(
            A, rhs.reshape(-1), x0=x, rtol=0.5 * tol, atol=0.0, maxiter=max_iter, M=M,
            callback=callback,
        )
        res = _norm(s, _residual(s, x.reshape(shape), rhs, r)) / bnorm
        hist.append(res)
        if res <= tol or count[0] >= max_iter:
            break
    return x.reshape(shape), res, count[0], mg.sweeps, hist


def _solve_direct(s, rhs, bnorm):
    A, b, index = scheme_matrix(s)
    x = spla.spsolve(A.tocsc(), b)
    g = np.zeros(s.shape)
    g.reshape(-1)[index] = x
    r = np.empty(s.shape)
    res = _norm(s, _residual(s, g, rhs, r)) / bnorm
    return g, res, 1, 0, [res]


def _solve_auto(leg, scheme, turn_drift, rhs, bnorm, tol, x0) -> SolveResult:
    """Pick the solver by κ (measured, benchmarks/bench_pde_car.py), fall back to BiCGStab.

    κ ≥ 1: line Gauss–Seidel (transport dominates: 12–24 sweeps); 0.25 ≤ κ < 1:
    multigrid V-cycles; κ < 0.25: BiCGStab + V-cycle. A method that stalls hands its
    iterate to BiCGStab.
    """
    kappa = float(leg.kappa)
    levels = None
    g, res, it, sw, hist, label = x0, np.inf, 0, 0, [], ""
    if kappa >= _AUTO_GS_KAPPA:
        g, res, it, sw, hist = _solve_gauss_seidel(
            scheme, rhs, bnorm, tol, _AUTO_GS_CYCLES, x0)
        label = "line Gauss-Seidel, 4 upwind orders, cyclic Thomas per heading line"
    elif kappa >= _AUTO_MG_KAPPA:
        levels = build_hierarchy(leg, scheme, turn_drift)
        g, res, it, sw, hist = _solve_multigrid(
            scheme, levels, rhs, bnorm, tol, _AUTO_MG_CYCLES, x0)
        label = f"geometric multigrid V(2,2), {len(levels)} levels, line GS smoother"
    if label:
        _log.info("car solve (κ = %g): %s, residual %.3g after %d iterations", kappa,
                  label, res, it)
    if not res <= tol:
        if label:
            _log.info("car solve (κ = %g): stalled at residual %.3g > tol %.3g; falling "
                      "back to BiCGStab", kappa, res, tol)
        else:
            _log.info("car solve (κ = %g < %g): BiCGStab with a V-cycle preconditioner",
                      kappa, _AUTO_MG_KAPPA)
        levels = levels or build_hierarchy(leg, scheme, turn_drift)
        g, res, it2, sw2, hist2 = _solve_bicgstab(scheme, levels, rhs, bnorm, tol, 200, g)
        it, sw, hist = it + it2, sw + sw2, hist + hist2
        label = ((label + ", then ") if label else "") + (
            f"BiCGStab, V(2,2)-cycle preconditioner ({len(levels)} levels, "
            "line GS smoother, coarse LU)")
    if not res <= tol:
        raise SolverError(
            f"car PDE solver (auto) reached relative residual {res:.3g} > tol {tol:.3g}")
    return SolveResult(_finish(scheme, g), res, it, sw, label, hist)


def solve_scheme(
    leg: CanonicalLeg,
    scheme: CarScheme,
    *,
    turn_drift=None,
    tol: float = 1e-8,
    method: str = "auto",
    max_iter: int | None = None,
    x0: np.ndarray | None = None,
) -> SolveResult:
    """Solve (I − P) g = b for the scheme to relative residual ``tol``.

    Parameters
    ----------
    leg, scheme
        The canonical leg and its assembled scheme.
    turn_drift
        The β the scheme was assembled with (for the coarse grids of multigrid).
    tol
        Target relative residual ‖b − (I − P) g‖₂/‖b‖₂ over the unknowns.
    method
        One of :data:`METHODS`.
    max_iter
        Cap on iterations (default: 200 for multigrid/BiCGStab, 20000 for Gauss–Seidel).
    x0
        Initial guess (grid-shaped), e.g. an interpolated coarse solution.

    Raises
    ------
    SolverError
        If the tolerance is not reached.
    """
    if method not in METHODS:
        raise ValueError(f"method must be one of {METHODS}, got {method!r}")
    rhs = _masked_rhs(scheme)
    bnorm = _norm(scheme, rhs)
    if bnorm == 0.0:
        # the goal is unreachable in one step from every node: g = 0
        return SolveResult(scheme.initial(), 0.0, 0, 0, method)
    if method == "auto":
        return _solve_auto(leg, scheme, turn_drift, rhs, bnorm, tol, x0)
    name = method
    if name == "direct":
        g, res, it, sw, hist = _solve_direct(scheme, rhs, bnorm)
        label = "scipy spsolve (SuperLU)"
    elif name == "gauss-seidel":
        g, res, it, sw, hist = _solve_gauss_seidel(
            scheme, rhs, bnorm, tol, max_iter or 20000, x0)
        label = "line Gauss-Seidel, 4 upwind orders, cyclic Thomas per heading line"
    else:
        levels = build_hierarchy(leg, scheme, turn_drift)
        if name == "multigrid":
            g, res, it, sw, hist = _solve_multigrid(
                scheme, levels, rhs, bnorm, tol, max_iter or 200, x0)
            label = f"geometric multigrid V(2,2), {len(levels)} levels, line GS smoother"
        else:
            g, res, it, sw, hist = _solve_bicgstab(
                scheme, levels, rhs, bnorm, tol, max_iter or 200, x0)
            label = (f"BiCGStab, V(2,2)-cycle preconditioner ({len(levels)} levels, "
                     "line GS smoother, coarse LU)")
    if not res <= max(tol, 1e-14) * 1.0000001 and name != "direct":
        raise SolverError(
            f"car PDE solver ({name}) reached relative residual {res:.3g} > tol {tol:.3g} "
            f"after {it} iterations")
    return SolveResult(_finish(scheme, g), res, it, sw, label, hist)
