"""The bounded-input closed loop on the grid: success probability h of a placed leg.

With the applied input u = sat(u*) the success probability h (reach G before leaving D)
solves the linear PDE of the uncontrolled problem with the added drift G·sat(u*)
(docs/design.md §2). In canonical units (x = ℓ x̃, t = t̃/σ²):

* integrator: ½Δh + β·∇h = 0, β = ℓ Rᵀ sat_B(u*)/σ² = sat_{Bℓ/σ²}(c), with
  c the law's canonical field (u* = σ² R c/ℓ; c = ∇log g for the paper's law,
  Λ (∇log g)(Λy) for the margin-shrunk law of :mod:`navtool.core.control`);
* car: κ cos θ ∂x h + κ sin θ ∂y h + ½∂θθ h + β ∂θ h = 0, β = sat_{ω_max/σ²}(c),
  solved at the leg's *true* κ = v/(σ²ℓ), not the table's, so the effect of choosing
  the nearest catalog κ shows in h.

h = 1 on ∂G and 0 where the process leaves D, as for g. This is the grid's number for
certification, independent of the Monte Carlo.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from navtool.core.models import DubinsCar, car_kappa
from navtool.core.tables import PlacedTable, Table

__all__ = ["closed_loop_table", "canonical_bound"]


def canonical_bound(placed: PlacedTable) -> float:
    """The input bound in canonical units: Bℓ/σ² (integrator) or ω_max/σ² (car)."""
    model = placed.model
    bound = placed.effective_bound
    if isinstance(model, DubinsCar):
        return bound / model.sigma**2
    return bound * placed.transform.scale / model.sigma**2


def closed_loop_table(placed: PlacedTable, cells: int = 128, heading_cells: int = 48) -> Table:
    """Solve h for a placed leg under the saturated law (see the module notes).

    Parameters
    ----------
    placed
        The leg: table, placement and vehicle.
    cells
        Grid cells along the leg axis.
    heading_cells
        Car only: heading nodes.

    Returns
    -------
    Table
        h on its own grid over the same canonical domain (``meta['closed_loop']``),
        to be placed with the leg's transform.
    """
    table = placed.table
    bound = canonical_bound(placed)
    if table.leg.model == "dubins":
        from navtool.core.pde_car import solve_car

        model = placed.model
        kappa = car_kappa(model.speed, model.sigma, placed.transform.scale)
        leg = replace(table.leg, kappa=kappa)

        def turn(points: np.ndarray) -> np.ndarray:
            c = placed.law_field(points)
            return np.clip(c[:, 0], -bound, bound)

        return solve_car(leg, cells, heading_cells, turn_drift=turn)

    from navtool.core.pde_integrator import solve_integrator

    def drift(points: np.ndarray) -> np.ndarray:
        c = placed.law_field(points)
        if not math.isfinite(bound):
            return c
        norm = np.linalg.norm(c, axis=1, keepdims=True)
        return c * np.minimum(1.0, bound / np.maximum(norm, 1e-300))

    return solve_integrator(table.leg, cells, drift=drift, error_estimate=False)
