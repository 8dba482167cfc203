r"""Compiled kernels for the car's Markov chain system g = P g + r (see pde_car_scheme).

The transition probabilities of a node are formed on the fly from the scheme's compact
storage (:class:`navtool.core.pde_car_scheme.CarScheme`): per-heading rates of a regular
step, per-node crossing fractions and boundary values, and the turn drift (closed loop).

* :func:`line_sweep` — one Gauss–Seidel sweep that solves every heading line
  (x_i, y_j, ·) exactly: the periodic tridiagonal system
  g_k − p⁻_k g_{k−1} − p⁺_k g_{k+1} = r_k + p¹_k g(p + h v¹_k, θ_k) + p²_k g(p + h v²_k, θ_k)
  by the cyclic Thomas algorithm (Sherman–Morrison), visiting (i, j) in one of the four
  orders (±x, ±y) so that the upwind lattice points of one heading quadrant are fresh.
  In the open loop every line without a boundary crossing has the same tridiagonal
  matrix, factorised once (:func:`regular_line_factor`);
* :func:`apply_operator`, :func:`residual` and :func:`boundary_rhs` — (I − P) g,
  r − (I − P) g and the one-step probability b of reaching ∂G;
* :func:`restrict` and :func:`prolong_add` — full weighting and bilinear interpolation in
  (x, y) between nested grids (2h → h), θ unchanged;
* :func:`log_derivative` — the control ∂θ log g by central differences;
* :func:`dot`, :func:`dot_b`, :func:`krylov_direction`, :func:`krylov_update` — the
  serial (so reproducible) reductions and fused updates of BiCGStab; :func:`copy_lines`
  — the extension of a field past ∂D.

Every kernel releases the GIL (two legs can be solved at once on two threads).
Arrays are C-contiguous ``(nx, ny, nθ)``, float64 (float32 for the V-cycle's work
arrays), addressed through flat views (the
lattice neighbour of heading k is a fixed flat offset); fixed nodes are skipped (their
rows are identities handled by the caller). ``chain`` is the tuple of
:func:`chain_arrays`, ``reg`` that of :func:`regular_line_factor`.
"""

from __future__ import annotations

import numba
import numpy as np

__all__ = [
    "chain_arrays", "regular_line_factor", "line_sweep", "apply_operator", "residual",
    "boundary_rhs", "restrict", "prolong_add", "log_derivative", "dot",
    "krylov_direction", "krylov_update", "copy_lines", "dot_b",
]


def chain_arrays(scheme) -> tuple:
    """The scheme's arrays in the order the kernels take them (``chain``).

    (unknown, regular, flat offsets of v₁, v₂ per heading ``(nθ, 2)``, direction
    indices ``(nθ, 2)``, regular rates ``(nθ, 2)``, crossing_row, fraction,
    boundary_value, 1/(2h_θ²), 1/h_θ, β (a dummy in the open loop), closed loop?,
    killing rate μ)
    """
    beta = scheme.turn_drift
    closed = beta is not None
    if beta is None:
        beta = np.zeros((1, 1, 1))
    _, ny, nt = scheme.shape
    off = scheme.offsets[scheme.heading_dirs]  # (nθ, 2, 2)
    flat = np.ascontiguousarray((off[:, :, 0] * ny + off[:, :, 1]) * nt, dtype=np.int64)
    ht = scheme.grid.spacing[2]
    return (scheme.unknown, scheme.regular, flat, scheme.heading_dirs,
            scheme.heading_rate, scheme.crossing_row, scheme.fraction, scheme.boundary_value,
            float(scheme.theta_rate), float(1.0 / ht), beta, bool(closed),
            float(scheme.kill_rate))


@numba.njit(inline="always")
def _probs(r1, s1, b1, r2, s2, b2, ap, am, kill):
    """(p₁, p₂, p⁻, p⁺, b, d) of a node from its rates (scalars only, so it inlines).

    r₁, r₂: regular-step rates of the heading; s₁, s₂: crossing fractions (0: regular);
    b₁, b₂: boundary values at the crossings; ap, am: heading jump rates; kill: the
    killing rate μ of the time cost (added to d; 0.0 leaves d bit for bit).
    """
    inflow = 0.0
    a1 = 0.0
    a2 = 0.0
    if s1 > 0.0:
        r1 = r1 / s1
        inflow += r1 * b1
    else:
        a1 = r1
    if s2 > 0.0:
        r2 = r2 / s2
        inflow += r2 * b2
    else:
        a2 = r2
    dd = r1 + r2 + ap + am + kill
    inv = 1.0 / dd
    return a1 * inv, a2 * inv, am * inv, ap * inv, inflow * inv, dd


