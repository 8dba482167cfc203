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
* ``"mr-multigrid"`` — V-cycles each followed by a minimal-residual step length (one
  extra vector; between multigrid and BiCGStab in cost and robustness).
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

from navtool.core.grid import UniformGrid
from navtool.core.pde_car_kernels import (
    apply_operator,
    boundary_rhs,
    chain_arrays,
    dot,
    dot_b,
    krylov_direction,
    krylov_update,
    line_sweep,
    prolong_add,
    regular_line_factor,
    residual,
    restrict,
)
from navtool.core.pde_car_scheme import CarScheme, assemble_car_scheme, scheme_matrix
from navtool.core.tables import CanonicalLeg
from navtool.errors import SolverError

_log = logging.getLogger(__name__)

__all__ = ["SolveResult", "Level", "solve_scheme", "coarsen_grid", "build_hierarchy",
           "METHODS"]

METHODS = ("auto", "bicgstab", "multigrid", "mr-multigrid", "gauss-seidel", "direct")
_ORDERS = ((1, 1), (-1, -1), (1, -1), (-1, 1))
_MIN_COARSE_CELLS = 8
_MAX_LU_UNKNOWNS = 40000
_AUTO_GS_KAPPA = 1.0
_AUTO_MG_KAPPA = 0.25
_AUTO_GS_CYCLES = 40  # 160 sweeps before handing over to BiCGStab
_AUTO_MG_CYCLES = 30
_COARSE_CYCLES = 8
_MG_DTYPE = np.float32


@dataclass
class SolveResult:
    """Solution and solver facts."""

    g: np.ndarray
    residual: float
    iterations: int
    sweeps: int
    solver: str
    history: list[float] = field(default_factory=list)


class Level:
    """A scheme with its kernel arrays, regular-line factorisation and work buffers.

    ``chain`` and ``reg`` are what the kernels take; the buffers multigrid uses on the
    level are allocated on first use and kept for later solves (:meth:`release`).

    Vectors are grid arrays that hold 0 at fixed nodes. A right-hand side ``None``
    stands for the scheme's own b (formed on the fly by the kernels, never stored).
    """

    def __init__(self, scheme: CarScheme):
        self.scheme = scheme
        self.chain = chain_arrays(scheme)
        self.reg = regular_line_factor(scheme.heading_rate, scheme.theta_rate,
                                       scheme.kill_rate)
        self.mask = scheme.unknown[:, :, None]
        self._buffers: dict[str, np.ndarray] = {}
        self._lu = None

    @property
    def shape(self) -> tuple[int, int, int]:
        """Grid shape."""
        return self.scheme.shape

    def buffer(self, name: str, dtype=np.float64) -> np.ndarray:
        """A named work array of the grid's shape (zero when first made)."""
        if name not in self._buffers:
            self._buffers[name] = np.zeros(self.shape, dtype=dtype)
        return self._buffers[name]

    def release(self) -> None:
        """Drop the work arrays."""
        self._buffers.clear()

    def coarse_solver(self):
        """Sparse LU of the level's matrix (the coarsest grid), or None if too big."""
        if self._lu is None and self.scheme.n_unknowns <= _MAX_LU_UNKNOWNS:
            import scipy.sparse.linalg as spla

            A, _, index = scheme_matrix(self.scheme)
            self._lu = (spla.splu(A.tocsc()), index)
        return self._lu

    def sweep(self, g: np.ndarray, rhs: np.ndarray | None, order: tuple[int, int]) -> None:
        """One line Gauss–Seidel sweep in place."""
        line_sweep(g, g if rhs is None else rhs, self.chain, self.reg, order[0], order[1],
                   rhs is None)

    def residual(self, g: np.ndarray, rhs: np.ndarray | None, out: np.ndarray) -> float:
        """Set out = rhs − (I − P) g (0 at fixed nodes); returns ‖out‖₂."""
        return float(np.sqrt(residual(g, g if rhs is None else rhs, self.chain, self.reg,
                                      out, rhs is None)))

    def apply(self, g: np.ndarray, out: np.ndarray) -> np.ndarray:
        """Set out = (I − P) g (0 at fixed nodes)."""
        apply_operator(g, self.chain, self.reg, out)
        return out

    def rhs(self) -> np.ndarray:
        """b, the one-step probability of reaching ∂G, 0 at fixed nodes."""
        out = np.empty(self.shape)
        boundary_rhs(self.chain, out)
        return out

    def norm(self, v: np.ndarray) -> float:
        """Euclidean norm (fixed nodes hold 0 in every vector)."""
        return float(np.sqrt(dot(v, v)))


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
) -> list[Level]:
    """Levels on the grids h, 2h, 4h, ... (finest first), rediscretised.

    A node-array ``turn_drift`` is sampled at the nested coarse nodes; a callable is
    evaluated there.
    """
    levels = [Level(scheme)]
    beta = turn_drift
    while len(levels) < max_levels:
        coarse = coarsen_grid(levels[-1].scheme.grid)
        if coarse is None:
            break
        if beta is not None and not callable(beta):
            beta = np.asarray(beta)[::2, ::2, :]
        levels.append(Level(assemble_car_scheme(leg, coarse, beta,
                                                directions=scheme.directions)))
    return levels


