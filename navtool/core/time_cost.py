r"""The time-aware optimal law: the robot pays q per second on top of its input energy.

The paper's running cost ½uᵀ(ΣΣᵀ)⁻¹u does not charge for time, so its optimal law lets
the robot drift (two_disks: inputs near 5 mm/s against a 1 m/s bound). With the running
cost

.. math:: L = q + \tfrac12 u^\top (\Sigma\Sigma^\top)^{-1} u, \qquad q \ge 0,

the paper's log transform still linearises the Hamilton–Jacobi–Bellman equation
(paper §III, eq. 5–8): V = −log ψ with

.. math:: b\cdot\nabla\psi + \tfrac12 \operatorname{tr}(A\nabla^2\psi) - q\,\psi = 0
          \ \text{in } D\setminus G, \qquad \psi = 1 \text{ on } \partial G,
          \quad \psi = 0 \text{ on } \partial D,

the optimal law u* = ΣΣᵀGᵀ∇log ψ, and by Feynman–Kac with killing
ψ(x) = E[e^{−qτ} 1{the uncontrolled process hits G before ∂D}]. The expected cost of
the unbounded law from x, energy plus q × time, is exactly −log ψ(x): the paper's
oracle, now with time in it. q = 0 is the paper.

Canonical units (docs/design.md §3). Single integrator (Σ = σI), x = ℓy, t = ℓ²s/σ²:
½Δψ − ½μψ = 0 with

.. math:: \mu = 2 q \ell^2 / \sigma^2,

a screened Laplace equation; so a table depends on μ and is solved per leg at plan time
(like the margin-shrunk law tables; docs/law.md). Far from walls ψ ≈ e^{−√(2q) d/σ}
(d the distance to go) and the law moves at σ√(2q): a mission may state that *nominal
speed* v instead, q = v²/(2σ²) (:func:`time_cost_from_speed`).

Storage. ψ spans hundreds of orders of magnitude on a leg (two_disks at v = 0.2 m/s:
−log ψ ≈ 80 per metre), far below float32 (and, on long legs, float64). A table with
μ > 0 therefore solves and stores the *scaled* success function

.. math:: \varphi = \psi\, e^{\rho\, d_G(y)}, \qquad d_G(y) = \max(0, |y - c| - \varepsilon),

with ρ ≤ √μ the slowest decay rate of the discrete screened operator (the rate along a
grid axis, :func:`discrete_rate`); φ is of order one, between 0 and 1 (free-space
comparison: ψ ≤ e^{−√μ d_G} in one to three dimensions, and the discrete solution
decays at least at ρ), and it is what the linear solver sees (a diagonal similarity of
the M-matrix, so the scheme and its maximum principle are unchanged and the relative
residual controls ψ's *relative* error everywhere). ``Table.meta['value_rate']`` holds ρ
and −log ψ = −log φ + ρ d_G (:meth:`navtool.core.tables.Table.value`).

Choosing legs (:func:`fit_cost_bound`). The fitting objective is the expected cost at
a leg's start, now −log ψ_μ with μ set by the placement's scale. Fitting scores
thousands of placements, so it uses the larger of two lower bounds of −log ψ_μ that
need no solve: −log g (the catalog table, q = 0; ψ_μ ≤ g) and the free-space value
V_free,μ (the goal ball alone, no walls; ψ_μ ≤ ψ_free). It is exact as μ → 0 and, as
μ → ∞, up to the walls' share, which vanishes like e^{−2√μ w} for a start w clear of
them.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["time_cost_from_speed", "nominal_speed", "canonical_mu", "discrete_rate",
           "goal_distance", "free_space_value", "fit_cost_bound"]


def time_cost_from_speed(speed: float, sigma: float) -> float:
    r"""The time cost q = v²/(2σ²) whose law cruises at ``speed`` far from walls.

    .. math:: q = \frac{v^2}{2\sigma^2}
    """
    if not (math.isfinite(speed) and speed >= 0 and sigma > 0):
        raise ValueError("speed must be a finite number >= 0 and sigma > 0")
    return speed * speed / (2.0 * sigma * sigma)


def nominal_speed(time_cost: float, sigma: float) -> float:
    r"""The speed v = σ√(2q) of the time-aware law far from walls and goal.

    In one dimension, free space: ψ = e^{−kx} with k = √(2q)/σ solves ½σ²ψ'' = qψ, and
    u* = σ²(log ψ)' has the magnitude σ²k = σ√(2q).
    """
    if not (math.isfinite(time_cost) and time_cost >= 0 and sigma > 0):
        raise ValueError("time_cost must be a finite number >= 0 and sigma > 0")
    return sigma * math.sqrt(2.0 * time_cost)


def canonical_mu(time_cost: float, scale: float, sigma: float) -> float:
    r"""μ = 2qℓ²/σ² of an integrator leg placed at scale ℓ (0 for q = 0).

    .. math:: \mu = \frac{2 q \ell^2}{\sigma^2}
    """
    if not (math.isfinite(time_cost) and time_cost >= 0):
        raise ValueError("time_cost must be a finite number >= 0")
    return 2.0 * time_cost * scale * scale / (sigma * sigma)


def discrete_rate(mu: float, spacing) -> float:
    r"""The slowest decay rate of the discrete screened operator on a grid: ρ.

    A node field ψ_j = e^{−ρ h j} along one axis of spacing h solves the scheme's
    (Δ_h − μ)ψ = 0 when 2(cosh ρh − 1)/h² = μ; along any other direction the decay is
    faster (cosh is convex). ρ is the least of the axes' rates:

    .. math:: \rho = \min_k \frac{\operatorname{arccosh}(1 + \mu h_k^2/2)}{h_k} \le \sqrt{\mu}

    (→ √μ as h → 0).
    """
    if mu <= 0:
        return 0.0
    return float(min(np.arccosh(1.0 + 0.5 * mu * h * h) / h for h in np.atleast_1d(spacing)))


def goal_distance(goal_center, goal_radius: float, points: np.ndarray) -> np.ndarray:
    """d_G(y) = max(0, |y − c| − ε) at canonical points ``(N, d)`` (positions only)."""
    pts = np.atleast_2d(np.asarray(points, dtype=float))
    c = np.asarray(goal_center, dtype=float)
    d = c.size
    return np.maximum(0.0, np.linalg.norm(pts[:, :d] - c, axis=1) - float(goal_radius))


def free_space_value(mu: float, dim: int, r: np.ndarray, eps: float) -> np.ndarray:
    r"""−log ψ of the goal ball B(c, ε) alone in free space, at distances r = |y − c|.

    With k = √μ, the decaying solutions of ½Δψ = ½μψ, ψ(ε) = 1:

    .. math:: V_1 = k(r - \varepsilon), \quad
              V_2 = \log\frac{K_0(k\varepsilon)}{K_0(kr)}, \quad
              V_3 = k(r - \varepsilon) + \log\frac{r}{\varepsilon}

    (in one, two and three dimensions; 0 for r ≤ ε). A domain only lowers ψ, so this is
    a lower bound of the leg's −log ψ.
    """
    from scipy.special import k0e

    k = math.sqrt(max(mu, 0.0))
    rr = np.maximum(np.asarray(r, dtype=float), eps)
    if k == 0.0:
        return np.zeros_like(rr)
    if dim == 1:
        return k * (rr - eps)
    if dim == 2:
        return k * (rr - eps) + np.log(k0e(k * eps) / k0e(k * rr))
    return k * (rr - eps) + np.log(rr / eps)


def fit_cost_bound(cost_q0: np.ndarray, mu: float, dim: int, goal_center, goal_radius,
                   points: np.ndarray) -> np.ndarray:
    r"""The fitting objective with a time cost: max(−log g, V_free,μ) (module notes).

    .. math:: \max\big(-\log g(y),\ V_{\mathrm{free},\mu}(|y - c|)\big) \le -\log\psi_\mu(y)

    ``cost_q0`` is −log g at the canonical ``points``; μ = 0 returns it unchanged.
    """
    base = np.asarray(cost_q0, dtype=float)
    if mu <= 0:
        return base
    pts = np.atleast_2d(np.asarray(points, dtype=float))[:, :dim]
    r = np.linalg.norm(pts - np.asarray(goal_center, dtype=float), axis=1)
    return np.maximum(base, free_space_value(mu, dim, r, float(goal_radius)))
