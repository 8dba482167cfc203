"""The generated C controller is the Python controller (navtool export-firmware).

Every comparison feeds C and Python the same float32-representable states and checks

* the switching rule (status and leg) — exactly, except at states within the derived
  float32 rounding band of a wall or a goal sphere, where either answer is correct;
* the input, ‖u_C − u_Python‖₂ ≤ the a-priori float32 bound of :func:`input_tolerance`
  (plus the uint16 quantisation step where used).

Fixtures are exact or synthetic tables built here (closed-form annulus, smooth
synthetic fields on p = 4 and car legs) and, when the solver is present, a table solved
by :func:`navtool.core.pde_integrator.solve_integrator`.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.ndimage import maximum_filter

from navtool.core.grid import UniformGrid
from navtool.core.models import DubinsCar, SingleIntegrator
from navtool.core.stats import clopper_pearson
from navtool.core.tables import CanonicalLeg, PlacedTable, Table
from navtool.core.transforms import Similarity
from navtool.firmware import build
from navtool.firmware.generate import OUTPUT_FILES, generate_firmware
from navtool.firmware.layout import build_layout
from navtool.firmware.quantize import quantization_error, sample_states
from navtool.firmware.reference import ACTIVE, ARRIVED, FAULT, reference_step
from navtool.firmware.sanitize import safe_comment

pytestmark = pytest.mark.firmware

GCC = shutil.which("gcc")
ARM_GCC = shutil.which("arm-none-eabi-gcc")
QEMU = shutil.which("qemu-system-arm")
needs_gcc = pytest.mark.skipif(GCC is None, reason="gcc not installed")
needs_arm = pytest.mark.skipif(ARM_GCC is None, reason="arm-none-eabi-gcc not installed "
                               "(make install-firmware-tools)")
needs_qemu = pytest.mark.skipif(ARM_GCC is None or QEMU is None,
                                reason="arm-none-eabi-gcc or qemu-system-arm not installed")
HARNESS = Path(__file__).parent / "firmware_harness"

U32 = 2.0**-24  # unit roundoff of float32
SAFETY = 2.0  # the bound below is first order in U32; ×2 dominates the dropped O(U32²) terms


# ---------------------------------------------------------------------------------------
# Tables: exact or synthetic, all finite, extended outside D as the contract requires
# ---------------------------------------------------------------------------------------

def annulus_table(n: int = 41, eps: float = 0.1) -> Table:
    """Unit disk, goal B(0, ε): g = ln(1/r)/ln(1/ε), c = ∇log g = −x̂/(r ln(1/r)).

    Outside [ε, 1 − h/2] the radius is clamped, which extends c from inside.
    """
    leg = CanonicalLeg("single-integrator", 2, (1.0, 1.0), 2.0, (0.0, 0.0), eps)
    h = 2.0 / (n - 1)
    grid = UniformGrid((-1.0, -1.0), (h, h), (n, n), (False, False))
    x = grid.nodes()
    r = np.linalg.norm(x, axis=-1)
    rc = np.clip(r, eps, 1.0 - 0.5 * h)
    g = np.clip(np.log(1.0 / np.maximum(r, 1e-12)) / np.log(1.0 / eps), 0.0, 1.0)
    unit = x / np.maximum(r, 1e-12)[..., None]
    c = -unit / (rc * np.log(1.0 / rc))[..., None]
    return Table(leg, grid, g, np.moveaxis(c, -1, 0), {"id": "annulus-41"})


def corridor_table() -> Table:
    """p = 4 rounded rectangle (1 × 0.5), goal at (0.6, 0): a smooth synthetic field."""
    leg = CanonicalLeg("single-integrator", 2, (1.0, 0.5), 4.0, (0.6, 0.0), 0.12)
    grid = UniformGrid((-1.0, -0.5), (0.05, 0.05), (41, 21), (False, False))
    x = grid.nodes()
    cx = 2.0 * np.cos(1.3 * x[..., 0] + 0.4) * (1 + x[..., 1] ** 2) + 0.5
    cy = -3.0 * x[..., 1] * np.exp(x[..., 0]) + 0.2 * np.sin(5 * x[..., 0])
    g = np.clip(1 - np.abs(x[..., 0] - 0.6), 0, 1)
    return Table(leg, grid, g, np.stack([cx, cy]), {"id": "corridor-p4-synthetic"})


def car_table(kappa: float = 1.0) -> Table:
    """Car leg (1 × 0.6, p = 4), goal (0.5, 0) r 0.15; synthetic periodic ∂θ field."""
    leg = CanonicalLeg("dubins", 2, (1.0, 0.6), 4.0, (0.5, 0.0), 0.15, kappa)
    nth = 16
    grid = UniformGrid((-1.0, -0.6, 0.0), (0.1, 0.1, 2 * np.pi / nth), (21, 13, nth),
                       (False, False, True))
    x = grid.nodes()
    bearing = np.arctan2(-x[..., 1], 0.5 - x[..., 0])
    c = 1.5 * np.sin(bearing - x[..., 2]) * (1 + 0.5 * x[..., 0] ** 2) + 0.1 * x[..., 1]
    g = np.full(grid.shape, 0.5)
    return Table(leg, grid, g, c[None], {"id": "car-synthetic"})


def line_table() -> Table:
    """1-D interval (−1, 1), goal at 0.5 radius 0.1; c = smooth synthetic."""
    leg = CanonicalLeg("single-integrator", 1, (1.0,), 2.0, (0.5,), 0.1)
    grid = UniformGrid((-1.0,), (0.02,), (101,), (False,))
    x = grid.axis(0)
    c = (0.5 - x) * 3.0 + np.sin(7 * x)
    return Table(leg, grid, np.clip(1 - np.abs(x - 0.5), 0, 1), c[None, :], {"id": "line"})


def box3_table() -> Table:
    """3-D superellipsoid (1, 0.5, 0.5), p = 4; synthetic smooth field."""
    leg = CanonicalLeg("single-integrator", 3, (1.0, 0.5, 0.5), 4.0, (0.6, 0.0, 0.0), 0.1)
    grid = UniformGrid((-1.0, -0.5, -0.5), (0.1, 0.1, 0.1), (21, 11, 11), (False,) * 3)
    x = grid.nodes()
    c = np.stack([np.cos(x[..., 0]) + x[..., 1], -2 * x[..., 1] + 0.3 * x[..., 2],
                  -2 * x[..., 2] * (1 + x[..., 0] ** 2)])
    return Table(leg, grid, np.full(grid.shape, 0.5), c, {"id": "box3"})


def solved_table() -> Table | None:
    """A p = 4 corridor solved by the project's PDE solver (None if unavailable)."""
    try:
        from navtool.core.pde_integrator import solve_integrator
    except ImportError:
        return None
    leg = CanonicalLeg("single-integrator", 2, (1.0, 0.5), 4.0, (0.6, 0.0), 0.12)
    table = solve_integrator(leg, 32, error_estimate=False)
    return Table(table.leg, table.grid, table.g, table.control, {**table.meta, "id": "solved"})


