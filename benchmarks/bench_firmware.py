"""Benchmark of the generated C controller (navtool export-firmware).

Plans (tables at catalog-like resolution):

* ``integrator-2d``: three legs sharing one p = 4 corridor table solved by
  :func:`navtool.core.pde_integrator.solve_integrator` (128 cells along x);
* ``annulus-2d``: three legs sharing the closed-form annulus table (129² nodes);
* ``car``: two legs sharing a synthetic car table of 97 × 59 × 48 nodes (the catalog's
  car resolution; only the size and the code path matter here, not the values).

For each plan, float32 and u16 storage: bytes of tables and descriptors, host code
bytes (.text of gcc -O2), Cortex-M4F ``arm-none-eabi-size`` figures, host CPU-time
ns per ``navtool_step`` (C loop over 2000 states inside leg 0, best of 5 runs of 200
passes), and Cortex-M4F instructions per step under ``qemu-system-arm -M mps2-an386
-icount shift=0`` (SysTick ticks of a timed loop, converted to instructions by a
calibration loop of known length; qemu does not model pipeline cycles: on a real M4F
expect roughly 1–1.5 cycles per instruction for this FPU-heavy, branch-light code).

Run: ``python benchmarks/bench_firmware.py`` (prints JSON), or ``benchmarks/run.py``.
"""

from __future__ import annotations

import json
import shutil
import sys
import time

import numpy as np

from navtool.core.grid import UniformGrid
from navtool.core.models import DubinsCar, SingleIntegrator
from navtool.core.tables import CanonicalLeg, PlacedTable, Table
from navtool.core.transforms import Similarity
from navtool.firmware import build
from navtool.firmware.figures import firmware_figures
from navtool.firmware.generate import generate_firmware
from navtool.firmware.quantize import sample_states

SEED = 20261213


def _annulus(n: int = 129, eps: float = 0.1) -> Table:
    leg = CanonicalLeg("single-integrator", 2, (1.0, 1.0), 2.0, (0.0, 0.0), eps)
    h = 2.0 / (n - 1)
    grid = UniformGrid((-1.0, -1.0), (h, h), (n, n), (False, False))
    x = grid.nodes()
    r = np.linalg.norm(x, axis=-1)
    rc = np.clip(r, eps, 1.0 - 0.5 * h)
    g = np.clip(np.log(1.0 / np.maximum(r, 1e-12)) / np.log(1.0 / eps), 0.0, 1.0)
    c = -(x / np.maximum(r, 1e-12)[..., None]) / (rc * np.log(1.0 / rc))[..., None]
    return Table(leg, grid, g, np.moveaxis(c, -1, 0), {"id": "annulus-129"})


def _solved() -> Table:
    from navtool.core.pde_integrator import solve_integrator

    leg = CanonicalLeg("single-integrator", 2, (1.0, 0.5), 4.0, (0.6, 0.0), 0.12)
    t = solve_integrator(leg, 128, error_estimate=False)
    return Table(t.leg, t.grid, t.g, t.control, {**t.meta, "id": "corridor-p4-128"})


def _car(nx: int = 97, ny: int = 59, nth: int = 48) -> Table:
    leg = CanonicalLeg("dubins", 2, (1.0, 0.6), 4.0, (0.5, 0.0), 0.15, 1.0)
    grid = UniformGrid((-1.0, -0.6, 0.0), (2.0 / (nx - 1), 1.2 / (ny - 1), 2 * np.pi / nth),
                       (nx, ny, nth), (False, False, True))
    x = grid.nodes()
    bearing = np.arctan2(-x[..., 1], 0.5 - x[..., 0])
    c = 1.5 * np.sin(bearing - x[..., 2])
    return Table(leg, grid, np.full(grid.shape, 0.5), c[None], {"id": "car-97x59x48"})