@numba.njit(inline="always")
def _turn(base, inv_ht, bt):
    """Heading jump rates (to θ + h_θ, to θ − h_θ) for the turn drift bt (upwind)."""
    if bt > 0.0:
        return base + bt * inv_ht, base
    return base, base - bt * inv_ht


@numba.njit(inline="always")
def _node_probs(hd, hr, frac, bval, base, inv_ht, beta, closed, kill, rw, i, j, k):
    """:func:`_probs` of node (i, j, k) whose crossing row is ``rw`` (the chain's arrays)."""
    o1 = hd[k, 0]
    o2 = hd[k, 1]
    ap, am = _turn(base, inv_ht, beta[i, j, k] if closed else 0.0)
    return _probs(hr[k, 0], frac[rw, o1], bval[rw, o1], hr[k, 1], frac[rw, o2],
                  bval[rw, o2], ap, am, kill)


@numba.njit(cache=True, nogil=True)
def _factor(lo, up, cp, inv_den, z):
    """Factorise the cyclic system x_k − lo_k x_{k−1} − up_k x_{k+1} (indices mod n).

    Sherman–Morrison with γ = −1 (A = T + u vᵀ, u = (γ, 0, …, 0, −up_{n−1}),
    v = (1, 0, …, 0, −lo₀/γ)), Thomas on T. Strictly diagonally dominant when
    lo_k + up_k < 1 (the chain leaves the line, or dies, with positive probability), so no
    pivoting is needed. Fills cp, inv_den (T's LU), z = T⁻¹u; returns (a₀, 1 + vᵀz).
    """
    n = lo.shape[0]
    a0 = -lo[0]
    cn = -up[n - 1]
    # T: diag 1 except T₀₀ = 1 − γ = 2, T_{n−1,n−1} = 1 − a₀ cₙ/γ = 1 + a₀ cₙ
    inv_den[0] = 0.5
    cp[0] = -up[0] * 0.5
    z[0] = -0.5
    for k in range(1, n):
        bb = 1.0 if k < n - 1 else 1.0 + a0 * cn
        inv_den[k] = 1.0 / (bb + lo[k] * cp[k - 1])
        cp[k] = -up[k] * inv_den[k] if k < n - 1 else 0.0
        uk = 0.0 if k < n - 1 else cn
        z[k] = (uk + lo[k] * z[k - 1]) * inv_den[k]
    for k in range(n - 2, -1, -1):
        z[k] -= cp[k] * z[k + 1]
    return a0, 1.0 + z[0] - a0 * z[n - 1]


@numba.njit(inline="always")
def _solve_factored(lo, cp, inv_den, z, a0, den_sm, rhs, out):
    n = rhs.shape[0]
    out[0] = rhs[0] * inv_den[0]
    for k in range(1, n):
        out[k] = (rhs[k] + lo[k] * out[k - 1]) * inv_den[k]
    for k in range(n - 2, -1, -1):
        out[k] -= cp[k] * out[k + 1]
    fact = (out[0] - a0 * out[n - 1]) / den_sm
    for k in range(n):
        out[k] -= fact * z[k]


@numba.njit(cache=True, nogil=True)
def regular_line_factor(hr, base, kill=0.0):
    """Shared data of the open-loop lines without crossings (killing rate ``kill``).

    Returns ``(F, a₀, 1 + vᵀz)`` with ``F`` of shape ``(7, nθ)``: rows p₁, p₂, lo (= up),
    cp, inv_den, z of :func:`_factor`, and the total rate d.
    """
    nt = hr.shape[0]
    F = np.empty((7, nt))
    for k in range(nt):
        d = hr[k, 0] + hr[k, 1] + 2.0 * base + kill
        F[0, k] = hr[k, 0] / d
        F[1, k] = hr[k, 1] / d
        F[2, k] = base / d
        F[6, k] = d
    cp = np.empty(nt)
    inv_den = np.empty(nt)
    z = np.empty(nt)
    a0, den_sm = _factor(F[2], F[2], cp, inv_den, z)
    F[3] = cp
    F[4] = inv_den
    F[5] = z
    return F, a0, den_sm


