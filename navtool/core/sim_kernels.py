"""Compiled kernels of the closed-loop Monte Carlo: random numbers, control, one path.

Random numbers
    xoshiro256** (Blackman & Vigna) for 64-bit words, one independent stream per block
    of paths, and Doornik's 128-layer ziggurat (ZIGNOR, "An improved ziggurat method to
    generate normal random samples", 2005) for standard normals: one 64-bit word per
    normal in ~99% of draws (7 low bits pick the layer, the top 53 bits the abscissa).

Paths
    Each leg is simulated in its own canonical frame y = Rᵀ(x − o)/ℓ (the table's
    frame); the map is applied once at every switch. For the integrator, with
    Σ = σI, the canonical SDE is dy = Rᵀu/ℓ dt + (σ/ℓ) dW' with W' = RᵀW again a
    Brownian motion, so simulating in the canonical frame is exact in law. For the car,
    dx̃ = (v/ℓ) cos θ̃ dt, dθ̃ = ω dt + σ dW (θ̃ = θ − α).

Boundary monitoring (docs/design.md §4)
    Integrator: the Euler–Maruyama path is checked at the steps only, which misses
    excursions between steps and overstates success by O(√dt). Two corrections:

    * ``bridge`` (default): between two steps at distances e₀, e₁ from a boundary the
      Brownian bridge (the path given its end points; with the drift frozen over the
      step its law does not depend on the drift) crosses a flat boundary with
      probability exp(−2 e₀e₁/(s²dt)), s = σ/ℓ the canonical noise; a uniform draw
      decides, for ∂D and for ∂G. Distances to the superellipse are first order,
      (1 − F)/|∇F|. Valid also when the drift is large on the step's scale, e.g. the
      unbounded law σ²∇log g ~ σ²/dist next to ∂D.
    * ``shift`` (Gobet–Menozzi): the domain shrinks and the goal grows by
      δ = c₀·s·√dt with c₀ = −ζ(1/2)/√(2π) ≈ 0.5826 (docs/design.md §4); it assumes a drift
      that is smooth on the scale s√dt, so it over-corrects next to ∂D under the
      unbounded law (tests/test_simulate.py measures both).

    Both leave an O(dt) error for smooth data. Car: the noise drives only θ, so
    nᵀΣ = 0 on the walls and neither correction applies; the position is piecewise
    linear in time, the domain (p ≥ 2) and the goal disk are convex, and the crossing
    is located inside the step exactly for the goal (segment–disk) and by linear
    interpolation of F for the wall (a convex set cannot be left and re-entered along
    one segment).

Interpolation
    :func:`interp3` reproduces :func:`navtool.core.grid.interpolate_kernel` operation by
    operation (same order, so the same floating-point numbers) on scalars, without
    allocating and without passing arrays (numba reference-counts every array handed
    to a function, which cost ~4× the interpolation itself and serialised threads on
    the shared tables), so the kernel computes the control exactly as
    ``PlacedTable.input``.
"""

from __future__ import annotations

import numba
import numpy as np

__all__ = [
    "GM_CONSTANT",
    "normal_fill",
    "run_paths",
    "control_world",
    "SUCCESS",
    "EXIT",
    "TIMEOUT",
    "NOT_STARTED",
]

#: Gobet–Menozzi boundary-shift constant −ζ(1/2)/√(2π).
GM_CONSTANT = 0.5825971579390106

NOT_STARTED = 0
SUCCESS = 1
EXIT = 2
TIMEOUT = 3

TWO_PI = 2.0 * np.pi


def _ziggurat_tables(layers: int = 128, r: float = 3.442619855899,
                     v: float = 9.91256303526217e-3) -> tuple[np.ndarray, np.ndarray]:
    """Doornik's ZIGNOR tables: layer abscissae x_i and ratios x_{i+1}/x_i."""
    x = np.zeros(layers + 1)
    f = np.exp(-0.5 * r * r)
    x[0] = v / f
    x[1] = r
    x[layers] = 0.0
    for i in range(2, layers):
        x[i] = np.sqrt(-2.0 * np.log(v / x[i - 1] + f))
        f = np.exp(-0.5 * x[i] * x[i])
    ratio = x[1:] / x[:-1]
    return x, ratio


_ZX, _ZR = _ziggurat_tables()
_ZIG_R = 3.442619855899
_TO_UNIT = 1.0 / 9007199254740992.0  # 2**-53


@numba.njit(inline="always")
def _rotl(x, k):
    return (x << np.uint64(k)) | (x >> np.uint64(64 - k))