def plans() -> dict[str, list[PlacedTable]]:
    """The benchmark plans."""
    integ = SingleIntegrator(2, 0.5, 1.0)
    solved = _solved()
    ann = _annulus()
    car = _car()
    model = DubinsCar(0.3, 0.5, 1.2)
    return {
        "integrator-2d": [PlacedTable(solved, Similarity.from_angle((2.0 * i, 0.5 * i), 2.0,
                                                                    0.2 * i), integ)
                          for i in range(3)],
        "annulus-2d": [PlacedTable(ann, Similarity.from_angle((1.0 * i, 0.2 * i), 1.5, 0.3 * i),
                                   integ) for i in range(3)],
        "car": [PlacedTable(car, Similarity.from_angle((2.0, 1.0), 1.7, 0.8), model),
                PlacedTable(car, Similarity.from_angle((3.0, 2.5), 2.0, -2.6), model)],
    }


def _measure(legs: list[PlacedTable], quantize: str | None) -> dict:
    files = generate_firmware(legs, control_rate=50.0, quantize=quantize,
                              mission_name="benchmark")
    fig = firmware_figures(legs, files, quantize, measure=False)
    rng = np.random.default_rng(SEED)
    states = sample_states(legs[0], 2000, rng)
    scratch = build.scratch_dir()
    try:
        build.write_files(files, scratch)
        if build.find_tool("gcc"):
            t0 = time.perf_counter()
            fig["host"] = build.host_code_size(scratch)
            fig["host"]["compile_seconds"] = time.perf_counter() - t0
            host = build.HostController(build.compile_host_library(scratch))
            runs = [host.bench_ns(states, 0, 200) for _ in range(5)]
            fig["host"]["ns_per_step"] = min(runs)
            fig["host"]["ns_per_step_runs"] = runs
            # the Python reference on the same states, for scale (vectorised, per state;
            # one call first so numba's compilation is not timed)
            legs[0].input(states[:10])
            t0 = time.process_time()
            for _ in range(5):
                legs[0].input(states)
            fig["host"]["python_vectorised_ns_per_state"] = (
                (time.process_time() - t0) / (5 * states.shape[0]) * 1e9)
        if build.find_tool("arm-none-eabi-gcc"):
            fig["cortex_m4f"] = build.arm_object_size(scratch)
            if build.find_tool("qemu-system-arm"):
                res = build.run_on_qemu(scratch, states[:500], np.zeros(500, dtype=int),
                                        reps=4)
                fig["cortex_m4f"]["instructions_per_step"] = res.instructions_per_step
                fig["cortex_m4f"]["instruction_count_method"] = (
                    "qemu -icount shift=0, SysTick over 4 passes of 500 states, "
                    "calibrated by a 2-instruction loop")
    finally:
        shutil.rmtree(scratch, ignore_errors=True)
    return fig


def run() -> dict:
    """All figures, JSON-ready."""
    out: dict = {"seed": SEED, "timing": "host: CPU time (CLOCK_THREAD_CPUTIME_ID), best of 5",
                 "target_ns_per_step_2d": 25.0, "plans": {}}
    for name, legs in plans().items():
        out["plans"][name] = {mode or "float32": _measure(legs, mode) for mode in (None, "u16")}
    return out


def summary(result: dict) -> list[tuple[str, object]]:
    """Rows for the README table."""
    rows = []
    for name, modes in result["plans"].items():
        for mode, fig in modes.items():
            rows.append((f"firmware {name} {mode} table bytes", fig["table_bytes"]))
            if "ns_per_step" in fig.get("host", {}):
                rows.append((f"firmware {name} {mode} host ns/step",
                             round(fig["host"]["ns_per_step"], 1)))
            if "instructions_per_step" in fig.get("cortex_m4f", {}):
                rows.append((f"firmware {name} {mode} M4F instructions/step",
                             round(fig["cortex_m4f"]["instructions_per_step"])))
    return rows


if __name__ == "__main__":
    json.dump(run(), sys.stdout, indent=1)
    sys.stdout.write("\n")