@numba.njit(cache=True, nogil=True)
def line_sweep(g, rhs, chain, reg, dir_i, dir_j, rhs_is_b):
    """One line Gauss–Seidel sweep in place (order ``dir_i``, ``dir_j`` = ±1).

    With ``rhs_is_b`` the right-hand side is the scheme's b, formed on the fly (``rhs``
    is not read).
    """
    unknown, regular, fo, hd, hr, row, frac, bval, base, inv_ht, beta, closed, kill = chain
    F, a0r, densm = reg
    nx, ny, nt = g.shape
    gf = g.reshape(-1)
    rf = rhs.reshape(-1)
    r = np.empty(nt)
    sol = np.empty(nt)
    lo = np.empty(nt)
    up = np.empty(nt)
    cp = np.empty(nt)
    inv_den = np.empty(nt)
    z = np.empty(nt)
    fp1 = F[0]
    fp2 = F[1]
    flo = F[2]
    fcp = F[3]
    finv = F[4]
    fz = F[5]
    fo1 = fo[:, 0].copy()
    fo2 = fo[:, 1].copy()
    for ii in range(nx):
        i = ii if dir_i > 0 else nx - 1 - ii
        for jj in range(ny):
            j = jj if dir_j > 0 else ny - 1 - jj
            if not unknown[i, j]:
                continue
            b = (i * ny + j) * nt
            if regular[i, j] and not closed:
                for k in range(nt):
                    r[k] = (fp1[k] * gf[b + k + fo1[k]] + fp2[k] * gf[b + k + fo2[k]]
                            + (0.0 if rhs_is_b else rf[b + k]))
                _solve_factored(flo, fcp, finv, fz, a0r, densm, r, sol)
            else:
                rw = row[i, j]
                for k in range(nt):
                    p1, p2, pm, pp, bk, _ = _node_probs(
                        hd, hr, frac, bval, base, inv_ht, beta, closed, kill, rw, i, j, k)
                    v = bk if rhs_is_b else rf[b + k]
                    if p1 != 0.0:
                        v += p1 * gf[b + k + fo1[k]]
                    if p2 != 0.0:
                        v += p2 * gf[b + k + fo2[k]]
                    r[k] = v
                    lo[k] = pm
                    up[k] = pp
                a0, den_sm = _factor(lo, up, cp, inv_den, z)
                _solve_factored(lo, cp, inv_den, z, a0, den_sm, r, sol)
            for k in range(nt):
                gf[b + k] = sol[k]


@numba.njit(cache=True, nogil=True)
def apply_operator(g, chain, reg, out):
    """Compute out = (I − P) g on unknown nodes, 0 on fixed nodes."""
    unknown, regular, fo, hd, hr, row, frac, bval, base, inv_ht, beta, closed, kill = chain
    F = reg[0]
    fp1 = F[0]
    fp2 = F[1]
    flo = F[2]
    fo1 = fo[:, 0].copy()
    fo2 = fo[:, 1].copy()
    nx, ny, nt = g.shape
    gf = g.reshape(-1)
    of = out.reshape(-1)
    for i in range(nx):
        for j in range(ny):
            b = (i * ny + j) * nt
            if not unknown[i, j]:
                for k in range(nt):
                    of[b + k] = 0.0
            elif regular[i, j] and not closed:
                of[b] = (gf[b] - flo[0] * (gf[b + nt - 1] + gf[b + 1])
                         - fp1[0] * gf[b + fo1[0]] - fp2[0] * gf[b + fo2[0]])
                for k in range(1, nt - 1):
                    of[b + k] = (gf[b + k] - flo[k] * (gf[b + k - 1] + gf[b + k + 1])
                                 - fp1[k] * gf[b + k + fo1[k]] - fp2[k] * gf[b + k + fo2[k]])
                k = nt - 1
                of[b + k] = (gf[b + k] - flo[k] * (gf[b + k - 1] + gf[b])
                             - fp1[k] * gf[b + k + fo1[k]] - fp2[k] * gf[b + k + fo2[k]])
            else:
                rw = row[i, j]
                for k in range(nt):
                    km = k - 1 if k > 0 else nt - 1
                    kp = k + 1 if k < nt - 1 else 0
                    p1, p2, pm, pp, _, _ = _node_probs(
                        hd, hr, frac, bval, base, inv_ht, beta, closed, kill, rw, i, j, k)
                    v = gf[b + k] - pm * gf[b + km] - pp * gf[b + kp]
                    if p1 != 0.0:
                        v -= p1 * gf[b + k + fo1[k]]
                    if p2 != 0.0:
                        v -= p2 * gf[b + k + fo2[k]]
                    of[b + k] = v