def _missions() -> dict[str, list[PlacedTable]]:
    integ = SingleIntegrator(2, 0.5, 1.0)
    ann = annulus_table()
    out = {
        # three legs sharing one table; waypoints 1 apart, domains of radius 1.5
        "annulus": [PlacedTable(ann, Similarity.from_angle((1.0 * i, 0.2 * i), 1.5, 0.3 * i),
                                integ) for i in range(3)],
        # two tables, far from the origin, rotated and scaled
        "mixed": [
            PlacedTable(corridor_table(), Similarity.from_angle((105.0, -47.0), 2.3, 2.1), integ),
            PlacedTable(ann, Similarity.from_angle((104.0, -44.0), 3.0, -0.7), integ),
        ],
        # goals 0 and 1 overlap: one call may advance two legs
        "overlap": [PlacedTable(ann, Similarity.from_angle((0.05 * i, 0.0), 1.0, 0.0), integ)
                    for i in range(2)]
        + [PlacedTable(ann, Similarity.from_angle((1.0, 0.0), 1.2, 0.0), integ)],
        "car": [
            PlacedTable(car_table(), Similarity.from_angle((2.0, 1.0), 1.7, 0.8),
                        DubinsCar(0.3, 0.5, 1.2)),
            PlacedTable(car_table(), Similarity.from_angle((3.0, 2.5), 2.0, -2.6),
                        DubinsCar(0.3, 0.5, 1.2)),
        ],
        "line": [PlacedTable(line_table(), Similarity.from_angle((3.0,), 2.0, np.pi),
                             SingleIntegrator(1, 0.4, 0.8))],
        "box3": [PlacedTable(box3_table(), Similarity.from_matrix(
            (1.0, 2.0, 3.0), 1.5, _rotation3(0.4, -0.3)), SingleIntegrator(3, 0.3, np.inf))],
    }
    solved = solved_table()
    if solved is not None:
        out["solved"] = [PlacedTable(solved, Similarity.from_angle((-3.0, 4.0), 2.0, 1.0),
                                     SingleIntegrator(2, 0.5, 0.6))]
        # the hold-aware law: its own table read at λy, the input capped below B
        out["law"] = [PlacedTable(corridor_table(), Similarity.from_angle((1.0, 2.0), 2.5, 0.4),
                                  SingleIntegrator(2, 0.5, 2.0), solved, 1.08, 1.3),
                      PlacedTable(ann, Similarity.from_angle((4.0, 3.0), 2.0, -0.3),
                                  SingleIntegrator(2, 0.5, 2.0), ann, 1.02, 1.3)]
        # the time-aware law (issue 16): a screened law table (μ = 400, |c| ≈ 20) with
        # its wall push; to the firmware it is just another table
        out["timecost"] = [PlacedTable(corridor_table(),
                                       Similarity.from_angle((0.5, -1.0), 2.5, 0.2),
                                       SingleIntegrator(2, 0.5, 2.0), time_cost_table(),
                                       1.05, 1.3)]
    return out


def time_cost_table() -> Table:
    """The p = 4 corridor at μ = 400, solved, with the law's wall push (navtool.core.control)."""
    from navtool.core.control import with_wall_push
    from navtool.core.pde_integrator import solve_integrator

    leg = CanonicalLeg("single-integrator", 2, (1.0, 0.5), 4.0, (0.6, 0.0), 0.12, mu=400.0)
    table = with_wall_push(solve_integrator(leg, 64, error_estimate=False), 60.0)
    return Table(table.leg, table.grid, table.g, table.control, {**table.meta, "id": "timed"})


def _rotation3(a: float, b: float) -> np.ndarray:
    rz = np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])
    ry = np.array([[np.cos(b), 0, np.sin(b)], [0, 1, 0], [-np.sin(b), 0, np.cos(b)]])
    return rz @ ry


MISSIONS = _missions()
VARIANTS = [(name, q) for name in MISSIONS for q in (None, "u16")]


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    """Generated, compiled and loaded controllers, cached per (mission, quantize)."""
    cache: dict = {}

    def get(name: str, quantize: str | None = None):
        key = (name, quantize)
        if key not in cache:
            if GCC is None:
                pytest.skip("gcc not installed")
            legs = MISSIONS[name]
            files = generate_firmware(legs, control_rate=50.0, quantize=quantize,
                                      mission_name=name)
            d = build.write_files(files, tmp_path_factory.mktemp(f"{name}-{quantize}"))
            lib = build.compile_host_library(d)
            cache[key] = (legs, files, d, build.HostController(lib),
                          build_layout(legs, control_rate=50.0, quantize=quantize))
        return cache[key]

    return get


# ---------------------------------------------------------------------------------------
# The float32 error bound, derived term by term
# ---------------------------------------------------------------------------------------

def _cell_pairs(a: np.ndarray, axis: int, periodic: bool):
    if periodic:
        return a, np.roll(a, -1, axis=axis)
    lo = np.take(a, np.arange(a.shape[axis] - 1), axis=axis)
    hi = np.take(a, np.arange(1, a.shape[axis]), axis=axis)
    return lo, hi


