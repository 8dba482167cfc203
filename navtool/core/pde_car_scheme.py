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
κh|cos θ sin θ|(|cos θ| + |sin θ|) smears the paths that graze ∂G and ∂D; with 16
directions (max-norm ≤ 2, the default) the crosswind diffusion vanishes on 16 headings
and is several times smaller between them (measured errors: :mod:`navtool.core.pde_car`).

Here s ∈ (0, 1] is the fraction of the segment p → p + h v at which it first meets ∂D
(value 0) or ∂G (value 1): the chain then jumps to that boundary point, at its true
position rather than to a staircase node (s = 1 for a regular step). Because D is convex
(a superellipse with p ≥ 2) a node inside D only references unknown nodes or boundary
values, and the exit condition holds exactly where the drift leaves D.

Unknown nodes are the nodes in D \ Ḡ; the other nodes carry fixed values (1 in Ḡ,
0 outside D) and the identity row g = value.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from navtool.core.grid import UniformGrid
from navtool.core.tables import CanonicalLeg

__all__ = [
    "CarScheme", "car_grid", "assemble_car_scheme", "scheme_matrix", "crossing_fractions",
    "lattice_directions", "heading_stencil", "DEFAULT_DIRECTIONS",
]

_AXIS_TOL = 1e-12
DEFAULT_DIRECTIONS = 16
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
    r"""The normalised linear system g = P g + b of the Markov chain.

    Attributes
    ----------
    grid
        Node grid (x, y, θ).
    unknown
        ``(nx, ny)`` mask of unknown nodes (in D \ Ḡ).
    fixed
        ``(nx, ny)`` values of the other nodes: 1 in Ḡ, 0 outside D.
    p1, p2, pm, pp
        Transition probabilities to the lattice points p + h v₁, p + h v₂ (the heading's
        bracketing directions) and to θ ∓ h_θ, shape ``(nx, ny, nθ)``; 0 where the step
        ends on a boundary.
    b
        Probability of jumping onto ∂G in one step (fixed value at fixed nodes).
    diag
        The unnormalised diagonal d (1 at fixed nodes): rows of the generator are d × rows
        of (I − P), which the multigrid uses to move residuals between grids.
    off1, off2
        ``(nθ, 2)`` lattice offsets v₁, v₂ per heading.
    directions
        Number of lattice directions (see :func:`assemble_car_scheme`).
    """

    grid: UniformGrid
    unknown: np.ndarray
    fixed: np.ndarray
    p1: np.ndarray
    p2: np.ndarray
    pm: np.ndarray
    pp: np.ndarray
    b: np.ndarray
    diag: np.ndarray
    off1: np.ndarray
    off2: np.ndarray
    directions: int = 4

    @property
    def shape(self) -> tuple[int, int, int]:
        """Grid shape (nx, ny, nθ)."""
        return self.grid.shape  # type: ignore[return-value]

    @property
    def n_unknowns(self) -> int:
        """Number of unknowns (unknown spatial nodes × headings)."""
        return int(self.unknown.sum()) * self.shape[2]

    def initial(self) -> np.ndarray:
        """Fixed values at fixed nodes, 0 at unknown nodes."""
        g = np.zeros(self.shape)
        g[~self.unknown] = self.fixed[~self.unknown][:, None]
        return g


def _wall_fraction(leg: CanonicalLeg, pts: np.ndarray, step: np.ndarray) -> np.ndarray:
    """First t in (0, 1] with p + t·step on ∂D (inf when p + step is still in D).

    F(p + t step) is convex in t and F(p) < 1, so the root is unique; bisection.
    """
    dom = leg.domain()
    out = np.full(pts.shape[0], np.inf)
    crosses = ~dom.contains(pts + step)
    if not crosses.any():
        return out
    p = pts[crosses]
    lo = np.zeros(p.shape[0])
    hi = np.ones(p.shape[0])
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        inside = dom.contains(p + mid[:, None] * step)
        lo = np.where(inside, mid, lo)
        hi = np.where(inside, hi, mid)
    out[crosses] = hi
    return out


