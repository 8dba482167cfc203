"""Benchmark of the single-integrator PDE solver (navtool.core.pde_integrator).

2-D annulus (R = 1, goal radius 0.1 at the centre, exact g = ln(1/r)/ln(10)) at
129², 257², 513² and 1025² nodes: median wall time of a few solves (one at 1025²),
the time of each phase, peak traced memory, max error against the exact solution, and
AMG against SuperLU side by side at 257² and 513².

Run: ``python benchmarks/bench_pde_integrator.py`` (prints JSON), or through
``benchmarks/run.py``.
"""

from __future__ import annotations

import json
import statistics
import time
import tracemalloc

import numpy as np

from navtool.core.cutcell import assemble, build_geometry
from navtool.core.pde_integrator import (
    AMG_OPTIONS,
    _control,
    _node_field,
    grid_cells,
    solve_integrator,
    solve_system,
)
from navtool.core.tables import CanonicalLeg

EPS = 0.1
LEG = CanonicalLeg("single-integrator", 2, (1.0, 1.0), 2.0, (0.0, 0.0), EPS)
SIZES = {128: 3, 256: 3, 512: 3, 1024: 1}  # cells -> repeats


def _exact(points: np.ndarray) -> np.ndarray:
    r = np.linalg.norm(points, axis=-1)
    with np.errstate(divide="ignore"):
        g = np.log(1.0 / r) / np.log(1.0 / EPS)
    return np.where(r <= EPS, 1.0, np.clip(g, 0.0, None))


def _phases(cells: int) -> dict:
    """Seconds of each phase of one solve (geometry, assembly, AMG setup+solve, control)."""
    t0 = time.perf_counter()
    geom = build_geometry(LEG.semi_axes, LEG.exponent, LEG.goal_center, LEG.goal_radius,
                          grid_cells(LEG, cells))
    t1 = time.perf_counter()
    A, b = assemble(geom)
    t2 = time.perf_counter()
    import pyamg

    ml = pyamg.ruge_stuben_solver(A, **AMG_OPTIONS)
    t3 = time.perf_counter()
    x = ml.solve(b, tol=1e-10, maxiter=40)
    t4 = time.perf_counter()
    _control(geom, np.clip(_node_field(geom, x), 0.0, 1.0))
    t5 = time.perf_counter()
    return {"geometry": t1 - t0, "assembly": t2 - t1, "amg_setup": t3 - t2,
            "amg_solve": t4 - t3, "control": t5 - t4, "levels": len(ml.levels)}


def _amg_vs_superlu(cells: int) -> dict:
    geom = build_geometry(LEG.semi_axes, LEG.exponent, LEG.goal_center, LEG.goal_radius,
                          grid_cells(LEG, cells))
    A, b = assemble(geom)
    out = {}
    for name in ("amg", "superlu"):
        t = time.perf_counter()
        x, _, _ = solve_system(A, b, 2, name, 1e-10)
        out[f"{name}_seconds"] = time.perf_counter() - t
        out[f"{name}_residual"] = float(np.linalg.norm(A @ x - b) / np.linalg.norm(b))
    out["superlu_over_amg"] = out["superlu_seconds"] / out["amg_seconds"]
    return out


def run() -> dict:
    """Measure the solver; returns a JSON-ready dict."""
    solve_integrator(LEG, 32, error_estimate=False)  # imports, numba cache
    sizes = []
    for cells, repeats in SIZES.items():
        times, cpu = [], []
        table = None
        for _ in range(repeats):
            t, c = time.perf_counter(), time.process_time()
            table = solve_integrator(LEG, cells, solver="amg", error_estimate=False)
            times.append(time.perf_counter() - t)
            cpu.append(time.process_time() - c)
        tracemalloc.start()
        solve_integrator(LEG, cells, solver="amg", error_estimate=False)
        _, peak = tracemalloc.get_traced_memory()
        tracemalloc.stop()
        err = float(np.max(np.abs(table.g - _exact(table.grid.nodes()))))
        sizes.append({
            "nodes": f"{cells + 1}^2",
            "cells": cells,
            "unknowns": table.meta["unknowns"],
            "repeats": repeats,
            "median_seconds": statistics.median(times),
            "all_seconds": times,
            "median_cpu_seconds": statistics.median(cpu),
            "peak_traced_mib": peak / 2**20,
            "max_error": err,
            "error_times_cells_squared": err * cells**2,
            "solver": table.meta["solver"],
            "iterations": table.meta["iterations"],
            "residual": table.meta["residual"],
            "phases": _phases(cells) if cells <= 512 else None,
        })
    return {
        "problem": "annulus R=1, goal radius 0.1 at the centre (exact ln(1/r)/ln 10)",
        "amg_options": {k: (list(v) if isinstance(v, tuple) else v)
                        for k, v in AMG_OPTIONS.items()},
        "sizes": sizes,
        "amg_vs_superlu": {f"{c + 1}^2": _amg_vs_superlu(c) for c in (256, 512)},
        "note": "wall times on a shared 2-core machine; compare ratios within one run",
    }


def summary(result: dict) -> list[tuple[str, object]]:
    """Rows for the README table."""
    rows = []
    for s in result["sizes"]:
        rows.append((f"2-D solve {s['nodes']} (s, median)", s["median_seconds"]))
        rows.append((f"2-D solve {s['nodes']} (CPU s, median)", s["median_cpu_seconds"]))
        rows.append((f"2-D max error {s['nodes']}", s["max_error"]))
    for size, r in result["amg_vs_superlu"].items():
        rows.append((f"SuperLU/AMG time {size}", r["superlu_over_amg"]))
    return rows


if __name__ == "__main__":
    print(json.dumps(run(), indent=1))