@numba.njit(inline="always")
def next_u64(s):
    """xoshiro256**: advance the 4-word state ``s`` in place and return a 64-bit word."""
    s0 = s[0]
    s1 = s[1]
    s2 = s[2]
    s3 = s[3]
    result = _rotl(s1 * np.uint64(5), 7) * np.uint64(9)
    t = s1 << np.uint64(17)
    s2 ^= s0
    s3 ^= s1
    s1 ^= s2
    s0 ^= s3
    s2 ^= t
    s3 = _rotl(s3, 45)
    s[0] = s0
    s[1] = s1
    s[2] = s2
    s[3] = s3
    return result


@numba.njit(inline="always")
def next_uniform(s):
    """Uniform double in [0, 1) from the top 53 bits."""
    return float(next_u64(s) >> np.uint64(11)) * _TO_UNIT


@numba.njit
def _normal_tail(s, negative):
    # Marsaglia's tail method beyond R (Doornik's DRanNormalTail).
    while True:
        x = np.log(1.0 - next_uniform(s)) / _ZIG_R
        y = np.log(1.0 - next_uniform(s))
        if -2.0 * y >= x * x:
            break
    return x - _ZIG_R if negative else _ZIG_R - x


@numba.njit(inline="always")
def next_normal(s):
    """Standard normal by the 128-layer ziggurat."""
    while True:
        w = next_u64(s)
        i = np.int64(w & np.uint64(127))
        u = 2.0 * (float(w >> np.uint64(11)) * _TO_UNIT) - 1.0
        if abs(u) < _ZR[i]:
            return u * _ZX[i]
        if i == 0:
            return _normal_tail(s, u < 0.0)
        x = u * _ZX[i]
        f0 = np.exp(-0.5 * (_ZX[i] * _ZX[i] - x * x))
        f1 = np.exp(-0.5 * (_ZX[i + 1] * _ZX[i + 1] - x * x))
        if f1 + next_uniform(s) * (f0 - f1) < 1.0:
            return x


@numba.njit(cache=True)
def normal_fill(state, out):
    """Fill ``out`` with standard normals from the stream ``state`` (4 uint64, updated)."""
    for i in range(out.shape[0]):
        out[i] = next_normal(state)


@numba.njit(inline="always")
def _axis(x, lower, spacing, count, periodic):
    # one axis of grid.interpolate_kernel: (i, i + 1, t) with its clamping / wrapping
    u = (x - lower) / spacing
    if periodic:
        i = int(np.floor(u))
        t = u - i
        i = i % count
        return i, (i + 1) % count, t
    if not (u > 0.0):  # also catches NaN
        u = 0.0
    top = count - 1.0
    if u > top:
        u = top
    i = int(np.floor(u))
    if i > count - 2:
        i = count - 2
    t = u - i
    return i, i + 1, t


