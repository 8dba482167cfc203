"""Speed of the closed-loop Monte Carlo kernel, beside numpy's normal sampler.

``run() -> dict``; as a script it prints the dict as JSON. Figures are path-steps per
second (one Euler–Maruyama step of one path, two normals for the 2-D integrator) of

* the closed-loop kernel: 2-D single integrator on the unit disk with the exact
  annulus control field (ε = 0.1) on a 101² grid, start r = 0.5, σ = 1, |u| ≤ 2,
  dt = 1e-4, control at 1 kHz (one table look-up per 10 steps), 1 and 2 threads;
* the Feynman–Kac estimator (the same kernel with u ≡ 0);
* ``numpy.random.Generator.standard_normal`` (PCG64) samples per second, measured in
  the same process: on a shared machine the ratio kernel/numpy is the stable figure.
"""

from __future__ import annotations

import json
import time

import numba
import numpy as np

from navtool.core.feynman_kac import uncontrolled_leg
from navtool.core.grid import UniformGrid
from navtool.core.models import SingleIntegrator
from navtool.core.simulate import simulate
from navtool.core.tables import CanonicalLeg, PlacedTable, Table
from navtool.core.transforms import Similarity


def _annulus(cells: int = 100, eps: float = 0.1) -> Table:
    leg = CanonicalLeg("single-integrator", 2, (1.0, 1.0), 2.0, (0.0, 0.0), eps)
    h = 2.0 / cells
    grid = UniformGrid((-1.0, -1.0), (h, h), (cells + 1, cells + 1), (False, False))
    x = grid.nodes()
    r = np.hypot(x[..., 0], x[..., 1])
    rin = np.clip(1.0 - np.maximum(np.abs(1.0 - r), h / 2), eps, None)
    g = np.where(r < 1, np.clip(np.log(1 / np.clip(r, eps, None)) / np.log(1 / eps), 0, 1), 0)
    coef = -1.0 / (rin * np.log(1.0 / rin))
    rs = np.where(r > 0, r, 1.0)
    return Table(leg, grid, g, np.stack([coef * x[..., 0] / rs, coef * x[..., 1] / rs]),
                 {"id": "annulus-exact"})


def _rate(legs, starts, workers, **kw) -> tuple[float, float]:
    t0 = time.perf_counter()
    res = simulate(legs, starts, workers=workers, **kw)
    wall = time.perf_counter() - t0
    steps = float(np.sum(np.rint(res.time / res.dt)))
    return steps / wall, float(np.mean(res.outcome[:, 0] == 1))


def run(paths: int = 8192, normals: int = 20_000_000) -> dict:
    """Measure and return the rates (see the module notes)."""
    placed = PlacedTable(_annulus(), Similarity.from_angle((0.0, 0.0), 1.0, 0.0),
                         SingleIntegrator(2, 1.0, input_bound=2.0))
    starts = np.tile([0.5, 0.0], (paths, 1))
    kw = dict(control_rate=1000.0, dt=1e-4, seed=1)
    simulate([placed], starts[:256], **kw)  # compile or load the cache
    gen = np.random.default_rng(0)
    gen.standard_normal(1000)
    t0 = time.perf_counter()
    gen.standard_normal(normals)
    numpy_rate = normals / (time.perf_counter() - t0)
    out: dict = {"numpy_standard_normal_per_s": numpy_rate,
                 "threads_available": numba.config.NUMBA_NUM_THREADS}
    for w in (1, 2):
        rate, success = _rate([placed], starts, w, **kw)
        out[f"closed_loop_path_steps_per_s_{w}_threads"] = rate
        out[f"closed_loop_ratio_to_numpy_normals_{w}_threads"] = rate / numpy_rate
        out["closed_loop_success"] = success
    fk = uncontrolled_leg(placed.table.leg)
    rate, success = _rate([fk], starts, 2, control_rate=1e4, dt=1e-4, seed=2,
                          controlled=False)
    out["feynman_kac_path_steps_per_s_2_threads"] = rate
    out["feynman_kac_success"] = success
    out["feynman_kac_exact"] = float(np.log(2) / np.log(10))
    out["setup"] = {"paths": paths, "dt": 1e-4, "control_rate": 1000.0, "grid": "101x101",
                    "model": "2-D single integrator, sigma 1, |u| <= 2"}
    return out


def summary(result: dict) -> list[tuple[str, object]]:
    """Rows for the README table."""
    return [
        ("closed loop, path-steps/s, 1 thread",
         f"{result['closed_loop_path_steps_per_s_1_threads']:.3g}"),
        ("closed loop, path-steps/s, 2 threads",
         f"{result['closed_loop_path_steps_per_s_2_threads']:.3g}"),
        ("numpy standard_normal, samples/s", f"{result['numpy_standard_normal_per_s']:.3g}"),
        ("closed loop (2 threads) / numpy normals",
         f"{result['closed_loop_ratio_to_numpy_normals_2_threads']:.2f}"),
        ("Feynman-Kac, path-steps/s, 2 threads",
         f"{result['feynman_kac_path_steps_per_s_2_threads']:.3g}"),
    ]


if __name__ == "__main__":
    print(json.dumps(run(), indent=2))
