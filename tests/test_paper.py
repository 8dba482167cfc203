"""Reduced versions of the paper's §V experiments (navtool.paper) against exact oracles.

Thresholds come from the method: the 1-D scheme is exact for piecewise-linear g, the
interpolation error of σ²/d is (h/d)²/4, Monte Carlo means carry Student-t intervals
(widened here from 95 % to a family-wise 99.9 % by the ratio of normal quantiles) and
proportions exact Clopper–Pearson ones. The cost identity E[cost] = −log g(q₀) holds
for the continuous-time law; the simulated law loses the paths that cross ∂D between
steps (reported as exits). A lost path stops within about one step's noise δ = σ√dt
of ∂D, where the cost still to pay is −log g there; so the lost fraction (its exact
upper bound f⁺) times that cost bounds how far below −log g(q₀) the mean may sit.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from scipy.stats import norm

from navtool import paper
from navtool.core.models import SingleIntegrator
from navtool.core.pde_integrator import grid_cells
from navtool.io.catalog_file import Catalog

REPO = Path(__file__).resolve().parents[1]
FAMILY = 0.999  # family-wise coverage of the mean checks


def widen(m: dict, k: int = 1) -> float:
    """Half-width of a 95 % interval widened to FAMILY coverage over k checks."""
    half = 0.5 * (m["upper"] - m["lower"])
    z95 = norm.ppf(0.5 + m["confidence"] / 2.0)
    return half * norm.ppf(1.0 - (1.0 - FAMILY) / (2.0 * k)) / z95


def lost_upper(p: dict) -> float:
    """Exact upper bound on the fraction of paths that did not reach the goal."""
    return 1.0 - p["lower"]


# ------------------------------------------------------------------------ §V.A


@pytest.fixture(scope="module")
def particle():
    return paper.particle_half_space(n_paths=512, starts=(0.6, 2.0, 3.0), seed=3,
                                     catalog_table=Catalog.open().load("si1-c0p5-e0p05"))


def test_particle_exact_g_and_law(particle):
    # piecewise-linear g is reproduced exactly by the second-order scheme (rounding only)
    assert particle["solve"]["g_max_abs_error"] < 1e-10
    # the shipped table stores g as float32: exact up to that rounding (2⁻²⁴ ≈ 6e-8)
    assert particle["catalog_table"]["g_max_abs_error"] < 1e-6
    # linear interpolation of σ²/d between nodes: relative error ≤ (h/d)²/4, d ≥ 0.1
    h = 4.0 / particle["solve"]["cells"]
    assert particle["solve"]["u_max_rel_error"] <= (h / 0.1) ** 2 / 4.0 * 1.01
    for row in particle["starts"]:
        assert row["table_cost"] == pytest.approx(row["expected_cost"], abs=1e-6)
        x = row["x0"]
        assert row["u_star"] == pytest.approx(10.0 / x if x < 0.9 else -10.0 / (4.0 - x))


def test_particle_cost_identity(particle):
    sim = particle["simulation"]
    delta = math.sqrt(paper.PARTICLE_SIGMA2 * sim["dt"])
    v_band = -math.log(float(paper.particle_exact_g(4.0 - delta)))  # the smaller g side
    k = len(particle["starts"])
    for row in particle["starts"]:
        c = row["cost"]
        assert math.isfinite(c["mean"]) and c["lower"] < c["mean"] < c["upper"]
        deficit = lost_upper(row["success"]) * v_band
        assert row["expected_cost"] - deficit - widen(c, k) <= c["mean"]
        assert c["mean"] <= row["expected_cost"] + widen(c, k)


def test_particle_feynman_kac_baseline(particle):
    fk = particle["feynman_kac"]
    est = fk["estimate"]
    assert fk["half_width"] <= 0.01
    # exact g(3) = 1/2.9 inside the exact interval (its O(dt) bias is ~1e-4 here)
    assert est["lower"] <= fk["g_exact"] <= est["upper"]
    assert fk["seconds"] > 0 and particle["solve"]["seconds"] > 0


# ------------------------------------------------------------------------ §V.B


@pytest.fixture(scope="module")
def gap():
    return paper.optimality_gap(REPO / "missions/two_disks.toml", n_paths=256, seed=5,
                                disk_cells=128, record=4)


def _band_cost(placed, delta: float) -> float:
    """Max of −log g over points δ inside ∂D (the cost a path lost there still owed)."""
    leg = placed.table.leg
    b = leg.domain().boundary(256)
    a = np.asarray(leg.semi_axes)
    p = leg.exponent
    grad = p * np.sign(b) * np.abs(b) ** (p - 1) / a**p
    inward = -grad / np.linalg.norm(grad, axis=1, keepdims=True)
    q = b + inward * delta / placed.transform.scale
    g, _ = placed.table.evaluate(q)
    return float(np.max(-np.log(np.clip(g, 1e-300, 1.0))))


@pytest.mark.slow
def test_gap_costs_finite_with_intervals(gap):
    for key in ("waypoint", "global"):
        c = gap[key]["cost"]
        assert np.isfinite([c["mean"], c["lower"], c["upper"]]).all()
        assert c["lower"] < c["mean"] < c["upper"]
        assert c["n"] > 0
        t = gap[key]["time"]
        assert 0 < t["lower"] < t["mean"] < t["upper"]


@pytest.mark.slow
def test_gap_leg_cost_identity(gap):
    plan = gap["records"]["plan"]
    legs = paper.place_legs(plan, Catalog.open(), SingleIntegrator(2, gap["sigma"]))
    dt = gap["waypoint"]["dt"]
    delta = gap["sigma"] * math.sqrt(dt)
    k = len(gap["legs"]) + 1
    for row, placed in zip(gap["legs"], legs, strict=True):
        d = row["cost_minus_expected"]
        deficit = lost_upper(row["success"]) * _band_cost(placed, delta)
        assert -deficit - widen(d, k) <= d["mean"] <= widen(d, k), row
    g = gap["global"]
    d = g["cost_minus_expected"]
    deficit = lost_upper(g["success"]) * _band_cost(gap["records"]["disk_placed"],
                                                    gap["sigma"] * math.sqrt(g["dt"]))
    assert -deficit - widen(d, k) <= d["mean"] <= widen(d, k)


@pytest.mark.slow
def test_gap_records_and_grid(gap):
    rec = gap["records"]
    assert rec["waypoint"] is not None and rec["global"] is not None
    assert rec["waypoint"].inputs.shape[1] == 2
    assert rec["global"].inputs.shape[1] == 2


def test_disk_problem_places_the_goal():
    leg, tr = paper.disk_problem([1, 1], [9, 9], 0.25, [5, 5], 5 * math.sqrt(2))
    assert tr.to_world(np.asarray(leg.goal_center)[None])[0] == pytest.approx([9, 9])
    assert leg.goal_radius * tr.scale == pytest.approx(0.25)
    assert np.linalg.norm(tr.to_canonical(np.array([[1.0, 1.0]]))[0]) < 1.0
    assert grid_cells(leg, 16) == (16, 16)
    with pytest.raises(ValueError):
        paper.disk_problem([0, 0], [1, 0], 0.1, [5, 0], 4.0)


def test_higher_dimensions_reports_the_solve():
    res = paper.higher_dimensions(cells=(8, 12))
    r8, r12 = res["rows"]
    assert 0 < r8["unknowns"] < r12["unknowns"]
    assert r8["peak_mib"] > 0 and r8["seconds"] > 0
    assert r12["table_bytes_float32"] == 4 * 4 * 13**3


@pytest.mark.slow
def test_report_keeps_hand_written_text(particle, gap, tmp_path):
    import importlib.util

    spec = importlib.util.spec_from_file_location("reproduce_paper",
                                                  REPO / "scripts/reproduce_paper.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    results = {"particle": particle, "gap": gap, "car": "car tables missing",
               "dims": paper.higher_dimensions(cells=(8,))}
    path = mod.write_report(tmp_path, results, True, 1.0)
    text = path.read_text(encoding="utf-8")
    assert mod.BEGIN in text and mod.END in text and "Where navtool differs" in text
    path.write_text("my notes\n" + text.replace("## Where navtool differs", "## Mine"),
                    encoding="utf-8")
    mod.write_report(tmp_path, results, True, 2.0)
    again = path.read_text(encoding="utf-8")
    assert again.startswith("my notes\n") and "## Mine" in again
    assert again.count(mod.BEGIN) == 1 and "2 s in all" in again


# ------------------------------------------------------------------------ §V.C


def _car_tables() -> bool:
    return any(e.leg.model == "dubins" for e in Catalog.open().entries)


@pytest.mark.slow
@pytest.mark.skipif(not _car_tables(), reason="car tables missing from tables/catalog.json")
def test_car_success_monotone_in_bound():
    res = paper.stochastic_car(REPO / "missions/car_corridor.toml", n_paths=256, seed=7,
                               bounds=(0.5, 1.0, 2.0, 4.0), record=2)
    assert {r["law"] for r in res["rows"]} == {"navtool", "paper"}
    for law in ("navtool", "paper"):
        rows = [r for r in res["rows"] if r["law"] == law]
        assert [r["omega_max"] for r in rows] == [0.5, 1.0, 2.0, 4.0]
        for r in rows:
            s = r["success"]
            assert 0.0 <= s["lower"] <= s["estimate"] <= s["upper"] <= 1.0
        for a, b in zip(rows, rows[1:], strict=False):
            assert b["success"]["upper"] >= a["success"]["lower"], (a, b)