@numba.njit(inline="always")
def interp3(fields, off, ncell, nf, ndim, l0, h0, n0, p0, l1, h1, n1, p1, l2, h2, n2, p2,
            x0, x1, x2):
    """Multilinear interpolation by the rule of ``grid.interpolate_kernel`` (≤ 3 axes).

    ``fields[off + f*ncell + flat]`` is field f (f < nf ≤ 3) at flat node index
    ``flat`` (C order); axis k has lower ``l_k``, spacing ``h_k``, ``n_k`` nodes and
    periodicity ``p_k``. Scalars in and out (no arrays but ``fields``), so the compiled
    loop pays no reference counting. The weights, the corner order (corner bit k set =
    upper node on axis k, corners ascending), the accumulation from 0.0 and the
    skipping of zero weights are those of the reference kernel: the same floating-point
    numbers. Returns three values (unused ones 0).
    """
    i0, j0, t0 = _axis(x0, l0, h0, n0, p0)
    v0 = 0.0
    v1 = 0.0
    v2 = 0.0
    if ndim == 1:
        for f in range(nf):
            base = off + f * ncell
            acc = 0.0
            ww = 1.0 - t0
            if ww != 0.0:
                acc += ww * fields[base + i0]
            ww = t0
            if ww != 0.0:
                acc += ww * fields[base + j0]
            if f == 0:
                v0 = acc
        return v0, v1, v2
    i1, j1, t1 = _axis(x1, l1, h1, n1, p1)
    if ndim == 2:
        w0 = (1.0 - t0) * (1.0 - t1)
        w1 = t0 * (1.0 - t1)
        w2 = (1.0 - t0) * t1
        w3 = t0 * t1
        for f in range(nf):
            base = off + f * ncell
            acc = 0.0
            ww = w0
            if ww != 0.0:
                acc += ww * fields[base + i0 * n1 + i1]
            ww = w1
            if ww != 0.0:
                acc += ww * fields[base + j0 * n1 + i1]
            ww = w2
            if ww != 0.0:
                acc += ww * fields[base + i0 * n1 + j1]
            ww = w3
            if ww != 0.0:
                acc += ww * fields[base + j0 * n1 + j1]
            if f == 0:
                v0 = acc
            elif f == 1:
                v1 = acc
        return v0, v1, v2
    i2, j2, t2 = _axis(x2, l2, h2, n2, p2)
    s1 = n2
    s0 = n1 * n2
    a0 = 1.0 - t0
    a1 = 1.0 - t1
    a2 = 1.0 - t2
    for f in range(nf):
        base = off + f * ncell
        acc = 0.0
        ww = a0 * a1 * a2
        if ww != 0.0:
            acc += ww * fields[base + i0 * s0 + i1 * s1 + i2]
        ww = t0 * a1 * a2
        if ww != 0.0:
            acc += ww * fields[base + j0 * s0 + i1 * s1 + i2]
        ww = a0 * t1 * a2
        if ww != 0.0:
            acc += ww * fields[base + i0 * s0 + j1 * s1 + i2]
        ww = t0 * t1 * a2
        if ww != 0.0:
            acc += ww * fields[base + j0 * s0 + j1 * s1 + i2]
        ww = a0 * a1 * t2
        if ww != 0.0:
            acc += ww * fields[base + i0 * s0 + i1 * s1 + j2]
        ww = t0 * a1 * t2
        if ww != 0.0:
            acc += ww * fields[base + j0 * s0 + i1 * s1 + j2]
        ww = a0 * t1 * t2
        if ww != 0.0:
            acc += ww * fields[base + i0 * s0 + j1 * s1 + j2]
        ww = t0 * t1 * t2
        if ww != 0.0:
            acc += ww * fields[base + j0 * s0 + j1 * s1 + j2]
        if f == 0:
            v0 = acc
        elif f == 1:
            v1 = acc
        else:
            v2 = acc
    return v0, v1, v2


@numba.njit(inline="always")
def grid_scalars(g_lower, g_spacing, g_count, g_periodic, leg):
    """Leg ``leg``'s grid as 12 scalars (axes beyond the grid's: dummies)."""
    nd = g_lower.shape[1]
    l0 = g_lower[leg, 0]
    h0 = g_spacing[leg, 0]
    n0 = g_count[leg, 0]
    p0 = g_periodic[leg, 0]
    l1, h1, n1, p1 = 0.0, 1.0, 2, False
    l2, h2, n2, p2 = 0.0, 1.0, 2, False
    if nd > 1:
        l1 = g_lower[leg, 1]
        h1 = g_spacing[leg, 1]
        n1 = g_count[leg, 1]
        p1 = g_periodic[leg, 1]
    if nd > 2:
        l2 = g_lower[leg, 2]
        h2 = g_spacing[leg, 2]
        n2 = g_count[leg, 2]
        p2 = g_periodic[leg, 2]
    return l0, h0, n0, p0, l1, h1, n1, p1, l2, h2, n2, p2


@numba.njit(inline="always")
def integrator_input(c0, c1, c2, d, s2, ell, bound, saturate):
    """Canonical drift of u = sat(σ² R c/ℓ): (b0, b1, b2, cost rate, ‖u‖, saturated).

    ‖u*‖ = σ²‖c‖/ℓ; u = u*·min(1, B/‖u*‖) (radial, as ``SingleIntegrator.saturate``);
    the canonical drift is Rᵀu/ℓ = σ² c·fac/ℓ²; the cost rate ½‖u‖²/σ².
    """
    n2 = c0 * c0
    if d > 1:
        n2 += c1 * c1
    if d > 2:
        n2 += c2 * c2
    unorm = s2 * np.sqrt(n2) / ell
    fac = 1.0
    if saturate and bound < unorm:
        fac = bound / max(unorm, 1e-300)
    k = s2 * fac / (ell * ell)
    unorm *= fac
    return c0 * k, c1 * k, c2 * k, 0.5 * unorm * unorm / s2, unorm, fac < 1.0


