r"""An independent Feynman–Kac estimate of the canonical car's success function g.

Written for the accuracy tests (and the car solver benchmark); it shares no code with
navtool's PDE solver or its simulator. In canonical units the uncontrolled car is

.. math:: dx = \kappa\cos\theta\,dt,\quad dy = \kappa\sin\theta\,dt,\quad d\theta = dW,

and g(q) = P^q[the path reaches the closed goal disk before leaving the superellipse]
(paper eq. 8–9). With a time cost μ > 0 (killing, the car's ψ of navtool.core.pde_car)
a hitting path with canonical hitting time τ (the step count plus the fraction of the
last step at which the segment meets the disk, times dt) survives with probability
e^{−μτ}: it is counted as a hit when a fresh uniform U < e^{−μτ} (so the counts are
Bernoulli(ψ) and Clopper–Pearson applies), and the weights e^{−μτ} are summed too
(ψ's plain Monte Carlo mean). U is drawn only when μ > 0, so μ = 0 keeps the streams
and counts of the paper's estimate. The paths are integrated by Strang splitting: a heading kick of
variance dt/2, a straight segment of length κ dt, a kick of dt/2 (consecutive half
kicks merged), which is second order in dt for the law of the path (the frozen-heading
Euler step is first order); the goal is hit when a segment meets the disk (the
quadratic), the wall when a segment's end leaves the domain, the earlier crossing
(bisection on the segment for the wall) deciding when both happen in one step.

Random numbers: xoshiro256+ streams seeded by splitmix64 from (seed, block), one block
of 1024 paths per stream, Box–Muller normals; each path's outcome is stored by its
index, so the counts depend on the seed only (not on the number of threads).
"""

from __future__ import annotations

import math

import numba
import numpy as np

__all__ = ["fk_counts", "lattice_states", "reference_dt"]

_BLOCK = 1024


@numba.njit(inline="always")
def _rotl(x, k):
    return (x << np.uint64(k)) | (x >> np.uint64(64 - k))


