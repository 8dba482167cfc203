r"""Convex duality for exact containment: support functions, dual bounds, their maximisers.

Every obstacle *piece* (a disk or sphere, a box, one edge of a polygon) and every leg's
domain (a superellipse, :mod:`navtool.core.superellipse`) is convex, so their distance is
the value of a dual problem over unit directions; this module holds that machinery, and
:mod:`navtool.core.free_space` the free spaces that use it.

Exact containment
-----------------
A leg's domain D (a superellipse, :mod:`navtool.core.superellipse`) is convex, and so is
every obstacle *piece*: a disk or sphere, a box, or one edge of a polygon. For convex
sets the distance is the value of a dual problem over unit directions u,

.. math::

    \operatorname{dist}(D, K) = \max_{\|u\| = 1}
        \big[\min_{y \in K} u \cdot y - h_D(u)\big],
    \qquad h_D(u) = u \cdot c + \Big(\sum_k |a_k (R^T u)_k|^q\Big)^{1/q},\;
    q = p/(p-1),

where h_D is the closed-form support function of the superellipse D = {F < 1}.
*Every* direction u gives a rigorous lower bound on the distance (weak duality: the
line u·x = h_D(u) separates D from the part of K beyond it), and the maximum is the
exact distance (strong duality). So a numerical maximisation can only err on the safe
side: containment is accepted only with a direction that proves it, never because a
search missed a contact. The true curve or surface is used, not points on it.

Placing a domain as D(ℓ) = z + ℓ S, with S convex and 0 in its interior (support
function s(u) > 0), the dual condition becomes a bound on the scale,

.. math::

    D(\ell) \text{ avoids } K \oplus B_c
    \iff \ell \le \max_u \frac{N_K(u)}{s(u)},\qquad
    N_K(u) = \min_{y \in K} u \cdot (y - z) - c,

so the largest scale (:meth:`navtool.core.free_space.FreeSpace.scale_limit`) is computed
directly, piece by piece, as the maximum of a ratio that is quasi-concave on the arc
(cap) of directions where N_K > 0 (a concave function over a convex one). Directions are
scanned (256 on the circle, 400 on the sphere), refined by shrinking local scans (on the
circle, or on tangent-plane grids on the sphere), and the kinks of N_K (edge normals,
box face normals) are tried exactly. The result is multiplied by (1 − 1e−12) against
rounding.
A domain is contained iff its centre is free and the largest scale of D − centre
about its centre is ≥ 1 (:meth:`navtool.core.free_space.FreeSpace.contains_domain`).

Polygons (obstacles and the workspace boundary) enter as their edges: a connected D
that avoids every edge by ≥ c and whose centre is free cannot meet the polygon.
The outer box of :class:`navtool.core.free_space.FreeSpace3D` is handled in closed form
through h_D(±e_k).
Boxes are treated exactly through their support function (not inflated as boxes).

Known conservatism: near an exact tangency (distance = c to within ~1e−10 of the
domain's size) the search may fail to find a proving direction and reject; a domain
that is accepted is always contained (up to floating-point rounding of h_D).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from functools import cached_property

import numba
import numpy as np

from navtool.core.superellipse import Superellipse

__all__ = [
    "ConvexBody",
    "gauge_bounds",
    "gauge_lower_bound",
    "ROUNDING_GUARD",
    "maximize_directions",
    "point_segment_distance",
    "point_box_distance",
    "segment_box_distance",
    "Pieces",
]

#: Factor applied to computed scale limits against floating-point rounding.
ROUNDING_GUARD = 1.0 - 1e-12

# --------------------------------------------------------------------------- bodies
@dataclass(frozen=True)
class ConvexBody:
    """S = R (D₀ − g): a superellipse D₀ = {Σ|y_k/a_k|^p < 1} shifted by −g and rotated.

    Its support function is s(u) = h₀(Rᵀu) − (Rᵀu)·g with
    h₀(v) = (Σ_k |a_k v_k|^q)^{1/q}, q = p/(p − 1) (Hölder dual of the p-"norm").
    The shift g must lie inside D₀ so that 0 is interior to S and s(u) > 0.

    Parameters
    ----------
    semi_axes
        a_k > 0.
    exponent
        p ≥ 2 (1-D: unused).
    rotation
        R, ``(d, d)``.
    shift
        g, ``(d,)``.
    """

    semi_axes: tuple[float, ...]
    exponent: float
    rotation: tuple[tuple[float, ...], ...]
    shift: tuple[float, ...]

    @classmethod
    def of_domain(cls, domain: Superellipse) -> ConvexBody:
        """The body D − centre of a world domain (so D = centre + 1·S)."""
        return cls(domain.semi_axes, domain.exponent, domain.rotation,
                   tuple(0.0 for _ in domain.center))

    @classmethod
    def make(cls, semi_axes, exponent, rotation, shift) -> ConvexBody:
        """Build from array-likes."""
        return cls(tuple(float(a) for a in semi_axes), float(exponent),
                   tuple(tuple(float(v) for v in row) for row in np.asarray(rotation, float)),
                   tuple(float(v) for v in np.ravel(shift)))

    @property
    def dim(self) -> int:
        """Spatial dimension."""
        return len(self.semi_axes)

    @cached_property
    def _arrays(self):
        a = np.asarray(self.semi_axes, dtype=float)
        r = np.asarray(self.rotation, dtype=float)
        g = np.asarray(self.shift, dtype=float)
        p = 2.0 if self.dim == 1 else self.exponent
        return a, r, g, p / (p - 1.0)

    def support(self, u: np.ndarray) -> np.ndarray:
        """s(u) for directions ``(..., d)``; returns shape ``(...)``."""
        a, r, g, q = self._arrays
        v = np.asarray(u, dtype=float) @ r
        h0 = np.sum(np.abs(a * v) ** q, axis=-1) ** (1.0 / q)
        return h0 - v @ g

    def radius(self) -> float:
        """An upper bound on max_{y ∈ S} |y| (the box of D₀ shifted by g)."""
        a, _, g, _ = self._arrays
        return float(np.sqrt(np.sum((a + np.abs(g)) ** 2)))

    def level(self, y: np.ndarray) -> np.ndarray:
        """F₀(g + Rᵀ y) for points y ``(N, d)`` of S's frame (< 1 inside S)."""
        a, r, g, _ = self._arrays
        p = 2.0 if self.dim == 1 else self.exponent
        body = np.atleast_2d(y) @ r + g
        return np.sum(np.abs(body / a) ** p, axis=-1)

    @property
    def _inradius(self) -> float:
        return _inradius_of(self.semi_axes, self.exponent, self.shift)

    def inradius(self, samples: int = 2048) -> float:
        """A lower bound on min_u s(u), the radius of the largest ball about 0 in S.

        s is Lipschitz on the unit circle with constant ≤ :meth:`radius` (|s(u) − s(v)|
        ≤ max_{y∈S} |y|·|u − v|), so the least of ``samples`` equally spaced values minus
        radius·2 sin(π/(2·samples)) bounds it from below (2-D; 1-D: exact).
        """
        if self.dim == 1:
            return float(min(self.support(np.array([[1.0], [-1.0]]))))
        if self.dim != 2:
            raise NotImplementedError("inradius is implemented in 1-D and 2-D")
        t = 2.0 * np.pi * np.arange(samples) / samples
        vals = self.support(np.column_stack([np.cos(t), np.sin(t)]))
        return float(vals.min() - self.radius() * 2.0 * math.sin(math.pi / (2 * samples)))