@numba.njit(inline="always")
def car_input(c0, s2, bound, saturate):
    """Turn rate ω = clip(σ² c, ±ω_max): (ω, cost rate ½ω²/σ², |ω|, saturated)."""
    om = s2 * c0
    sat = False
    if saturate:
        if om > bound:
            om = bound
            sat = True
        elif om < -bound:
            om = -bound
            sat = True
    return om, 0.5 * om * om / s2, abs(om), sat


@numba.njit(inline="always")
def _level(y, semi, expo, pint, d):
    # F(y) = Σ |y_k/a_k|^p (superellipse.py)
    f = 0.0
    for k in range(d):
        t = abs(y[k] / semi[k])
        if pint == 2:
            f += t * t
        elif pint == 4:
            t2 = t * t
            f += t2 * t2
        elif pint > 0:
            tp = 1.0
            for _ in range(pint):
                tp *= t
            f += tp
        else:
            f += t**expo
    return f


@numba.njit(inline="always")
def level3(y0, y1, y2, ia0, ia1, ia2, expo, pint):
    """F = Σ |y_k/a_k|^p on scalars (``ia_k`` = 1/a_k, 0 for missing axes)."""
    t0 = abs(y0 * ia0)
    t1 = abs(y1 * ia1)
    t2 = abs(y2 * ia2)
    if pint == 2:
        return t0 * t0 + t1 * t1 + t2 * t2
    if pint == 4:
        return (t0 * t0) ** 2 + (t1 * t1) ** 2 + (t2 * t2) ** 2
    return t0**expo + t1**expo + t2**expo


@numba.njit(inline="always")
def grad_norm3(y0, y1, y2, ia0, ia1, ia2, expo):
    """|∇F| on scalars: ∂_k F = p |y_k/a_k|^{p−1}/a_k (up to sign)."""
    g0 = expo * abs(y0 * ia0) ** (expo - 1.0) * ia0
    g1 = expo * abs(y1 * ia1) ** (expo - 1.0) * ia1
    g2 = expo * abs(y2 * ia2) ** (expo - 1.0) * ia2
    return np.sqrt(g0 * g0 + g1 * g1 + g2 * g2)


@numba.njit(inline="always")
def _to_canonical(kind, d, leg, xw, y, offs, rot, scale, angle):
    for k in range(d):
        acc = 0.0
        for j in range(d):
            acc += (xw[j] - offs[leg, j]) * rot[leg, j, k]
        y[k] = acc / scale[leg]
    if kind == 1:
        y[2] = (xw[2] - angle[leg]) % TWO_PI


@numba.njit(inline="always")
def _to_world(kind, d, leg, y, xw, offs, rot, scale, angle):
    for j in range(d):
        acc = 0.0
        for k in range(d):
            acc += rot[leg, j, k] * y[k]
        xw[j] = offs[leg, j] + scale[leg] * acc
    if kind == 1:
        xw[2] = (y[2] + angle[leg]) % TWO_PI


@numba.njit(cache=True)
def control_world(kind, d, m, leg, states, offs, rot, scale, angle, fields, f_off, f_ncell,
                  g_lower, g_spacing, g_count, g_periodic, lscale, sigma, bound, saturate,
                  out):
    """Applied world inputs at world states, by the kernel's own code path (for tests)."""
    ns = g_lower.shape[1]
    y = np.zeros(3)
    l0, h0, n0, p0, l1, h1, n1, p1, l2, h2, n2, p2 = grid_scalars(
        g_lower, g_spacing, g_count, g_periodic, leg)
    s2 = sigma * sigma
    for p in range(states.shape[0]):
        _to_canonical(kind, d, leg, states[p], y, offs, rot, scale, angle)
        z2 = y[2] * lscale[leg, 2] if kind == 0 else y[2]
        v0, v1, v2 = interp3(fields, f_off[leg], f_ncell[leg], m, ns, l0, h0, n0, p0,
                             l1, h1, n1, p1, l2, h2, n2, p2, y[0] * lscale[leg, 0],
                             y[1] * lscale[leg, 1], z2)
        if kind == 0:
            v0 *= lscale[leg, 0]
            v1 *= lscale[leg, 1]
            v2 *= lscale[leg, 2]
            b0, b1, b2, _, _, _ = integrator_input(v0, v1, v2, d, s2, scale[leg], bound,
                                                   saturate)
            for j in range(d):
                acc = rot[leg, j, 0] * b0
                if d > 1:
                    acc += rot[leg, j, 1] * b1
                if d > 2:
                    acc += rot[leg, j, 2] * b2
                out[p, j] = acc * scale[leg]
        else:
            om, _, _, _ = car_input(v0, s2, bound, saturate)
            out[p, 0] = om