@numba.njit(inline="always")
def _splitmix(z):
    z = z + np.uint64(0x9E3779B97F4A7C15)
    w = z
    w = (w ^ (w >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    w = (w ^ (w >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    return z, w ^ (w >> np.uint64(31))


@numba.njit(inline="always")
def _next(s):
    result = s[0] + s[3]
    t = s[1] << np.uint64(17)
    s[2] ^= s[0]
    s[3] ^= s[1]
    s[1] ^= s[2]
    s[0] ^= s[3]
    s[2] ^= t
    s[3] = _rotl(s[3], 45)
    return result


@numba.njit(inline="always")
def _uniform(s):
    return (_next(s) >> np.uint64(11)) * (1.0 / 9007199254740992.0)


@numba.njit(inline="always")
def _level(x, y, a, b, p):
    if p == 4.0:
        u = (x / a) ** 2
        v = (y / b) ** 2
        return u * u + v * v
    return abs(x / a) ** p + abs(y / b) ** p


@numba.njit(parallel=True, cache=True)
def _kernel(starts, n, dt, kappa, a, b, p, cx, cy, r, max_steps, seed, mu, hits, weight,
            running):
    total = starts.shape[0] * n
    sq = math.sqrt(dt)
    step = kappa * dt
    blocks = (total + _BLOCK - 1) // _BLOCK
    for c in numba.prange(blocks):
        s = np.empty(4, dtype=np.uint64)
        z = np.uint64(seed) * np.uint64(0x100000001B3) + np.uint64(c)
        for i in range(4):
            z, s[i] = _splitmix(z)
        spare = 0.0
        has = False
        for m in range(c * _BLOCK, min(total, (c + 1) * _BLOCK)):
            q = m // n
            x = starts[q, 0]
            y = starts[q, 1]
            th = starts[q, 2]
            kick = math.sqrt(0.5 * dt)
            done = False
            hit_time = 0.0
            for n_step in range(max_steps):
                if has:
                    nrm = spare
                    has = False
                else:
                    u1 = _uniform(s)
                    u2 = _uniform(s)
                    rad = math.sqrt(-2.0 * math.log(1.0 - u1))
                    nrm = rad * math.cos(2.0 * math.pi * u2)
                    spare = rad * math.sin(2.0 * math.pi * u2)
                    has = True
                th += kick * nrm
                kick = sq
                dx = step * math.cos(th)
                dy = step * math.sin(th)
                wx = x - cx
                wy = y - cy
                qa = dx * dx + dy * dy
                qb = 2.0 * (wx * dx + wy * dy)
                qc = wx * wx + wy * wy - r * r
                disc = qb * qb - 4.0 * qa * qc
                tg = 2.0
                if disc >= 0.0:
                    t = (-qb - math.sqrt(disc)) / (2.0 * qa)
                    if 0.0 <= t <= 1.0:
                        tg = t
                    elif qc <= 0.0:
                        tg = 0.0
                if _level(x + dx, y + dy, a, b, p) >= 1.0:
                    lo = 0.0
                    hi = 1.0
                    for _ in range(50):
                        mid = 0.5 * (lo + hi)
                        if _level(x + mid * dx, y + mid * dy, a, b, p) < 1.0:
                            lo = mid
                        else:
                            hi = mid
                    hits[m] = 1 if tg <= hi else 0
                    hit_time = (n_step + tg) * dt
                    done = True
                    break
                if tg <= 1.0:
                    hits[m] = 1
                    hit_time = (n_step + tg) * dt
                    done = True
                    break
                x += dx
                y += dy
            running[m] = 0 if done else 1
            weight[m] = float(hits[m])
            if mu > 0.0 and hits[m] == 1:
                w = math.exp(-mu * hit_time)
                weight[m] = w
                if _uniform(s) >= w:
                    hits[m] = 0


def reference_dt(kappa: float) -> float:
    """The step used for the references: κ dt ≤ 0.01 (0.002 at κ ≥ 5), dt ≤ 0.1."""
    return 0.002 if kappa >= 5.0 else min(0.1, 0.01 / kappa)


def fk_counts(leg, states, n: int, seed: int, dt: float | None = None,
              t_max: float = 1e4, mu: float = 0.0, weights: bool = False):
    """Hits and still-running paths (at ``t_max``) of ``n`` paths from each state.

    ``leg`` is a canonical car leg (:class:`navtool.core.tables.CanonicalLeg`), whose
    domain is centred at the origin and unrotated; ``states`` is ``(P, 3)``. With
    ``mu`` > 0 a hit survives the killing with probability e^{−μτ} (module notes), so
    k/n estimates ψ; ``weights=True`` also returns the per-state sums of e^{−μτ} over
    the hitting paths (ψ's weighted estimate; with μ = 0, the hit counts).
    """
    starts = np.ascontiguousarray(np.atleast_2d(states), dtype=np.float64)
    dt = reference_dt(leg.kappa) if dt is None else dt
    total = starts.shape[0] * n
    hits = np.zeros(total, dtype=np.uint8)
    running = np.zeros(total, dtype=np.uint8)
    weight = np.zeros(total)
    a, b = (float(v) for v in leg.semi_axes)
    cx, cy = (float(v) for v in leg.goal_center)
    _kernel(starts, int(n), float(dt), float(leg.kappa), a, b, float(leg.exponent), cx, cy,
            float(leg.goal_radius), int(t_max / dt) + 1, int(seed), float(mu), hits,
            weight, running)
    k = hits.reshape(-1, n).sum(axis=1, dtype=np.int64)
    u = running.reshape(-1, n).sum(axis=1, dtype=np.int64)
    if weights:
        return k, u, weight.reshape(-1, n).sum(axis=1)
    return k, u


def lattice_states(leg, count: int, seed: int, *, pilot: int = 4000,
                   lo: float = 0.03, hi: float = 0.97, min_goal_radii: float = 3.0):
    """``count`` test states drawn by a fixed rule (no look at any grid solution).

    Candidates: the nodes of the 32-cell, 16-heading car grid (nodes of every finer
    grid of the family, so the comparison needs no interpolation) with domain level
    |x|^p + |y/b|^p ≤ 0.9 and distance from the goal centre ≥ ``min_goal_radii`` goal
    radii, in a seeded random order; a candidate is kept when a pilot estimate
    (``pilot`` paths) of g lies in [lo, hi] (states where g is neither ≈ 0 nor ≈ 1).
    """
    from navtool.core.pde_car_scheme import car_grid

    rng = np.random.default_rng(seed)
    grid = car_grid(leg, 32, 16)
    xs, ys, ts = grid.axes()
    cand = np.array([(x, y, t) for x in xs for y in ys for t in ts])
    level = leg.domain().level(cand[:, :2])
    c = np.asarray(leg.goal_center)
    dist = np.hypot(cand[:, 0] - c[0], cand[:, 1] - c[1])
    cand = cand[(level <= 0.9) & (dist >= min_goal_radii * leg.goal_radius)]
    rng.shuffle(cand)
    out: list[np.ndarray] = []
    for start in range(0, len(cand), 64):
        chunk = cand[start:start + 64]
        k, _ = fk_counts(leg, chunk, pilot, int(rng.integers(1, 2**31)))
        for q, kk in zip(chunk, k, strict=True):
            if lo <= kk / pilot <= hi and len(out) < count:
                out.append(q)
        if len(out) >= count:
            break
    return np.array(out)
