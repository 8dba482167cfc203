r"""Markov chain approximation of the stochastic car's success PDE (paper eq. 7, 15).

In canonical units (x = ℓ x̃, t = t̃/σ²) the success function of the car solves

.. math::

    \kappa \cos\theta\, \partial_x g + \kappa \sin\theta\, \partial_y g
    + \beta\, \partial_\theta g + \tfrac12 \partial_{\theta\theta} g = 0
    \quad \text{in } (D \setminus G) \times S^1,

with g = 1 on ∂G × S¹ and g = 0 where the process leaves D (eq. 7 with eq. 15's b, G, Σ;
β = 0 open loop, β = sat(∂θ log g) closed loop). The diffusion acts on θ only, so the
value 0 is attained only where the drift leaves D.

The discretisation is a monotone Markov chain approximation (Kushner and Dupuis) on
the nodes (x_i, y_j, θ_k), spacing h in x, y and h_θ in θ. The heading's unit vector is
split between the two lattice directions that bracket it, e_θ = α v₁ + β v₂ with
α, β ≥ 0 (:func:`heading_stencil`), and the chain jumps

* to p + h v₁ at rate ``κ α / (s₁ h)`` and to p + h v₂ at rate ``κ β / (s₂ h)``
  (upwind transport: the mean displacement per unit time is exactly κ e_θ),
* to θ_{k±1} at rate ``1/(2 h_θ²) + β_turn^±/h_θ`` (central ½∂θθ, upwind turn drift),

so that g = Σ (a/d) g_target with d the total rate (transition probabilities a/d ≥ 0:
0 ≤ g ≤ 1 and a discrete maximum principle). With ``directions = 4`` (v ∈ {±e_x, ±e_y})
this is the classical upwind scheme, whose crosswind numerical diffusion
κh|cos θ sin θ|(|cos θ| + |sin θ|) smears the paths that graze ∂G and ∂D. Splitting
between bracketing directions of a richer lattice (all primitive vectors of max-norm
≤ M) shrinks the crosswind part: it vanishes on the lattice headings and is of order
κh·|v|·sin²(gap) between them; the along-track part grows with |v| but only shifts
arrival times. 48 directions (M = 4) is the default, 16 (M = 2) the previous one
(measured errors: :mod:`navtool.core.pde_car`, docs/car.md).

Here s ∈ (0, 1] is the fraction of the segment p → p + h v at which it first meets ∂D
(value 0) or ∂G (value 1): the chain then jumps to that boundary point, at its true
position rather than to a staircase node (s = 1 for a regular step). Because D is convex
(a superellipse with p ≥ 2) a node inside D only references unknown nodes or boundary
values, and the exit condition holds exactly where the drift leaves D.

Storage is compact (what makes a 128²×64 solve fit in a few arrays): the rates of a
regular step depend on the heading only, so the scheme keeps them per heading
(``heading_rate``), the crossing fractions and boundary values per lattice direction
for the spatial nodes near ∂D and ∂G only (``fraction``, ``boundary_value``, rows
indexed by ``crossing_row``), and the turn drift β per node (closed loop only). The
compiled kernels (:mod:`navtool.core.pde_car_kernels`) form the transition
probabilities of a node on the fly; :func:`transition_probabilities` gives
them as full arrays (tests, the sparse matrix of :func:`scheme_matrix`).

Unknown nodes are the nodes in D \ Ḡ; the other nodes carry fixed values (1 in Ḡ,
0 outside D) and the identity row g = value.

Time cost (:mod:`navtool.core.time_cost`, docs/law.md). With the running cost
q + ½|ω|²/σ² the value is V = −log ψ, ψ = E[e^{−qτ}; reach G before ∂D] (Feynman–Kac
with killing). In canonical time t̃ = σ²t the killing rate is μ = q/σ² (the energy
½|ω|²/σ² dt is ½β² dt̃ with β = ω/σ², so the log transform is the canonical one), and
ψ solves the equation above with −μψ added. The chain gets the same term as a jump to
a cemetery state at rate μ: with d the total jump rate of a node (the chain's
interpolation interval is Δt = 1/d, Kushner–Dupuis)

.. math:: \psi(x) = \sum_y \frac{a(x, y)}{d(x) + \mu}\,\psi(y)
          = \frac{1}{1 + \mu\,\Delta t(x)} \sum_y p(x, y)\,\psi(y),

the exact killing of the continuous-time chain (the holding time is exponential with
rate d, the cemetery clock with rate μ), and 1/(1 + μΔt) = e^{−μΔt} + O(Δt²). The
chain stays monotone and becomes sub-stochastic (0 ≤ ψ ≤ g ≤ 1); every row gains
diagonal dominance μ/(d + μ), so none of the solvers converges slower. μ = 0 adds 0.0
to d: the paper's chain, bit for bit.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numba
import numpy as np

from navtool.core.grid import UniformGrid
from navtool.core.tables import CanonicalLeg

__all__ = [
    "CarScheme", "car_grid", "assemble_car_scheme", "scheme_matrix", "crossing_fractions",
    "lattice_directions", "heading_stencil", "transition_probabilities",
    "DEFAULT_DIRECTIONS",
]

_AXIS_TOL = 1e-12
DEFAULT_DIRECTIONS = 48
_MIN_FRACTION = 1e-6


def _nesting_multiple(cells: int) -> int:
    """2^k with 2^k | cells and cells/2^k >= 8 (at least 2): y cells are a multiple."""
    m = 2
    while cells % (2 * m) == 0 and cells // (2 * m) >= 8:
        m *= 2
    return m


def car_grid(leg: CanonicalLeg, cells: int, heading_cells: int) -> UniformGrid:
    """The node grid of a car table.

    x has ``cells`` cells over [−1, 1] (h = 2/cells); y the same spacing and the least
    number of cells covering [−b, b] that is a multiple of 2^k, the largest power of two
    with cells/2^k ≥ 8 (so the grids 2h, 4h, ... used by multigrid and Richardson
    extrapolation are nested), centred on 0; θ is periodic with ``heading_cells`` nodes
    at j·2π/n_θ.
    """
    if cells < 4 or cells % 2:
        raise ValueError(f"cells must be an even number >= 4, got {cells}")
    if heading_cells < 4:
        raise ValueError(f"heading_cells must be >= 4, got {heading_cells}")
    h = 2.0 / cells
    b = float(leg.semi_axes[1])
    m = _nesting_multiple(cells)
    ny_cells = m * int(np.ceil((2.0 * b / h - 1e-9) / m))
    ht = 2.0 * np.pi / heading_cells
    return UniformGrid(
        lower=(-1.0, -0.5 * ny_cells * h, 0.0),
        spacing=(h, h, ht),
        count=(cells + 1, ny_cells + 1, heading_cells),
        periodic=(False, False, True),
    )


@dataclass(frozen=True, eq=False)
class CarScheme:
    r"""The Markov chain g = P g + b, stored compactly.

    Attributes
    ----------
    grid
        Node grid (x, y, θ).
    unknown
        ``(nx, ny)`` mask of unknown nodes (in D \ Ḡ).
    fixed
        ``(nx, ny)`` values of the other nodes: 1 in Ḡ, 0 outside D.
    offsets
        ``(m, 2)`` lattice directions v used by the transport steps.
    heading_dirs
        ``(nθ, 2)`` indices into ``offsets`` of heading k's bracketing directions v₁, v₂.
    heading_rate
        ``(nθ, 2)`` regular-step rates κα/h, κβ/h of heading k (0 for an unused one).
    crossing_row
        ``(nx, ny)`` row of the node in ``fraction`` and ``boundary_value``: its own row
        for an unknown node with a crossing on some heading, else the last row (zeros).
    fraction
        ``(rows, m)`` crossing fraction s ∈ (0, 1] of the step along ``offsets[d]``
        from that node (0: a regular step to the lattice point).
    boundary_value
        ``(rows, m)`` the value (0 on ∂D, 1 on ∂G) where that step crosses.
    theta_rate
        1/(2 h_θ²), the rate of each heading jump from diffusion.
    turn_drift
        ``(nx, ny, nθ)`` canonical turn drift β (closed loop), or ``None``; it adds
        β⁺/h_θ to the jump to θ + h_θ and β⁻/h_θ to the jump to θ − h_θ.
    regular
        ``(nx, ny)``: unknown nodes with no crossing on any heading (their heading lines
        share one tridiagonal factorisation in the open loop).
    directions
        Number of lattice directions (see :func:`assemble_car_scheme`).
    kill_rate
        μ ≥ 0, the killing rate of the time cost (canonical units, 0: the paper's
        chain): it is added to every unknown node's total rate d, so the chain dies
        with probability μ/(d + μ) at each jump (module notes, "Time cost").
    """

    grid: UniformGrid
    unknown: np.ndarray
    fixed: np.ndarray
    offsets: np.ndarray
    heading_dirs: np.ndarray
    heading_rate: np.ndarray
    crossing_row: np.ndarray
    fraction: np.ndarray
    boundary_value: np.ndarray
    theta_rate: float
    turn_drift: np.ndarray | None
    regular: np.ndarray
    directions: int = DEFAULT_DIRECTIONS
    kill_rate: float = 0.0

    @property
    def shape(self) -> tuple[int, int, int]:
        """Grid shape (nx, ny, nθ)."""
        return self.grid.shape  # type: ignore[return-value]

    @property
    def n_unknowns(self) -> int:
        """Number of unknowns (unknown spatial nodes × headings)."""
        return int(self.unknown.sum()) * self.shape[2]

    @property
    def off1(self) -> np.ndarray:
        """``(nθ, 2)`` lattice offsets v₁ per heading."""
        return self.offsets[self.heading_dirs[:, 0]]

    @property
    def off2(self) -> np.ndarray:
        """``(nθ, 2)`` lattice offsets v₂ per heading."""
        return self.offsets[self.heading_dirs[:, 1]]

    def initial(self) -> np.ndarray:
        """Fixed values at fixed nodes, 0 at unknown nodes."""
        g = np.zeros(self.shape)
        g[~self.unknown] = self.fixed[~self.unknown][:, None]
        return g


_MAX_NORM = {8: 1, 16: 2, 32: 3, 48: 4, 80: 5, 96: 6, 144: 7, 176: 8}


def lattice_directions(count: int) -> np.ndarray:
    """The ``count`` transport directions, primitive lattice vectors sorted by angle.

    4: the axes (the classical upwind scheme); otherwise all primitive vectors with
    max(|m₁|, |m₂|) ≤ M: 8 (M = 1, the diagonals too), 16 (M = 2), 32 (3), 48 (4),
    80 (5), 96 (6), 144 (7), 176 (8).
    """
    if count == 4:
        vs = [(1, 0), (0, 1), (-1, 0), (0, -1)]
    elif count in _MAX_NORM:
        m = _MAX_NORM[count]
        vs = [(a, b) for a in range(-m, m + 1) for b in range(-m, m + 1)
              if (a, b) != (0, 0) and np.gcd(a, b) == 1]
    else:
        raise ValueError(f"directions must be 4 or one of {sorted(_MAX_NORM)}, got {count}")
    vs.sort(key=lambda v: np.mod(np.arctan2(v[1], v[0]), 2 * np.pi))
    return np.array(vs, dtype=np.int64)


def heading_stencil(theta: np.ndarray, directions: int):
    """Split each heading into the two lattice directions that bracket it.

    e_θ = α v₁ + β v₂ with α, β ≥ 0 and v₁, v₂ adjacent in angle among
    :func:`lattice_directions` (``directions`` = 4: the axes, the classical upwind
    scheme).

    Returns
    -------
    off1, off2 : numpy.ndarray
        ``(nθ, 2)`` integer offsets v₁, v₂.
    w1, w2 : numpy.ndarray
        ``(nθ,)`` weights α, β.
    """
    dirs = lattice_directions(directions)
    ang = np.mod(np.arctan2(dirs[:, 1], dirs[:, 0]), 2 * np.pi)
    th = np.mod(theta, 2 * np.pi)
    n = len(dirs)
    j = np.searchsorted(ang, th + 1e-13, side="right") - 1
    j = np.mod(j, n)
    v1, v2 = dirs[j], dirs[(j + 1) % n]
    e = np.column_stack([np.cos(th), np.sin(th)])
    det = v1[:, 0] * v2[:, 1] - v1[:, 1] * v2[:, 0]
    w1 = (e[:, 0] * v2[:, 1] - e[:, 1] * v2[:, 0]) / det
    w2 = (v1[:, 0] * e[:, 1] - v1[:, 1] * e[:, 0]) / det
    w1 = np.where(np.abs(w1) < _AXIS_TOL, 0.0, w1)
    w2 = np.where(np.abs(w2) < _AXIS_TOL, 0.0, w2)
    if np.any(w1 < 0) or np.any(w2 < 0):
        raise AssertionError("heading stencil weights must be >= 0")
    return v1.astype(np.int64), v2.astype(np.int64), w1, w2


@numba.njit(cache=True)
def _level(x, y, a, b, p):
    return abs(x / a) ** p + abs(y / b) ** p


@numba.njit(cache=True)
def _classify(xs, ys, a, b, p, cx, cy, r, unknown, fixed):
    """Mark the unknown nodes (in D, not in Ḡ); fixed = 1 in Ḡ, 0 elsewhere."""
    for i in range(xs.shape[0]):
        for j in range(ys.shape[0]):
            x = xs[i]
            y = ys[j]
            goal = (x - cx) ** 2 + (y - cy) ** 2 <= r * r
            unknown[i, j] = _level(x, y, a, b, p) < 1.0 and not goal
            fixed[i, j] = 1.0 if goal else 0.0


@numba.njit(cache=True)
def _crossings(xs, ys, h, a, b, p, cx, cy, r, unknown, fixed, offsets, fraction, value):
    """Fill fraction[i, j, d] (0: regular) and value[i, j, d] for every unknown node.

    The step p → p + h v meets ∂G at the least root t ∈ (0, 1] of |p + t h v − c| = r
    (the quadratic) and ∂D, when p + h v is outside D, at the unique t with
    F(p + t h v) = 1 (F convex along the segment, F(p) < 1; 60 bisections). A lattice
    point that is not an unknown node although the segment crosses nothing (on ∂D or
    ∂G up to rounding) ends the step on the boundary there (s = 1, its fixed value).
    """
    nx, ny = unknown.shape
    for i in range(nx):
        for j in range(ny):
            for d in range(offsets.shape[0]):
                fraction[i, j, d] = 0.0
                value[i, j, d] = 0.0
            if not unknown[i, j]:
                continue
            x = xs[i]
            y = ys[j]
            for d in range(offsets.shape[0]):
                vx = offsets[d, 0]
                vy = offsets[d, 1]
                sx = h * vx
                sy = h * vy
                wx = x - cx
                wy = y - cy
                qa = sx * sx + sy * sy
                qb = 2.0 * (wx * sx + wy * sy)
                qc = wx * wx + wy * wy - r * r
                disc = qb * qb - 4.0 * qa * qc
                tg = np.inf
                if disc >= 0.0:
                    t = (-qb - np.sqrt(disc)) / (2.0 * qa)
                    if t > 0.0 and t <= 1.0:
                        tg = t
                tw = np.inf
                if not _level(x + sx, y + sy, a, b, p) < 1.0:
                    lo = 0.0
                    hi = 1.0
                    for _ in range(60):
                        mid = 0.5 * (lo + hi)
                        if _level(x + mid * sx, y + mid * sy, a, b, p) < 1.0:
                            lo = mid
                        else:
                            hi = mid
                    tw = hi
                t = min(tw, tg)
                if t < np.inf:
                    fraction[i, j, d] = max(t, _MIN_FRACTION)
                    value[i, j, d] = 1.0 if tg <= tw else 0.0
                else:
                    ni = min(max(i + vx, 0), nx - 1)
                    nj = min(max(j + vy, 0), ny - 1)
                    if not unknown[ni, nj]:
                        fraction[i, j, d] = 1.0
                        value[i, j, d] = fixed[ni, nj]


def _classified_nodes(leg: CanonicalLeg, grid: UniformGrid):
    nx, ny = grid.shape[0], grid.shape[1]
    unknown = np.zeros((nx, ny), dtype=np.bool_)
    fixed = np.zeros((nx, ny))
    a, b = (float(v) for v in leg.semi_axes)
    c = leg.goal_center
    _classify(grid.axis(0), grid.axis(1), a, b, float(leg.exponent), float(c[0]),
              float(c[1]), float(leg.goal_radius), unknown, fixed)
    return unknown, fixed


def crossing_fractions(
    leg: CanonicalLeg, grid: UniformGrid, offsets: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    r"""Node classes and boundary crossings along lattice directions.

    Parameters
    ----------
    leg, grid
        The car leg and a grid from :func:`car_grid`.
    offsets
        ``(m, 2)`` integer lattice directions v.

    Returns
    -------
    unknown, fixed : numpy.ndarray
        ``(nx, ny)``: the unknown nodes (in D \ Ḡ) and the others' values (1 in Ḡ, 0
        outside D).
    fraction, value : numpy.ndarray
        ``(nx, ny, m)``: the fraction s ∈ (0, 1] of the segment from an unknown node p
        to p + h v at which it first meets ∂D (value 0) or ∂G (value 1), or 0 when the
        lattice point is reached first (a regular step).
    """
    unknown, fixed = _classified_nodes(leg, grid)
    nx, ny = unknown.shape
    m = offsets.shape[0]
    fraction = np.empty((nx, ny, m))
    value = np.empty((nx, ny, m))
    a, b = (float(v) for v in leg.semi_axes)
    c = leg.goal_center
    _crossings(grid.axis(0), grid.axis(1), float(grid.spacing[0]), a, b,
               float(leg.exponent), float(c[0]), float(c[1]), float(leg.goal_radius),
               unknown, fixed, np.ascontiguousarray(offsets, dtype=np.int64), fraction, value)
    return unknown, fixed, fraction, value


def _compact_crossings(fraction: np.ndarray, value: np.ndarray):
    """Rows of the nodes with a crossing, and a last all-zero row for every other node."""
    nx, ny, m = fraction.shape
    crossing = np.any(fraction > 0.0, axis=2)
    n = int(crossing.sum())
    row = np.full((nx, ny), n, dtype=np.int64)
    row[crossing] = np.arange(n)
    frac = np.zeros((n + 1, m))
    val = np.zeros((n + 1, m))
    frac[:n] = fraction[crossing]
    val[:n] = value[crossing]
    return crossing, row, frac, val


TurnDrift = Callable[[np.ndarray], np.ndarray] | np.ndarray


def _turn_drift_on_nodes(turn_drift: TurnDrift | None, grid: UniformGrid) -> np.ndarray | None:
    if turn_drift is None:
        return None
    if callable(turn_drift):
        nodes = grid.nodes().reshape(-1, 3)
        beta = np.asarray(turn_drift(nodes), dtype=float).reshape(grid.shape)
    else:
        beta = np.asarray(turn_drift, dtype=float)
        if beta.shape != grid.shape:
            raise ValueError(f"turn_drift array has shape {beta.shape}, grid {grid.shape}")
    if not np.all(np.isfinite(beta)):
        raise ValueError("turn_drift must be finite")
    return np.ascontiguousarray(beta)


def assemble_car_scheme(
    leg: CanonicalLeg, grid: UniformGrid, turn_drift: TurnDrift | None = None,
    directions: int = DEFAULT_DIRECTIONS,
) -> CarScheme:
    """The upwind Markov chain on ``grid`` (rates and boundary crossings).

    Parameters
    ----------
    leg
        A car leg (``model == "dubins"``), κ = ``leg.kappa``, killing rate μ =
        ``leg.mu`` (the time cost in canonical units, module notes).
    grid
        A grid from :func:`car_grid` (or a coarsening of one).
    turn_drift
        Canonical turn-rate drift β: a callable on canonical states ``(N, 3) -> (N,)``
        or an array of ``grid.shape``; ``None`` for the uncontrolled car.
    directions
        Number of lattice directions of the transport steps (:func:`lattice_directions`;
        4 is the classical upwind scheme, steps along the axes).

    Returns
    -------
    CarScheme
        The chain (see the module docstring for the rates).
    """
    if leg.model != "dubins":
        raise ValueError("assemble_car_scheme needs a car leg")
    kappa = float(leg.kappa)
    nt = grid.shape[2]
    h, ht = grid.spacing[0], grid.spacing[2]
    th = grid.axis(2)
    off1, off2, w1, w2 = heading_stencil(th, directions)
    used = sorted({tuple(int(a) for a in v) for v in np.vstack([off1[w1 > 0], off2[w2 > 0]])})
    index = {v: i for i, v in enumerate(used)}
    offsets = np.array(used, dtype=np.int64).reshape(-1, 2)
    heading_dirs = np.zeros((nt, 2), dtype=np.int64)
    heading_rate = np.zeros((nt, 2))
    for k in range(nt):
        for col, off, w in ((0, off1, w1), (1, off2, w2)):
            if w[k] > 0.0:
                heading_dirs[k, col] = index[(int(off[k, 0]), int(off[k, 1]))]
                heading_rate[k, col] = kappa * w[k] / h
    unknown, fixed, fraction, boundary_value = crossing_fractions(leg, grid, offsets)
    crossing, row, fraction, boundary_value = _compact_crossings(fraction, boundary_value)
    regular = unknown & ~crossing
    beta = _turn_drift_on_nodes(turn_drift, grid)
    return CarScheme(grid, unknown, fixed, offsets, heading_dirs, heading_rate, row,
                     fraction, boundary_value, 0.5 / ht**2, beta, regular, int(directions),
                     float(leg.mu))


def transition_probabilities(scheme: CarScheme) -> dict[str, np.ndarray]:
    """The chain's transition probabilities as full node arrays (tests, sparse matrix).

    Returns
    -------
    dict
        ``p1``, ``p2`` (to p + h v₁, p + h v₂; 0 where the step crosses a boundary),
        ``pm``, ``pp`` (to θ ∓ h_θ), ``b`` (one-step probability of reaching ∂G; the
        fixed value at fixed nodes) and ``diag`` (the total rate d, killing μ included;
        1 at fixed nodes), each ``(nx, ny, nθ)``. With μ > 0 the probabilities of a
        node sum to 1 − μ/d (the rest is the cemetery).
    """
    nx, ny, nt = scheme.shape
    ht = scheme.grid.spacing[2]
    total = np.zeros((nx, ny, nt))
    inflow = np.zeros((nx, ny, nt))
    p = [np.zeros((nx, ny, nt)), np.zeros((nx, ny, nt))]
    for k in range(nt):
        for col in range(2):
            rate = scheme.heading_rate[k, col]
            if rate == 0.0:
                continue
            d = scheme.heading_dirs[k, col]
            s = scheme.fraction[scheme.crossing_row, d]
            crossing = s > 0.0
            r = rate / np.where(crossing, s, 1.0)
            total[:, :, k] += r
            p[col][:, :, k] = np.where(crossing, 0.0, r)
            inflow[:, :, k] += np.where(
                crossing, r * scheme.boundary_value[scheme.crossing_row, d], 0.0)
    base = scheme.theta_rate
    if scheme.turn_drift is None:
        ap = np.full((nx, ny, nt), base)
        am = ap.copy()
    else:
        ap = base + np.maximum(scheme.turn_drift, 0.0) / ht
        am = base + np.maximum(-scheme.turn_drift, 0.0) / ht
    d = total + ap + am + scheme.kill_rate
    mask = scheme.unknown[:, :, None]
    return {
        "p1": np.where(mask, p[0] / d, 0.0),
        "p2": np.where(mask, p[1] / d, 0.0),
        "pp": np.where(mask, ap / d, 0.0),
        "pm": np.where(mask, am / d, 0.0),
        "b": np.where(mask, inflow / d, scheme.fixed[:, :, None]),
        "diag": np.where(mask, d, 1.0),
    }


def scheme_matrix(scheme: CarScheme):
    """The system (I − P) g_U = b_U over the unknowns, as a sparse matrix.

    Returns
    -------
    A : scipy.sparse.csr_matrix
        ``(n, n)`` with n = :attr:`CarScheme.n_unknowns`.
    rhs : numpy.ndarray
        ``(n,)``, the one-step probability of reaching ∂G.
    index : numpy.ndarray
        Flat (C-order) grid index of each unknown.
    """
    import scipy.sparse as sp

    tp = transition_probabilities(scheme)
    nx, ny, nt = scheme.shape
    full = np.broadcast_to(scheme.unknown[:, :, None], (nx, ny, nt))
    index = np.flatnonzero(full)
    pos = -np.ones(nx * ny * nt, dtype=np.int64)
    pos[index] = np.arange(index.size)
    i, j, k = np.unravel_index(index, (nx, ny, nt))
    rows = [np.arange(index.size)]
    cols = [np.arange(index.size)]
    vals = [np.ones(index.size)]
    off1, off2 = scheme.off1, scheme.off2

    def add(prob, ii, jj, kk):
        p = prob[i, j, k]
        nz = p != 0.0
        ii, jj = np.clip(ii, 0, nx - 1), np.clip(jj, 0, ny - 1)
        target = np.ravel_multi_index((ii[nz], jj[nz], kk[nz]), (nx, ny, nt))
        col = pos[target]
        if np.any(col < 0):
            raise AssertionError("scheme references a fixed node")
        rows.append(np.arange(index.size)[nz])
        cols.append(col)
        vals.append(-p[nz])

    add(tp["p1"], i + off1[k, 0], j + off1[k, 1], k)
    add(tp["p2"], i + off2[k, 0], j + off2[k, 1], k)
    add(tp["pp"], i, j, (k + 1) % nt)
    add(tp["pm"], i, j, (k - 1) % nt)
    A = sp.csr_matrix(
        (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
        shape=(index.size, index.size),
    )
    return A, tp["b"].ravel()[index].copy(), index