@numba.njit
def _record(p, kind, d, m, leg, y, point, drift, offs, rot, scale, angle, t_now,
            rec_states, rec_inputs, rec_t, rec_leg, rec_count, rec_meta):
    # rec_meta[p] = (stride, tick); decimate by two when full.
    ns = rec_states.shape[2]
    cap = rec_t.shape[1]
    if rec_count[p] >= cap:
        half = cap // 2
        for q in range(half):
            for k in range(ns):
                rec_states[p, q, k] = rec_states[p, 2 * q, k]
            for k in range(m):
                rec_inputs[p, q, k] = rec_inputs[p, 2 * q, k]
            rec_t[p, q] = rec_t[p, 2 * q]
            rec_leg[p, q] = rec_leg[p, 2 * q]
        rec_count[p] = half
        rec_meta[p, 0] *= 2
    if rec_meta[p, 1] % rec_meta[p, 0] == 0:
        q = rec_count[p]
        _to_world(kind, d, leg, y, point, offs, rot, scale, angle)
        for k in range(ns):
            rec_states[p, q, k] = point[k]
        if kind == 0:
            for jj in range(d):
                acc = 0.0
                for k in range(d):
                    acc += rot[leg, jj, k] * drift[k]
                rec_inputs[p, q, jj] = acc * scale[leg]
        else:
            rec_inputs[p, q, 0] = drift[2]
        rec_t[p, q] = t_now
        rec_leg[p, q] = leg
        rec_count[p] = q + 1
    rec_meta[p, 1] += 1


