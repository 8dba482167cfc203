"""Compiled kernels for the car's Markov chain system g = P g + r (see pde_car_scheme).

* :func:`line_sweep` — one Gauss–Seidel sweep that solves every heading line
  (x_i, y_j, ·) exactly: the periodic tridiagonal system
  g_k − p⁻_k g_{k−1} − p⁺_k g_{k+1} = r_k + p¹_k g(p + h v¹_k, θ_k) + p²_k g(p + h v²_k, θ_k)
  by the cyclic Thomas algorithm (Sherman–Morrison), visiting (i, j) in one of the four
  orders (±x, ±y) so that the upwind lattice points of one heading quadrant are fresh;
* :func:`apply_operator` and :func:`residual` — (I − P) g and r − (I − P) g;
* :func:`restrict` and :func:`prolong_add` — full weighting and bilinear interpolation in
  (x, y) between nested grids (2h → h), θ unchanged.

Arrays are ``(nx, ny, nθ)`` float64; fixed nodes are skipped (their rows are identities
handled by the caller).
"""

from __future__ import annotations

import numba
import numpy as np

__all__ = ["line_sweep", "apply_operator", "residual", "restrict", "prolong_add"]


@numba.njit(cache=True)
def _cyclic_solve(lo, up, rhs, out, bb, z, u, cp):
    """Solve x_k − lo_k x_{k−1} − up_k x_{k+1} = rhs_k (indices mod n).

    Strictly diagonally dominant when lo_k + up_k < 1 (the chain leaves the line with
    positive probability), so no pivoting is needed. Sherman–Morrison with γ = −1.
    """
    n = rhs.shape[0]
    a0 = -lo[0]  # coefficient of x_{n-1} in row 0
    cn = -up[n - 1]  # coefficient of x_0 in row n-1
    gamma = -1.0
    for k in range(n):
        bb[k] = 1.0
    bb[0] = 1.0 - gamma
    bb[n - 1] = 1.0 - a0 * cn / gamma
    # Thomas on the tridiagonal T: sub -lo[k] (k>=1), diag bb, super -up[k] (k<=n-2)
    u[0] = gamma
    for k in range(1, n - 1):
        u[k] = 0.0
    u[n - 1] = cn
    # forward elimination for both right-hand sides
    denom = bb[0]
    cp[0] = -up[0] / denom
    out[0] = rhs[0] / denom
    z[0] = u[0] / denom
    for k in range(1, n):
        sub = -lo[k]
        denom = bb[k] - sub * cp[k - 1]
        if k < n - 1:
            cp[k] = -up[k] / denom
        out[k] = (rhs[k] - sub * out[k - 1]) / denom
        z[k] = (u[k] - sub * z[k - 1]) / denom
    for k in range(n - 2, -1, -1):
        out[k] -= cp[k] * out[k + 1]
        z[k] -= cp[k] * z[k + 1]
    fact = (out[0] + a0 * out[n - 1] / gamma) / (1.0 + z[0] + a0 * z[n - 1] / gamma)
    for k in range(n):
        out[k] -= fact * z[k]


@numba.njit(cache=True)
def line_sweep(g, rhs, p1, p2, pm, pp, o1, o2, unknown, dir_i, dir_j):
    """One line Gauss–Seidel sweep in place (order ``dir_i``, ``dir_j`` = ±1)."""
    nx, ny, nt = g.shape
    r = np.empty(nt)
    sol = np.empty(nt)
    bb = np.empty(nt)
    z = np.empty(nt)
    u = np.empty(nt)
    cp = np.empty(nt)
    lo = np.empty(nt)
    up = np.empty(nt)
    for ii in range(nx):
        i = ii if dir_i > 0 else nx - 1 - ii
        for jj in range(ny):
            j = jj if dir_j > 0 else ny - 1 - jj
            if not unknown[i, j]:
                continue
            for k in range(nt):
                v = rhs[i, j, k]
                a = p1[i, j, k]
                if a != 0.0:
                    v += a * g[i + o1[k, 0], j + o1[k, 1], k]
                a = p2[i, j, k]
                if a != 0.0:
                    v += a * g[i + o2[k, 0], j + o2[k, 1], k]
                r[k] = v
                lo[k] = pm[i, j, k]
                up[k] = pp[i, j, k]
            _cyclic_solve(lo, up, r, sol, bb, z, u, cp)
            for k in range(nt):
                g[i, j, k] = sol[k]


