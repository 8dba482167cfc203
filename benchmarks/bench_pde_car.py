"""Benchmark of the car tables: solve time and peak memory, accuracy, κ tolerance.

* **solve** — ``solve_car(leg, 128, 64)`` with its defaults (the table a plan solves at
  a leg's own κ: 48 lattice directions, nested iteration over the grids h, 2h, ...,
  two-grid Richardson) on the canonical leg p = 4, semi-axes (1, 1), goal r = 0.15 at
  (0.55, 0), for κ ∈ {0.05, 0.15, 0.5, 1.5, 5}; also 256²×64 (the catalog's solve grid)
  at κ ∈ {0.05, 0.5, 5}. Every case runs in a fresh child process: ``seconds`` is the
  solve's wall time after the compiled kernels are loaded (a 32-cell solve at the same
  κ), ``cpu_seconds`` its CPU time (the solve is single-threaded, so this is what it
  takes on an idle core: the machine is shared, ``load_average_1min`` says how busy it
  was), and ``peak_rss_mb`` the child's maximum resident set (Python, numpy, scipy,
  numba and the solve). Beside it, in the same run and on the same 128²×64 matrix, scipy's ILU
  (spilu, drop 1e-4, fill 10) + BiCGStab in its own child with a hard time cap.
* **accuracy** — shapes (1, 1) and (1, 0.3), κ ∈ {0.05, 5}: g at the 20 states of
  ``tests/car_fk_reference.lattice_states`` (grid nodes ≥ 3 goal radii from the goal
  centre, a pilot estimate of g in [0.03, 0.97]) against that module's Feynman–Kac
  estimate with 10⁶ paths each (Clopper–Pearson 95% half-width ≤ 0.001), for
  grids 64²×32 … 256²×64 (and the fine grids of ``ACCURACY_FINE`` at κ = 5: 512²×128,
  and 1024²×256, 1024²×512 and 2048²×256 on the b = 0.3 corridor; 2048²×256 peaks at
  about 14 GB), extrapolated (the default) and not, and the previous 16-direction chain
  at 128²×64 and 256²×64. The fine grids are solved each in
  a fresh child process (kernels loaded first, as for **solve**), which adds
  ``peak_rss_mb`` to their rows. The tests (tests/test_car_accuracy.py) use the same
  states and seeds.
* **kappa_tolerance** — max |g(κ e^δ) − g(κ)| over the nodes of D \\ G (and over the
  nodes ≥ 3 goal radii from the goal) at 128²×64, δ ∈ {0.01, 0.03, 0.1}.

Run as a script to print JSON; ``--time-cost``: only the ψ accuracy rows; ``--fine``:
only the fine-grid rows of ``ACCURACY_FINE``, merged into the accuracy cases of
benchmarks/results/pde_car.json (after checking that the Feynman–Kac estimate of this
run equals the stored one: same seeds, same paths), without rerunning the rest.
"""

from __future__ import annotations

import json
import multiprocessing as mp
import os
import resource
import sys
import time
from pathlib import Path

TESTS = Path(__file__).resolve().parents[1] / "tests"

SOLVE_KAPPAS = (0.05, 0.15, 0.5, 1.5, 5.0)
SOLVE_GRIDS = ((128, 64), (256, 64))
LARGE_GRID_KAPPAS = (0.05, 0.5, 5.0)
ILU_KAPPAS = (0.05, 0.5, 5.0)
ILU_CAP_SECONDS = 20.0
ACCURACY_CASES = ((1.0, 0.05), (0.3, 0.05), (1.0, 5.0), (0.3, 5.0))
ACCURACY_GRIDS = ((64, 32), (128, 32), (128, 64), (256, 64))
#: finer grids per (b, κ), each solve in its own child (time and peak memory)
ACCURACY_FINE = {(1.0, 5.0): ((512, 128),),
                 (0.3, 5.0): ((512, 128), (1024, 256), (1024, 512), (2048, 256))}
ACCURACY_D16 = ((128, 64), (256, 64))  # the previous 16-direction chain, for comparison
#: Time-cost (killing) rate μ per κ of the ψ accuracy rows: about half of g killed at
#: κ = 0.05 (long canonical hitting times), a quarter at κ = 5.
TIME_COST_MU = {0.05: 0.01, 5.0: 1.0}
TIME_COST_GRIDS = ((64, 32), (128, 64))
TIME_COST_PATHS = 100_000
FK_PATHS = 1_000_000
STATES = 20
TOL_DELTAS = (0.01, 0.03, 0.1)