@functools.lru_cache(maxsize=256)
def _inradius_of(semi_axes, exponent, shift) -> float:
    """ConvexBody.inradius, which does not depend on the rotation (cached)."""
    dim = len(semi_axes)
    return ConvexBody(semi_axes, exponent, tuple(tuple(float(i == j) for j in range(dim))
                                                 for i in range(dim)), shift).inradius()


def gauge_bounds(body: ConvexBody, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Lower and upper bounds on the gauge γ(w) = inf{ℓ > 0 : w ∈ ℓS} of S = R(D₀ − g₀).

    Along the ray y(σ) = g₀ + σ Rᵀw the convex level φ(σ) = F₀(y(σ)) − 1 is negative at
    0 and crosses 0 once, at σ* = 1/γ. For p = 2 the root is closed form; otherwise
    Newton's method from a point beyond the root (where some |y_k| = 1) decreases
    monotonically to σ* (φ convex). Checking φ < 0 at σ(1 − 1e−12) certifies
    σ_lo ≤ σ*, hence γ ≤ 1/σ_lo (the upper bound); checking φ ≥ 0 at σ(1 + 1e−12)
    certifies σ_hi ≥ σ*, hence γ ≥ 1/σ_hi (the lower bound). Where a check fails,
    bisection (56 halvings) takes over. γ(0) = 0.
    """
    w = np.atleast_2d(np.asarray(w, dtype=float))
    if body.dim == 2:
        a, r, g, _ = body._arrays
        lower = np.empty(len(w))
        upper = np.empty(len(w))
        _gauge_2d(np.ascontiguousarray(w), r[0, 0], r[0, 1], r[1, 0], r[1, 1], a[0], a[1],
                  g[0], g[1], float(body.exponent), body.radius(), lower, upper)
        return lower, upper
    norm = np.linalg.norm(w, axis=1)
    lower = np.zeros(len(w))
    upper = np.zeros(len(w))
    nz = norm > 0
    if not np.any(nz):
        return lower, upper
    a, r, g, _ = body._arrays
    p = 2.0 if body.dim == 1 else body.exponent
    wn = w[nz]
    v = (wn @ r) / a  # direction in scaled body coordinates
    g_s = g / a
    if p == 2.0:
        # |g + σv|² = 1: the positive root in closed form
        vv = np.sum(v * v, axis=1)
        gv = v @ g_s
        sig = (-gv + np.sqrt(np.maximum(gv * gv - vv * (g_s @ g_s - 1.0), 0.0))) / vv
    else:
        # |g_k + σ v_k| < 1 for every k inside D₀: a start beyond the root
        with np.errstate(divide="ignore"):
            sig = np.min(np.where(v != 0, (1.0 - g_s * np.sign(v)) / np.abs(v), np.inf),
                         axis=1)
    for _ in range(0 if p == 2.0 else 40):
        y = g_s + sig[:, None] * v
        ay = np.abs(y)
        phi = np.sum(ay**p, axis=1) - 1.0
        dphi = np.sum(p * ay ** (p - 1) * np.sign(y) * v, axis=1)
        step = np.where(dphi > 0, phi / np.where(dphi > 0, dphi, 1.0), 0.0)
        sig = sig - step
        if np.all(np.abs(step) <= 1e-14 * sig):
            break
    big = 2.0 * body.radius() / norm[nz]  # beyond every root: |σw| ≥ 2·radius(S)

    def bisect(rows):
        blo = np.zeros(rows.size)
        bhi = big[rows].copy()
        for _ in range(56):
            mid = 0.5 * (blo + bhi)
            inside = body.level(mid[:, None] * wn[rows]) < 1.0
            blo = np.where(inside, mid, blo)
            bhi = np.where(inside, bhi, mid)
        return blo, bhi

    lo = sig * (1.0 - 1e-12)
    hi = sig * (1.0 + 1e-12)
    ok_lo = body.level(lo[:, None] * wn) < 1.0
    ok_hi = ~(body.level(hi[:, None] * wn) < 1.0) & np.isfinite(hi)
    bad = np.flatnonzero(~(ok_lo & ok_hi))
    if bad.size:
        blo, bhi = bisect(bad)
        lo[bad] = blo
        hi[bad] = bhi
    with np.errstate(divide="ignore"):
        upper[nz] = np.where(lo > 0, 1.0 / lo, np.inf)
        lower[nz] = 1.0 / hi
    return lower, upper


def gauge_lower_bound(body: ConvexBody, w: np.ndarray) -> np.ndarray:
    """γ(w) bounded from below (:func:`gauge_bounds`): w ∉ ℓS for every ℓ < the value.

    2-D bodies use a compiled scalar version of the same Newton iteration and checks
    (:func:`_gauge_2d`).
    """
    return gauge_bounds(body, w)[0]


@numba.njit(cache=True)
def _level2(y0, y1, a0, a1, g0, g1, p):
    t0 = abs((y0 + g0) / a0)
    t1 = abs((y1 + g1) / a1)
    if p == 2.0:
        return t0 * t0 + t1 * t1
    return t0**p + t1**p


@numba.njit(cache=True)
def _gauge_2d(w, r00, r01, r10, r11, a0, a1, g0, g1, p, radius, lower, upper):
    """Bounds 1/σ_hi ≤ γ ≤ 1/σ_lo of the gauge of 2-D points (see :func:`gauge_bounds`)."""
    gs0 = g0 / a0
    gs1 = g1 / a1
    for k in range(w.shape[0]):
        wx = w[k, 0]
        wy = w[k, 1]
        nrm = math.sqrt(wx * wx + wy * wy)
        if nrm == 0.0:
            lower[k] = 0.0
            upper[k] = 0.0
            continue
        # body frame: Rᵀw = (w @ r)
        b0 = wx * r00 + wy * r10
        b1 = wx * r01 + wy * r11
        v0 = b0 / a0
        v1 = b1 / a1
        if p == 2.0:
            vv = v0 * v0 + v1 * v1
            gv = v0 * gs0 + v1 * gs1
            gg = gs0 * gs0 + gs1 * gs1
            sig = (-gv + math.sqrt(max(gv * gv - vv * (gg - 1.0), 0.0))) / vv
        else:
            sig = math.inf
            if v0 != 0.0:
                sig = min(sig, (1.0 - gs0 * (1.0 if v0 > 0 else -1.0)) / abs(v0))
            if v1 != 0.0:
                sig = min(sig, (1.0 - gs1 * (1.0 if v1 > 0 else -1.0)) / abs(v1))
            for _ in range(60):
                y0 = gs0 + sig * v0
                y1 = gs1 + sig * v1
                ay0 = abs(y0)
                ay1 = abs(y1)
                phi = ay0**p + ay1**p - 1.0
                s0 = 1.0 if y0 > 0 else (-1.0 if y0 < 0 else 0.0)
                s1 = 1.0 if y1 > 0 else (-1.0 if y1 < 0 else 0.0)
                dphi = p * (ay0 ** (p - 1.0) * s0 * v0 + ay1 ** (p - 1.0) * s1 * v1)
                if not dphi > 0.0:
                    break
                step = phi / dphi
                sig -= step
                if abs(step) <= 1e-14 * sig:
                    break
        hi = sig * (1.0 + 1e-12)
        lo = sig * (1.0 - 1e-12)
        ok = (math.isfinite(hi) and _level2(hi * b0, hi * b1, a0, a1, g0, g1, p) >= 1.0
              and lo > 0.0 and _level2(lo * b0, lo * b1, a0, a1, g0, g1, p) < 1.0)
        if not ok:  # bisection on [0, beyond every root]
            lo = 0.0
            hi = 2.0 * radius / nrm
            for _ in range(56):
                mid = 0.5 * (lo + hi)
                if _level2(mid * b0, mid * b1, a0, a1, g0, g1, p) < 1.0:
                    lo = mid
                else:
                    hi = mid
        lower[k] = 1.0 / hi
        upper[k] = 1.0 / lo if lo > 0.0 else math.inf


# ---------------------------------------------------------- direction maximisers
def _unit_circle(t: np.ndarray) -> np.ndarray:
    return np.stack([np.cos(t), np.sin(t)], axis=-1)


def _maximize_circle(make_f, n: int, extra: np.ndarray | None = None,
                     target: float = math.inf, m: int = 256, local: int = 33,
                     rounds: int = 8) -> np.ndarray:
    """Per-piece max over the unit circle of f(U) → ``(n, K)``, U ``(1|n, K, 2)``.

    ``make_f(rows)`` returns f for the pieces ``rows``. Scan of ``m`` angles and the
    ``extra`` candidates; pieces whose best value is already ≥ ``target`` stop there
    (only the minimum over pieces matters to the callers). The others are refined by
    ``rounds`` local scans of ``local`` points on the bracket of ±one step around the
    best sample, each shrinking the bracket 16-fold (to ~1e−11 rad after 8 rounds; for a
    unimodal function the maximiser stays in the bracket). Every returned value is a
    value of f, so for the dual bounds it is always a valid (rigorous) bound.
    """
    rows = np.arange(n)
    f = make_f(rows)
    t = np.linspace(0.0, 2 * np.pi, m, endpoint=False)
    vals = f(_unit_circle(t)[None])
    j = np.argmax(vals, axis=1)
    best = vals[rows, j]
    if extra is not None and extra.shape[1] > 0:
        best = np.maximum(best, f(extra).max(axis=1))
    act = np.flatnonzero(best < target)
    if act.size == 0:
        return best
    f = make_f(act)
    step = 2 * np.pi / m
    lo = t[j[act]] - step
    hi = t[j[act]] + step
    sub = best[act]
    na = act.size
    frac = np.linspace(0.0, 1.0, local)[None, :]
    arows = np.arange(na)
    for _ in range(rounds):
        x = lo[:, None] + (hi - lo)[:, None] * frac
        v = f(_unit_circle(x))
        k = np.argmax(v, axis=1)
        sub = np.maximum(sub, v[arows, k])
        h = (hi - lo) / (local - 1)
        centre = x[arows, k]
        lo, hi = centre - h, centre + h
    best[act] = sub
    return best


def _fibonacci_sphere(m: int) -> np.ndarray:
    k = np.arange(m) + 0.5
    z = 1.0 - 2.0 * k / m
    r = np.sqrt(1.0 - z * z)
    phi = np.pi * (3.0 - math.sqrt(5.0)) * k
    return np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=-1)


def _tangent_basis(u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    ref = np.where(np.abs(u[:, :1]) < 0.9, np.array([[1.0, 0.0, 0.0]]),
                   np.array([[0.0, 1.0, 0.0]]))
    e1 = np.cross(u, ref)
    e1 /= np.linalg.norm(e1, axis=1, keepdims=True)
    e2 = np.cross(u, e1)
    return e1, e2


def _maximize_sphere(make_f, n: int, extra: np.ndarray | None = None,
                     target: float = math.inf, m: int = 400, rounds: int = 34) -> np.ndarray:
    """Per-piece max over the unit sphere: scan, then shrinking 7×7 tangent-plane grids.

    Each round moves to the best of a 7×7 grid of half-width w in the tangent plane at
    the current direction and halves w (to ~1e−11 after 34 rounds).

    As for :func:`_maximize_circle`, every returned value is a value of f.
    """
    rows = np.arange(n)
    f = make_f(rows)
    dirs = _fibonacci_sphere(m)
    vals = f(dirs[None])
    j = np.argmax(vals, axis=1)
    best = vals[rows, j]
    u = dirs[j].copy()
    if extra is not None and extra.shape[1] > 0:
        ev = f(extra)
        k = np.argmax(ev, axis=1)
        better = ev[rows, k] > best
        best = np.where(better, ev[rows, k], best)
        u = np.where(better[:, None], extra[rows, k], u)
    act = np.flatnonzero(best < target)
    if act.size == 0:
        return best
    f = make_f(act)
    sub, u = best[act], u[act]
    na = act.size
    arows = np.arange(na)
    k = np.arange(-3, 4) / 3.0
    ga, gb = (v.ravel()[None, :, None] for v in np.meshgrid(k, k, indexing="ij"))
    w = 2.0 * math.sqrt(4.0 * np.pi / m)
    for _ in range(rounds):
        e1, e2 = _tangent_basis(u)
        cand = u[:, None, :] + w * (ga * e1[:, None, :] + gb * e2[:, None, :])
        cand /= np.linalg.norm(cand, axis=2, keepdims=True)
        cv = f(cand)
        j = np.argmax(cv, axis=1)
        better = cv[arows, j] > sub
        sub = np.where(better, cv[arows, j], sub)
        u = np.where(better[:, None], cand[arows, j], u)
        w *= 0.5
    best[act] = sub
    return best


def maximize_directions(make_f, n: int, dim: int, extra=None, target: float = math.inf
                        ) -> np.ndarray:
    """Per-piece maximum of f over unit directions (circle in 2-D, sphere in 3-D).

    Every returned value is a value of f, so for the dual bounds it is a rigorous bound.
    """
    if n == 0:
        return np.zeros(0)
    if dim == 2:
        return _maximize_circle(make_f, n, extra, target)
    return _maximize_sphere(make_f, n, extra, target)


# ------------------------------------------------------------------ convex pieces
def point_segment_distance(x: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distances from points x ``(N, d)`` to segments [a_j, b_j] → ``(N, J)``."""
    ab = b - a
    ax = x[:, None, :] - a[None]
    den = np.sum(ab * ab, axis=1)
    t = np.clip(np.sum(ax * ab[None], axis=2) / np.where(den > 0, den, 1.0), 0.0, 1.0)
    d = ax - t[..., None] * ab[None]
    return np.sqrt(np.sum(d * d, axis=2))


def point_box_distance(x: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Distances from points ``(N, d)`` to boxes [lo_j, hi_j] → ``(N, J)`` (0 inside)."""
    d = np.maximum(np.maximum(lo[None] - x[:, None], x[:, None] - hi[None]), 0.0)
    return np.sqrt(np.sum(d * d, axis=2))


def segment_box_distance(p: np.ndarray, q: np.ndarray, lo: np.ndarray,
                          hi: np.ndarray) -> np.ndarray:
    """Exact distance from the segment [p, q] to each box [lo_j, hi_j] → ``(J,)``.

    Along x(t) = p + t(q − p) the squared distance Σ_k max(lo_k − x_k, x_k − hi_k, 0)² is
    a quadratic between the breakpoints where some x_k crosses lo_k or hi_k; on each
    piece its minimiser is t* = Σ_A d_k (b_k − p_k) / Σ_A d_k² over the active
    coordinates A (bound b_k), clipped to the piece. The distance is evaluated at every
    breakpoint and every t*, so the minimum is exact up to rounding.
    """
    d = q - p
    with np.errstate(divide="ignore", invalid="ignore"):
        tb = np.concatenate([(lo - p) / d, (hi - p) / d], axis=1)
    tb = np.where(np.isfinite(tb), np.clip(tb, 0.0, 1.0), 0.0)
    t = np.sort(np.concatenate([np.zeros((len(lo), 1)), np.ones((len(lo), 1)), tb], axis=1),
                axis=1)
    a, b = t[:, :-1], t[:, 1:]
    mid = 0.5 * (a + b)
    x = p + mid[..., None] * d
    below = x < lo[:, None, :]
    above = x > hi[:, None, :]
    bound = np.where(below, lo[:, None, :], hi[:, None, :])
    active = below | above
    num = np.sum(np.where(active, d * (bound - p), 0.0), axis=2)
    den = np.sum(np.where(active, d * d, 0.0), axis=2)
    tstar = np.clip(np.where(den > 0, num / np.where(den > 0, den, 1.0), mid), a, b)
    cand = np.concatenate([t, tstar], axis=1)
    xc = p + cand[..., None] * d
    gap = np.maximum(np.maximum(lo[:, None, :] - xc, xc - hi[:, None, :]), 0.0)
    return np.sqrt(np.sum(gap * gap, axis=2)).min(axis=1)


class Pieces:
    """Convex obstacle pieces: balls (centre, radius), segments (a, b) and boxes (lo, hi).

    ``n_value(kind, idx, z, U)`` is N_K(u) + c = min_{y∈K} u·(y − z) for the selected
    pieces, U broadcasting as ``(1|n, K, d)``.
    """

    def __init__(self, dim, balls=None, segments=None, boxes=None):
        self.dim = dim
        e = np.zeros((0, dim))
        self.ball_c = e if balls is None else balls[0]
        self.ball_r = np.zeros(0) if balls is None else balls[1]
        self.seg_a = e if segments is None else segments[0]
        self.seg_b = e if segments is None else segments[1]
        self.box_lo = e if boxes is None else boxes[0]
        self.box_hi = e if boxes is None else boxes[1]

    def distances(self, z: np.ndarray) -> dict[str, np.ndarray]:
        """Distance from z ``(d,)`` to each piece (0 inside)."""
        zz = z[None]
        out = {}
        out["ball"] = np.maximum(
            np.linalg.norm(self.ball_c - z, axis=1) - self.ball_r, 0.0)
        out["seg"] = (point_segment_distance(zz, self.seg_a, self.seg_b)[0]
                      if len(self.seg_a) else np.zeros(0))
        out["box"] = (point_box_distance(zz, self.box_lo, self.box_hi)[0]
                      if len(self.box_lo) else np.zeros(0))
        return out

    def n_value(self, kind: str, idx: np.ndarray, z: np.ndarray):
        """A function U ↦ min_{y∈K_j} u·(y − z) for the pieces ``idx`` of ``kind``."""
        if kind == "ball":
            o = (self.ball_c[idx] - z)[:, None, :]
            r = self.ball_r[idx][:, None]
            return lambda u: np.sum(u * o, axis=-1) - r
        if kind == "seg":
            a = (self.seg_a[idx] - z)[:, None, :]
            b = (self.seg_b[idx] - z)[:, None, :]
            return lambda u: np.minimum(np.sum(u * a, axis=-1), np.sum(u * b, axis=-1))
        mid = (0.5 * (self.box_lo[idx] + self.box_hi[idx]) - z)[:, None, :]
        half = (0.5 * (self.box_hi[idx] - self.box_lo[idx]))[:, None, :]
        return lambda u: np.sum(u * mid, axis=-1) - np.sum(half * np.abs(u), axis=-1)

    def extra_directions(self, kind: str, idx: np.ndarray, z: np.ndarray) -> np.ndarray:
        """Candidate directions ``(n, K, d)`` at the kinks of N_K and toward the piece."""
        d = self.dim
        if kind == "ball":
            v = self.ball_c[idx] - z
            nv = np.linalg.norm(v, axis=1, keepdims=True)
            return (v / np.where(nv > 0, nv, 1.0))[:, None, :]
        if kind == "seg":
            ab = self.seg_b[idx] - self.seg_a[idx]
            if d == 2:
                nrm = np.stack([-ab[:, 1], ab[:, 0]], axis=1)
                nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
                return np.stack([nrm, -nrm], axis=1)
            return np.zeros((len(idx), 0, d))
        eye = np.eye(d)
        faces = np.concatenate([eye, -eye])[None].repeat(len(idx), axis=0)
        mid = 0.5 * (self.box_lo[idx] + self.box_hi[idx]) - z
        nm = np.linalg.norm(mid, axis=1, keepdims=True)
        toward = (mid / np.where(nm > 0, nm, 1.0))[:, None, :]
        return np.concatenate([faces, toward], axis=1)


# ---------------------------------------------------------------- the interface
