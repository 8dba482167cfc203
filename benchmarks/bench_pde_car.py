"""Benchmark of the car PDE solver: time, iterations, residual and peak memory.

For κ ≈ 0.05, 0.5, 5 and grids 64²×32, 128²×64, 160²×72 on a canonical leg (p = 4,
semi-axes (1, 1), goal r = 0.15 at (0.5, 0), 16 transport directions): navtool's
solver (BiCGStab with a multigrid V-cycle preconditioner, line Gauss–Seidel smoothing)
beside scipy's ILU-preconditioned BiCGStab (spilu + bicgstab) on the same matrix in the
same run. Every case runs in a fresh child process, so ``peak_rss_mb`` (the child's
maximum resident set) is the memory of that case alone; the scipy run gets a hard time
cap (the child is terminated) and the row says so. Run as a script to print JSON.
"""

from __future__ import annotations

import json
import multiprocessing as mp
import resource
import time

KAPPAS = (0.05, 0.5, 5.0)
GRIDS = ((64, 32), (128, 64), (160, 72))
ILU_CAP_SECONDS = 20.0
TOL = 1e-8
GS_MAX_CYCLES = 100  # 400 sweeps


def _leg(kappa: float):
    from navtool.core.tables import CanonicalLeg

    return CanonicalLeg("dubins", 2, (1.0, 1.0), 4.0, (0.5, 0.0), 0.15, kappa)


def _navtool_case(kappa, cells, nt, with_gs, queue):
    from navtool.core.pde_car_scheme import assemble_car_scheme, car_grid
    from navtool.core.pde_car_solvers import solve_scheme
    from navtool.errors import SolverError

    leg = _leg(kappa)
    grid = car_grid(leg, cells, nt)
    solve_scheme(leg, assemble_car_scheme(leg, car_grid(leg, 16, 8)))  # load kernels
    t0 = time.perf_counter()
    scheme = assemble_car_scheme(leg, grid)
    t_asm = time.perf_counter() - t0
    t1 = time.perf_counter()
    res = solve_scheme(leg, scheme, tol=TOL, method="bicgstab")
    t_solve = time.perf_counter() - t1
    row = {
        "unknowns": scheme.n_unknowns, "assemble_seconds": t_asm,
        "solve_seconds": t_solve, "total_seconds": t_asm + t_solve,
        "bicgstab_iterations": res.iterations, "fine_equivalent_sweeps": res.sweeps,
        "residual": res.residual, "solver": res.solver,
    }
    t2 = time.perf_counter()
    res = solve_scheme(leg, scheme, tol=TOL, method="multigrid")
    row["multigrid"] = {"seconds": time.perf_counter() - t2, "v_cycles": res.iterations,
                        "residual": res.residual}
    if with_gs:
        t2 = time.perf_counter()
        try:
            gs = solve_scheme(leg, scheme, tol=TOL, method="gauss-seidel",
                              max_iter=GS_MAX_CYCLES)
            row["gauss_seidel"] = {"seconds": time.perf_counter() - t2, "sweeps": gs.sweeps,
                                   "residual": gs.residual}
        except SolverError as exc:
            row["gauss_seidel"] = {"seconds": time.perf_counter() - t2, "status": str(exc)}
    row["peak_rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    queue.put(row)


def _ilu_case(kappa, cells, nt, queue):
    import numpy as np
    import scipy.sparse.linalg as spla

    from navtool.core.pde_car_scheme import assemble_car_scheme, car_grid, scheme_matrix

    leg = _leg(kappa)
    A, b, _ = scheme_matrix(assemble_car_scheme(leg, car_grid(leg, cells, nt)))
    A = A.tocsc()
    t0 = time.perf_counter()
    queue.put({"stage": "spilu started"})
    ilu = spla.spilu(A, drop_tol=1e-4, fill_factor=10)
    t_setup = time.perf_counter() - t0
    queue.put({"stage": "bicgstab started", "setup_seconds": t_setup})
    M = spla.LinearOperator(A.shape, matvec=ilu.solve, dtype=float)
    count = [0]

    def cb(_x):
        count[0] += 1

    x, info = spla.bicgstab(A, b, rtol=TOL, atol=0.0, maxiter=5000, M=M, callback=cb)
    res = float(np.linalg.norm(b - A @ x) / np.linalg.norm(b))
    queue.put({
        "stage": "done", "status": "ok" if info == 0 else f"not converged (info={info})",
        "seconds": time.perf_counter() - t0, "setup_seconds": t_setup,
        "iterations": count[0], "residual": res,
        "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
    })


def _run_child(target, args, timeout):
    ctx = mp.get_context("spawn")
    queue = ctx.Queue()
    proc = ctx.Process(target=target, args=(*args, queue))
    t0 = time.perf_counter()
    proc.start()
    last: dict = {}
    while True:
        left = timeout - (time.perf_counter() - t0)
        try:
            msg = queue.get(timeout=max(left, 0.01))
            last.update(msg)
            if "stage" not in msg or msg["stage"] == "done":
                break
        except Exception:  # queue.Empty: out of time
            proc.terminate()
            proc.join()
            last["status"] = f"capped at {timeout:.0f} s during {last.get('stage', 'setup')}"
            return last
    proc.join()
    return last


def run(kappas=KAPPAS, grids=GRIDS, ilu_cap: float = ILU_CAP_SECONDS) -> dict:
    """Time the solvers case by case; returns a JSON-ready dict."""
    rows = []
    for cells, nt in grids:
        for kappa in kappas:
            row = {"cells": cells, "heading_cells": nt, "kappa": kappa}
            with_gs = cells <= 128 and kappa in (kappas[0], kappas[-1])
            row.update(_run_child(_navtool_case, (kappa, cells, nt, with_gs), 600.0))
            ilu = _run_child(_ilu_case, (kappa, cells, nt), ilu_cap)
            ilu.pop("stage", None)
            row["ilu_bicgstab"] = ilu
            if ilu.get("status") == "ok":
                row["ilu_over_navtool_time"] = ilu["seconds"] / row["solve_seconds"]
            rows.append(row)
            print(json.dumps(row), flush=True)
    return {"benchmark": "pde_car", "tol": TOL, "ilu_cap_seconds": ilu_cap, "rows": rows}


if __name__ == "__main__":
    print(json.dumps(run(), indent=1))


def summary(result: dict) -> list[tuple[str, object]]:
    """README rows: time, residual and peak memory per grid and κ."""
    rows = []
    for r in result["rows"]:
        name = f"{r['cells']}²×{r['heading_cells']} κ={r['kappa']:g}"
        rows.append((f"car solve {name} [s] / residual / peak RSS MB",
                     f"{r['total_seconds']:.2f} / {r['residual']:.1e} / {r['peak_rss_mb']:.0f}"))
    rows.append(("scipy spilu + BiCGStab", "did not finish within the cap on any grid "
                 f"({result.get('ilu_cap_seconds')} s)"))
    return rows