@numba.njit(cache=True)
def apply_operator(g, p1, p2, pm, pp, o1, o2, unknown, out):
    """Compute out = (I − P) g on unknown nodes, 0 on fixed nodes."""
    nx, ny, nt = g.shape
    for i in range(nx):
        for j in range(ny):
            if not unknown[i, j]:
                for k in range(nt):
                    out[i, j, k] = 0.0
                continue
            for k in range(nt):
                v = g[i, j, k]
                km = k - 1 if k > 0 else nt - 1
                kp = k + 1 if k < nt - 1 else 0
                v -= pm[i, j, k] * g[i, j, km] + pp[i, j, k] * g[i, j, kp]
                a = p1[i, j, k]
                if a != 0.0:
                    v -= a * g[i + o1[k, 0], j + o1[k, 1], k]
                a = p2[i, j, k]
                if a != 0.0:
                    v -= a * g[i + o2[k, 0], j + o2[k, 1], k]
                out[i, j, k] = v


@numba.njit(cache=True)
def residual(g, rhs, p1, p2, pm, pp, o1, o2, unknown, out):
    """Compute out = rhs − (I − P) g on unknown nodes, 0 on fixed nodes."""
    apply_operator(g, p1, p2, pm, pp, o1, o2, unknown, out)
    nx, ny, nt = g.shape
    for i in range(nx):
        for j in range(ny):
            if unknown[i, j]:
                for k in range(nt):
                    out[i, j, k] = rhs[i, j, k] - out[i, j, k]


@numba.njit(cache=True)
def restrict(fine, diag_f, diag_c, unknown_c, out):
    """Full weighting of d_f·fine onto the coarse grid, divided by d_c (unknowns only).

    Rows of the normalised system are generator rows divided by d, so the residual is
    moved between grids in generator units: r_c = R(d_f r_f)/d_c.
    """
    nxc, nyc, nt = out.shape
    nxf, nyf = fine.shape[0], fine.shape[1]
    for ic in range(nxc):
        for jc in range(nyc):
            if not unknown_c[ic, jc]:
                for k in range(nt):
                    out[ic, jc, k] = 0.0
                continue
            for k in range(nt):
                out[ic, jc, k] = 0.0
            for di in range(-1, 2):
                i = 2 * ic + di
                if i < 0 or i >= nxf:
                    continue
                for dj in range(-1, 2):
                    j = 2 * jc + dj
                    if j < 0 or j >= nyf:
                        continue
                    w = (2 - abs(di)) * (2 - abs(dj)) / 16.0
                    for k in range(nt):
                        out[ic, jc, k] += w * diag_f[i, j, k] * fine[i, j, k]
            for k in range(nt):
                out[ic, jc, k] /= diag_c[ic, jc, k]


@numba.njit(cache=True)
def prolong_add(coarse, unknown_f, fine):
    """Add to fine the bilinear interpolation of coarse (nested nodes 2h → h), unknowns only."""
    nxf, nyf, nt = fine.shape
    for i in range(nxf):
        i0 = i // 2
        i1 = i0 + (i % 2)
        for j in range(nyf):
            if not unknown_f[i, j]:
                continue
            j0 = j // 2
            j1 = j0 + (j % 2)
            for k in range(nt):
                fine[i, j, k] += 0.25 * (
                    coarse[i0, j0, k] + coarse[i1, j0, k] + coarse[i0, j1, k] + coarse[i1, j1, k]
                )