@numba.njit(cache=True, nogil=True)
def residual(g, rhs, chain, reg, out, rhs_is_b):
    """Compute out = rhs − (I − P) g on unknown nodes, 0 on fixed nodes; returns ‖out‖².

    With ``rhs_is_b`` the right-hand side is the scheme's b, formed on the fly (``rhs``
    is not read).
    """
    apply_operator(g, chain, reg, out)
    unknown, regular, fo, hd, hr, row, frac, bval, base, inv_ht, beta, closed, kill = chain
    of = out.reshape(-1)
    rf = rhs.reshape(-1)
    nx, ny, nt = g.shape
    s = 0.0
    for i in range(nx):
        for j in range(ny):
            if not unknown[i, j]:
                continue
            b = (i * ny + j) * nt
            if not rhs_is_b:
                for k in range(nt):
                    v = rf[b + k] - of[b + k]
                    of[b + k] = v
                    s += v * v
            elif regular[i, j] and not closed:
                for k in range(nt):
                    v = -of[b + k]
                    of[b + k] = v
                    s += v * v
            else:
                rw = row[i, j]
                for k in range(nt):
                    bk = _node_probs(
                        hd, hr, frac, bval, base, inv_ht, beta, closed, kill, rw, i, j, k)[4]
                    v = bk - of[b + k]
                    of[b + k] = v
                    s += v * v
    return s


@numba.njit(cache=True, nogil=True)
def dot_b(v, chain):
    """Σ b·v over the nodes (b formed on the fly; 0 on regular and fixed nodes)."""
    unknown, regular, fo, hd, hr, row, frac, bval, base, inv_ht, beta, closed, kill = chain
    nx, ny, nt = v.shape
    s = 0.0
    for i in range(nx):
        for j in range(ny):
            if not unknown[i, j] or regular[i, j]:
                continue
            rw = row[i, j]
            for k in range(nt):
                bk = _node_probs(
                    hd, hr, frac, bval, base, inv_ht, beta, closed, kill, rw, i, j, k)[4]
                s += bk * v[i, j, k]
    return s


@numba.njit(cache=True, nogil=True)
def boundary_rhs(chain, out):
    """The one-step probability b of jumping onto ∂G (0 at fixed and regular nodes)."""
    unknown, regular, fo, hd, hr, row, frac, bval, base, inv_ht, beta, closed, kill = chain
    nx, ny, nt = out.shape
    for i in range(nx):
        for j in range(ny):
            for k in range(nt):
                out[i, j, k] = 0.0
            if not unknown[i, j] or regular[i, j]:
                continue
            rw = row[i, j]
            for k in range(nt):
                out[i, j, k] = _node_probs(
                    hd, hr, frac, bval, base, inv_ht, beta, closed, kill, rw, i, j, k)[4]


@numba.njit(cache=True, nogil=True)
def _line_rates(chain, i, j, out):
    """out[k] = d at node (i, j, k) (an unknown node), computed from the rates."""
    unknown, regular, fo, hd, hr, row, frac, bval, base, inv_ht, beta, closed, kill = chain
    nt = out.shape[0]
    rw = row[i, j]
    for k in range(nt):
        out[k] = _node_probs(
            hd, hr, frac, bval, base, inv_ht, beta, closed, kill, rw, i, j, k)[5]