@numba.njit
def _leg_integrator(p, d, m, leg, y, st, offs, rot, scale, angle, semi, expo, pint, gmax,
                    goal_c, goal_r, g_lower, g_spacing, g_count, g_periodic, f_off, f_ncell,
                    fields, lscale, sigma, bound, controlled, saturate, dt, hold, cap, shift,
                    bridge, t0,
                    point, cvals, drift, idx, idx1, wts, strides,
                    rec_states, rec_inputs, rec_t, rec_leg, rec_count, rec_meta):
    """One integrator leg from canonical y (updated). Returns (outcome, steps, cost, umax, sat)."""
    ell = scale[leg]
    s2 = sigma * sigma
    ampl = sigma / ell * np.sqrt(dt)
    foff = f_off[leg]
    fnc = f_ncell[leg]
    gl0, gh0, gn0, gp0, gl1, gh1, gn1, gp1, gl2, gh2, gn2, gp2 = grid_scalars(
        g_lower, g_spacing, g_count, g_periodic, leg)
    la0 = lscale[leg, 0]
    la1 = lscale[leg, 1]
    la2 = lscale[leg, 2]
    a0 = 1.0 / semi[leg, 0]
    a1 = 1.0 / semi[leg, 1] if d > 1 else 0.0
    a2 = 1.0 / semi[leg, 2] if d > 2 else 0.0
    pe = expo[leg]
    pi = pint[leg]
    c0 = goal_c[leg, 0]
    c1 = goal_c[leg, 1] if d > 1 else 0.0
    c2 = goal_c[leg, 2] if d > 2 else 0.0
    gr = goal_r[leg]
    dlt = shift[leg]
    grs = (gr + dlt) * (gr + dlt)
    fthr = 1.0 - dlt * gmax[leg]
    y0 = y[0]
    y1 = y[1] if d > 1 else 0.0
    y2 = y[2] if d > 2 else 0.0
    r2 = (y0 - c0) ** 2 + (y1 - c1) ** 2 + (y2 - c2) ** 2
    if r2 <= gr * gr:
        return SUCCESS, 0, 0.0, 0.0, 0.0
    f = _level(y, semi[leg], pe, pi, d)
    if f >= 1.0:
        return EXIT, 0, 0.0, 0.0, 0.0
    # Brownian-bridge monitoring: between two steps at distances e0, e1 from a flat
    # boundary the bridge crosses it with probability exp(-2 e0 e1 / (s^2 dt)),
    # whatever the (frozen) drift. It is drawn when e0 e1 < 25 s^2 dt (below that
    # the probability is < e^-50). Wall distances are computed within `near` of the
    # wall and set to `near` (a lower bound) beyond, which can only overstate exits,
    # and only after a jump of > near = 10 s sqrt(dt) in one step.
    inv_var = 2.0 / (ampl * ampl)
    near = 10.0 * ampl
    small = 25.0 * ampl * ampl
    fnear = 1.0 - near * gmax[leg]
    eg0 = np.sqrt(r2) - gr
    ew0 = near
    if f >= fnear:
        ew0 = (1.0 - f) / max(grad_norm3(y0, y1, y2, a0, a1, a2, pe), 1e-300)
    n_record = rec_count.shape[0]
    steps = 0
    countdown = 0
    c_acc = 0.0
    s_acc = 0.0
    u_hi = 0.0
    rate = 0.0
    sat = False
    b0 = 0.0
    b1 = 0.0
    b2 = 0.0
    res = NOT_STARTED
    while True:
        if countdown == 0:
            countdown = hold
            if controlled:
                v0, v1, v2 = interp3(fields, foff, fnc, m, d, gl0, gh0, gn0, gp0, gl1,
                                     gh1, gn1, gp1, gl2, gh2, gn2, gp2, la0 * y0, la1 * y1,
                                     la2 * y2)
                e0, e1, e2, rate, unorm, sat = integrator_input(la0 * v0, la1 * v1,
                                                                la2 * v2, d, s2, ell,
                                                                bound, saturate)
                drift[0] = e0
                drift[1] = e1
                drift[2] = e2
                b0 = e0 * dt
                b1 = e1 * dt
                b2 = e2 * dt
                if unorm > u_hi:
                    u_hi = unorm
            if p < n_record:
                y[0] = y0
                if d > 1:
                    y[1] = y1
                if d > 2:
                    y[2] = y2
                _record(p, 0, d, m, leg, y, point, drift, offs, rot, scale, angle,
                        t0 + steps * dt, rec_states, rec_inputs, rec_t, rec_leg, rec_count,
                        rec_meta)
        countdown -= 1
        steps += 1
        y0 += b0 + ampl * next_normal(st)
        if d > 1:
            y1 += b1 + ampl * next_normal(st)
        if d > 2:
            y2 += b2 + ampl * next_normal(st)
        c_acc += rate
        if sat:
            s_acc += dt
        e0 = y0 - c0
        e1 = y1 - c1
        e2 = y2 - c2
        r2 = e0 * e0 + e1 * e1 + e2 * e2
        if r2 <= grs:
            res = SUCCESS
            break
        if bridge:
            eg1 = np.sqrt(r2) - gr
            if eg0 * eg1 < small:
                if next_uniform(st) < np.exp(-eg0 * eg1 * inv_var):
                    res = SUCCESS
                    break
            eg0 = eg1
        f = level3(y0, y1, y2, a0, a1, a2, pe, pi)
        if bridge:
            if f >= 1.0:
                res = EXIT
                break
            ew1 = near
            if f >= fnear:
                ew1 = (1.0 - f) / max(grad_norm3(y0, y1, y2, a0, a1, a2, pe), 1e-300)
            if ew0 * ew1 < small:
                if next_uniform(st) < np.exp(-ew0 * ew1 * inv_var):
                    res = EXIT
                    break
            ew0 = ew1
        elif f >= fthr:
            # outside the domain shrunk by dlt (first-order distance (1 − F)/|∇F|)
            if f >= 1.0 or (1.0 - f) < dlt * grad_norm3(y0, y1, y2, a0, a1, a2, pe):
                res = EXIT
                break
        if steps >= cap:
            res = TIMEOUT
            break
    if res == SUCCESS:
        rr = np.sqrt(r2)
        if rr > 0.0:
            y0 = c0 + (y0 - c0) * (gr / rr)
            y1 = c1 + (y1 - c1) * (gr / rr)
            y2 = c2 + (y2 - c2) * (gr / rr)
    y[0] = y0
    if d > 1:
        y[1] = y1
    if d > 2:
        y[2] = y2
    return res, steps, c_acc * dt, u_hi, s_acc


