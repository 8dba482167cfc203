"""The hold-aware law (navtool.core.control): its rule, its geometry, and its effect.

The effect test is the issue's: on the 1-D case of the paper's §V.A (D = (0, 4),
G = [0.9, 1.1], σ² = 10, 100 Hz hold) the default law must lose at least 5× fewer paths
than the paper's law, shown with Clopper–Pearson bounds at fixed seeds: the lower bound
of the paper law's loss ≥ 5 × the upper bound of the new law's loss (99.9 % each).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from test_simulate import annulus_table, interval_table

from navtool.core.control import (
    LawSpec,
    default_margin,
    hold_bound,
    law_cells,
    margin_leg,
    max_margin,
    wall_push,
    with_wall_push,
)
from navtool.core.models import DubinsCar, SingleIntegrator
from navtool.core.simulate import kernel_inputs, simulate
from navtool.core.stats import clopper_pearson
from navtool.core.tables import CanonicalLeg, PlacedTable
from navtool.core.transforms import Similarity
from navtool.io.table_cache import solve_spec


def test_margin_rule_closed_form():
    m = SingleIntegrator(2, 0.05, 1.0)
    # T = 5 ms: 2σ√T = 7.07 mm; B_T = 2σ/√T = 1.41 m/s > B, so 2σ²/B = 5 mm
    assert hold_bound(m, 200.0) == pytest.approx(2 * 0.05 * math.sqrt(200))
    assert default_margin(m, 200.0) == pytest.approx(2 * 0.05 / math.sqrt(200) + 0.005)
    # unbounded: the cap sets B_eff = 2σ/√T, so δ = 2σ√T + σ√T = 3σ√T
    p = SingleIntegrator(1, math.sqrt(10.0))
    assert default_margin(p, 100.0) == pytest.approx(3 * math.sqrt(10.0) * 0.1)
    assert default_margin(p, 100.0, input_cap=math.inf) == pytest.approx(
        2 * math.sqrt(10.0) * 0.1)
    # the car: two turning radii 2v/ω_max plus one hold's travel v/f
    assert default_margin(DubinsCar(0.02, 0.25, 0.5), 20.0) == pytest.approx(0.08 + 0.001)
    assert default_margin(DubinsCar(0.02, 0.25), 20.0) == 0.0
    assert math.isinf(hold_bound(DubinsCar(0.02, 0.25, 0.5), 20.0))
    assert LawSpec(0.0, math.inf, "paper").is_paper_law
    with pytest.raises(ValueError):
        LawSpec(-1.0, 1.0, "bad")


def test_margin_leg_is_the_shrunk_domain_with_the_same_goal():
    leg = CanonicalLeg("single-integrator", 2, (1.0, 0.35), 4.0, (0.55, 0.0), 0.042)
    ell, delta = 2.0, 0.05
    law, lam = margin_leg(leg, ell, delta)
    ell_law = ell / lam
    # world semi-axes ℓa_k − δ, goal centre and radius unchanged
    np.testing.assert_allclose(np.asarray(law.semi_axes) * ell_law,
                               np.asarray(leg.semi_axes) * ell - delta, rtol=1e-12)
    assert law.goal_center[0] * ell_law == pytest.approx(leg.goal_center[0] * ell)
    assert law.goal_radius * ell_law == pytest.approx(leg.goal_radius * ell)
    assert margin_leg(leg, ell, 0.0) == (leg, 1.0)
    top = max_margin(leg, ell)
    assert top == pytest.approx(ell * min(0.5 * 0.35, 0.8 * (1 - 0.55 - 0.042)))
    with pytest.raises(ValueError):
        margin_leg(leg, ell, 1.01 * top)


def test_law_cells_resolve_the_saturation_layer():
    leg = CanonicalLeg("single-integrator", 2, (1.0, 0.25), 8.0, (0.55, 0.0), 0.03)
    # h = 2ℓ/cells ≤ 8σ²/B: ℓ = 2.2 m, σ²/B = 2.5 mm → ≥ 220 cells → 256 (the most)
    assert law_cells(leg, 2.2, 0.05, 1.0) == 256
    assert law_cells(leg, 1.0, 0.05, 1.0) == 128
    assert law_cells(leg, 0.1, 0.05, 1.0) == 64
    assert law_cells(leg, 2.2, 0.05, math.inf) == 64
    one = CanonicalLeg("single-integrator", 1, (1.0,), 2.0, (0.5,), 0.05)
    assert law_cells(one, 2.0, 0.05, 1.0) == 256


def test_law_field_and_kernel_read_the_law_table_at_lambda_y():
    rng = np.random.default_rng(5)
    table, law = annulus_table(40), annulus_table(60, eps=0.12)
    placed = PlacedTable(table, Similarity.from_angle((2.0, -1.0), 1.7, 0.6),
                         SingleIntegrator(2, 0.3, input_bound=2.0), law, 1.07, 0.4)
    assert placed.effective_bound == 0.4
    q = placed.transform.to_world(rng.uniform(-1.1, 1.1, (400, 2)))
    y = placed.to_canonical(q)
    _, c = law.evaluate(1.07 * y)
    np.testing.assert_allclose(placed.law_field(y), 1.07 * c, rtol=1e-13)
    np.testing.assert_allclose(placed.optimal_input(q),
                               0.09 * placed.transform.gradient_to_world(1.07 * c),
                               rtol=1e-12, atol=1e-15)
    for unbounded in (False, True):
        mine = kernel_inputs([placed], 0, q, unbounded=unbounded)
        ref = placed.optimal_input(q) if unbounded else placed.input(q)
        np.testing.assert_allclose(mine, ref, rtol=1e-12, atol=1e-15)
    assert np.max(np.linalg.norm(placed.input(q), axis=1)) <= 0.4 * (1 + 1e-12)
    with pytest.raises(ValueError):
        PlacedTable(table, placed.transform, placed.model, law, 0.9)


def _particle_legs(margin: float | None):
    """§V.A: D = (0, 4), G = [0.9, 1.1], σ² = 10; the paper's or the default law."""
    table = interval_table(256, center=-0.5, eps=0.05)  # canonical (−1, 1), goal at −0.5
    model = SingleIntegrator(1, math.sqrt(10.0))
    tr = Similarity.from_angle((2.0,), 2.0, 0.0)
    if margin is None:
        return [PlacedTable(table, tr, model)]
    top = max_margin(table.leg, 2.0)
    law_leg, lam = margin_leg(table.leg, 2.0, min(margin, top))
    cap = hold_bound(model, 100.0)
    push = wall_push(model.sigma, cap, 2.0 / lam)
    return [PlacedTable(table, tr, model, solve_spec(law_leg, 256, wall_push=push), lam,
                        cap)]


