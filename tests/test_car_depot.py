"""A Dubins car mission on the Nav2 depot map (../shared/maps/nav2_depot): plan, certify,
export-firmware, as a user runs them.

The route is planned in OMPL's Dubins space (the default for a car with a bounded turn
rate), centred and smoothed back to curvature ≤ ω_max/v; every leg gets a law table at
its own κ. The certificate's verdict at a fixed seed is deterministic; the requirement
0.9 sits far below the 1.000 [0.996, 1.000] of benchmarks/bench_car.py (1024 paths), so
the anytime-valid bound at 512 paths (≥ 0.98 with no loss) decides it.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from navtool.cli.main import cli
from navtool.core.path_centering import polyline_curvature

MAPS = Path(__file__).resolve().parents[1].parent / "shared" / "maps"
DEPOT = MAPS / "nav2_depot" / "depot.yaml"

needs_depot = pytest.mark.skipif(not DEPOT.is_file(),
                                 reason="../shared/maps not present beside the clone")

MISSION = f"""\
format = "navtool.mission/1"
name = "depot car"

[workspace]
map = "{DEPOT}"
clearance = 0.25

[vehicle]
model = "dubins"
speed = 0.5
sigma = 0.25
input_bound = 1.0
control_rate = 20.0

[mission]
start = [3.0, 3.0, 0.0]
goal = [10.0, 8.0]
goal_radius = 0.3

[planner]
name = "rrtstar"
iterations = 3000
seed = 1
"""


def run(*args):
    return CliRunner().invoke(cli, [str(a) for a in args])


@needs_depot
def test_dubins_car_on_the_depot_plans_certifies_and_exports(tmp_path):
    (tmp_path / "m.toml").write_text(MISSION)
    plan = tmp_path / "m.plan.json"
    r = run("-q", "plan", tmp_path / "m.toml", "-o", plan)
    assert r.exit_code == 0, r.output
    doc = json.loads(plan.read_text())
    assert doc["planner"]["space"] == "dubins"
    assert len(doc["legs"]) >= 1
    for leg in doc["legs"]:
        assert leg["law"]["table"] is not None  # solved at the leg's own κ
        assert leg["table"]["kappa_leg"] > 0
    cert = tmp_path / "m.cert.json"
    r = run("-q", "certify", plan, "--paths", 512, "--seed", 1, "--require", 0.9,
            "--no-grid", "--engine", "threads", "-o", cert)
    assert r.exit_code == 0, r.output
    c = json.loads(cert.read_text())
    assert c["mission"]["decision"] == "PASS"
    fw = tmp_path / "fw"
    r = run("export-firmware", plan, "-o", fw, "--no-measure", "--json")
    assert r.exit_code == 0, r.output
    fig = json.loads(r.stdout)
    assert sorted(p.name for p in fw.iterdir()) == ["README.md", "navtool_controller.c",
                                                    "navtool_controller.h"]
    by = fig["table_bytes_by_storage"]
    assert by["float32"] == fig["table_bytes"] == 2 * by["u16"]


CORRIDOR = Path(__file__).resolve().parents[1] / "missions" / "car_corridor.toml"


@pytest.mark.parametrize("where", [pytest.param("depot", marks=needs_depot), "corridor"])
def test_centred_dubins_route_keeps_the_turning_bound(tmp_path, where):
    """Centred and smoothed (corridor), or kept as OMPL's Dubins path where smoothing
    cannot meet the bound inside the free space (the depot route): either way every
    turn, the one away from the start heading included, is within 1/ρ. OMPL's arcs are
    sampled into chords, each read as Δ/(2ρ sin(Δ/2)) ≤ (1 + Δ²/24)/ρ: 1 % for the
    chords of up to 0.48 rad it draws."""
    import navtool
    from navtool.planning.pipeline import _route

    if where == "depot":
        (tmp_path / "m.toml").write_text(MISSION)
        m = navtool.load_mission(tmp_path / "m.toml").spec
    else:
        m = navtool.load_mission(CORRIDOR).spec
    space = m.free_space()
    start = np.asarray(m.start, dtype=float)
    goal = np.asarray(m.goal, dtype=float)
    rho = m.vehicle.speed / m.vehicle.input_bound
    path = _route(m, space, start[:2], goal[:2], rho, kind="dubins", heading=start[2])
    pts = np.asarray(path.waypoints)
    assert np.allclose(pts[0], start[:2]) and np.allclose(pts[-1], goal[:2])
    assert all(space.segment_free(a, b) for a, b in zip(pts[:-1], pts[1:], strict=True))
    assert path.headings is not None and path.headings[0] == pytest.approx(start[2])
    step = np.linalg.norm(pts[1] - pts[0])
    lead = pts[0] - step * np.array([np.cos(start[2]), np.sin(start[2])])
    assert polyline_curvature(np.vstack([lead, pts])).max() <= (1.0 / rho) * 1.01
    if where == "corridor":  # centred: farther from the walls than OMPL's route
        from dataclasses import replace

        plain = replace(m, planner=replace(m.planner, center=False))
        raw = np.asarray(_route(plain, space, start[:2], goal[:2], rho, kind="dubins",
                                heading=start[2]).waypoints)
        raster = space.clearance_raster(start[:2])

        def nearest_wall(p):
            i, j = raster.cell_of(p[len(p) // 10: -len(p) // 10])
            return raster.distance[j, i].min()

        assert nearest_wall(pts) > nearest_wall(raw) + 2 * raster.h