class _Multigrid:
    """V-cycle (pre- and post-smoothing by line sweeps) for (I − P) e = r from e = 0.

    The cycle works in float32 (its corrections and residuals): it is used as a
    preconditioner or a defect correction, whose residuals are float64.
    """

    def __init__(self, levels: list[Level], pre: int = 2, post: int = 2):
        self.levels = levels
        self.pre = pre
        self.post = post
        self.sweeps = 0
        self._lu = levels[-1].coarse_solver()

    def _cycle(self, level: int, rhs: np.ndarray) -> np.ndarray:
        lv = self.levels[level]
        e = lv.buffer("mg_e", _MG_DTYPE)
        e[...] = 0.0
        if level == len(self.levels) - 1:
            if self._lu is None:  # coarsest grid too big to factor: fixed sweeps
                for n in range(4 * _COARSE_CYCLES):
                    lv.sweep(e, rhs, _ORDERS[n % 4])
                self.sweeps += 4 * _COARSE_CYCLES
                return e
            lu, index = self._lu
            flat = e.reshape(-1)
            flat[index] = lu.solve(rhs.reshape(-1)[index].astype(np.float64))
            return e
        r = lv.buffer("mg_r", _MG_DTYPE)
        for n in range(self.pre):
            lv.sweep(e, rhs, _ORDERS[n % 4])
        lv.residual(e, rhs, r)
        c = self.levels[level + 1]
        rc = c.buffer("mg_rhs", _MG_DTYPE)
        restrict(r, lv.chain, lv.reg, c.chain, rc)
        ec = self._cycle(level + 1, rc)
        prolong_add(ec, lv.scheme.unknown, e)
        for n in range(self.post):
            lv.sweep(e, rhs, _ORDERS[(n + 2) % 4])
        self.sweeps += self.pre + self.post
        return e

    def apply(self, rhs: np.ndarray) -> np.ndarray:
        """Approximate (I − P)⁻¹ rhs by one V-cycle (a fixed linear map).

        Returns a view of a buffer that the next call overwrites.
        """
        return self._cycle(0, rhs)


def _finish(s: CarScheme, g: np.ndarray) -> np.ndarray:
    g[~s.unknown] = s.fixed[~s.unknown][:, None]
    return g


def _start(lv: Level, x0, overwrite: bool):
    if x0 is None:
        return np.zeros(lv.shape)
    if overwrite and x0.dtype == np.float64 and x0.flags.c_contiguous:
        x0[~lv.scheme.unknown] = 0.0
        return x0
    return np.where(lv.mask, x0, 0.0)


def _solve_gauss_seidel(lv: Level, bnorm, tol, max_iter, x):
    r = np.empty(lv.shape)
    hist = []
    sweeps = 0
    res = np.inf
    for it in range(1, max_iter + 1):
        for order in _ORDERS:
            lv.sweep(x, None, order)
        sweeps += 4
        res = lv.residual(x, None, r) / bnorm
        hist.append(res)
        if res <= tol:
            return x, res, it, sweeps, hist
    return x, res, max_iter, sweeps, hist