def _goal_fraction(leg: CanonicalLeg, pts: np.ndarray, step: np.ndarray) -> np.ndarray:
    """First t in (0, 1] with |p + t·step − c| = r (inf if the segment misses Ḡ)."""
    w = pts - np.asarray(leg.goal_center)
    a = float(step @ step)
    bq = 2.0 * (w @ step)
    cq = np.sum(w * w, axis=1) - leg.goal_radius**2
    disc = bq * bq - 4.0 * a * cq
    out = np.full(pts.shape[0], np.inf)
    ok = disc >= 0.0
    t = (-bq[ok] - np.sqrt(disc[ok])) / (2.0 * a)
    tt = np.full(ok.sum(), np.inf)
    hit = (t > 0.0) & (t <= 1.0)
    tt[hit] = t[hit]
    out[ok] = tt
    return out


def lattice_directions(count: int) -> np.ndarray:
    """The ``count`` transport directions, primitive lattice vectors sorted by angle.

    4: the axes (the classical upwind scheme); 8: also the diagonals (max(|m₁|, |m₂|) ≤ 1);
    16: max(|m₁|, |m₂|) ≤ 2; 32: ≤ 3.
    """
    if count == 4:
        vs = [(1, 0), (0, 1), (-1, 0), (0, -1)]
    elif count in (8, 16, 32):
        m = {8: 1, 16: 2, 32: 3}[count]
        vs = [(a, b) for a in range(-m, m + 1) for b in range(-m, m + 1)
              if (a, b) != (0, 0) and np.gcd(a, b) == 1]
    else:
        raise ValueError(f"directions must be 4, 8, 16 or 32, got {count}")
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


def crossing_fractions(
    leg: CanonicalLeg, grid: UniformGrid, unknown: np.ndarray, fixed: np.ndarray,
    directions,
) -> dict[tuple[int, int], tuple[np.ndarray, np.ndarray]]:
    """Boundary crossings along lattice directions.

    Returns
    -------
    dict
        For each direction v (a tuple of two ints): ``(s, value)``, arrays ``(nx, ny)``.
        ``s`` is the fraction of the segment from an unknown node p to p + h v at which
        it first meets ∂D (value 0) or ∂G (value 1), or ``nan`` when the lattice point is
        reached first (a regular step). ``fixed`` holds the values of the nodes that are
        not unknown (used when a lattice point lies on a boundary up to rounding).
    """
    x, y = grid.axis(0), grid.axis(1)
    xx, yy = np.meshgrid(x, y, indexing="ij")
    idx = np.nonzero(unknown)
    pts = np.column_stack([xx[idx], yy[idx]])
    h = grid.spacing[0]
    nx, ny = unknown.shape
    out = {}
    for v in directions:
        v = (int(v[0]), int(v[1]))
        step = h * np.array(v, dtype=float)
        tw = _wall_fraction(leg, pts, step)
        tg = _goal_fraction(leg, pts, step)
        t = np.minimum(tw, tg)
        s = np.full(unknown.shape, np.nan)
        val = np.zeros(unknown.shape)
        hit = np.isfinite(t)
        s[idx[0][hit], idx[1][hit]] = np.maximum(t[hit], _MIN_FRACTION)
        val[idx[0][hit], idx[1][hit]] = (tg[hit] <= tw[hit]).astype(float)
        # a lattice point on ∂G or ∂D up to rounding: the step ends on the boundary
        ni = np.clip(idx[0] + v[0], 0, nx - 1)
        nj = np.clip(idx[1] + v[1], 0, ny - 1)
        missed = ~hit & ~unknown[ni, nj]
        s[idx[0][missed], idx[1][missed]] = 1.0
        val[idx[0][missed], idx[1][missed]] = fixed[ni[missed], nj[missed]]
        out[v] = (s, val)
    return out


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
    return beta


