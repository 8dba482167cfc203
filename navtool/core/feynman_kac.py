r"""Feynman–Kac Monte Carlo estimate of the success function g (the paper's own method).

By the Feynman–Kac formula (paper eq. 8–9) the solution of eq. (7) with g = 1 on ∂G and
g = 0 on ∂D is

.. math:: g(q) = \mathbb{P}^q[\zeta(\tau) \in \partial G],\qquad
          d\zeta = b(\zeta)\,dt + G(\zeta)\Sigma(\zeta)\,dW,

the probability that the *uncontrolled* process from q reaches the goal before leaving
the domain. In a canonical leg's units (docs/design.md §3) the integrator is dζ = dW (g does
not depend on σ or the scale) and the car is dx = κ cos θ dt, dy = κ sin θ dt, dθ = dW.

With a time cost (``leg.mu`` > 0, :mod:`navtool.core.time_cost`) the same formula with
killing gives the solution of ½Δψ − ½μψ = 0 (car: the same killing rate μ/2 per unit of
canonical time):

.. math:: \psi(q) = \mathbb{E}^q\big[e^{-\mu\tau/2}\, 1\{\zeta(\tau) \in \partial G\}\big],

estimated exactly as a proportion: every path carries an independent exponential clock
E ~ Exp(1) and succeeds when it reaches G before ∂D *and* μτ/2 < E, an event of
probability e^{−μτ/2} given the path. So the estimate of ψ is again a Bernoulli count
with its Clopper–Pearson interval (the clocks come from ``rng`` after the paths' seed).

This is the independent check of the grid solvers and the baseline of the benchmarks.
The estimator is the closed-loop kernel of :mod:`navtool.core.sim_kernels` run with
u ≡ 0, so it shares its exit-time corrections: for the integrator the Brownian-bridge
crossing probability exp(−2e₀e₁/dt) per step (default) or the Gobet–Menozzi shift of ∂D
inwards and ∂G outwards by 0.5826·√dt (canonical σ = 1); either removes the O(√dt)
bias of monitoring the boundary at the steps only, leaving O(dt); for the car, the
crossing located inside each step. Each estimate carries its exact Clopper–Pearson
interval; paths stopped by the time cap count as failures and are reported.
"""

from __future__ import annotations

import numpy as np

from navtool.core.grid import UniformGrid
from navtool.core.models import DubinsCar, SingleIntegrator
from navtool.core.simulate import simulate
from navtool.core.stats import ProportionEstimate
from navtool.core.tables import CanonicalLeg, PlacedTable, Table
from navtool.core.transforms import Similarity

__all__ = ["estimate_success", "uncontrolled_leg"]


def uncontrolled_leg(leg: CanonicalLeg) -> PlacedTable:
    """The canonical leg in its own frame with the canonical vehicle and no input.

    The returned placement (identity map, σ = 1; car: speed κ) carries a table with a
    zero control field, i.e. u ≡ 0: the uncontrolled process of eq. (9).
    """
    n = leg.state_dim
    lower = tuple(-a for a in leg.semi_axes) + ((0.0,) if leg.model == "dubins" else ())
    spacing = tuple(2.0 * a for a in leg.semi_axes) + (
        (np.pi,) if leg.model == "dubins" else ())
    periodic = (False,) * leg.dim + ((True,) if leg.model == "dubins" else ())
    grid = UniformGrid(lower, spacing, (2,) * n, periodic)
    table = Table(leg, grid, np.zeros(grid.shape), np.zeros((leg.control_dim, *grid.shape)),
                  {"id": "uncontrolled", "scheme": "none", "solver": "none"})
    if leg.model == "dubins":
        model = DubinsCar(speed=float(leg.kappa), sigma=1.0)
        transform = Similarity.from_angle((0.0, 0.0), 1.0, 0.0)
    else:
        model = SingleIntegrator(leg.dim, 1.0)
        transform = Similarity.from_matrix(np.zeros(leg.dim), 1.0, np.eye(leg.dim))
    return PlacedTable(table, transform, model)


def estimate_success(leg: CanonicalLeg, points: np.ndarray, n_paths: int, dt: float,
                     rng: np.random.Generator, *, confidence: float = 0.95,
                     boundary: str = "bridge", time_cap: float | None = None,
                     workers: int | None = None) -> list[ProportionEstimate]:
    """Monte Carlo estimate of g at canonical points (eq. 8), with exact intervals.

    With ``leg.mu`` > 0: of ψ = E[e^{−μτ/2} 1{G first}] (killing; module notes).

    Parameters
    ----------
    leg
        The canonical problem (domain, goal, model, κ).
    points
        Canonical states ``(P, state_dim)`` (car: x, y, θ).
    n_paths
        Paths per point.
    dt
        Euler–Maruyama step in canonical time.
    rng
        Source of the seed (one draw of four 63-bit words); results depend only on it.
    confidence
        Coverage of each Clopper–Pearson interval.
    boundary
        Integrator exit-time correction: ``"bridge"`` (default), ``"shift"``
        (Gobet–Menozzi) or ``"none"`` (naive); see :func:`navtool.core.simulate.simulate`.
    time_cap
        Canonical time after which a path counts as a failure (reported as timeout).
    workers
        Threads; the result does not depend on it.

    Returns
    -------
    list of ProportionEstimate
        One per point.
    """
    pts = np.atleast_2d(np.asarray(points, dtype=float))
    if pts.shape[1] != leg.state_dim:
        raise ValueError(f"points need {leg.state_dim} columns")
    if n_paths < 1 or not dt > 0:
        raise ValueError("n_paths must be >= 1 and dt > 0")
    placed = uncontrolled_leg(leg)
    seed = np.random.SeedSequence([int(v) for v in rng.integers(0, 2**63, size=4)])
    starts = np.repeat(pts, n_paths, axis=0)
    res = simulate([placed], starts, control_rate=1.0 / dt, dt=dt, time_cap=time_cap,
                   seed=seed, workers=workers, boundary=boundary, controlled=False)
    success = res.outcome[:, 0] == 1
    if leg.mu > 0:  # killing at rate μ/2: an independent exponential clock per path
        clocks = rng.exponential(size=success.size)
        success &= 0.5 * leg.mu * res.time[:, 0] < clocks
    out = res.outcome[:, 0].reshape(pts.shape[0], n_paths)
    ok = np.count_nonzero(success.reshape(pts.shape[0], n_paths), axis=1)
    timeouts = np.count_nonzero(out == 3, axis=1)
    return [ProportionEstimate.from_counts(int(k), n_paths, confidence, int(t))
            for k, t in zip(ok, timeouts, strict=True)]