def _solve_multigrid(levels, bnorm, tol, max_iter, x):
    lv = levels[0]
    mg = _Multigrid(levels)
    r = np.empty(lv.shape)
    hist = []
    res = lv.residual(x, None, r) / bnorm
    for it in range(1, max_iter + 1):
        x += mg.apply(r)
        res = lv.residual(x, None, r) / bnorm
        hist.append(res)
        if res <= tol:
            return x, res, it, mg.sweeps, hist
    return x, res, max_iter, mg.sweeps, hist


def _solve_bicgstab(levels, bnorm, tol, max_iter, x):
    """Right-preconditioned BiCGStab (van der Vorst) on grid arrays, V-cycle as M.

    The shadow residual is b (formed on the fly), which saves a vector. Restarts (at
    most twice) from the iterate when the recursive residual has drifted from the true
    one.
    """
    lv = levels[0]
    mg = _Multigrid(levels)
    shape = lv.shape
    r = np.empty(shape)
    v = np.empty(shape)
    t = np.empty(shape)
    p = np.empty(shape)
    count = 0
    hist: list[float] = []
    stop = (0.5 * tol * bnorm) ** 2
    res = lv.residual(x, None, r) / bnorm
    for _ in range(3):
        if res <= tol or count >= max_iter:
            break
        p[...] = 0.0
        v[...] = 0.0
        rho = alpha = omega = 1.0
        while count < max_iter:
            count += 1
            rho_new = dot_b(r, lv.chain)
            if rho_new == 0.0 or omega == 0.0:
                break
            beta = (rho_new / rho) * (alpha / omega)
            rho = rho_new
            krylov_direction(p, r, v, beta, omega)
            phat = mg.apply(p)  # a view of the V-cycle's buffer, used before the next
            lv.apply(phat, v)
            denom = dot_b(v, lv.chain)
            if denom == 0.0:
                break
            alpha = rho / denom
            if krylov_update(x, phat, r, v, alpha) <= stop:  # r is now s
                break
            shat = mg.apply(r)
            lv.apply(shat, t)
            tt = dot(t, t)
            omega = dot(t, r) / tt if tt > 0.0 else 0.0
            if krylov_update(x, shat, r, t, omega) <= stop:
                break
        res = lv.residual(x, None, r) / bnorm
        hist.append(res)
    return x, res, count, mg.sweeps, hist


def _solve_mr_multigrid(levels, bnorm, tol, max_iter, x):
    """Multigrid with a minimal-residual step on each V-cycle's correction.

    z = V(r), x ← x + α z with α = (Az, r)/(Az, Az), r ← r − α Az (the recursive
    residual, refreshed at the end).
    """
    lv = levels[0]
    mg = _Multigrid(levels)
    r = np.empty(lv.shape)
    az = np.empty(lv.shape)
    hist = []
    res = lv.residual(x, None, r) / bnorm
    it = 0
    for _ in range(3):
        while it < max_iter and res > 0.5 * tol:
            it += 1
            z = mg.apply(r)
            lv.apply(z, az)
            aa = dot(az, az)
            alpha = dot(az, r) / aa if aa > 0.0 else 1.0
            res = np.sqrt(max(krylov_update(x, z, r, az, alpha), 0.0)) / bnorm
            hist.append(res)
        res = lv.residual(x, None, r) / bnorm
        if res <= tol or it >= max_iter:
            break
    return x, res, it, mg.sweeps, hist


def _solve_direct(lv: Level, bnorm):
    import scipy.sparse.linalg as spla

    A, b, index = scheme_matrix(lv.scheme)
    x = spla.spsolve(A.tocsc(), b)
    g = np.zeros(lv.shape)
    g.reshape(-1)[index] = x
    r = np.empty(lv.shape)
    res = lv.residual(g, None, r) / bnorm
    return g, res, 1, 0, [res]


def _mg_label(levels):
    return f"geometric multigrid V(2,2), {len(levels)} levels, line GS smoother"


def _bicg_label(levels):
    return (f"BiCGStab, V(2,2)-cycle preconditioner ({len(levels)} levels, "
            "line GS smoother, coarse LU)")


_GS_LABEL = "line Gauss-Seidel, 4 upwind orders, cyclic Thomas per heading line"


