r"""Cut-cell (Shortley–Weller) geometry and the monotone operator on a node grid.

A canonical single-integrator leg (docs/design.md §3) has the domain
D = {x : F(x) = Σ_k |x_k/a_k|^p < 1} and the closed goal ball
G = {x : |x − c| ≤ ε}. Nodes of a uniform grid over the box Π_k [−a_k, a_k] are
*unknown* when they lie in D \ G, *outer* when F ≥ 1 (g = 0) and *goal* when in G
(g = 1).

From each unknown node, along each axis k and each direction s = ±1, the *arm* is the
distance to the next node (h_k), or, when the grid line leaves D \ G before that node,
the true distance θ h_k to the crossing (Shortley–Weller). Both crossings are exact:

* ∂D along axis k: only x_k changes, so the crossing is at
  x_k = s a_k (1 − Σ_{m≠k} |x_m/a_m|^p)^{1/p};
* ∂G: the smaller positive root t of |x + s t e_k − c|² = ε².

Because D is convex (p ≥ 1) a segment between two nodes inside D stays in D; a segment
between two nodes outside G can still clip the ball, and the ∂G test catches that.

:func:`assemble` builds the generator of the Markov chain approximation of
½Δu + β·∇u = 0 (paper eq. 7 with b = 0, G = I and, for the closed loop, the drift β),
multiplied by 2 (with the time cost of :mod:`navtool.core.time_cost`, −μu_0 is added):

.. math::

    \sum_k \Big[ \frac{2 (u_k^+ - u_0)}{h_k^+ (h_k^+ + h_k^-)}
                 + \frac{2 (u_k^- - u_0)}{h_k^- (h_k^+ + h_k^-)} \Big]
    + \sum_k 2 \Big[ \beta_k^+ \frac{u_k^+ - u_0}{h_k^+}
                    + \beta_k^- \frac{u_k^- - u_0}{h_k^-} \Big] = 0,

with β_k^± = max(±β_k, 0) (upwind) and u_k^± the neighbour value, or the boundary value
(0 on ∂D, 1 on ∂G) at a crossing. Every off-diagonal coefficient is ≥ 0 and the
diagonal is their sum, so the matrix is an M-matrix (a discrete maximum principle
holds and 0 ≤ u ≤ 1) and the coefficients, normalised, are transition probabilities
of a locally consistent Markov chain (Kushner–Dupuis). The diffusion part is exact for
quadratics, so its truncation error is O(h²) at regular nodes and O(h) at cut nodes,
which still gives O(h²) convergence of u (Shortley–Weller); the upwind drift is O(h).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from navtool.core.grid import UniformGrid

__all__ = ["CutCellGeometry", "build_geometry", "assemble", "gradient", "MIN_ARM_FRACTION"]

#: Arms shorter than this fraction of h are lengthened to it: the boundary moves by
#: less than 1e-8 h, far below the O(h²) truncation error, and no coefficient exceeds
#: 1e8 times a regular one.
MIN_ARM_FRACTION = 1e-8


@dataclass(frozen=True, eq=False)
class CutCellGeometry:
    """Node classes and Shortley–Weller arms on a grid.

    Parameters
    ----------
    grid
        The node grid (non-periodic, over the box Π_k [−a_k, a_k]).
    coords
        Node coordinates, one array of shape ``grid.shape`` per axis.
    inside
        F < 1 (open domain D).
    goal
        Nodes in the closed goal ball G.
    unknown
        ``inside & ~goal``: the nodes where the PDE is solved.
    arm
        Shape ``(d, 2, *grid.shape)``; ``arm[k, 0]`` towards −x_k, ``arm[k, 1]`` towards
        +x_k. Meaningful on unknown nodes.
    cut
        Same shape: whether that arm ends on ∂D or ∂G rather than at a node.
    arm_value
        Same shape: the boundary value at a cut arm's end (0 on ∂D, 1 on ∂G).
    index
        Unknown number of each node, −1 for known nodes.
    """

    grid: UniformGrid
    coords: tuple[np.ndarray, ...]
    inside: np.ndarray
    goal: np.ndarray
    unknown: np.ndarray
    arm: np.ndarray
    cut: np.ndarray
    arm_value: np.ndarray
    index: np.ndarray

    @property
    def n_unknown(self) -> int:
        """Number of unknowns."""
        return int(np.count_nonzero(self.unknown))


def _shift(a: np.ndarray, k: int, s: int) -> np.ndarray:
    """``out[i] = a[i + s e_k]`` (wrapping; only read at unknown nodes, never on the box edge)."""
    return np.roll(a, -s, axis=k)


def build_geometry(semi_axes, exponent: float, goal_center, goal_radius: float,
                   cells: tuple[int, ...]) -> CutCellGeometry:
    """Classify the nodes and compute the exact Shortley–Weller arms.

    Parameters
    ----------
    semi_axes
        a_k of the domain |x_1/a_1|^p + ... < 1 (1-D: the interval (−a_1, a_1)).
    exponent
        p ≥ 2 (ignored in 1-D).
    goal_center, goal_radius
        The closed goal ball.
    cells
        Number of cells per axis; axis k has nodes x_k = a_k (2j/n_k − 1), j = 0..n_k.

    Returns
    -------
    CutCellGeometry
    """
    a = np.asarray(semi_axes, dtype=float)
    d = a.size
    p = 2.0 if d == 1 else float(exponent)
    c = np.asarray(goal_center, dtype=float)
    eps = float(goal_radius)
    n = np.asarray(cells, dtype=int)
    spacing = 2.0 * a / n
    grid = UniformGrid(tuple(-a), tuple(spacing), tuple(int(v) + 1 for v in n), (False,) * d)
    axes = [a[k] * (2.0 * np.arange(n[k] + 1) / n[k] - 1.0) for k in range(d)]
    coords = tuple(np.meshgrid(*axes, indexing="ij"))
    terms = [np.abs(coords[k] / a[k]) ** p for k in range(d)]
    level = np.sum(terms, axis=0)
    inside = level < 1.0
    for k in range(d):  # the box edge is on or outside ∂D; make it so despite rounding
        edge = [slice(None)] * d
        for j in (0, -1):
            edge[k] = j
            inside[tuple(edge)] = False
    q = [coords[k] - c[k] for k in range(d)]
    r2 = np.sum([qk * qk for qk in q], axis=0)
    goal = r2 <= eps * eps
    unknown = inside & ~goal

    shape = grid.shape
    arm = np.empty((d, 2, *shape))
    cut = np.zeros((d, 2, *shape), dtype=bool)
    arm_value = np.zeros((d, 2, *shape))
    with np.errstate(invalid="ignore", divide="ignore"):
        for k in range(d):
            hk = spacing[k]
            rest = level - terms[k]
            tcross = a[k] * np.clip(1.0 - rest, 0.0, None) ** (1.0 / p)
            disc = eps * eps - (r2 - q[k] * q[k])
            root = np.sqrt(np.clip(disc, 0.0, None))
            for side, s in enumerate((-1, 1)):
                # ∂D: the neighbour is outside D (convexity: at most one crossing).
                cut_dom = ~_shift(inside, k, s)
                dist_dom = np.minimum(tcross - s * coords[k], hk)
                # ∂G: smaller positive root of t² + 2 s q_k t + |q|² − ε² = 0.
                t1 = -s * q[k] - root
                cut_goal = _shift(goal, k, s) | ((disc >= 0.0) & (t1 > 0.0) & (t1 <= hk))
                dist_goal = np.minimum(np.where(cut_goal, t1, hk), hk)
                dist_dom = np.where(cut_dom, dist_dom, np.inf)
                dist_goal = np.where(cut_goal, dist_goal, np.inf)
                is_cut = cut_dom | cut_goal
                dist = np.minimum(dist_dom, dist_goal)
                dist = np.where(is_cut, np.maximum(dist, MIN_ARM_FRACTION * hk), hk)
                arm[k, side] = dist
                cut[k, side] = is_cut
                arm_value[k, side] = np.where(dist_goal <= dist_dom, 1.0, 0.0)
    arm_value[~cut] = 0.0
    index = np.full(shape, -1, dtype=np.int64)
    index[unknown] = np.arange(int(np.count_nonzero(unknown)))
    return CutCellGeometry(grid, coords, inside, goal, unknown, arm, cut, arm_value, index)


def assemble(geom: CutCellGeometry, drift: np.ndarray | None = None,
             screening: float = 0.0) -> tuple[sp.csr_matrix, np.ndarray]:
    """Matrix A and right-hand side b of the monotone scheme (module docstring).

    The system is scaled by h_min²/2 (entries of order one); a uniform scale does not
    change the relative residual ‖A u − b‖/‖b‖.

    Parameters
    ----------
    geom
        Node classes and arms.
    drift
        Canonical drift β at the nodes, shape ``(d, *grid.shape)``, or None (Laplace).
    screening
        μ ≥ 0: the scheme of ½Δu + β·∇u − ½μu = 0 (the time cost of
        :mod:`navtool.core.time_cost`; the killed chain): μ is added to the (doubled)
        diagonal, which keeps the M-matrix and makes every row sum > 0.

    Returns
    -------
    A : scipy.sparse.csr_matrix
        An M-matrix: positive diagonal, non-positive off-diagonal entries, row sums ≥ 0.
    b : numpy.ndarray
        Boundary contributions (≥ 0), one per unknown.
    """
    d = geom.grid.ndim
    unk = geom.unknown
    rows_idx = geom.index[unk]
    n = rows_idx.size
    scale = 0.5 * min(geom.grid.spacing) ** 2
    diag = np.zeros(n)
    rhs = np.zeros(n)
    rows, cols, vals = [], [], []
    for k in range(d):
        hm = geom.arm[k, 0][unk]
        hp = geom.arm[k, 1][unk]
        for side, s in enumerate((-1, 1)):
            hs = hp if s > 0 else hm
            coef = 2.0 / (hs * (hm + hp))
            if drift is not None:
                bk = drift[k][unk]
                coef = coef + 2.0 * np.maximum(s * bk, 0.0) / hs
            coef = coef * scale
            diag += coef
            is_cut = geom.cut[k, side][unk]
            rhs += np.where(is_cut, coef * geom.arm_value[k, side][unk], 0.0)
            nb = _shift(geom.index, k, s)[unk]
            keep = ~is_cut
            rows.append(rows_idx[keep])
            cols.append(nb[keep])
            vals.append(-coef[keep])
    if screening > 0:
        diag += float(screening) * scale
    rows.append(rows_idx)
    cols.append(rows_idx)
    vals.append(diag)
    A = sp.csr_matrix(
        (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(n, n)
    )
    A.sum_duplicates()
    return A, rhs


def gradient(geom: CutCellGeometry, u: np.ndarray) -> np.ndarray:
    r"""∇u at unknown nodes by the three-point formula on the (cut) arms.

    With arms h⁻, h⁺ and end values u⁻, u⁺ (a node or a boundary crossing),

    .. math::

        \partial_k u \approx \frac{(h^-)^2 (u^+ - u_0) + (h^+)^2 (u_0 - u^-)}
                                     {h^+ h^- (h^+ + h^-)},

    exact for quadratics, so O(h²) even at cut nodes (it uses the true boundary value).

    Parameters
    ----------
    geom
        Node classes and arms.
    u
        Node values, shape ``grid.shape`` (known nodes hold their boundary values).

    Returns
    -------
    numpy.ndarray
        Shape ``(d, *grid.shape)``; zero at known nodes.
    """
    d = geom.grid.ndim
    out = np.zeros((d, *geom.grid.shape))
    unk = geom.unknown
    u0 = u[unk]
    for k in range(d):
        hm = geom.arm[k, 0][unk]
        hp = geom.arm[k, 1][unk]
        um = np.where(geom.cut[k, 0][unk], geom.arm_value[k, 0][unk], _shift(u, k, -1)[unk])
        up = np.where(geom.cut[k, 1][unk], geom.arm_value[k, 1][unk], _shift(u, k, 1)[unk])
        out[k][unk] = (hm * hm * (up - u0) + hp * hp * (u0 - um)) / (hp * hm * (hp + hm))
    return out
