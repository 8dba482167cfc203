"""certify() on a 1-D two-leg mission whose every number is known exactly.

Legs: the exact interval table (D = (−1, 1), G = [0.3, 0.5] canonical), placed at 0 and
at 0.8, σ = 0.5, |u| ≤ 0.5: leg 1 from −0.4 always arrives at 0.3 (paths are continuous),
which is leg 2's worst start on ∂G_1 = {0.3, 0.5}; so the end-to-end mission success
equals the product of the legs' worst-start successes, each given exactly by the
scale-function quadrature of the saturated drift (tests/test_simulate.py). Thresholds:
exact 99.9 % Clopper–Pearson intervals, or the certificate's own stated confidence.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from test_simulate import interval_table, placed_1d, scale_quadrature

from navtool.core.certification import SamplingState, boundary_candidates, certify
from navtool.core.grid import UniformGrid
from navtool.core.simulate import simulate
from navtool.core.stats import clopper_pearson
from navtool.core.tables import CanonicalLeg, PlacedTable, Table

SIGMA, BOUND, X0 = 0.5, 0.5, -0.4
RATE = 2500.0  # with dt = 4e-4 one step per control period: the drift is continuous


@pytest.fixture(scope="module")
def mission():
    table = interval_table(100)
    legs = [placed_1d(table, SIGMA, BOUND), placed_1d(table, SIGMA, BOUND, offset=0.8)]
    h1, _ = scale_quadrature(table, SIGMA, BOUND, X0)
    h2_worst, _ = scale_quadrature(table, SIGMA, BOUND, 0.3 - 0.8)
    h2_other, _ = scale_quadrature(table, SIGMA, BOUND, 0.5 - 0.8)
    return legs, table, (h1, h2_worst, h2_other)


def exact_h_table(table: Table, nodes: int = 101) -> Table:
    """h of the saturated law on a fine grid by quadrature: an exact closed-loop 'grid'."""
    leg = table.leg
    grid = UniformGrid((-1.0,), (2.0 / (nodes - 1),), (nodes,), (False,))
    x = grid.axis(0)
    lo_goal = leg.goal_center[0] - leg.goal_radius
    hi_goal = leg.goal_center[0] + leg.goal_radius
    h = np.array([scale_quadrature(table, SIGMA, BOUND, v, n=4001)[0]
                  if -1.0 < v < lo_goal else (1.0 if lo_goal <= v <= hi_goal else np.nan)
                  for v in x])
    h = np.where(np.isnan(h), 0.0, h)  # right side not needed: starts are on the left
    return Table(CanonicalLeg("single-integrator", 1, (1.0,), 2.0, leg.goal_center,
                              leg.goal_radius), grid, h, np.zeros((1, nodes)),
                 {"id": "exact-h", "solver": "quadrature"})


def test_certificate_numbers_against_exact(mission):
    legs, table, (h1, h2w, h2o) = mission
    calls = []
    cert = certify(legs, [X0], control_rate=RATE, paths=1000, seed=21, confidence=0.99,
                   closed_loop_grid=lambda placed: exact_h_table(table),
                   progress=lambda done, total: calls.append((done, total)))
    assert 0.3 < h1 < 0.99 and 0.3 < h2w < h2o < 0.999  # a non-trivial mission
    m = cert.mission
    exact = h1 * h2w
    assert m.trials == 1024  # rounded up to whole blocks
    # end-to-end bounds at the certificate's 99 % (fixed seed: a deterministic check)
    assert m.lower <= exact <= m.upper
    leg1, leg2 = cert.legs
    # (a) from the arrivals: leg 2 starts at 0.3 in every successful path
    assert leg2.from_arrivals.lower <= h2w <= leg2.from_arrivals.upper
    assert leg1.from_arrivals.lower <= h1 <= leg1.from_arrivals.upper
    # composable: leg 1 from the start, leg 2 from both points of ∂G_1, each bound
    # below its exact value; the worst candidate is 0.3
    c1, c2 = leg1.composable, leg2.composable
    assert c1["candidates"][0]["lower_bound"] <= h1
    assert [c["state"] for c in c2["candidates"]] == [[pytest.approx(0.3)],
                                                      [pytest.approx(0.5)]]
    assert c2["candidates"][0]["lower_bound"] <= h2w
    assert c2["candidates"][1]["lower_bound"] <= h2o
    assert c2["worst_state"] == [pytest.approx(0.3)]
    assert cert.composable_lower_bound <= exact
    assert cert.composable_lower_bound > exact - 0.15  # not vacuous
    assert cert.composable_candidates == 3
    assert c2["level_each"] == pytest.approx(1 - 0.01 / 3)
    # candidate streams keep pace: 2 candidates × ⌈4·256/(2·16)⌉ = 32 blocks each
    assert [c["trials"] for c in c2["candidates"]] == [512, 512]
    # grid numbers: the injected exact h at the candidates
    assert leg2.grid["success_min_candidates"] == pytest.approx(h2w, abs=2e-3)
    assert leg1.grid["success_at_start"] == pytest.approx(h1, abs=2e-3)
    # cost and time statistics are populated and consistent
    assert leg1.cost["mean"] > 0 and leg1.time_to_goal["q50"] <= leg1.time_to_goal["q99"]
    assert 0.0 < leg1.saturated_share <= 1.0
    assert leg1.max_input == pytest.approx(BOUND)
    assert leg1.exits + leg1.timeouts + leg1.from_arrivals.successes == 1024
    # progress: monotone and ending at the total
    assert calls and all(b[0] >= a[0] for a, b in zip(calls, calls[1:], strict=False))
    assert calls[-1][0] == calls[-1][1]
    json.dumps(cert.to_json())


@pytest.mark.parametrize("workers, window, chunk", [(1, 1, None), (2, 2, None),
                                                   (2, 5, None), (1, 3, 100)])
def test_same_certificate_for_any_workers_window_and_chunk(mission, workers, window, chunk):
    legs, _, _ = mission
    ref = certify(legs, [X0], control_rate=RATE, paths=700, seed=5, confidence=0.95,
                  require=0.6).to_json()
    other = certify(legs, [X0], control_rate=RATE, paths=700, seed=5, confidence=0.95,
                    require=0.6, workers=workers, window=window, chunk=chunk).to_json()
    assert json.dumps(ref) == json.dumps(other)


def test_require_just_below_exact_passes_and_just_above_fails(mission):
    legs, _, (h1, h2w, _) = mission
    exact = h1 * h2w
    for seed in (3, 4):
        below = certify(legs, [X0], control_rate=RATE, paths=40000, seed=seed,
                        confidence=0.95, require=exact - 0.03, composable=False)
        above = certify(legs, [X0], control_rate=RATE, paths=40000, seed=seed,
                        confidence=0.95, require=exact + 0.03, composable=False)
        assert below.decision == "PASS" and below.mission.lower >= exact - 0.03
        assert above.decision == "FAIL" and above.mission.upper < exact + 0.03
        # stopped at the first block that decided
        assert below.paths < 40000 and above.paths < 40960
        assert below.composable_lower_bound is None


def test_resumed_run_equals_one_longer_run(mission):
    legs, _, _ = mission
    short = certify(legs, [X0], control_rate=RATE, paths=512, seed=9)
    resumed = certify(legs, [X0], control_rate=RATE, paths=1536, seed=9,
                      resume=SamplingState.from_json(json.loads(json.dumps(
                          short.state.to_json())), len(legs)))
    whole = certify(legs, [X0], control_rate=RATE, paths=1536, seed=9)
    assert json.dumps(resumed.to_json()) == json.dumps(whole.to_json())
    with pytest.raises(ValueError, match="other options: seed"):
        certify(legs, [X0], control_rate=RATE, paths=1536, seed=10, resume=short.state)


def test_interrupted_run_keeps_its_blocks_and_resumes(mission):
    legs, _, _ = mission
    from navtool.core.sampling import local_runner

    base = local_runner(legs)
    rounds = []

    def flaky(tasks):
        rounds.append(len(tasks))
        if len(rounds) == 3:
            raise KeyboardInterrupt
        yield from base(tasks)

    with pytest.raises(KeyboardInterrupt) as info:
        certify(legs, [X0], control_rate=RATE, paths=2048, seed=12, runner=flaky)
    partial = info.value.partial_certificate
    assert partial.paths == 2 * 2 * 256  # two folded rounds of two blocks
    resumed = certify(legs, [X0], control_rate=RATE, paths=2048, seed=12,
                      resume=partial.state)
    whole = certify(legs, [X0], control_rate=RATE, paths=2048, seed=12)
    assert json.dumps(resumed.to_json()) == json.dumps(whole.to_json())


def test_boundary_candidates_lie_on_the_goal_sphere():
    from test_simulate import annulus_table

    from navtool.core.models import SingleIntegrator
    from navtool.core.transforms import Similarity

    placed = PlacedTable(annulus_table(20), Similarity.from_angle((1.0, 1.0), 2.0, 0.5),
                         SingleIntegrator(2, 1.0))
    c, r = placed.goal()
    pts = boundary_candidates(placed)
    np.testing.assert_allclose(np.linalg.norm(pts - c, axis=1), r)
    assert pts.shape == (16, 2)


def test_with_the_project_closed_loop_solver(mission):
    from navtool.core import closed_loop

    legs, table, (h1, h2w, _) = mission
    cert = certify(legs[:1], [X0], control_rate=RATE, paths=256, seed=1, confidence=0.95,
                   closed_loop_grid=lambda p: closed_loop.closed_loop_table(p, cells=200))
    grid = cert.legs[0].grid
    # first-order upwind scheme at h = 0.01: within 0.02 of the exact h (its own
    # Richardson estimate is recorded in the table's meta)
    assert grid["success_at_candidates"][0] == pytest.approx(h1, abs=0.02)
    assert "seconds" not in json.dumps(grid)  # no wall clock in a certificate


def test_car_mission_structure():
    from test_simulate import steering_car_table

    from navtool.core.models import DubinsCar
    from navtool.core.transforms import Similarity

    table = steering_car_table()
    model = DubinsCar(speed=1.0, sigma=1.0, input_bound=2.0)
    legs = [PlacedTable(table, Similarity.from_angle((0.0, 0.0), 1.0, 0.0), model),
            PlacedTable(table, Similarity.from_angle((1.2, 0.0), 2.0, 0.0), model)]
    cert = certify(legs, [-0.6, 0.0, 0.0], control_rate=100.0, paths=256, seed=2,
                   confidence=0.9)
    comp = cert.legs[1].composable
    assert len(comp["candidates"]) == 64 and cert.composable_candidates == 65
    # every candidate sampled (no screening), one block each, and bounded
    assert {c["trials"] for c in comp["candidates"]} == {16}
    lows = [c["lower_bound"] for c in comp["candidates"]]
    assert comp["lower_bound"] == min(lows) == lows[comp["worst_candidate"]]
    # the reported worst start is on ∂G_1 with a heading
    c, r = legs[0].goal()
    assert np.linalg.norm(np.asarray(comp["worst_state"][:2]) - c) == pytest.approx(r)
    assert cert.legs[1].kappa == {"leg": pytest.approx(0.5), "table": 1.0}
    assert cert.composable_lower_bound <= cert.legs[0].composable["lower_bound"]
    json.dumps(cert.to_json())


def test_grid_closed_loop_agrees_with_monte_carlo_2d():
    from test_simulate import annulus_table

    from navtool.core import closed_loop
    from navtool.core.models import SingleIntegrator
    from navtool.core.transforms import Similarity

    placed = PlacedTable(annulus_table(100), Similarity.from_angle((0.0, 0.0), 1.0, 0.0),
                         SingleIntegrator(2, 1.0, input_bound=1.0))
    q0 = np.array([[0.5, 0.0], [0.0, -0.7]])
    fine, coarse = (PlacedTable(closed_loop.closed_loop_table(placed, cells=c),
                                placed.transform, placed.model).success(q0) for c in (100, 50))
    # the monotone scheme is first order: |h_h − h_2h| estimates the error of h_h
    richardson = np.abs(fine - coarse)
    dt = 2.5e-4
    for i in range(2):
        res = simulate([placed], np.repeat(q0[i:i + 1], 3000, axis=0), control_rate=1 / dt,
                       dt=dt, seed=30 + i)
        k = int(np.count_nonzero(res.outcome[:, 0] == 1))
        lo, up = clopper_pearson(k, 3000, 0.999)
        assert lo - richardson[i] - dt <= fine[i] <= up + richardson[i] + dt