def _solve_auto(leg, levels, bnorm, tol, x) -> SolveResult:
    """Pick the solver by κ (measured, benchmarks/bench_pde_car.py), fall back to BiCGStab.

    κ ≥ 1: line Gauss–Seidel (transport dominates: 12–24 sweeps); 0.25 ≤ κ < 1:
    multigrid V-cycles; κ < 0.25: BiCGStab + V-cycle. A method that stalls hands its
    iterate to BiCGStab.
    """
    kappa = float(leg.kappa)
    lv = levels[0]
    res, it, sw, hist, label = np.inf, 0, 0, [], ""
    if kappa >= _AUTO_GS_KAPPA:
        x, res, it, sw, hist = _solve_gauss_seidel(lv, bnorm, tol, _AUTO_GS_CYCLES, x)
        label = _GS_LABEL
    elif kappa >= _AUTO_MG_KAPPA:
        x, res, it, sw, hist = _solve_multigrid(levels, bnorm, tol, _AUTO_MG_CYCLES, x)
        label = _mg_label(levels)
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
        x, res, it2, sw2, hist2 = _solve_bicgstab(levels, bnorm, tol, 200, x)
        it, sw, hist = it + it2, sw + sw2, hist + hist2
        label = ((label + ", then ") if label else "") + _bicg_label(levels)
    if not res <= tol:
        raise SolverError(
            f"car PDE solver (auto) reached relative residual {res:.3g} > tol {tol:.3g}")
    return SolveResult(_finish(lv.scheme, x), res, it, sw, label, hist)


def solve_scheme(
    leg: CanonicalLeg,
    scheme: CarScheme,
    *,
    turn_drift=None,
    tol: float = 1e-8,
    method: str = "auto",
    max_iter: int | None = None,
    x0: np.ndarray | None = None,
    levels: list[Level] | None = None,
    overwrite_x0: bool = False,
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
    levels
        The hierarchy of :func:`build_hierarchy` for ``scheme`` (built if not given).
    overwrite_x0
        Let the solver iterate in ``x0``'s storage (saves a grid array).

    Raises
    ------
    SolverError
        If the tolerance is not reached.
    """
    if method not in METHODS:
        raise ValueError(f"method must be one of {METHODS}, got {method!r}")
    if levels is None:
        levels = ([Level(scheme)] if method in ("gauss-seidel", "direct")
                  else build_hierarchy(leg, scheme, turn_drift))
    lv = levels[0]
    if lv.scheme is not scheme:
        raise ValueError("levels[0] must hold the scheme")
    bnorm = lv.norm(lv.rhs())
    if bnorm == 0.0:
        # the goal is unreachable in one step from every node: g = 0
        return SolveResult(scheme.initial(), 0.0, 0, 0, method)
    if method == "direct":
        g, res, it, sw, hist = _solve_direct(lv, bnorm)
        return SolveResult(_finish(scheme, g), res, it, sw, "scipy spsolve (SuperLU)", hist)
    x = _start(lv, x0, overwrite_x0)
    if method == "auto":
        return _solve_auto(leg, levels, bnorm, tol, x)
    name = method
    if name == "gauss-seidel":
        g, res, it, sw, hist = _solve_gauss_seidel(lv, bnorm, tol, max_iter or 20000, x)
        label = _GS_LABEL
    elif name == "multigrid":
        g, res, it, sw, hist = _solve_multigrid(levels, bnorm, tol, max_iter or 200, x)
        label = _mg_label(levels)
    elif name == "mr-multigrid":
        g, res, it, sw, hist = _solve_mr_multigrid(levels, bnorm, tol, max_iter or 200, x)
        label = "minimal-residual " + _mg_label(levels)
    else:
        g, res, it, sw, hist = _solve_bicgstab(levels, bnorm, tol, max_iter or 200, x)
        label = _bicg_label(levels)
    if not res <= max(tol, 1e-14) * 1.0000001:
        raise SolverError(
            f"car PDE solver ({name}) reached relative residual {res:.3g} > tol {tol:.3g} "
            f"after {it} iterations")
    return SolveResult(_finish(scheme, g), res, it, sw, label, hist)