def _leg(kappa: float, b: float = 1.0):
    from navtool.core.tables import CanonicalLeg

    return CanonicalLeg("dubins", 2, (1.0, b), 4.0, (0.55, 0.0), 0.15 * b, kappa)


def state_seed(b: float, kappa: float) -> int:
    """Seed of the accuracy states of a case (shared with tests/test_car_accuracy.py)."""
    return int(round(1000 * b + 10 * kappa))


def fk_seed(b: float, kappa: float) -> int:
    """Seed of the Feynman–Kac paths of a case (shared with the tests)."""
    return 99 + int(round(100 * b)) + int(round(10 * kappa))


def _navtool_case(kappa, cells, nt, queue):
    from navtool.core.pde_car import solve_car

    # load (or, after a kernel edit, compile) every kernel signature of this κ's solver
    # path before timing: a 16-cell grid misses two of them (measured), 32 cells do not
    solve_car(_leg(kappa), 32, 16)
    load = os.getloadavg()[0]
    t0, c0 = time.perf_counter(), time.process_time()
    table = solve_car(_leg(kappa), cells, nt)
    seconds, cpu = time.perf_counter() - t0, time.process_time() - c0
    m = table.meta
    queue.put({
        "seconds": seconds, "cpu_seconds": cpu, "load_average_1min": load,
        "solver": m["solver"], "iterations": m["iterations"],
        "residual": m["residual"], "directions": m["directions"],
        "extrapolated": m["extrapolated"], "error_estimate": m["error_estimate"],
        "nodes": int(table.g.size),
        "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
    })


def _ilu_case(kappa, cells, nt, queue):
    import numpy as np
    import scipy.sparse.linalg as spla

    from navtool.core.pde_car_scheme import assemble_car_scheme, car_grid, scheme_matrix

    leg = _leg(kappa)
    A, b, _ = scheme_matrix(assemble_car_scheme(leg, car_grid(leg, cells, nt)))
    A = A.tocsc()
    t0 = time.perf_counter()
    queue.put({"stage": "spilu started", "unknowns": int(A.shape[0])})
    ilu = spla.spilu(A, drop_tol=1e-4, fill_factor=10)
    t_setup = time.perf_counter() - t0
    queue.put({"stage": "bicgstab started", "setup_seconds": t_setup})
    M = spla.LinearOperator(A.shape, matvec=ilu.solve, dtype=float)
    count = [0]

    def cb(_x):
        count[0] += 1

    x, info = spla.bicgstab(A, b, rtol=1e-8, atol=0.0, maxiter=5000, M=M, callback=cb)
    res = float(np.linalg.norm(b - A @ x) / np.linalg.norm(b))
    queue.put({
        "stage": "done", "status": "ok" if info == 0 else f"not converged (info={info})",
        "seconds": time.perf_counter() - t0, "setup_seconds": t_setup,
        "iterations": count[0], "residual": res,
        "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
    })