@pytest.mark.parametrize("seed", [1, 2])
def test_hold_aware_law_loses_five_times_fewer_paths(seed):
    n = 6000
    model = SingleIntegrator(1, math.sqrt(10.0))
    losses = {}
    for name, margin in (("paper", None), ("hold-aware", default_margin(model, 100.0))):
        legs = _particle_legs(margin)
        res = simulate(legs, np.full((n, 1), 3.0), control_rate=100.0, seed=seed)
        k = int(np.count_nonzero(res.outcome[:, 0] == 1))
        lo, up = clopper_pearson(n - k, n, 0.999)  # the loss's interval
        losses[name] = (lo, up)
    assert losses["paper"][0] >= 5.0 * losses["hold-aware"][1], losses


def test_wall_push_saturates_outside_the_law_domain_only():
    leg = CanonicalLeg("single-integrator", 2, (1.0, 0.5), 4.0, (0.55, 0.0), 0.06)
    plain = solve_spec(leg, 64)
    push = wall_push(0.05, 1.0, 2.0)
    assert push == pytest.approx(4 * 1.0 * 2.0 / 0.05**2)
    law = with_wall_push(plain, push)
    pts = law.grid.nodes().reshape(-1, 2)
    outside = ~leg.domain().contains(pts)
    c0 = plain.control.reshape(2, -1)
    c1 = law.control.reshape(2, -1)
    np.testing.assert_array_equal(c1[:, ~outside], c0[:, ~outside])
    n1 = np.linalg.norm(c1[:, outside], axis=0)
    moved = np.linalg.norm(c0[:, outside], axis=0) > 0
    np.testing.assert_allclose(n1[moved], push, rtol=1e-12)
    # same directions
    cos = np.sum(c0[:, outside][:, moved] * c1[:, outside][:, moved], axis=0) / (
        np.linalg.norm(c0[:, outside][:, moved], axis=0) * n1[moved])
    assert np.all(cos > 1 - 1e-12)
    assert with_wall_push(plain, 0.0) is plain