def _cell_stats(field: np.ndarray, periodic: tuple[bool, ...]):
    """Per cell (and its neighbours): max |f| over corners, max |Δ_k f| over k-edges."""
    corners = [field]
    for k, per in enumerate(periodic):
        corners = [side for c in corners for side in _cell_pairs(c, k, per)]
    fmax = np.max(np.abs(np.stack(corners)), axis=0)
    lips = []
    g = len(periodic)
    for k in range(g):
        diffs = [np.abs(corners[c + (1 << (g - 1 - k))] - corners[c])
                 for c in range(1 << g) if not (c >> (g - 1 - k)) & 1]
        lips.append(np.max(np.stack(diffs), axis=0))
    modes = ["wrap" if p else "nearest" for p in periodic]
    return (maximum_filter(fmax, size=3, mode=modes),
            [maximum_filter(v, size=3, mode=modes) for v in lips])


def _cells_of(table: Table, x: np.ndarray) -> tuple[np.ndarray, ...]:
    """Cell index per axis of grid coordinates x, by the rule of interpolate_kernel."""
    idx = []
    for k in range(table.grid.ndim):
        n = table.grid.count[k]
        if table.grid.periodic[k]:
            idx.append(np.floor(np.mod(x[:, k], n)).astype(np.int64) % n)
        else:
            u = np.clip(x[:, k], 0, n - 1)
            idx.append(np.minimum(np.floor(u).astype(np.int64), n - 2))
    return tuple(idx)