@numba.njit
def _leg_car(p, leg, y, st, offs, rot, scale, angle, semi, expo, pint,
             goal_c, goal_r, g_lower, g_spacing, g_count, g_periodic, f_off, f_ncell,
             fields, lscale, sigma, speed, bound, controlled, saturate, dt, hold, cap, t0,
             point, cvals, drift, idx, idx1, wts, strides,
             rec_states, rec_inputs, rec_t, rec_leg, rec_count, rec_meta):
    """One car leg from canonical (x, y, θ) (updated). Returns (outcome, time, cost, umax, sat)."""
    ell = scale[leg]
    s2 = sigma * sigma
    ampl = sigma * np.sqrt(dt)
    vdt = speed / ell * dt
    foff = f_off[leg]
    fnc = f_ncell[leg]
    gl0, gh0, gn0, gp0, gl1, gh1, gn1, gp1, gl2, gh2, gn2, gp2 = grid_scalars(
        g_lower, g_spacing, g_count, g_periodic, leg)
    a = semi[leg]
    pe = expo[leg]
    pi = pint[leg]
    gx = goal_c[leg, 0]
    gy = goal_c[leg, 1]
    gr = goal_r[leg]
    if (y[0] - gx) ** 2 + (y[1] - gy) ** 2 <= gr * gr:
        return SUCCESS, 0.0, 0.0, 0.0, 0.0
    ia0 = 1.0 / a[0]
    ia1 = 1.0 / a[1]
    if level3(y[0], y[1], 0.0, ia0, ia1, 0.0, pe, pi) >= 1.0:
        return EXIT, 0.0, 0.0, 0.0, 0.0
    n_record = rec_count.shape[0]
    steps = 0
    countdown = 0
    c_acc = 0.0
    s_acc = 0.0
    u_hi = 0.0
    rate = 0.0
    sat = False
    om_dt = 0.0
    frac = 1.0
    res = NOT_STARTED
    x0 = y[0]
    y0 = y[1]
    th0 = y[2]
    while True:
        if countdown == 0:
            countdown = hold
            if controlled:
                v0, _, _ = interp3(fields, foff, fnc, 1, 3, gl0, gh0, gn0, gp0, gl1, gh1,
                                   gn1, gp1, gl2, gh2, gn2, gp2, lscale[leg, 0] * y[0],
                                   lscale[leg, 1] * y[1], y[2] % TWO_PI)
                om, rate, unorm, sat = car_input(v0, s2, bound, saturate)
                drift[2] = om
                om_dt = om * dt
                if unorm > u_hi:
                    u_hi = unorm
            if p < n_record:
                _record(p, 1, 2, 1, leg, y, point, drift, offs, rot, scale, angle,
                        t0 + steps * dt, rec_states, rec_inputs, rec_t, rec_leg, rec_count,
                        rec_meta)
        countdown -= 1
        steps += 1
        x0 = y[0]
        y0 = y[1]
        th0 = y[2]
        dx = vdt * np.cos(th0)
        dy = vdt * np.sin(th0)
        th1 = th0 + om_dt + ampl * next_normal(st)
        y[0] = x0 + dx
        y[1] = y0 + dy
        y[2] = th1
        # first crossing of the goal circle along the chord
        ox = x0 - gx
        oy = y0 - gy
        qa = dx * dx + dy * dy
        qb = ox * dx + oy * dy
        qc = ox * ox + oy * oy - gr * gr
        sg = 2.0
        disc = qb * qb - qa * qc
        if disc >= 0.0 and qa > 0.0:
            root = (-qb - np.sqrt(disc)) / qa
            if 0.0 <= root <= 1.0:
                sg = root
        f1 = level3(x0 + dx, y0 + dy, 0.0, ia0, ia1, 0.0, pe, pi)
        sd = 2.0
        if f1 >= 1.0:
            f0 = level3(x0, y0, 0.0, ia0, ia1, 0.0, pe, pi)
            sd = (1.0 - f0) / (f1 - f0) if f1 > f0 else 1.0
        if sg <= 1.0 and sg <= sd:
            res = SUCCESS
            frac = sg
        elif sd <= 1.0:
            res = EXIT
            frac = sd
        if res != NOT_STARTED:
            y[0] = x0 + frac * dx
            y[1] = y0 + frac * dy
            y[2] = th0 + frac * (th1 - th0)
            c_acc += rate * frac
            if sat:
                s_acc += dt * frac
            break
        c_acc += rate
        if sat:
            s_acc += dt
        if steps >= cap:
            res = TIMEOUT
            break
    return res, (steps - 1 + frac) * dt, c_acc * dt, u_hi, s_acc