def _accuracy_solve(leg, cells, nt, extrapolate, directions, states, queue):
    """One accuracy row's solve in a child: g at the states, wall seconds, peak RSS."""
    from navtool.core.pde_car import solve_car

    solve_car(leg, 32, 16)  # load the kernels first, as _navtool_case
    t0 = time.perf_counter()
    table = solve_car(leg, cells, nt, extrapolate=extrapolate, directions=directions)
    seconds = time.perf_counter() - t0
    queue.put({"g": table.evaluate(states)[0].tolist(), "seconds": seconds,
               "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024})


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
    last.pop("stage", None)
    return last


def solve_rows(ilu_cap: float = ILU_CAP_SECONDS) -> list[dict]:
    """Time and memory per κ and grid, each in a child; scipy beside at 128²×64."""
    rows = []
    for cells, nt in SOLVE_GRIDS:
        for kappa in SOLVE_KAPPAS:
            if cells > 128 and kappa not in LARGE_GRID_KAPPAS:
                continue
            row = {"cells": cells, "heading_cells": nt, "kappa": kappa}
            row.update(_run_child(_navtool_case, (kappa, cells, nt), 600.0))
            if cells == 128 and kappa in ILU_KAPPAS:
                row["ilu_bicgstab"] = _run_child(_ilu_case, (kappa, cells, nt), ilu_cap)
            rows.append(row)
            print(json.dumps(row), flush=True)
    return rows


def accuracy_case(b: float, kappa: float, grids, paths: int = FK_PATHS,
                  count: int = STATES, mu: float = 0.0, fine=(), d16: bool = True) -> dict:
    """Max |g − p̂| at the reference states of a case, per grid, with and without
    extrapolation (g at grid nodes: no interpolation).

    ``fine``: more grids, each solved in a fresh child process (rows with
    ``peak_rss_mb``); ``d16``: also the 16-direction rows of ``ACCURACY_D16``.

    ``mu`` > 0: the time-cost table ψ (leg.mu = μ) against the reference with killing
    e^{−μτ} (tests/car_fk_reference.py), at the same states (chosen at μ = 0).
    """
    import numpy as np
    from scipy.stats import beta as beta_dist

    sys.path.insert(0, str(TESTS))
    from car_fk_reference import fk_counts, lattice_states, reference_dt

    from navtool.core.pde_car import solve_car

    leg = _leg(kappa, b)
    states = lattice_states(leg, count, state_seed(b, kappa))
    t0 = time.perf_counter()
    k, running = fk_counts(leg, states, paths, fk_seed(b, kappa), mu=mu)
    fk_seconds = time.perf_counter() - t0
    if mu > 0:
        from dataclasses import replace

        leg = replace(leg, mu=mu)
    lo = np.where(k > 0, beta_dist.ppf(0.025, k, paths - k + 1), 0.0)
    hi = np.where(k < paths, beta_dist.ppf(0.975, k + 1, paths - k), 1.0)
    p = k / paths
    out = {"b": b, "kappa": kappa, "mu": mu, "states": states.tolist(),
           "fk_estimate": p.tolist(),
           "fk_paths": paths, "fk_dt": reference_dt(kappa), "fk_running": int(running.sum()),
           "fk_halfwidth_max": float(np.max((hi - lo) / 2)), "fk_seconds": fk_seconds,
           "grids": {}}
    runs = [(c, nt, 48, ex, False) for c, nt in grids for ex in (True, False)]
    runs += [(c, nt, 48, ex, True) for c, nt in fine for ex in (True, False)]
    runs += [(c, nt, 16, False, False) for c, nt in (ACCURACY_D16 if d16 else ())]
    for cells, nt, directions, extrapolate, child in runs:
        row = {}
        if child:
            got = _run_child(_accuracy_solve,
                             (leg, cells, nt, extrapolate, directions, states), 3600.0)
            g, seconds = np.asarray(got["g"]), got["seconds"]
            row["peak_rss_mb"] = got["peak_rss_mb"]
        else:
            t0 = time.perf_counter()
            table = solve_car(leg, cells, nt, extrapolate=extrapolate,
                              directions=directions)
            seconds = time.perf_counter() - t0
            g = table.evaluate(states)[0]
        err = g - p
        name = (f"{cells}x{nt}" + ("" if extrapolate else " plain")
                + ("" if directions == 48 else f" d{directions}"))
        out["grids"][name] = {"max_abs_error": float(np.abs(err).max()),
                              "rms_error": float(np.sqrt(np.mean(err**2))),
                              "errors": err.tolist(), "seconds": seconds, **row}
        print(json.dumps({"case": [b, kappa], "grid": name,
                          "max": out["grids"][name]["max_abs_error"]}), flush=True)
    return out


def kappa_tolerance() -> list[dict]:
    """Sensitivity of g to κ at 128²×64: what a catalog κ off by e^δ costs."""
    import numpy as np

    from navtool.core.pde_car import solve_car

    rows = []
    for b in (1.0, 0.3):
        for kappa in (0.05, 0.5, 5.0):
            base = solve_car(_leg(kappa, b), 128, 64)
            nodes = base.grid.nodes()[:, :, 0, :2]
            leg = _leg(kappa, b)
            level = leg.domain().level(nodes.reshape(-1, 2)).reshape(nodes.shape[:2])
            dist = np.hypot(nodes[..., 0] - 0.55, nodes[..., 1])
            inside = (level < 1.0) & (dist > leg.goal_radius)
            far = (level <= 0.9) & (dist >= 3 * leg.goal_radius)
            for delta in TOL_DELTAS:
                other = solve_car(_leg(kappa * float(np.exp(delta)), b), 128, 64)
                dg = np.abs(other.g - base.g)
                rows.append({"b": b, "kappa": kappa, "delta": delta,
                             "max_dg": float(dg[inside].max()),
                             "max_dg_far": float(dg[far].max()),
                             "max_dg_over_delta": float(dg[inside].max() / delta)})
    return rows


def run(ilu_cap: float = ILU_CAP_SECONDS) -> dict:
    """Every part; returns a JSON-ready dict."""
    out = {"benchmark": "pde_car", "tol": 1e-8, "ilu_cap_seconds": ilu_cap,
           "rows": solve_rows(ilu_cap)}
    out["accuracy"] = [accuracy_case(b, k, ACCURACY_GRIDS, fine=ACCURACY_FINE.get((b, k), ()))
                       for b, k in ACCURACY_CASES]
    out["accuracy_time_cost"] = time_cost_accuracy()
    out["kappa_tolerance"] = kappa_tolerance()
    return out


def time_cost_accuracy(paths: int = TIME_COST_PATHS) -> list[dict]:
    """ψ (μ > 0) against Feynman–Kac with killing, per case (``accuracy_case(mu=...)``)."""
    return [accuracy_case(b, k, TIME_COST_GRIDS, paths=paths, mu=TIME_COST_MU[k])
            for b, k in ACCURACY_CASES]


def summary(result: dict) -> list[tuple[str, object]]:
    """README rows: time and memory per κ, scipy beside, accuracy vs Feynman–Kac."""
    rows = []
    for r in result["rows"]:
        name = f"{r['cells']}²×{r['heading_cells']} κ={r['kappa']:g}"
        value = f"{r['cpu_seconds']:.2f} / {r['peak_rss_mb']:.0f}"
        ilu = r.get("ilu_bicgstab")
        if ilu is not None:
            value += (f" (scipy ILU+BiCGStab {ilu['seconds']:.1f} s)"
                      if ilu.get("status") == "ok" else
                      f" (scipy ILU+BiCGStab: {ilu['status'].replace(' started', '')})")
        rows.append((f"car solve {name}: CPU s / peak RSS MB", value))
    for a in result.get("accuracy", []):  # no "|" in the cells: they are Markdown
        best = ", ".join(f"{g} {v['max_abs_error']:.4f}" for g, v in a["grids"].items()
                         if " " not in g and not g.startswith(("64x", "128x32")))
        rows.append((f"car max error vs Feynman–Kac, b={a['b']:g} κ={a['kappa']:g} "
                     f"(20 states, FK ±{a['fk_halfwidth_max']:.4f})", best))
    for a in result.get("accuracy_time_cost", []):
        grids = ", ".join(f"{g} {v['max_abs_error']:.4f}" for g, v in a["grids"].items()
                          if " " not in g)
        rows.append((f"car ψ max error vs Feynman–Kac with killing, b={a['b']:g} "
                     f"κ={a['kappa']:g} μ={a['mu']:g} (FK ±{a['fk_halfwidth_max']:.4f})",
                     grids))
    return rows


def add_fine_rows(path: Path) -> dict:
    """Solve only the ``ACCURACY_FINE`` rows and merge them into the stored results.

    The case's Feynman–Kac estimate is recomputed (same seeds and paths) and must equal
    the stored one, so the new rows are against the same reference as the others.
    """
    data = json.loads(path.read_text())
    cases = {(a["b"], a["kappa"]): a for a in data["result"]["accuracy"]}
    for (b, kappa), fine in ACCURACY_FINE.items():
        new = accuracy_case(b, kappa, (), fine=fine, d16=False)
        old = cases[(b, kappa)]
        if new["states"] != old["states"] or new["fk_estimate"] != old["fk_estimate"]:
            raise RuntimeError(f"b={b} κ={kappa}: the reference differs from {path}")
        grids = {**old["grids"], **new["grids"]}  # in run()'s order: d16 rows last
        old["grids"] = dict(sorted(grids.items(), key=lambda kv: " d" in kv[0]))
    path.write_text(json.dumps(data, indent=1) + "\n")
    return data


if __name__ == "__main__":
    if sys.argv[1:] == ["--time-cost"]:  # only the ψ accuracy rows (run() has them too)
        print(json.dumps({"accuracy_time_cost": time_cost_accuracy()}, indent=1))
    elif sys.argv[1:] == ["--fine"]:
        add_fine_rows(Path(__file__).resolve().parent / "results" / "pde_car.json")
    else:
        print(json.dumps(run(), indent=1))