def assemble_car_scheme(
    leg: CanonicalLeg, grid: UniformGrid, turn_drift: TurnDrift | None = None,
    directions: int = DEFAULT_DIRECTIONS,
) -> CarScheme:
    """Transition probabilities of the upwind Markov chain on ``grid``.

    Parameters
    ----------
    leg
        A car leg (``model == "dubins"``), κ = ``leg.kappa``.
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
        The normalised system g = P g + b (see the module docstring for the rates).
    """
    if leg.model != "dubins":
        raise ValueError("assemble_car_scheme needs a car leg")
    kappa = float(leg.kappa)
    nx, ny, nt = grid.shape
    h, ht = grid.spacing[0], grid.spacing[2]
    x, y, th = grid.axes()
    xx, yy = np.meshgrid(x, y, indexing="ij")
    pos = np.column_stack([xx.ravel(), yy.ravel()])
    inside = leg.domain().contains(pos).reshape(nx, ny)
    c = np.asarray(leg.goal_center)
    in_goal = ((xx - c[0]) ** 2 + (yy - c[1]) ** 2) <= leg.goal_radius**2
    unknown = inside & ~in_goal
    fixed = np.where(in_goal, 1.0, 0.0)

    off1, off2, w1, w2 = heading_stencil(th, directions)
    used = {tuple(v) for v in np.vstack([off1[w1 > 0], off2[w2 > 0]])}
    cross = crossing_fractions(leg, grid, unknown, fixed, sorted(used))

    total = np.zeros((nx, ny, nt))
    p1 = np.zeros((nx, ny, nt))
    p2 = np.zeros((nx, ny, nt))
    inflow = np.zeros((nx, ny, nt))
    for k in range(nt):
        for off, w, p in ((off1, w1, p1), (off2, w2, p2)):
            if w[k] == 0.0:
                continue
            s, v = cross[(int(off[k, 0]), int(off[k, 1]))]
            regular = np.isnan(s)
            rate = kappa * w[k] / (h * np.where(regular, 1.0, s))
            total[:, :, k] += rate
            p[:, :, k] = np.where(regular, rate, 0.0)
            inflow[:, :, k] += np.where(regular, 0.0, rate * v)
    beta = _turn_drift_on_nodes(turn_drift, grid)
    base = 0.5 / ht**2
    if beta is None:
        ap = np.full((nx, ny, nt), base)
        am = ap.copy()
    else:
        ap = base + np.maximum(beta, 0.0) / ht
        am = base + np.maximum(-beta, 0.0) / ht
    d = total + ap + am
    mask = unknown[:, :, None]
    p1 = np.where(mask, p1 / d, 0.0)
    p2 = np.where(mask, p2 / d, 0.0)
    pp = np.where(mask, ap / d, 0.0)
    pm = np.where(mask, am / d, 0.0)
    b = np.where(mask, inflow / d, fixed[:, :, None])
    diag = np.where(mask, d, 1.0)
    return CarScheme(grid, unknown, fixed, p1, p2, pm, pp, b, diag, off1, off2, int(directions))


def scheme_matrix(scheme: CarScheme) -> tuple[sp.csr_matrix, np.ndarray, np.ndarray]:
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
    nx, ny, nt = scheme.shape
    full = np.broadcast_to(scheme.unknown[:, :, None], (nx, ny, nt))
    index = np.flatnonzero(full)
    pos = -np.ones(nx * ny * nt, dtype=np.int64)
    pos[index] = np.arange(index.size)
    i, j, k = np.unravel_index(index, (nx, ny, nt))
    rows = [np.arange(index.size)]
    cols = [np.arange(index.size)]
    vals = [np.ones(index.size)]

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

    add(scheme.p1, i + scheme.off1[k, 0], j + scheme.off1[k, 1], k)
    add(scheme.p2, i + scheme.off2[k, 0], j + scheme.off2[k, 1], k)
    add(scheme.pp, i, j, (k + 1) % nt)
    add(scheme.pm, i, j, (k - 1) % nt)
    A = sp.csr_matrix(
        (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
        shape=(index.size, index.size),
    )
    return A, scheme.b.ravel()[index].copy(), index