@numba.njit(parallel=True, cache=True)
def run_paths(kind, d, m, block, seeds, starts, first_leg, last_leg,
              offs, rot, scale, angle, semi, expo, pint, gmax, goal_c, goal_r,
              g_lower, g_spacing, g_count, g_periodic, f_off, f_ncell, fields, lscale,
              sigma, speed, bound, controlled, saturate, dt, hold, cap_steps, shift, bridge,
              outcome, time, cost, umax, sat_time, arrival, final_leg,
              rec_states, rec_inputs, rec_t, rec_leg, rec_count, threads):
    """Simulate ``starts.shape[0]`` paths of the switched closed loop (see module notes).

    Paths are split into blocks of ``block`` consecutive paths; block b draws from the
    stream ``seeds[b]`` and runs its paths one after another, so results do not depend
    on the number of threads. Outputs are written in place, indexed [path, leg].
    """
    n_paths = starts.shape[0]
    ns = starts.shape[1]
    nblocks = seeds.shape[0]
    rec_meta = np.ones((rec_count.shape[0], 2), dtype=np.int64)
    for r in range(rec_count.shape[0]):
        rec_meta[r, 1] = 0
    # Threads take blocks c, c + T, c + 2T, ... (the block -> stream map is fixed, so the
    # result does not depend on T); each thread works on its own copies of the
    # read-only tables, so no cache line is shared between threads in the loop.
    nchunks = max(1, min(threads, nblocks))
    for c in numba.prange(nchunks):
        fields_t = fields.copy()
        semi_t = semi.copy()
        expo_t = expo.copy()
        pint_t = pint.copy()
        gmax_t = gmax.copy()
        goal_c_t = goal_c.copy()
        goal_r_t = goal_r.copy()
        shift_t = shift.copy()
        offs_t = offs.copy()
        rot_t = rot.copy()
        scale_t = scale.copy()
        angle_t = angle.copy()
        g_lower_t = g_lower.copy()
        g_spacing_t = g_spacing.copy()
        g_count_t = g_count.copy()
        g_periodic_t = g_periodic.copy()
        f_off_t = f_off.copy()
        f_ncell_t = f_ncell.copy()
        lscale_t = lscale.copy()
        for b in range(c, nblocks, nchunks):
            st = seeds[b].copy()
            y = np.zeros(max(ns, 3))
            xw = np.empty(ns)
            point = np.empty(max(ns, 3))
            cvals = np.empty(m)
            drift = np.zeros(max(ns, 3))
            idx = np.empty(ns, dtype=np.int64)
            idx1 = np.empty(ns, dtype=np.int64)
            strides = np.empty(ns, dtype=np.int64)
            wts = np.empty(ns)
            for j in range(block):
                p = b * block + j
                if p >= n_paths:
                    break
                for k in range(ns):
                    xw[k] = starts[p, k]
                leg = first_leg
                t_mission = 0.0
                while True:
                    final_leg[p] = leg
                    _to_canonical(kind, d, leg, xw, y, offs_t, rot_t, scale_t, angle_t)
                    for k in range(drift.shape[0]):
                        drift[k] = 0.0
                    if kind == 0:
                        res, steps, c_leg, u_leg, s_leg = _leg_integrator(
                            p, d, m, leg, y, st, offs_t, rot_t, scale_t, angle_t, semi_t,
                            expo_t, pint_t, gmax_t, goal_c_t, goal_r_t, g_lower_t,
                            g_spacing_t, g_count_t, g_periodic_t, f_off_t, f_ncell_t,
                            fields_t, lscale_t, sigma, bound, controlled, saturate, dt, hold,
                            cap_steps[leg], shift_t, bridge, t_mission, point, cvals, drift,
                            idx, idx1, wts, strides, rec_states, rec_inputs, rec_t, rec_leg,
                            rec_count, rec_meta)
                        t_leg = steps * dt
                    else:
                        res, t_leg, c_leg, u_leg, s_leg = _leg_car(
                            p, leg, y, st, offs_t, rot_t, scale_t, angle_t, semi_t, expo_t,
                            pint_t, goal_c_t, goal_r_t, g_lower_t, g_spacing_t, g_count_t,
                            g_periodic_t, f_off_t, f_ncell_t, fields_t, lscale_t, sigma, speed,
                            bound,
                            controlled, saturate, dt, hold, cap_steps[leg], t_mission, point,
                            cvals, drift, idx, idx1, wts, strides, rec_states, rec_inputs,
                            rec_t, rec_leg, rec_count, rec_meta)
                    outcome[p, leg] = res
                    time[p, leg] = t_leg
                    cost[p, leg] = c_leg
                    umax[p, leg] = u_leg
                    sat_time[p, leg] = s_leg
                    t_mission += t_leg
                    if res != SUCCESS:
                        break
                    _to_world(kind, d, leg, y, xw, offs_t, rot_t, scale_t, angle_t)
                    for k in range(ns):
                        arrival[p, leg, k] = xw[k]
                    if leg >= last_leg:
                        break
                    leg += 1
            seeds[b, 0] = st[0]
            seeds[b, 1] = st[1]
            seeds[b, 2] = st[2]
            seeds[b, 3] = st[3]
