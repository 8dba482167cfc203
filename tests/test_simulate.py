"""Closed-loop Monte Carlo (navtool.core.simulate) against exact answers.

Fixtures are exact tables built from closed forms (1-D interval: g linear; 2-D annulus:
g = ln(1/r)/ln(1/ε)); the oracles are the scale-function quadratures of the 1-D
diffusion with the table's own (interpolated, saturated) drift, and the identity
E[cost] = −log g(q₀) of the unbounded optimal law (docs/design.md §2).

Tolerances: success counts against exact values use the two-sided Clopper–Pearson
interval at 99.9 % widened by the stated residual Euler–Maruyama bias after the
Gobet–Menozzi correction, b = dt·(σ/ℓ)²/λ² in units of the leg's length λ (the corrected
scheme is first order in dt; the uncorrected bias 0.5826·|∂h/∂n|·σ√dt is 10–100× larger
at the steps used). Means use the Student-t interval at 99.9 %.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy import integrate
from scipy import stats as st

from navtool.core import sim_kernels as K
from navtool.core.grid import UniformGrid, interpolate
from navtool.core.models import DubinsCar, SingleIntegrator
from navtool.core.simulate import BLOCK, kernel_inputs, simulate
from navtool.core.stats import clopper_pearson, mean_interval
from navtool.core.tables import CanonicalLeg, PlacedTable, Table
from navtool.core.transforms import Similarity

CONF = 0.999


# --------------------------------------------------------------------------- fixtures
def interval_table(cells: int = 200, center: float = 0.4, eps: float = 0.1) -> Table:
    """1-D D = (−1, 1), G = [c − ε, c + ε]; g linear on each side, c = (log g)' exact.

    Node values of the control at the walls use the distance max(1 − |x|, h/2), so the
    field stays finite; inside the goal each side's formula is continued to the centre.
    """
    leg = CanonicalLeg("single-integrator", 1, (1.0,), 2.0, (center,), eps)
    h = 2.0 / cells
    grid = UniformGrid((-1.0,), (h,), (cells + 1,), (False,))
    x = grid.axis(0)
    left = np.maximum(x + 1.0, h / 2)
    right = np.maximum(1.0 - x, h / 2)
    g = np.where(x < center - eps, (x + 1.0) / (center - eps + 1.0),
                 np.where(x > center + eps, (1.0 - x) / (1.0 - center - eps), 1.0))
    control = np.where(x < center, 1.0 / left, -1.0 / right)[None]
    return Table(leg, grid, np.clip(g, 0, 1), control, {"id": "interval-exact"})


def annulus_table(cells: int = 100, eps: float = 0.1) -> Table:
    """2-D unit disk, goal B(0, ε): g = ln(1/r)/ln(1/ε), ∇log g = −r̂/(r ln(1/r)).

    Nodes at or beyond the wall take the field at distance max(|1 − r|, h/2) inside
    (mirror extension); nodes inside the goal the field at r = ε.
    """
    leg = CanonicalLeg("single-integrator", 2, (1.0, 1.0), 2.0, (0.0, 0.0), eps)
    h = 2.0 / cells
    grid = UniformGrid((-1.0, -1.0), (h, h), (cells + 1, cells + 1), (False, False))
    x = grid.nodes()
    r = np.hypot(x[..., 0], x[..., 1])
    rin = 1.0 - np.maximum(np.abs(1.0 - r), h / 2)
    rin = np.clip(rin, eps, None)
    g = np.clip(np.log(1.0 / np.clip(r, eps, None)) / np.log(1.0 / eps), 0.0, 1.0)
    g = np.where(r < 1.0, g, 0.0)
    coef = -1.0 / (rin * np.log(1.0 / rin))
    rs = np.where(r > 0, r, 1.0)
    control = np.stack([coef * x[..., 0] / rs, coef * x[..., 1] / rs])
    return Table(leg, grid, g, control, {"id": "annulus-exact"})


def placed_1d(table: Table, sigma: float, bound: float = np.inf, offset: float = 0.0,
              scale: float = 1.0) -> PlacedTable:
    return PlacedTable(table, Similarity.from_angle((offset,), scale, 0.0),
                       SingleIntegrator(1, sigma, bound))


def scale_quadrature(table: Table, sigma: float, bound: float, x0: float,
                     n: int = 400_001) -> tuple[float, float]:
    """Exact h(x0) and E[∫½u²/σ² dt] of dX = sat(σ² c(X)) dt + σ dW on (−1, c − ε).

    c is the table's control interpolated by the grid rule. Scale density
    s = exp(−∫2β/σ²), S = ∫s, h = (S(x0) − S(−1))/(S(r) − S(−1)); the cost is
    ∫ G(x0, z) L(z) dz with the Green's function G = 2(S(x∧z) − S(l))(S(r) − S(x∨z))
    / ((S(r) − S(l)) σ² s(z)). Trapezoid on a mesh of n points through the grid nodes.
    """
    lo = -1.0
    hi = table.leg.goal_center[0] - table.leg.goal_radius
    z = np.union1d(np.linspace(lo, hi, n), table.grid.axis(0)[
        (table.grid.axis(0) > lo) & (table.grid.axis(0) < hi)])
    z = np.union1d(z, [x0])
    c = interpolate(table.grid, table.control[0], z[:, None])
    beta = np.clip(sigma**2 * c, -bound, bound)
    phi = integrate.cumulative_trapezoid(2.0 * beta / sigma**2, z, initial=0.0)
    s = np.exp(-(phi - phi.max()))
    S = integrate.cumulative_trapezoid(s, z, initial=0.0)
    i0 = int(np.searchsorted(z, x0))
    h = S[i0] / S[-1]
    L = 0.5 * beta**2 / sigma**2
    Sx = S[i0]
    green = 2.0 * np.where(z <= x0, S * (S[-1] - Sx), Sx * (S[-1] - S)) / (
        S[-1] * sigma**2 * s)
    cost = integrate.trapezoid(green * L, z)
    return float(h), float(cost)


def _contains(k: int, n: int, exact: float, bias: float) -> bool:
    lo, up = clopper_pearson(k, n, CONF)
    return lo - bias <= exact <= up + bias


# --------------------------------------------------------------------------- the law
def test_kernel_input_matches_placed_table_integrator():
    table = annulus_table(40)
    rng = np.random.default_rng(3)
    placed = PlacedTable(table, Similarity.from_angle((2.0, -1.0), 1.7, 0.6),
                         SingleIntegrator(2, 0.3, input_bound=0.05))
    q = placed.transform.to_world(rng.uniform(-1.2, 1.2, (500, 2)))
    for unbounded in (False, True):
        mine = kernel_inputs([placed], 0, q, unbounded=unbounded)
        ref = placed.optimal_input(q) if unbounded else placed.input(q)
        np.testing.assert_allclose(mine, ref, rtol=1e-12, atol=1e-15)
    assert np.max(np.linalg.norm(kernel_inputs([placed], 0, q), axis=1)) <= 0.05 * (1 + 1e-12)


def test_kernel_input_matches_placed_table_car():
    rng = np.random.default_rng(4)
    leg = CanonicalLeg("dubins", 2, (1.0, 0.5), 4.0, (0.6, 0.0), 0.1, kappa=2.0)
    grid = UniformGrid((-1.0, -0.5, 0.0), (0.1, 0.1, 2 * np.pi / 16), (21, 11, 16),
                       (False, False, True))
    table = Table(leg, grid, rng.uniform(0, 1, grid.shape),
                  rng.normal(size=(1, *grid.shape)), {"id": "random-field"})
    placed = PlacedTable(table, Similarity.from_angle((1.0, 2.0), 0.8, -2.0),
                         DubinsCar(0.02, 0.25, input_bound=0.03))
    can = np.column_stack([rng.uniform(-1.1, 1.1, 400), rng.uniform(-0.6, 0.6, 400),
                           rng.uniform(-10, 10, 400)])
    q = np.column_stack([placed.transform.to_world(can[:, :2]), can[:, 2]])
    np.testing.assert_allclose(kernel_inputs([placed], 0, q), placed.input(q),
                               rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(kernel_inputs([placed], 0, q, unbounded=True),
                               placed.optimal_input(q), rtol=1e-12, atol=1e-15)


def test_ziggurat_normals():
    state = np.array([11, 22, 33, 44], dtype=np.uint64)
    z = np.empty(200_000)
    K.normal_fill(state, z)
    # KS at level 1e-4 (fixed seed: deterministic), plus moments within 5 standard errors
    assert st.kstest(z, "norm").pvalue > 1e-4
    assert abs(z.mean()) < 5 / np.sqrt(z.size)
    assert abs(z.var() - 1.0) < 5 * np.sqrt(2.0 / z.size)
    assert abs(np.mean(z**4) - 3.0) < 5 * np.sqrt(96.0 / z.size)
    assert np.mean(np.abs(z) > 3.442619855899) == pytest.approx(
        2 * st.norm.sf(3.442619855899), abs=5 * np.sqrt(6e-4 / z.size))


# --------------------------------------------------------------------------- reproducibility
def test_same_seed_same_result_any_workers_and_prefix():
    placed = placed_1d(interval_table(100), sigma=1.0, bound=2.0)
    starts = np.full((3 * BLOCK + 17, 1), -0.3)
    runs = [simulate([placed], starts, control_rate=200.0, dt=1e-3, seed=7, workers=w)
            for w in (1, 2)]
    for name in ("outcome", "time", "cost", "max_input", "saturated_time"):
        np.testing.assert_array_equal(getattr(runs[0], name), getattr(runs[1], name))
    np.testing.assert_array_equal(runs[0].arrival, runs[1].arrival)
    head = simulate([placed], starts[:BLOCK], control_rate=200.0, dt=1e-3, seed=7)
    np.testing.assert_array_equal(head.time, runs[0].time[:BLOCK])
    tail = simulate([placed], starts[BLOCK:], control_rate=200.0, dt=1e-3, seed=7,
                    first_path=BLOCK)
    np.testing.assert_array_equal(tail.time, runs[0].time[BLOCK:])
    other = simulate([placed], starts[:BLOCK], control_rate=200.0, dt=1e-3, seed=8)
    assert not np.array_equal(other.time, head.time)


# --------------------------------------------------------------------------- 1-D exact
@pytest.mark.parametrize("bound", [np.inf, 1.0])
def test_interval_success_and_cost_against_quadrature(bound):
    sigma, x0, n = 1.0, -0.4, 2000
    dt = 1e-4 if not np.isfinite(bound) else 4e-4  # bounded drift: the bias is O(dt)
    table = interval_table(200)
    placed = placed_1d(table, sigma, bound)
    res = simulate([placed], np.full((n, 1), x0), control_rate=1 / dt, dt=dt, seed=11,
                   unbounded=not np.isfinite(bound))
    h, cost = scale_quadrature(table, sigma, bound, x0)
    k = int(np.count_nonzero(res.outcome[:, 0] == K.SUCCESS))
    assert _contains(k, n, h, bias=dt * sigma**2)
    m, lo, up = mean_interval(res.cost[:, 0], CONF)
    assert lo - dt <= cost <= up + dt
    if not np.isfinite(bound):
        # the unbounded law: E[cost] = −log g(x0) and success 1 (docs/design.md §2) hold for
        # the exact field; the table's interpolation near the wall costs a deficit that
        # the quadrature of the table's own law gives exactly and that is first order
        # in the grid spacing (halving the spacing halves it, within 20 %)
        g0 = (x0 + 1.0) / (0.3 + 1.0)
        gap = abs(cost + np.log(g0))
        assert lo - dt - gap <= -np.log(g0) <= up + dt + gap
        h2, cost2 = scale_quadrature(interval_table(400), sigma, bound, x0)
        assert 0.4 < (1 - h2) / (1 - h) < 0.6
        assert 0.4 < abs(cost2 + np.log(g0)) / gap < 0.6
    else:
        assert h < 0.99  # the bound matters here: the test is not the unbounded one


def test_interval_success_tends_to_one_as_step_shrinks():
    # unbounded law: its drift ~ σ²/(x + 1) is singular at the wall, so Euler–Maruyama
    # exits wrongly at coarse steps (noise √dt beats a drift step dt/d once d ≲ √dt);
    # the success rises as dt shrinks and at the finest step matches the table's exact h
    # (measured with 2000 paths: 0.973, 0.9935, 0.998 against h = 0.9988)
    table = interval_table(200)
    placed = placed_1d(table, 1.0)
    n, x0 = 2000, -0.4
    h, _ = scale_quadrature(table, 1.0, np.inf, x0)
    rates = []
    for dt in (1.6e-2, 1e-3, 6.25e-5):
        res = simulate([placed], np.full((n, 1), x0), control_rate=1 / dt, dt=dt, seed=5,
                       unbounded=True)
        rates.append(int(np.count_nonzero(res.outcome[:, 0] == K.SUCCESS)))
    bounds = [clopper_pearson(k, n, CONF) for k in rates]
    assert bounds[0][1] < bounds[2][0]  # strictly better at the finest step
    # the singular drift makes the step error O(√dt) here, not O(dt): no bias
    # allowance is claimed at the finest step, the exact interval alone must hold
    assert _contains(rates[2], n, h, bias=0.0)
    assert bounds[2][1] > 0.99 and h > 0.99


def test_zero_order_hold_and_time_cap():
    table = interval_table(100)
    placed = placed_1d(table, 1.0, bound=2.0)
    res = simulate([placed], np.full((300, 1), -0.4), control_rate=50.0, dt=1e-3,
                   time_cap=0.01, seed=1)
    o = res.outcome[:, 0]
    # 0.01 time units = 10 steps: a path 0.7 away cannot get there (|drift| ≤ 2 gives
    # 0.02, noise 10 steps has sd 0.1, > 0.7 is 7 sd): all stopped by the cap
    assert np.all((o == K.TIMEOUT) | (o == K.EXIT))
    assert np.count_nonzero(o == K.TIMEOUT) > 250
    assert not np.any(res.success())
    assert np.allclose(res.time[o == K.TIMEOUT, 0], 0.01)


# --------------------------------------------------------------------------- 2-D annulus
@pytest.mark.slow
def test_annulus_unbounded_cost_identity():
    table = annulus_table(200)
    placed = PlacedTable(table, Similarity.from_angle((1.0, 2.0), 2.0, 0.3),
                         SingleIntegrator(2, 0.5))
    q0 = placed.transform.to_world(np.array([[0.5, 0.0]]))
    n, dt = 1500, 4e-3  # canonical step (σ/ℓ)² dt = 2.5e-4
    res = simulate([placed], np.repeat(q0, n, axis=0), control_rate=1 / dt, dt=dt,
                   seed=2, unbounded=True)
    g0 = np.log(2.0) / np.log(10.0)
    k = int(np.count_nonzero(res.outcome[:, 0] == K.SUCCESS))
    assert clopper_pearson(k, n, CONF)[1] > 0.99
    m, lo, up = mean_interval(res.cost[:, 0], CONF)
    # allowance for the table's interpolation: twice the exact 1-D deficit at the same
    # spacing (0.009, test above); the t-interval half-width here is ~0.13
    assert lo - 0.02 <= -np.log(g0) <= up + 0.02
    assert res.arrival.shape == (n, 1, 2)
    ok = res.outcome[:, 0] == K.SUCCESS
    centre, radius = placed.goal()
    np.testing.assert_allclose(np.linalg.norm(res.arrival[ok, 0] - centre, axis=1), radius)


def test_two_legs_switching_and_records():
    table = interval_table(100)
    legs = [placed_1d(table, 0.5, 1.0), placed_1d(table, 0.5, 1.0, offset=0.8)]
    # leg 2's domain (−0.2, 1.8) holds G_1 = [0.3, 0.5]; its goal is [1.1, 1.3]
    res = simulate(legs, np.full((500, 1), -0.5), control_rate=100.0, dt=1e-3, seed=3,
                   record=2)
    o = res.outcome
    assert np.all((o[:, 1] != K.NOT_STARTED) == (o[:, 0] == K.SUCCESS))
    ok1 = o[:, 0] == K.SUCCESS
    np.testing.assert_allclose(res.arrival[ok1, 0, 0], 0.3)  # reached from the left
    ok2 = o[:, 1] == K.SUCCESS
    np.testing.assert_allclose(res.arrival[ok2, 1, 0], 1.1)
    assert np.all(np.isnan(res.arrival[~ok1, 0]))
    assert np.all(res.final_leg[~ok1] == 0) and np.all(res.final_leg[ok1] == 1)
    assert np.all(res.max_input <= 1.0 + 1e-12)
    assert np.all(res.saturated_time <= res.time + 1e-12)
    tr = res.trajectories[0]
    assert tr.states.shape[0] == tr.inputs.shape[0] == tr.t.shape[0] > 1
    assert np.all(np.diff(tr.t) > 0)
    for leg in (0, 1):
        inside = legs[leg].domain().contains(tr.states[tr.legs == leg])
        assert np.all(inside)


def steering_car_table(k: float = 3.0) -> Table:
    """A car table whose field steers the heading at the goal: c = −k sin(θ − φ(x, y)).

    Not an optimal law (g is not used by the simulation): a plain field to exercise the
    car's kernel, its crossing location and switching.
    """
    leg = CanonicalLeg("dubins", 2, (1.0, 0.5), 4.0, (0.6, 0.0), 0.1, kappa=1.0)
    grid = UniformGrid((-1.0, -0.5, 0.0), (0.05, 0.05, 2 * np.pi / 32), (41, 21, 32),
                       (False, False, True))
    x = grid.nodes()
    phi = np.arctan2(0.0 - x[..., 1], 0.6 - x[..., 0])
    c = -k * np.sin(x[..., 2] - phi)
    return Table(leg, grid, np.zeros(grid.shape), c[None], {"id": "steering"})


def test_car_two_legs_crossing_and_switching():
    table = steering_car_table()
    model = DubinsCar(speed=1.0, sigma=1.0, input_bound=2.0)
    legs = [PlacedTable(table, Similarity.from_angle((0.0, 0.0), 1.0, 0.0), model),
            PlacedTable(table, Similarity.from_angle((1.2, 0.0), 1.0, 0.0), model)]
    starts = np.tile([-0.6, 0.0, 0.0], (600, 1))
    runs = [simulate(legs, starts, control_rate=100.0, seed=9, workers=w) for w in (1, 2)]
    res = runs[0]
    np.testing.assert_array_equal(res.outcome, runs[1].outcome)
    np.testing.assert_array_equal(res.time, runs[1].time)
    o = res.outcome
    assert np.all((o[:, 1] != K.NOT_STARTED) == (o[:, 0] == K.SUCCESS))
    for leg in (0, 1):
        ok = o[:, leg] == K.SUCCESS
        assert np.count_nonzero(ok) > 0
        centre, radius = legs[leg].goal()
        # the crossing is located on the circle itself (inside the step), not after it
        np.testing.assert_allclose(np.linalg.norm(res.arrival[ok, leg, :2] - centre, axis=1),
                                   radius, rtol=1e-9)
        heading = res.arrival[ok, leg, 2]
        assert np.all((heading >= 0) & (heading < 2 * np.pi))
    assert np.all(res.max_input <= 2.0 + 1e-12)
    # exits are located on the wall: the time is a fraction of a step, > 0
    ex = o[:, 0] == K.EXIT
    assert np.all(res.time[ex, 0] > 0)
