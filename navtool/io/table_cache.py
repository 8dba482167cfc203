"""Tables solved at plan time, kept in a content-addressed cache in the user's cache folder.

A plan may need tables the shipped catalog does not hold — the law table of a leg's
margin-shrunk domain (navtool/core/control.py), a car leg at its own κ, a leg's
time-cost table at its own μ (navtool/core/time_cost.py; μ is part of the leg). Such
a table is fully determined by its *spec*: the canonical leg, the grid cells and the
solver's scheme. The cache key is the sha256 of that spec (canonical JSON), the file is
``<cache>/tables/<key>.npz`` in the table-file format (docs/table-format.md), written
atomically; a hit is validated like any table file and must match the spec. The cache
folder is ``$NAVTOOL_CACHE_DIR`` if set, else the platform's user cache folder
(platformdirs: ``~/.cache/navtool`` on Linux). The cache is an optimisation only: when
it cannot be written, the table is still solved and used.

Tables are always used as the file stores them (float32 values), solved or read, so a
plan made with a fresh solve and a certificate made from a cache hit see the same
numbers.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
from pathlib import Path

import numpy as np

from navtool.core.tables import CanonicalLeg, Table
from navtool.errors import TableError
from navtool.io.table_file import load_table, save_table, table_sha256

__all__ = ["cache_dir", "spec_key", "solved_table", "solve_spec", "car_table_for",
           "CAR_CELLS", "CAR_HEADING_CELLS"]

#: The grid of a car table solved at a leg's own κ (plan time): 128²×64, ≤ 1.5 s here
#: at every κ in [0.05, 5] (benchmarks/bench_pde_car.py).
CAR_CELLS = 128
CAR_HEADING_CELLS = 64

log = logging.getLogger(__name__)

#: Bump when a solver change makes old cached tables wrong (2: table format
#: navtool.table/2, whose content hash covers the metadata).
CACHE_VERSION = 2


def cache_dir() -> Path:
    """The folder of cached tables: ``$NAVTOOL_CACHE_DIR/tables`` or the user cache."""
    env = os.environ.get("NAVTOOL_CACHE_DIR")
    if env:
        return Path(env) / "tables"
    import platformdirs

    return Path(platformdirs.user_cache_dir("navtool")) / "tables"


def spec_key(leg: CanonicalLeg, cells: int, heading_cells: int = 0,
             wall_push: float = 0.0) -> str:
    """sha256 of the spec: canonical JSON of the leg, the cells, the scheme, the wall push.

    ``wall_push`` > 0 makes a law table (navtool.core.control.with_wall_push).
    """
    from navtool.core import pde_car, pde_integrator

    scheme = (pde_car.scheme_text(leg.mu) if leg.model == "dubins"
              else pde_integrator.SCHEME)
    spec = {"cache": CACHE_VERSION, "leg": leg.to_json(), "cells": int(cells),
            "heading_cells": int(heading_cells), "scheme": scheme,
            "wall_push": float(wall_push)}
    text = json.dumps(spec, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def _as_stored(table: Table) -> Table:
    """The table with float32-rounded values (what a table file holds)."""
    g = np.asarray(table.g, dtype="<f4").astype(np.float64)
    c = np.asarray(table.control, dtype="<f4").astype(np.float64)
    return Table(table.leg, table.grid, g, c, table.meta)


def solve_spec(leg: CanonicalLeg, cells: int, heading_cells: int = 0,
               wall_push: float = 0.0) -> Table:
    """Solve a spec with the project's solvers (no cache); values rounded as stored."""
    if leg.model == "dubins":
        from navtool.core.pde_car import solve_car

        table = solve_car(leg, int(cells), int(heading_cells))
    else:
        from navtool.core.pde_integrator import solve_integrator

        table = solve_integrator(leg, int(cells), error_estimate=False)
    if wall_push > 0:
        from navtool.core.control import with_wall_push

        table = with_wall_push(table, wall_push)
    key = spec_key(leg, cells, heading_cells, wall_push)
    meta = {k: v for k, v in table.meta.items() if "seconds" not in k}
    meta.update({"id": f"{'law' if wall_push > 0 else 'solved'}-{key[:16]}",
                 "spec_key": key})
    return _as_stored(Table(table.leg, table.grid, table.g, table.control, meta))