class Bounds:
    """A-priori float32 bounds for one firmware layout (first order in U32, ×SAFETY).

    * d = q − c: |δd_j| ≤ U(|c_j| + |d_j|) (rounding c, then the subtraction);
    * x_k = b_k + Σ M_kj d_j: |δx_k| ≤ Σ|M_kj||δd_j| + (n+3)U(|b_k| + Σ|M_kj||d_j|);
      heading: U·s(2|shift| + |θ|) + 3U|x_θ| + U·n_θ (the wrap subtraction);
    * the interpolant is Lipschitz in x_k with constant max|Δ_k f| on the cells around
      x (multilinear on each cell): |δc| ≤ Σ_k L_k |δx_k| + U·F (table rounding)
      + (3G + 4)U·F (lerp chain), F the local max |f|; u16 adds scale/2 (per node, and
      a convex combination of nodes keeps it) and the decoding offset + scale·v;
    * u = K c: |δu_i| ≤ Σ_f |K_if||δc_f| + (m+3)U Σ_f|K_if| F_f;
    * saturation is a projection on a convex set (1-Lipschitz) plus (m+6)U·B rounding.
    """

    def __init__(self, layout):
        self.layout = layout
        self.stats = {}
        for ti, tl in enumerate(layout.tables):
            per = tl.table.grid.periodic
            self.stats[ti] = [_cell_stats(f, per) for f in np.asarray(tl.table.control)]

    def input_tolerance(self, leg_index: int, q: np.ndarray) -> np.ndarray:
        lay = self.layout
        leg = lay.legs[leg_index]
        tl = lay.tables[leg.table_index]
        table = tl.table
        n, g, m = lay.space_dim, lay.grid_dim, lay.num_fields
        d = q[:, :n] - leg.center
        dd = U32 * (np.abs(leg.center) + np.abs(d))
        am = np.abs(leg.grid_matrix)
        dx = np.zeros((q.shape[0], g))
        x = np.zeros((q.shape[0], g))
        x[:, :n] = leg.grid_offset + d @ leg.grid_matrix.T
        dx[:, :n] = dd @ am.T + (n + 3) * U32 * (np.abs(leg.grid_offset) + np.abs(d) @ am.T)
        if lay.is_car:
            s = leg.heading_scale
            xt = (q[:, n] - leg.heading_shift) * s
            x[:, n] = xt
            dx[:, n] = (U32 * s * (2 * abs(leg.heading_shift) + np.abs(q[:, n]))
                        + 3 * U32 * np.abs(xt) + U32 * table.grid.count[n])
        cells = _cells_of(table, x)
        dc = np.zeros((q.shape[0], m))
        fmax = np.zeros((q.shape[0], m))
        for f in range(m):
            fm, lips = self.stats[leg.table_index][f]
            fl = fm[cells]
            err = sum(lips[k][cells] * dx[:, k] for k in range(g))
            if lay.quantize == "u16":
                err = err + tl.scale[f] / 2 + (3 * g + 6) * U32 * (fl + abs(tl.offset[f]))
            else:
                err = err + (3 * g + 5) * U32 * fl
            dc[:, f] = err
            fmax[:, f] = fl
        ak = np.abs(leg.gain)
        du = dc @ ak.T + (m + 3) * U32 * fmax @ ak.T
        tol = np.linalg.norm(du, axis=1)
        bound = lay.model.input_bound
        if np.isfinite(bound):
            tol = tol + (m + 6) * U32 * bound
        return SAFETY * tol

    def level_band(self, leg_index: int, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(F, half-width of the band around F = 1 where float32 may decide either way)."""
        leg = self.layout.legs[leg_index]
        n = self.layout.space_dim
        p = leg.exponent
        d = q[:, :n] - leg.center
        dd = U32 * (np.abs(leg.center) + np.abs(d))
        al = np.abs(leg.level_matrix)
        y = d @ leg.level_matrix.T
        dy = dd @ al.T + (n + 2) * U32 * np.abs(d) @ al.T
        F = np.sum(np.abs(y) ** p, axis=1)
        extra = p / 2 + n + 1 if leg.half_power else p + n + 4
        dF = np.sum(p * np.abs(y) ** (p - 1) * dy, axis=1) + extra * U32 * F
        return F, SAFETY * dF

    def goal_band(self, leg_index: int, q: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
        """(|e|², band half-width, r²) of the goal test of one leg."""
        leg = self.layout.legs[leg_index]
        n = self.layout.space_dim
        e = q[:, :n] - leg.goal_center
        de = U32 * (np.abs(leg.goal_center) + np.abs(e))
        r2 = np.sum(e * e, axis=1)
        band = np.sum(2 * np.abs(e) * de, axis=1) + (n + 1) * U32 * r2
        rr = leg.goal_radius**2
        return r2, SAFETY * (band + U32 * rr), rr


def compare(legs, layout, host, leg0, q, bounds: Bounds | None = None, c_results=None):
    """Run C and Python on the same states; assert agreement; return a summary.

    ``c_results`` = (status, leg, u) computed elsewhere (e.g. on the Cortex-M4F) replaces
    the host library's answer.
    """
    q = np.asarray(q, dtype=np.float32).astype(np.float64)
    leg0 = np.broadcast_to(np.asarray(leg0, dtype=np.int64), (q.shape[0],)).copy()
    bounds = bounds or Bounds(layout)
    sp, lp, up = reference_step(legs, leg0, q)
    sc, lc, uc = host.step(leg0, q) if c_results is None else c_results
    n_legs = len(legs)
    ambiguous = np.zeros(q.shape[0], dtype=bool)
    finite = np.all(np.isfinite(q), axis=1)
    for i in range(n_legs):
        # goal tests made on the Python path: legs leg0 .. lp (lp's test said "not in goal")
        on_path = finite & (leg0 <= i) & (i <= lp)
        if on_path.any():
            r2, band, rr = bounds.goal_band(i, q[on_path])
            ambiguous[np.flatnonzero(on_path)[np.abs(r2 - rr) <= band]] = True
        at = finite & (lp == i)
        if at.any():
            F, dF = bounds.level_band(i, q[at])
            ambiguous[np.flatnonzero(at)[np.abs(F - 1.0) <= dF]] = True
    clear = ~ambiguous
    bad = clear & ((sp != sc) | (lp != lc))
    assert not bad.any(), (
        f"{bad.sum()} states switch or fault differently, first: q={q[bad][0]}, "
        f"leg0={leg0[bad][0]}, python=({sp[bad][0]}, {lp[bad][0]}), "
        f"C=({sc[bad][0]}, {lc[bad][0]})")
    assert np.all(uc[sc != ACTIVE] == 0.0), "u must be 0 unless ACTIVE"
    assert np.all(np.isin(sc, (ACTIVE, ARRIVED, FAULT)))
    same = (sp == sc) & (lp == lc) & (sc == ACTIVE)
    err = np.zeros(q.shape[0])
    tol = np.zeros(q.shape[0])
    for i in range(n_legs):
        at = np.flatnonzero(same & (lc == i))
        if at.size:
            err[at] = np.linalg.norm(uc[at].astype(np.float64) - up[at], axis=1)
            tol[at] = bounds.input_tolerance(i, q[at])
    over = err > tol
    assert not over.any(), (
        f"{over.sum()} inputs off by more than the float32 bound; worst "
        f"err {err[over].max():.3e} vs tol {tol[over][np.argmax(err[over])]:.3e} at "
        f"q={q[over][np.argmax(err[over])]}")
    return {"n": int(q.shape[0]), "ambiguous": int(ambiguous.sum()),
            "active": int(same.sum()), "max_err": float(err.max()),
            "max_ratio": float(np.max(err[same] / tol[same])) if same.any() else 0.0,
            "status": {int(k): int(v) for k, v in zip(*np.unique(sc, return_counts=True),
                                                       strict=True)}}


# ---------------------------------------------------------------------------------------
# State generators
# ---------------------------------------------------------------------------------------

def wall_states(placed: PlacedTable, rng, per_delta: int = 300) -> np.ndarray:
    """States at F = (1 + δ)^p along random directions, δ from −1e-2 to +1e-2 and 0."""
    leg = placed.table.leg
    p = 2.0 if leg.dim == 1 else leg.exponent
    semi = np.asarray(leg.semi_axes)
    out = []
    for delta in (-1e-2, -1e-4, -1e-6, -1e-7, 0.0, 1e-7, 1e-6, 1e-4, 1e-2):
        v = rng.normal(size=(per_delta, leg.dim))
        t = np.sum(np.abs(v / semi) ** p, axis=1) ** (-1.0 / p)
        pos = placed.transform.to_world(v * (t * (1 + delta))[:, None])
        out.append(_with_heading(placed, pos, rng))
    return np.concatenate(out)


def goal_states(placed: PlacedTable, rng, per_delta: int = 300) -> np.ndarray:
    """States at distance r(1 + δ) from the goal centre, δ from −1e-2 to +1e-2."""
    centre, radius = placed.goal()
    d = centre.shape[0]
    out = []
    for delta in (-1e-2, -1e-5, -1e-7, 0.0, 1e-7, 1e-5, 1e-2):
        v = rng.normal(size=(per_delta, d))
        v /= np.linalg.norm(v, axis=1, keepdims=True)
        out.append(_with_heading(placed, centre + radius * (1 + delta) * v, rng))
    return np.concatenate(out)


def _with_heading(placed, pos, rng):
    if isinstance(placed.model, DubinsCar):
        return np.hstack([pos, rng.uniform(-4 * np.pi, 4 * np.pi, size=(pos.shape[0], 1))])
    return pos


# ---------------------------------------------------------------------------------------
# Tests
# ---------------------------------------------------------------------------------------

@needs_gcc
@pytest.mark.parametrize("name,quantize", VARIANTS)
def test_compiles_with_every_warning_as_error(built, name, quantize, tmp_path):
    _, files, _, _, _ = built(name, quantize)
    d = build.write_files(files, tmp_path)
    # every variant at -O2 (the library fixture also built it); two of them at all levels
    levels = ("-O0", "-O2", "-Os") if name in ("mixed", "car") else ("-O2",)
    for opt in levels:
        text = build.compile_check(d, opt=opt, flags=("-trigraphs",))
        assert "warning" not in text


@needs_gcc
@pytest.mark.parametrize("name,quantize", VARIANTS)
def test_matches_python_on_random_states(built, name, quantize):
    legs, _, _, host, layout = built(name, quantize)
    rng = np.random.default_rng(20261213)
    bounds = Bounds(layout)
    for i, placed in enumerate(legs):
        q = sample_states(placed, 10_000, rng)
        if isinstance(placed.model, DubinsCar):
            q[:, 2] = rng.uniform(-4 * np.pi, 4 * np.pi, size=q.shape[0])
        summary = compare(legs, layout, host, i, q, bounds)
        # the derived band is ~1e-6 of F: a uniform sample of 10^4 states should meet it
        # a handful of times at most (expected count ≪ 1)
        assert summary["ambiguous"] <= 5, summary
        assert summary["active"] >= 9_000, summary


@needs_gcc
@pytest.mark.parametrize("name", list(MISSIONS))
def test_walls_goal_spheres_and_switches(built, name):
    legs, _, _, host, layout = built(name)
    rng = np.random.default_rng(7)
    bounds = Bounds(layout)
    n_legs = len(legs)
    for i, placed in enumerate(legs):
        walls = wall_states(placed, rng)
        compare(legs, layout, host, i, walls, bounds)
        for start in {max(i - 1, 0), i}:
            compare(legs, layout, host, start, goal_states(placed, rng), bounds)
    # deep inside the last goal on the last leg: ARRIVED, u = 0; leg = N stays ARRIVED
    centre, _ = legs[-1].goal()
    q = _with_heading(legs[-1], centre[None], rng)
    status, leg, u = host.step(n_legs - 1, q)
    assert status[0] == ARRIVED and leg[0] == n_legs and np.all(u == 0)
    status, leg, u = host.step(n_legs, q + 100.0)
    assert status[0] == ARRIVED and leg[0] == n_legs
    # wall states well away from the band agree exactly (no state is ambiguous there)
    placed = legs[0]
    far = wall_states(placed, rng, per_delta=50)
    s = compare(legs, layout, host, 0, far[np.r_[0:50, 400:450]], bounds)
    assert s["ambiguous"] == 0


@needs_gcc
def test_one_call_can_cross_several_goal_sets(built):
    legs, _, _, host, layout = built("overlap")
    c0, r0 = legs[0].goal()
    c1, r1 = legs[1].goal()
    assert np.linalg.norm(c0 - c1) < r0 + r1  # the fixture really overlaps
    q = np.array([[0.5 * (c0[0] + c1[0]), 0.0]])
    status, leg, _ = host.step(0, q)
    sp, lp, _ = reference_step(legs, np.array([0]), q)
    assert (status[0], leg[0]) == (sp[0], lp[0]) == (ACTIVE, 2)


@needs_gcc
@pytest.mark.parametrize("name", ["annulus", "car", "box3", "line"])
def test_adversarial_states_are_refused_safely(built, name):
    legs, _, _, host, layout = built(name)
    n = layout.grid_dim
    specials = np.array([np.nan, np.inf, -np.inf, 3.4e38, -3.4e38, 1e38, 1e-45, -1e-45,
                         1e-40, 0.0, -0.0, 1.0], dtype=np.float32)
    rng = np.random.default_rng(3)
    combos = rng.choice(specials, size=(4000, n))
    combos[:20] = np.nan
    status, leg, u = host.step(rng.integers(0, len(legs), size=combos.shape[0]), combos)
    nonfinite = ~np.all(np.isfinite(combos), axis=1)
    assert np.all(status[nonfinite] == FAULT)
    assert np.all(u[status != ACTIVE] == 0)
    assert np.all(np.isfinite(u))
    if np.isfinite(layout.model.input_bound):
        assert np.all(np.linalg.norm(u, axis=1) <= layout.model.input_bound * (1 + 4 * U32))
    # the same finite states through Python
    fin = ~nonfinite
    compare(legs, layout, host, leg[fin] * 0, combos[fin].astype(np.float64))
    # points exactly on an axis-aligned wall of the first leg (F = 1 in both precisions
    # when the placement is the identity rotation) must fault
    # corrupt leg indices are refused
    status, leg, u = host.step(np.array([-1, len(legs) + 1, 2**31 - 1, -(2**31)]),
                               np.zeros((4, n)))
    assert np.all(status == FAULT) and np.all(u == 0)


@needs_gcc
def test_exactly_on_the_wall_faults(tmp_path):
    integ = SingleIntegrator(2, 0.5, 1.0)
    legs = [PlacedTable(annulus_table(), Similarity.from_angle((0.0, 0.0), 2.0, 0.0), integ)]
    d = build.write_files(generate_firmware(legs, control_rate=10.0), tmp_path)
    host = build.HostController(build.compile_host_library(d))
    q = np.array([[2.0, 0.0], [-2.0, 0.0], [0.0, 2.0], [0.0, -2.0],
                  [np.nextafter(np.float32(2.0), np.float32(0.0)), 0.0]])
    status, _, u = host.step(0, q)
    assert list(status[:4]) == [FAULT] * 4 and np.all(u[:4] == 0)
    assert status[4] == ACTIVE


def _sanitizer_works(tmp: Path) -> bool:
    src = tmp / "probe.c"
    src.write_text("int main(void) { return 0; }\n")
    done = subprocess.run([GCC, "-fsanitize=address,undefined", str(src), "-o",
                           str(tmp / "probe")], capture_output=True)
    if done.returncode != 0:
        return False
    return subprocess.run([str(tmp / "probe")], capture_output=True).returncode == 0


@needs_gcc
@pytest.mark.slow
@pytest.mark.parametrize("name,quantize", [("mixed", None), ("car", "u16"), ("box3", None),
                                           ("line", "u16")])
def test_sanitizers_find_nothing(built, name, quantize, tmp_path):
    if not _sanitizer_works(tmp_path):
        pytest.skip("gcc's address/undefined sanitizers do not run here")
    legs, _, d, _, layout = built(name, quantize)
    exe = tmp_path / "fuzz"
    build._run([GCC, *build.HOST_WARNING_FLAGS, "-O1", "-g", "-fsanitize=address,undefined",
                "-fno-sanitize-recover=all", "-fno-omit-frame-pointer", "-I", str(d),
                str(d / "navtool_controller.c"), str(HARNESS / "fuzz_driver.c"), "-o",
                str(exe), "-lm"])
    rng = np.random.default_rng(11)
    n = layout.grid_dim
    specials = np.array([np.nan, np.inf, -np.inf, 3.4e38, -3.4e38, 1e30, 1e-45, 1e-38,
                         0.0, -0.0], dtype=np.float32)
    parts = [rng.choice(specials, size=(3000, n))]
    for placed in legs:
        parts += [sample_states(placed, 1000, rng), wall_states(placed, rng, 50),
                  goal_states(placed, rng, 50)]
        lo = np.asarray(placed.domain().center) - 3 * max(placed.domain().semi_axes)
        box = rng.uniform(lo, -lo + 2 * np.asarray(placed.domain().center),
                          size=(1000, placed.table.leg.dim))
        parts.append(_with_heading(placed, box, rng))
    q = np.concatenate([p.astype(np.float32) for p in parts])
    if layout.is_car:
        q[-500:, 2] = rng.choice(np.array([1e30, -1e30, 1e7, 3e38, -0.0], np.float32), 500)
    legs0 = rng.integers(-2, len(legs) + 2, size=q.shape[0]).astype(np.int32)
    rec = np.zeros(q.shape[0], dtype=[("leg", "<i4"), ("q", "<f4", (n,))])
    rec["leg"], rec["q"] = legs0, q
    (tmp_path / "in.bin").write_bytes(rec.tobytes())
    env = {**os.environ, "ASAN_OPTIONS": "detect_leaks=1:abort_on_error=0:halt_on_error=1",
           "UBSAN_OPTIONS": "print_stacktrace=1:halt_on_error=1"}
    done = subprocess.run([str(exe), str(tmp_path / "in.bin"), str(tmp_path / "out.bin")],
                          capture_output=True, text=True, env=env, timeout=120)
    assert done.returncode == 0, done.stderr[-3000:]
    assert "runtime error" not in done.stderr and "Sanitizer" not in done.stderr
    assert f"records {q.shape[0]}" in done.stdout
    m = layout.num_fields
    out = np.frombuffer((tmp_path / "out.bin").read_bytes(),
                        dtype=[("status", "<i4"), ("leg", "<i4"), ("u", "<f4", (m,))])
    bad_leg = (legs0 < 0) | (legs0 > len(legs))
    assert np.all(out["status"][bad_leg] == FAULT)
    assert np.all(np.isfinite(out["u"]))


@needs_gcc
@pytest.mark.slow
def test_output_is_deterministic(tmp_path):
    legs = MISSIONS["mixed"]
    a = generate_firmware(legs, control_rate=50.0, quantize="u16", mission_name="m")
    b = generate_firmware(legs, control_rate=50.0, quantize="u16", mission_name="m")
    assert a == b
    # a fresh interpreter with another hash seed prints the same bytes
    here = str(Path(__file__).parent)
    script = (
        f"import sys, json; sys.path.insert(0, {here!r})\n"
        "import test_firmware as t\n"
        "from navtool.firmware.generate import generate_firmware\n"
        "f = generate_firmware(t.MISSIONS['mixed'], control_rate=50.0, quantize='u16',"
        " mission_name='m')\n"
        "sys.stdout.write(json.dumps(f))\n")
    env = {**os.environ, "PYTHONHASHSEED": "12345"}
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                          env=env, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    assert json.loads(done.stdout) == a
    for text in a.values():
        assert text.isascii()


def test_tables_shared_by_legs_are_emitted_once():
    legs = MISSIONS["annulus"]
    files = generate_firmware(legs, control_rate=50.0)
    c = files["navtool_controller.c"]
    assert c.count("static const float navtool_table_") == 1
    assert c.count(".data = navtool_table_0_data,") == 3
    layout = build_layout(legs, control_rate=50.0)
    nodes = int(np.prod(legs[0].table.grid.shape))
    assert layout.table_bytes == nodes * 2 * 4
    assert build_layout(legs, control_rate=50.0, quantize="u16").table_bytes == nodes * 2 * 2


def _code_only(text: str) -> str:
    """C text without comments and string literals (sanitised text has no */ and no ")."""
    return re.sub(r'"[^"\n]*"', '""', re.sub(r"/\*.*?\*/", " ", text, flags=re.S))


HOSTILE = ('evil */ int evil_injected(void) { return 1; } /* \n#include <stdio.h>\r\n'
           '??/ trigraph ??= \\ backslash "quote" `tick` \u00e9\u202e\x00 @LEGS@ '
           '// comment\n#define NAVTOOL_STATE_DIM 99\n' + "x" * 500)


@needs_gcc
def test_hostile_mission_text_cannot_inject(tmp_path):
    integ = SingleIntegrator(2, 0.5, 1.0)
    bad = annulus_table()
    bad = Table(bad.leg, bad.grid, bad.g, bad.control, {"id": HOSTILE})
    legs = [PlacedTable(bad, Similarity.from_angle((0.0, 0.0), 1.0, 0.0), integ)]
    files = generate_firmware(legs, control_rate=50.0, mission_name=HOSTILE,
                              source_note=HOSTILE)
    clean = safe_comment(HOSTILE)
    for name, text in files.items():
        assert text.isascii(), name
        if name.endswith((".c", ".h")):
            assert "evil" not in _code_only(text)
        assert "??" not in text and "\\" not in text
        assert "@LEGS@" not in text
    header = files["navtool_controller.h"]
    assert f'#define NAVTOOL_MISSION_NAME "{clean}"' in header
    assert header.count("#define NAVTOOL_STATE_DIM") == 1
    for forbidden in ("*/", "/*", "\n", "\\", '"', "?", "`", "@"):
        assert forbidden not in clean
    d = build.write_files(files, tmp_path)
    build.compile_check(d, flags=("-trigraphs",))
    nm = subprocess.run(["nm", str(d / "navtool_controller.o")], capture_output=True,
                        text=True)
    if nm.returncode == 0:
        assert "evil" not in nm.stdout
        assert "navtool_step" in nm.stdout
    host = build.HostController(build.compile_host_library(d))
    assert host.state_dim == 2  # the injected #define did not take effect
    # comments in C: each generated comment opener has exactly one closer
    c = files["navtool_controller.c"]
    assert c.count("/*") == c.count("*/")


def test_bad_inputs_raise_navtool_errors():
    from navtool.errors import InputError

    integ = SingleIntegrator(2, 0.5, 1.0)
    ann = annulus_table()
    with pytest.raises(InputError):
        generate_firmware([], control_rate=50.0)
    with pytest.raises(InputError):
        generate_firmware([PlacedTable(ann, Similarity.from_angle((0, 0), 1, 0), integ)],
                          control_rate=0.0)
    with pytest.raises(InputError):
        generate_firmware([PlacedTable(ann, Similarity.from_angle((0, 0), 1, 0), integ)],
                          control_rate=50.0, quantize="u8")
    other = SingleIntegrator(2, 0.7, 1.0)
    with pytest.raises(InputError):
        generate_firmware([PlacedTable(ann, Similarity.from_angle((0, 0), 1, 0), integ),
                           PlacedTable(ann, Similarity.from_angle((0, 0), 1, 0), other)],
                          control_rate=50.0)
    nan = ann.control.copy()
    nan[0, 0, 0] = np.nan
    broken = Table(ann.leg, ann.grid, ann.g, nan, {"id": "nan"})
    with pytest.raises(InputError):
        generate_firmware([PlacedTable(broken, Similarity.from_angle((0, 0), 1, 0), integ)],
                          control_rate=50.0)


@pytest.mark.parametrize("name", ["annulus", "mixed", "car", "box3"])
def test_quantization_error_is_within_its_bound(name):
    report = quantization_error(MISSIONS[name], samples_per_leg=3000,
                                rng=np.random.default_rng(5))
    assert report["max_error"] <= report["max_bound"] * (1 + 1e-9)
    assert report["max_error"] > 0  # the stored codes really differ from the floats
    json.dumps(report)


@needs_gcc
def test_a_wrong_table_value_is_caught(tmp_path):
    """The comparison can fail: one node off by 1e-4 relative is detected."""
    legs = MISSIONS["mixed"]
    t = legs[0].table
    ctrl = t.control.copy()
    ctrl[0, 20, 10] *= 1 + 1e-4
    wrong = [PlacedTable(Table(t.leg, t.grid, t.g, ctrl, t.meta), legs[0].transform,
                         legs[0].model), legs[1]]
    d = build.write_files(generate_firmware(wrong, control_rate=50.0), tmp_path)
    host = build.HostController(build.compile_host_library(d))
    node = np.array([[t.grid.axis(0)[20] + 0.01, t.grid.axis(1)[10] + 0.01]])
    q = legs[0].transform.to_world(node + 0.002 * np.random.default_rng(1).normal(size=(50, 2)))
    with pytest.raises(AssertionError, match="float32 bound"):
        compare(legs, build_layout(legs, control_rate=50.0), host, 0, q)


# ---------------------------------------------------------------------------------------
# Closed loop: the same success statistics with the C and the Python controller
# ---------------------------------------------------------------------------------------

def _closed_loop(step, legs, starts, dt, noise, max_steps):
    """Euler–Maruyama of the integrator, dq = u dt + σ dW, with ``step`` as controller."""
    sigma = legs[0].model.sigma
    q = starts.astype(np.float32).astype(np.float64)
    leg = np.zeros(q.shape[0], dtype=np.int64)
    outcome = np.zeros(q.shape[0], dtype=np.int64)  # 0 running, 1 arrived, -1 fault
    for k in range(max_steps):
        live = np.flatnonzero(outcome == 0)
        if live.size == 0:
            break
        status, leg[live], u = step(leg[live], q[live])
        outcome[live[status == ARRIVED]] = 1
        outcome[live[status == FAULT]] = -1
        go = live[status == ACTIVE]
        act = status == ACTIVE
        q[go] += u[act] * dt + sigma * np.sqrt(dt) * noise[k, go]
        q[go] = q[go].astype(np.float32)  # the robot's state estimate is float32
    return outcome


@needs_gcc
@pytest.mark.slow
def test_closed_loop_success_statistics_agree(built):
    legs, _, _, host, _ = built("annulus")
    n_paths, max_steps, rate = 600, 1500, 50.0
    dt = 1.0 / rate
    rng = np.random.default_rng(424242)
    noise = rng.normal(size=(max_steps, n_paths, 2))
    starts = np.tile([[-0.9, 0.6]], (n_paths, 1))
    out_c = _closed_loop(host.step, legs, starts, dt, noise, max_steps)
    out_p = _closed_loop(lambda lg, q: reference_step(legs, lg, q), legs, starts, dt, noise,
                         max_steps)
    k_c, k_p = int(np.sum(out_c == 1)), int(np.sum(out_p == 1))
    assert np.sum(out_c == 0) == 0 and np.sum(out_p == 0) == 0, "raise max_steps"
    lo_c, hi_c = clopper_pearson(k_c, n_paths, 0.99)
    lo_p, hi_p = clopper_pearson(k_p, n_paths, 0.99)
    assert lo_p <= k_c / n_paths <= hi_p and lo_c <= k_p / n_paths <= hi_c
    assert 0 < k_c < n_paths  # the bound B matters: a non-trivial probability
    # with common noise the two runs differ only where rounding flips a boundary event
    discordant = int(np.sum(out_c != out_p))
    assert discordant <= n_paths // 50, discordant

    from navtool.core.simulate import BOUNDARY_MODES, simulate

    # the naive discretely monitored estimator, as in the loop above (no exit correction)
    assert "none" in BOUNDARY_MODES
    res = simulate(legs, starts, control_rate=rate, dt=dt, seed=99, time_cap=max_steps * dt,
                   boundary="none")
    k_s = int(np.sum(res.success()))
    lo_s, hi_s = clopper_pearson(k_s, n_paths, 0.999)
    lo_c9, hi_c9 = clopper_pearson(k_c, n_paths, 0.999)
    # independent streams: 99.9% intervals that miss each other have probability ~3e-6
    assert hi_s >= lo_c9 and hi_c9 >= lo_s, (k_c, k_s)


# ---------------------------------------------------------------------------------------
# Cortex-M4F
# ---------------------------------------------------------------------------------------

@needs_arm
@pytest.mark.parametrize("name,quantize", [("annulus", None), ("car", "u16"), ("box3", None)])
def test_builds_for_cortex_m4f(built, name, quantize):
    _, _, d, _, layout = built(name, quantize)
    sizes = build.arm_object_size(d)
    assert sizes["data"] == 0 and sizes["bss"] == 0  # everything const lives in flash
    assert sizes["rodata"] >= layout.table_bytes
    assert sizes["text"] >= sizes["rodata"] + sizes["code"]


@needs_qemu
@pytest.mark.slow
@pytest.mark.parametrize("name,quantize", [("mixed", None), ("car", "u16")])
def test_cortex_m4f_under_qemu_matches_host_and_python(built, name, quantize, tmp_path):
    legs, files, _, host, layout = built(name, quantize)
    d = build.write_files(files, tmp_path)
    rng = np.random.default_rng(17)
    q = np.concatenate([np.concatenate([sample_states(p, 150, rng), wall_states(p, rng, 10),
                                        goal_states(p, rng, 10)]) for p in legs])
    leg0 = rng.integers(0, len(legs), size=q.shape[0])
    q = q.astype(np.float32)
    res = build.run_on_qemu(d, q, leg0, reps=2)
    compare(legs, layout, None, leg0, q, c_results=(res.status, res.leg, res.u))
    sh, lh, uh = host.step(leg0, q)
    # same IEEE single arithmetic and no FMA contraction (-std=c99 -ffp-contract=off),
    # and the only library calls (sqrtf, floorf, fabsf, fmaxf) are exact or correctly
    # rounded: the M4F and the host give bit-identical results
    assert np.array_equal(res.status, sh) and np.array_equal(res.leg, lh)
    assert np.array_equal(res.u.view(np.uint32), uh.view(np.uint32))
    assert 20 < res.instructions_per_step < 2000


# ---------------------------------------------------------------------------------------
# The command
# ---------------------------------------------------------------------------------------

def _write_plan(tmp: Path, legs: list[PlacedTable], rate: float, name: str) -> Path:
    from navtool.io.catalog_file import Catalog, CatalogEntry
    from navtool.io.plan_file import PLAN_FORMAT, vehicle_to_json, write_plan
    from navtool.io.table_file import save_table

    tables = tmp / "tables"
    tables.mkdir()
    entries, shas = [], {}
    for placed in legs:
        t = placed.table
        if t.id not in shas:
            shas[t.id] = save_table(t, tables / f"{t.id}.npz")
            entries.append(CatalogEntry(t.id, f"{t.id}.npz", shas[t.id], t.leg, 32, 0, None))
    Catalog(tables, entries).write()
    plan_legs = []
    # the mission starts at the first domain's centre (the canonical origin), G₀ small
    first = np.asarray(legs[0].transform.offset, dtype=float)
    start_state = list(map(float, first))
    if legs[0].model.name == "dubins":
        start_state.append(float(legs[0].transform.angle))
    for i, placed in enumerate(legs):
        dom = placed.domain()
        c, r = placed.goal()
        start = legs[i - 1].goal() if i else (first, 0.05 * placed.transform.scale)
        plan_legs.append({
            "index": i + 1,
            "start": {"center": list(map(float, start[0])), "radius": float(start[1])},
            "goal": {"center": list(map(float, c)), "radius": float(r)},
            "domain": dom.to_json(),
            "table": {"id": placed.table.id, "sha256": shas[placed.table.id],
                      "transform": placed.transform.to_json()},
            "law": {"margin": 0.0, "scale": 1.0, "table": None},
        })
    waypoints = [list(map(float, first))] + [leg["goal"]["center"] for leg in plan_legs]
    plan = {"format": PLAN_FORMAT, "vehicle": vehicle_to_json(legs[0].model, rate),
            "law": {"margin": 0.0, "input_cap": None},
            "mission": {"file": "synthetic.toml", "sha256": "0" * 64, "name": name},
            "start": start_state, "goal": dict(plan_legs[-1]["goal"]),
            "waypoints": waypoints, "legs": plan_legs}
    path = tmp / "plan.json"
    write_plan(plan, path)
    return path


@needs_gcc
def test_command_writes_the_firmware_of_a_plan(tmp_path, monkeypatch):
    from click.testing import CliRunner

    from navtool.cli.main import cli
    from navtool.io.plan_file import load_placed_legs

    plan = _write_plan(tmp_path, MISSIONS["mixed"], 40.0, "corridor */ run")
    monkeypatch.setenv("NAVTOOL_TABLES", str(tmp_path / "tables"))
    out = tmp_path / "fw"
    runner = CliRunner()
    res = runner.invoke(cli, ["export-firmware", str(plan), "-o", str(out), "--quantize",
                              "u16", "--json"])
    assert res.exit_code == 0, res.output
    fig = json.loads(res.stdout)
    assert sorted(p.name for p in out.iterdir()) == sorted(OUTPUT_FILES)
    _, _, rate, legs = load_placed_legs(plan)
    assert rate == 40.0
    want = generate_firmware(legs, control_rate=rate, quantize="u16",
                             mission_name="corridor */ run",
                             source_note=(out / "navtool_controller.c").read_text()
                             .split("Source: ")[1].split("\n")[0])
    for name, text in want.items():
        assert (out / name).read_text() == text
    assert fig["table_bytes"] == build_layout(legs, control_rate=rate,
                                              quantize="u16").table_bytes
    assert fig["table_bytes_by_storage"] == {
        "u16": fig["table_bytes"],
        "float32": build_layout(legs, control_rate=rate, quantize=None).table_bytes}
    assert fig["quantization"]["max_error"] <= fig["quantization"]["bound"]
    assert fig["host"]["ns_per_step"] > 0
    # an existing folder is updated in place, other files are left alone
    (out / "keep.txt").write_text("mine")
    res = runner.invoke(cli, ["export-firmware", str(plan), "-o", str(out), "--no-measure"])
    assert res.exit_code == 0, res.output
    assert (out / "keep.txt").read_text() == "mine"
    assert "table bytes" in res.stdout


def test_command_errors_exit_cleanly(tmp_path, monkeypatch):
    from click.testing import CliRunner

    from navtool.cli.main import cli

    runner = CliRunner()
    res = runner.invoke(cli, ["export-firmware", str(tmp_path / "none.json"), "-o",
                              str(tmp_path / "fw")])
    assert res.exit_code == 1 and "plan file not found" in res.output
    assert not (tmp_path / "fw").exists()
    res = runner.invoke(cli, ["export-firmware", "p.json", "-o", "x", "--quantize", "u8"])
    assert res.exit_code == 2
    plan = _write_plan(tmp_path, MISSIONS["annulus"], 50.0, "a")
    monkeypatch.setenv("NAVTOOL_TABLES", str(tmp_path / "tables"))
    blocker = tmp_path / "file"
    blocker.write_text("x")
    res = runner.invoke(cli, ["export-firmware", str(plan), "-o", str(blocker),
                              "--no-measure"])
    assert res.exit_code == 1 and "not a folder" in res.output
    assert blocker.read_text() == "x"
    assert not list(tmp_path.glob(".file.*"))  # no staging folder left behind
