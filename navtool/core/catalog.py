"""The catalog of canonical legs that navtool ships as precomputed tables.

Every entry is a :class:`TableSpec`: an identifier, a canonical leg
(:class:`~navtool.core.tables.CanonicalLeg`) and a grid resolution. The shipped set:

* 1-D integrator: the interval (−1, 1) with the goal at c ∈ {0, 0.25, 0.5, 0.75}
  (a leg placed with a flip covers −c) and radius ε ∈ {0.025, 0.05}. The paper's
  §V.A problem (D = (0, 4), G = [0.9, 1.1]) is c = 0.5, ε = 0.05 at scale ℓ = 2.
* 2-D integrator: superellipses from round rooms to long corridors: aspect
  1/b ∈ {1, 1.4, 2, 3, 4} × exponent p ∈ {2, 4, 8}, goal on the axis at
  x = 0.55, radius 0.12·b. Laplace's equation is scale- and rotation-invariant, so
  each table serves every leg of its shape exactly (docs/design.md §3).
* 3-D integrator: superellipsoids (1, b, b) with b ∈ {1, 0.5}, p ∈ {2, 4}.
* Car: rounded rectangles (p = 4) with b ∈ {1, 0.5, 0.3} over a κ family
  κ = v/(σ²ℓ) ∈ {0.05, 0.15, 0.5, 1.5, 5}, which spans the paper's robot
  (v = 0.02 m/s, Σ = 0.25 on legs of 0.1–2 m: κ ≈ 0.16–3.8). Selection takes the
  nearest κ in log scale and the plan records the mismatch.

Resolutions come from the convergence studies: 2-D integrator tables have ≥ 128 cells
across their narrow axis (Shortley–Weller, second order: max error ≈ 3.8/cells², the
Richardson estimate is stored per table); car tables are solved at 256 cells × 64
headings and shipped at 128 × 32 (the nodes keep the fine solution; each table stores
its two-grid error estimate), float32.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Iterable
from dataclasses import dataclass

from navtool.core.tables import CanonicalLeg, Table

_log = logging.getLogger(__name__)

__all__ = [
    "TableSpec",
    "default_catalog",
    "geometry_key",
    "nearest_kappa",
    "kappa_close_enough",
    "KAPPA_TOLERANCE",
    "build_table",
]

#: Largest |log κ_table − log κ_leg| at which a catalog table stands in for the leg's own.
#: Measured (docs/car.md, "κ tolerance"): over p = 4 shapes b ∈ {1, 0.3} and κ ∈ {0.05,
#: 0.5, 5} at 128²×64, max |g(κ e^δ) − g(κ)| over the nodes of D \ G is ≤ 0.33 |δ|, so
#: δ ≤ 0.01 keeps the κ mismatch below 0.0033, the accuracy the tables aim for.
KAPPA_TOLERANCE = 0.01


@dataclass(frozen=True)
class TableSpec:
    """One table to build: id, canonical leg, grid resolution."""

    id: str
    leg: CanonicalLeg
    cells: int
    heading_cells: int = 0

    def to_json(self) -> dict:
        """JSON-ready description (the catalog file's entry, without file facts)."""
        out = {"id": self.id, "leg": self.leg.to_json(), "cells": self.cells}
        if self.heading_cells:
            out["heading_cells"] = self.heading_cells
        return out


def _fmt(x: float) -> str:
    return f"{x:g}".replace(".", "p")


def default_catalog(
    cells_1d: int = 256,
    cells_2d: int = 256,
    cells_3d: int = 48,
    cells_car: int = 128,
    heading_cells: int = 32,
) -> list[TableSpec]:
    """The shipped catalog, in a fixed order (the build is deterministic)."""
    specs: list[TableSpec] = []
    for c in (0.0, 0.25, 0.5, 0.75):
        for eps in (0.025, 0.05):
            leg = CanonicalLeg("single-integrator", 1, (1.0,), 2.0, (c,), eps)
            specs.append(TableSpec(f"si1-c{_fmt(c)}-e{_fmt(eps)}", leg, cells_1d))
    for b in (1.0, 0.7, 0.5, 0.35, 0.25):
        for p in (2.0, 4.0, 8.0):
            leg = CanonicalLeg("single-integrator", 2, (1.0, b), p, (0.55, 0.0), 0.12 * b)
            # at least 128 cells across the narrow axis: thin corridors get finer grids
            cells = max(cells_2d, int(math.ceil(128 / b / 64)) * 64)
            specs.append(TableSpec(f"si2-b{_fmt(b)}-p{_fmt(p)}", leg, cells))
    for b in (1.0, 0.5):
        for p in (2.0, 4.0):
            leg = CanonicalLeg(
                "single-integrator", 3, (1.0, b, b), p, (0.55, 0.0, 0.0), 0.15 * b
            )
            specs.append(TableSpec(f"si3-b{_fmt(b)}-p{_fmt(p)}", leg, cells_3d))
    for b in (1.0, 0.5, 0.3):
        for kappa in (0.05, 0.15, 0.5, 1.5, 5.0):
            leg = CanonicalLeg(
                "dubins", 2, (1.0, b), 4.0, (0.55, 0.0), 0.15 * b, kappa=kappa
            )
            specs.append(
                TableSpec(f"car-b{_fmt(b)}-p4-k{_fmt(kappa)}", leg, cells_car, heading_cells)
            )
    return specs


def geometry_key(leg: CanonicalLeg) -> tuple:
    """Key of a canonical leg's geometry (model, dim, domain, goal), ignoring κ."""
    return (
        leg.model,
        leg.dim,
        tuple(round(a, 12) for a in leg.semi_axes),
        round(leg.exponent, 12),
        tuple(round(c, 12) for c in leg.goal_center),
        round(leg.goal_radius, 12),
    )


def nearest_kappa(candidates: Iterable[float], kappa: float) -> tuple[float, float]:
    """The candidate nearest to ``kappa`` in log scale, and the ratio κ_table/κ_leg."""
    cands = list(candidates)
    if not cands:
        raise ValueError("no candidate kappa")
    best = min(cands, key=lambda k: abs(math.log(k) - math.log(kappa)))
    _log.debug("nearest κ to %.4g among %s: %g (ratio %.3g)", kappa,
               ", ".join(f"{k:g}" for k in sorted(cands)), best, best / kappa)
    return best, best / kappa


def kappa_close_enough(kappa_table: float, kappa_leg: float,
                       tolerance: float = KAPPA_TOLERANCE) -> bool:
    """Whether a table at κ_table may serve a leg at κ_leg: |log κ_table − log κ_leg| ≤ tol."""
    if not (kappa_table > 0 and kappa_leg > 0):
        raise ValueError("kappa must be > 0")
    return abs(math.log(kappa_table) - math.log(kappa_leg)) <= tolerance


def build_table(spec: TableSpec, **options) -> Table:
    """Solve the table of one spec with the solver for its model."""
    leg = spec.leg
    if leg.model == "dubins":
        from navtool.core.pde_car import solve_car, subsample_car_table

        # solve fine, ship coarse: nodes keep the fine grid's accuracy (first-order
        # scheme), interpolation between them is the coarse grid's
        fine = solve_car(leg, 2 * spec.cells, 2 * spec.heading_cells, **options)
        table = subsample_car_table(fine, 2, 2)
    else:
        from navtool.core.pde_integrator import solve_integrator

        table = solve_integrator(leg, spec.cells, **options)
    meta = dict(table.meta)
    meta["id"] = spec.id
    return Table(leg, table.grid, table.g, table.control, meta)
