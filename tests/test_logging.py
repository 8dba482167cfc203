"""``-v`` shows the decisions users ask about: routing margins, table selection and
loading (cache hits), the car solver's choice and fallbacks."""

from __future__ import annotations

import logging
import subprocess
import sys
from pathlib import Path

from navtool.core.pde_car import solve_car
from navtool.core.tables import CanonicalLeg
from navtool.io.catalog_file import Catalog

REPO = Path(__file__).resolve().parents[1]


def test_verbose_plan_logs_routing_and_tables(tmp_path):
    out = subprocess.run(
        [sys.executable, "-m", "navtool.cli.main", "-v", "plan",
         str(REPO / "missions" / "car_corridor.toml"), "-o", str(tmp_path / "p.json"),
         "--json"], capture_output=True, text=True, check=True, cwd=tmp_path)
    err = out.stderr
    assert "INFO navtool.planning: routed with margin" in err
    assert "start or goal not free with it, relaxing" in err  # 4% of the diagonal is too wide
    assert "INFO navtool.io.catalog_file: table car-" in err and "selected for κ" in err
    assert "sha256" in err and "verified" in err and "cache hit" in err
    assert out.stdout.lstrip().startswith("{")  # logs never reach stdout
    quiet = subprocess.run(
        [sys.executable, "-m", "navtool.cli.main", "plan",
         str(REPO / "missions" / "particle_1d.toml"), "-o", str(tmp_path / "q.json"),
         "--json"], capture_output=True, text=True, check=True, cwd=tmp_path)
    assert "INFO" not in quiet.stderr


def test_catalog_logs_loads_and_cache_hits(caplog):
    cat = Catalog.open()
    entry = cat.entries[0]
    with caplog.at_level(logging.INFO, logger="navtool.io.catalog_file"):
        cat.load(entry.id)
        cat.load(entry.id)
    msgs = [r.getMessage() for r in caplog.records]
    assert msgs == [f"table {entry.id}: read {entry.file} (sha256 {entry.sha256[:12]}… "
                    "verified)", f"table {entry.id}: cache hit (already in memory)"]


def test_car_solver_logs_its_method(caplog):
    leg = CanonicalLeg("dubins", 2, (1.0, 1.0), 4.0, (0.5, 0.0), 0.2, kappa=2.0)
    with caplog.at_level(logging.INFO, logger="navtool.core.pde_car_solvers"):
        solve_car(leg, 16, 8)
    msgs = [r.getMessage() for r in caplog.records]
    assert any(m.startswith("car solve (κ = 2): line Gauss-Seidel") for m in msgs), msgs
    caplog.clear()
    slow = CanonicalLeg("dubins", 2, (1.0, 1.0), 4.0, (0.5, 0.0), 0.2, kappa=0.05)
    with caplog.at_level(logging.INFO, logger="navtool.core.pde_car_solvers"):
        solve_car(slow, 16, 8)
    msgs = [r.getMessage() for r in caplog.records]
    assert any(m.startswith("car solve (κ = 0.05 < 0.25): BiCGStab") for m in msgs), msgs