def solved_table(leg: CanonicalLeg, cells: int, heading_cells: int = 0,
                 expected_sha256: str | None = None, wall_push: float = 0.0
                 ) -> tuple[Table, bool]:
    """The table of a spec, from the cache or solved now (and then cached).

    Parameters
    ----------
    leg, cells, heading_cells, wall_push
        The spec (:func:`spec_key`).
    expected_sha256
        If given (from a plan), the table's content hash
        (:func:`navtool.io.table_file.table_sha256`: metadata and arrays) must equal it.

    Returns
    -------
    table, hit
        The table, and whether it came from the cache.

    Raises
    ------
    TableError
        The solved or cached table does not have ``expected_sha256`` (another solver
        version or machine gave other numbers).
    """
    key = spec_key(leg, cells, heading_cells, wall_push)
    path = cache_dir() / f"{key}.npz"
    table = None
    hit = False
    if path.is_file():
        try:
            table = load_table(path)
            if table.leg != leg or table.meta.get("spec_key") != key:
                log.warning("cached table %s does not match its spec; solving again", path)
                table = None
            else:
                hit = True
                log.info("table cache hit %s", key[:16])
        except TableError as exc:
            log.warning("ignoring a broken cached table (%s)", exc)
            table = None
    if table is None:
        table = solve_spec(leg, cells, heading_cells, wall_push)
        try:
            save_table(table, path)
            log.info("solved and cached table %s", key[:16])
        except OSError as exc:  # the cache is an optimisation only
            log.warning("could not write the table cache %s (%s)", path, exc.strerror)
    if expected_sha256 is not None and table_sha256(table) != expected_sha256:
        raise TableError(f"the table solved for this plan has sha256 "
                         f"{table_sha256(table)[:12]}…, the plan expects "
                         f"{expected_sha256[:12]}… (made by another solver version? "
                         f"re-plan)", file=str(path))
    return table, hit


def car_table_for(catalog, shape: CanonicalLeg, kappa: float, *,
                  tolerance: float | None = None, cells: int = CAR_CELLS,
                  heading_cells: int = CAR_HEADING_CELLS) -> tuple[Table, str]:
    """The car table for a leg of geometry ``shape`` at its own κ.

    The catalog's table of that geometry at the nearest κ when |log κ_table − log κ| ≤
    ``tolerance`` (default :data:`navtool.core.catalog.KAPPA_TOLERANCE`, measured in
    docs/car.md), else the table solved at κ itself on ``cells`` × ``heading_cells``
    (from the table cache, or solved now and cached; :func:`solved_table`).

    Parameters
    ----------
    catalog
        A :class:`navtool.io.catalog_file.Catalog`, or None (always solve).
    shape
        A car leg of the catalog's geometry (its κ is ignored).
    kappa
        The leg's κ = v/(σ² ℓ).

    Returns
    -------
    table, source
        The table, and ``"catalog"``, ``"cache"`` or ``"solved"``. A solved table's
        ``meta['spec_key']`` and ``content_sha256()`` identify it for a plan.
    """
    from dataclasses import replace

    from navtool.core.catalog import KAPPA_TOLERANCE, kappa_close_enough

    if shape.model != "dubins":
        raise ValueError("car_table_for needs a car leg")
    if not kappa > 0:
        raise ValueError("kappa must be > 0")
    tol = KAPPA_TOLERANCE if tolerance is None else float(tolerance)
    if catalog is not None:
        try:
            entry, _ = catalog.select(shape, kappa)
        except TableError:
            entry = None
        if entry is not None and kappa_close_enough(entry.leg.kappa, kappa, tol):
            log.info("car table for κ = %.4g: catalog %s (κ = %g, within %g in log κ)",
                     kappa, entry.id, entry.leg.kappa, tol)
            return catalog.load(entry.id), "catalog"
    leg = replace(shape, kappa=float(kappa))
    table, hit = solved_table(leg, cells, heading_cells)
    return table, "cache" if hit else "solved"
