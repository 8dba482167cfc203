"""Shared fixtures: exact tables built from closed forms (not mocks: exact answers)."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

from navtool.core.grid import UniformGrid
from navtool.core.tables import CanonicalLeg, Table

SHARED = Path(__file__).resolve().parents[2] / "shared"
if not SHARED.is_dir():  # CI lays shared/ beside the clone
    SHARED = Path(__file__).resolve().parents[1].parent / "shared"
MAPS = SHARED / "maps"
REPO = Path(__file__).resolve().parents[1]

# Commands run on the in-process engine unless a test chooses one (a Dask cluster per
# command costs seconds); tests/test_distributed.py runs the Dask engines.
os.environ.setdefault("NAVTOOL_ENGINE", "threads")
os.environ.pop("NAVTOOL_SCHEDULER", None)


def annulus_table(cells: int = 64, eps: float = 0.1) -> Table:
    """The unit disk with the goal ball B(0, ε): g = ln(1/r)/ln(1/ε), ∇log g exact."""
    leg = CanonicalLeg("single-integrator", 2, (1.0, 1.0), 2.0, (0.0, 0.0), eps)
    h = 2.0 / cells
    grid = UniformGrid((-1.0, -1.0), (h, h), (cells + 1, cells + 1), (False, False))
    x = grid.nodes()
    r = np.clip(np.hypot(x[..., 0], x[..., 1]), eps, None)
    rin = np.clip(r, eps, 1.0 - 1e-3)
    g = np.clip(np.log(1.0 / r) / np.log(1.0 / eps), 0.0, 1.0)
    coef = -1.0 / (rin * np.log(1.0 / rin))
    control = np.stack([coef * x[..., 0] / r, coef * x[..., 1] / r])
    return Table(leg, grid, g, control, {"id": "annulus-exact", "scheme": "closed form",
                                         "solver": "none", "residual": 0.0,
                                         "error_estimate": 0.0})


@pytest.fixture
def exact_annulus() -> Table:
    return annulus_table()


@pytest.fixture(scope="session")
def generated_maps(tmp_path_factory) -> dict[str, Path]:
    """Maps the project makes itself (navtool.io.map_factory), written once per session.

    ``office`` (the shipped drawing, rewritten), ``cluttered`` (seed 7, 15 m at 5 cm),
    ``movingai`` and ``movingai_scen`` (seed 7, 48 x 40 cells).
    """
    from navtool.io.map_factory import cluttered_map, movingai_map, office_map

    folder = tmp_path_factory.mktemp("generated_maps")
    ai_map, ai_scen = movingai_map(7, folder=folder)
    return {"office": office_map(folder), "cluttered": cluttered_map(7, folder=folder),
            "movingai": ai_map, "movingai_scen": ai_scen}