@numba.njit(cache=True, nogil=True)
def restrict(fine, chain_f, reg_f, chain_c, out):
    """Full weighting of d_f·fine onto the coarse grid, divided by d_c (unknowns only).

    Rows of the normalised system are generator rows divided by d, so the residual is
    moved between grids in generator units: r_c = R(d_f r_f)/d_c.
    """
    unknown_f, regular_f, closed_f = chain_f[0], chain_f[1], chain_f[11]
    unknown_c = chain_c[0]
    nxc, nyc, nt = out.shape
    nxf, nyf = fine.shape[0], fine.shape[1]
    df = np.empty(nt)
    dc = np.empty(nt)
    acc = np.empty(nt)
    fdf = reg_f[0][6]
    for ic in range(nxc):
        for jc in range(nyc):
            for k in range(nt):
                out[ic, jc, k] = 0.0
            if not unknown_c[ic, jc]:
                continue
            for k in range(nt):
                acc[k] = 0.0
            for di in range(-1, 2):
                i = 2 * ic + di
                if i < 0 or i >= nxf:
                    continue
                for dj in range(-1, 2):
                    j = 2 * jc + dj
                    if j < 0 or j >= nyf or not unknown_f[i, j]:
                        continue
                    w = (2 - abs(di)) * (2 - abs(dj)) / 16.0
                    if regular_f[i, j] and not closed_f:
                        for k in range(nt):
                            acc[k] += w * fdf[k] * fine[i, j, k]
                    else:
                        _line_rates(chain_f, i, j, df)
                        for k in range(nt):
                            acc[k] += w * df[k] * fine[i, j, k]
            _line_rates(chain_c, ic, jc, dc)
            for k in range(nt):
                out[ic, jc, k] = acc[k] / dc[k]


@numba.njit(cache=True, nogil=True)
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


@numba.njit(cache=True, nogil=True)
def log_derivative(g, inv_2ht, floor, out):
    """out[i, j, k] = (log g_{k+1} − log g_{k−1}) · inv_2ht (periodic k), g floored."""
    nx, ny, nt = g.shape
    lg = np.empty(nt)
    for i in range(nx):
        for j in range(ny):
            for k in range(nt):
                lg[k] = np.log(max(g[i, j, k], floor))
            for k in range(nt):
                km = k - 1 if k > 0 else nt - 1
                kp = k + 1 if k < nt - 1 else 0
                out[i, j, k] = (lg[kp] - lg[km]) * inv_2ht


@numba.njit(cache=True, nogil=True)
def dot(a, b):
    """Σ a·b over all entries (serial, so the sum is reproducible)."""
    af = a.reshape(-1)
    bf = b.reshape(-1)
    s = 0.0
    for n in range(af.shape[0]):
        s += af[n] * bf[n]
    return s


@numba.njit(cache=True, nogil=True)
def krylov_direction(p, r, v, beta, omega):
    """Set p ← r + β (p − ω v) (BiCGStab's search direction), in place."""
    pf = p.reshape(-1)
    rf = r.reshape(-1)
    vf = v.reshape(-1)
    for n in range(pf.shape[0]):
        pf[n] = rf[n] + beta * (pf[n] - omega * vf[n])


@numba.njit(cache=True, nogil=True)
def krylov_update(x, u, r, w, a):
    """Set x ← x + a u and r ← r − a w, in place; returns ‖r‖² after the update."""
    xf = x.reshape(-1)
    uf = u.reshape(-1)
    rf = r.reshape(-1)
    wf = w.reshape(-1)
    s = 0.0
    for n in range(xf.shape[0]):
        xf[n] += a * uf[n]
        rn = rf[n] - a * wf[n]
        rf[n] = rn
        s += rn * rn
    return s


@numba.njit(cache=True, nogil=True)
def copy_lines(field, src_i, src_j, where):
    """field[i, j, :] ← field[src_i[i, j], src_j[i, j], :] where ``where[i, j]``, in place.

    The sources must not be targets (they are unknown nodes, the targets fixed ones).
    """
    nx, ny, nt = field.shape
    for i in range(nx):
        for j in range(ny):
            if where[i, j]:
                si = src_i[i, j]
                sj = src_j[i, j]
                for k in range(nt):
                    field[i, j, k] = field[si, sj, k]
