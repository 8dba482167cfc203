r"""The feedback law: the paper's optimal law, read in a margin-shrunk copy of each domain.

The paper's law u* = ΣΣᵀGᵀ∇log g (eq. 5) keeps the process in D_i with probability one
in continuous time: next to ∂D its drift σ²∇log g ≈ σ²/d (g vanishes linearly at the
wall) beats the noise. A real controller holds its input for one control period T
(zero-order hold) and bounds it by B; near the wall the held drift is then too late or
too weak, and paths step out of D_i. Measured on the shipped missions (docs/law.md):
0.3–1 % of paths lost per leg at σ√T = 3.5 mm, 6 % on the paper's §V.A particle.

The hold-aware law keeps the paper's construction but applies it to the domain shrunk
by a margin δ: D_i^δ has the centre, rotation, exponent and goal of D_i and semi-axes
ℓa_k − δ, and the law is the optimal law of D_i^δ,

.. math:: u = \mathrm{sat}_B\big(\sigma^2 \nabla \log g_\delta\big), \qquad
          g_\delta = P[\text{reach } G_i \text{ before leaving } D_i^\delta],

while failure is still leaving the planned, obstacle-free D_i. In continuous time the
law never lets the process reach ∂D_i^δ; a path must overshoot by δ within about one
hold period (against the held inward drift) or push through the margin against the
saturated input to fail. Two scales set δ:

* the hold: the noise moves a path by σ√T in one period; a driftless Brownian path
  exceeds k σ√T within T with probability 2Φ̄(k) — 4.6 % for k = 2, but the held
  inward drift and the rarity of visits to the wall layer (probability ≈ δ/D for a
  path started D away, the Bessel picture) make the per-leg loss far smaller
  (measured: particle_1d 5.8 % → 0.01 % at δ = 2σ√T);
* the bound: inside the margin the law pushes inward at its bound B, and a Brownian
  path with drift −B crosses a layer of width w with probability e^{−2Bw/σ²}
  (scale function), so two saturation lengths σ²/B cost a factor e^{−4}.

The law also caps its input at B_T = 2σ/√T (:func:`hold_bound`): with the input held
for T, a drift that moves the robot by more than 2σ√T per period outruns the noise of
that period by two standard deviations and buys no safety the margin does not, but
it costs ½(u/σ)²T per period; next to ∂D^δ the optimal drift σ²/d would move a path
across a narrow domain in one period (measured on the §V.A particle: the cap cut the
mean cost from 7.3 to 1.9 at a success of 0.9996). The effective bound is
B_eff = min(B, B_T).

Hence the default (:func:`default_margin`), for the single integrator

.. math:: \delta = 2\,\sigma\sqrt{T} + 2\,\sigma^2/B_{\mathrm{eff}},

capped by what the leg admits (:func:`max_margin`); δ = 0 with no cap is the paper's
law. The car's noise acts on its heading only; what it needs is room to turn: heading
straight at the wall it must turn through a quarter circle of radius ρ = v/ω_max, and
its heading noise during that turn widens it further; its default margin is two
turning radii (the same room as its start margin) plus one hold period's travel,
δ = 2v/ω_max + vT. Measured (docs/car.md, benchmarks/bench_car.py): on car_corridor,
ρ = 4 cm, success rises with δ through 0–3 cm, ρ + vT and 6 cm, and the per-leg cap
(:func:`max_margin`) binds before 2ρ + vT on most legs.

The wall layer: at the grid nodes outside D_i^δ the law's table stores its control
direction (extended from the inside, pointing inward) with magnitude
:data:`WALL_PUSH_FACTOR` times the one that saturates the input (:func:`wall_push`,
:func:`with_wall_push`), so from within the last cell inside ∂D_i^δ and in the whole
margin the input is saturated and points inward, whatever the grid spacing (a larger
factor would only coarsen the firmware's 16-bit storage of the field). The paper's law
would need the field to grow like σ²/d down to the bound's scale σ²/B, i.e. a spacing
finer than ~4σ²/B (two_disks leg 8, ℓ = 2.2 m, 4096 paths from one start: without the
push 138 paths lost at 64 cells, 7 at 256, none at 512 with a mean cost of 3.07); with
it no path was lost at 64, 128 or 256 cells, at mean costs 4.10, 3.42, 3.20.
:func:`law_cells` picks h ≤ 8σ²/B_eff, at most 256 cells.

Placement: the law's table solves the canonical leg of D_i^δ at scale
ℓ_δ = ℓ(1 − δ/ℓ) (:func:`margin_leg`), so in the canonical frame of D_i the law reads
it at λy with λ = ℓ/ℓ_δ (:class:`~navtool.core.tables.PlacedTable`).

Time cost (:mod:`navtool.core.time_cost`, docs/law.md "Paying for time"): with
``LawSpec.time_cost`` q > 0 every leg's law table (also at δ = 0) solves the screened
problem at its own μ = 2qℓ_δ²/σ², on a grid that resolves ψ's decay length
(:func:`law_cells`: √μ h ≤ :data:`TIME_COST_RATE_CELL`, up to 512 cells in 2-D). A
car leg's law table is the killed chain at μ = q/σ² and its own κ
(:func:`navtool.core.pde_car.car_mu`; the same :data:`CAR_LAW_CELLS` grid, whose decay
per cell (μ/κ)h, :func:`time_cost_resolution`, must stay ≤ :data:`TIME_COST_MAX_RATE_CELL`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

from navtool.core.models import DubinsCar, SingleIntegrator, car_kappa
from navtool.core.tables import CanonicalLeg
from navtool.core.time_cost import canonical_mu

__all__ = ["LawSpec", "default_margin", "hold_bound", "effective_bound", "margin_leg",
           "max_margin", "law_cells", "with_wall_push", "wall_push", "WALL_PUSH_FACTOR",
           "time_cost_resolution"]

#: The law's margin may take at most this share of the smallest world semi-axis.
MAX_MARGIN_SHARE = 0.5
#: ... and at most this share of the gap between the goal ball and the wall ahead of it.
MAX_GOAL_GAP_SHARE = 0.8
#: Grid cells a law table may use (along the leg axis), coarse to fine.
LAW_CELLS = (64, 96, 128, 192, 256)
#: Cells of a car's law table along x (headings: half as many), as the shipped tables.
CAR_LAW_CELLS = 128
#: The law's field at grid nodes outside D^δ is this many times the magnitude that
#: saturates the input (:func:`wall_push`).
WALL_PUSH_FACTOR = 4.0
#: A time-cost law table aims at √μ·h ≤ this (ψ falls by at most e^{-1} per cell) ...
TIME_COST_RATE_CELL = 1.0
#: ... with up to these extra cell counts per dimension (2-D: 384 and 512; 3-D: none) ...
TIME_COST_CELLS = {2: (384, 512), 3: ()}
#: ... and a plan is refused when even the finest reaches only √μ·h > this.
TIME_COST_MAX_RATE_CELL = 2.5


@dataclass(frozen=True)
class LawSpec:
    """The law of a plan: the margin δ and the input cap (world units), and their rule.

    Parameters
    ----------
    margin
        δ ≥ 0 requested for every leg (a leg takes at most :func:`max_margin`).
    input_cap
        B_T, the hold cap on the input norm (``inf``: none).
    rule
        How δ was chosen (e.g. ``"2 sigma sqrt(T) + 2 sigma^2/B_eff"``, ``"mission"``).
    time_cost
        q ≥ 0, the cost per second of the time-aware law (:mod:`navtool.core.time_cost`):
        every leg's law table solves ψ at its own μ = 2qℓ_δ²/σ². 0: the paper's cost.
    """

    margin: float
    input_cap: float
    rule: str
    time_cost: float = 0.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.margin) and self.margin >= 0.0):
            raise ValueError(f"the law's margin must be a finite number >= 0, got "
                             f"{self.margin}")
        if not self.input_cap > 0:
            raise ValueError("the law's input cap must be > 0")
        if not (math.isfinite(self.time_cost) and self.time_cost >= 0.0):
            raise ValueError(f"the law's time cost must be a finite number >= 0, got "
                             f"{self.time_cost}")

    @property
    def is_paper_law(self) -> bool:
        """δ = 0, no cap and no time cost: the paper's law."""
        return self.margin == 0.0 and not math.isfinite(self.input_cap) \
            and self.time_cost == 0.0

    def to_json(self) -> dict:
        """JSON-ready form (``time_cost`` only when q > 0: q = 0 plans keep their bytes)."""
        out = {"kind": "optimal law of the margin-shrunk domain, input capped",
               "margin": self.margin,
               "input_cap": self.input_cap if math.isfinite(self.input_cap) else None,
               "rule": self.rule}
        if self.time_cost > 0:
            out["time_cost"] = self.time_cost
        return out


def hold_bound(model: SingleIntegrator | DubinsCar, control_rate: float) -> float:
    r"""The hold cap B_T = 2σ/√T of the integrator's input (``inf`` for the car).

    .. math:: B_T = 2\sigma\sqrt{f}
    """
    if isinstance(model, DubinsCar):
        return math.inf
    return 2.0 * model.sigma * math.sqrt(control_rate)


def effective_bound(model: SingleIntegrator | DubinsCar, control_rate: float,
                    capped: bool = True) -> float:
    """B_eff = min(B, B_T) (B alone when ``capped`` is False)."""
    if not capped:
        return float(model.input_bound)
    return min(float(model.input_bound), hold_bound(model, control_rate))


def default_margin(model: SingleIntegrator | DubinsCar, control_rate: float,
                   input_cap: float | None = None) -> float:
    r"""δ = 2σ√T + 2σ²/B_eff for the integrator; 2v/ω_max + vT for the car (module notes).

    .. math:: \delta = 2\sigma\sqrt{1/f} + 2\sigma^2/\min(B, B_T)

    with f the control rate and B_T the input cap (default :func:`hold_bound`); the
    second term vanishes when both are infinite.
    """
    if not (math.isfinite(control_rate) and control_rate > 0):
        raise ValueError("control_rate must be a finite number > 0")
    if isinstance(model, DubinsCar):
        if not math.isfinite(model.input_bound):
            return 0.0
        # two turning radii to turn away from a wall it heads at, plus one hold's travel
        return 2.0 * model.speed / model.input_bound + model.speed / control_rate
    cap = hold_bound(model, control_rate) if input_cap is None else float(input_cap)
    bound = min(float(model.input_bound), cap)
    hold = 2.0 * model.sigma * math.sqrt(1.0 / control_rate)
    return hold + (2.0 * model.sigma**2 / bound if math.isfinite(bound) else 0.0)


def law_cells(leg: CanonicalLeg, scale: float, sigma: float, bound: float) -> int:
    r"""Grid cells of a leg's law table: the saturation layer resolved to within 8×.

    With the wall push (module notes) any spacing is safe and a finer one only lowers
    the energy spent next to ∂D^δ; h = 2ℓ_δ/cells ≤ 8σ²/B_eff (256 cells on two_disks
    leg 8) cost 4 % more than a 512-cell table without the push there. The smallest of
    :data:`LAW_CELLS` with h ≤ 8σ²/B_eff, at most 256 (1-D: 256; 3-D: at most 64);
    ``bound`` is B_eff (``inf``: the coarsest).

    A time-cost leg (μ > 0) also resolves ψ's decay length 1/√μ (σ²/v in world units):
    √μ h ≤ :data:`TIME_COST_RATE_CELL`, with up to :data:`TIME_COST_CELLS` cells
    (1-D: up to 4096); :func:`time_cost_resolution` says what the chosen grid reaches.
    """
    if leg.model == "dubins":
        return CAR_LAW_CELLS
    need_mu = 2.0 * math.sqrt(leg.mu) / TIME_COST_RATE_CELL
    if leg.dim == 1:
        cells = 256
        while cells < need_mu and cells < 4096:
            cells *= 2
        return cells
    target = 8.0 * sigma**2 / bound if math.isfinite(bound) else math.inf
    need = max(2.0 * scale / max(target, 1e-300), need_mu if leg.mu > 0 else 0.0)
    ladder = LAW_CELLS + (TIME_COST_CELLS.get(leg.dim, ()) if leg.mu > 0 else ())
    top = 64 if leg.dim == 3 else ladder[-1]
    for c in ladder:
        if c >= need or c >= top:
            return c
    return top


def time_cost_resolution(leg: CanonicalLeg, cells: int) -> float:
    """The decay of log ψ per cell of a time-cost law table (h = 2/cells; 0 for μ = 0).

    Integrator: √μ·h. Car: (μ/κ)·h, the killing along a straight run at the canonical
    speed κ (q·h·ℓ/v in world units).
    """
    if leg.model == "dubins":
        return leg.mu / float(leg.kappa) * 2.0 / cells
    return math.sqrt(leg.mu) * 2.0 / cells


def max_margin(leg: CanonicalLeg, scale: float) -> float:
    """The largest margin a leg's law may take (world units).

    At most :data:`MAX_MARGIN_SHARE` of the smallest semi-axis, and the goal ball must
    stay inside D^δ with room to spare: δ/ℓ ≤ :data:`MAX_GOAL_GAP_SHARE` · (1 − g₀ − ε)
    along the leg's axis.
    """
    a_min = min(leg.semi_axes)
    along = 1.0 - (abs(leg.goal_center[0]) + leg.goal_radius)
    return scale * max(0.0, min(MAX_MARGIN_SHARE * a_min, MAX_GOAL_GAP_SHARE * along))


def margin_leg(leg: CanonicalLeg, scale: float, margin: float, model=None,
               time_cost: float = 0.0) -> tuple[CanonicalLeg, float]:
    r"""The canonical leg of D^δ and the lookup scale λ.

    With δ' = δ/ℓ, D^δ has semi-axes a_k − δ' in D's canonical frame; in its own
    canonical frame (first semi-axis 1) it is

    .. math:: a'_k = \frac{a_k - \delta'}{1 - \delta'}, \quad
              g'_0 = \frac{g_0}{1 - \delta'}, \quad \varepsilon' = \frac{\varepsilon}{1-\delta'},

    placed at scale ℓ_δ = ℓ(1 − δ'), so λ = 1/(1 − δ'). The car's leg gets its own
    κ = v/(σ²ℓ_δ) when ``model`` is given; with a time cost q > 0 (``model`` needed)
    the integrator's leg gets μ = 2qℓ_δ²/σ² (:mod:`navtool.core.time_cost`), the car's
    μ = q/σ² (:func:`navtool.core.pde_car.car_mu`; its κ at ℓ_δ also for δ = 0).

    Raises
    ------
    ValueError
        δ is negative or larger than :func:`max_margin`.
    """
    if margin < 0 or not math.isfinite(margin):
        raise ValueError(f"margin must be a finite number >= 0, got {margin}")
    if time_cost > 0:
        if model is None:
            raise ValueError("a time cost needs the model for its mu")
        shrunk, lam = margin_leg(leg, scale, margin, model)
        if leg.model == "dubins":
            from navtool.core.pde_car import car_mu

            kappa = car_kappa(model.speed, model.sigma, scale / lam)
            return replace(shrunk, kappa=kappa, mu=car_mu(time_cost, model.sigma)), lam
        return replace(shrunk, mu=canonical_mu(time_cost, scale / lam, model.sigma)), lam
    if margin == 0.0:
        return leg, 1.0
    if margin > max_margin(leg, scale) * (1 + 1e-12):
        raise ValueError(f"margin {margin:.4g} exceeds what the leg admits "
                         f"({max_margin(leg, scale):.4g})")
    dp = margin / scale
    shrink = 1.0 - dp
    semi = tuple(1.0 if k == 0 else (a - dp) / shrink for k, a in enumerate(leg.semi_axes))
    new = replace(leg, semi_axes=semi,
                  goal_center=tuple(c / shrink for c in leg.goal_center),
                  goal_radius=leg.goal_radius / shrink)
    if leg.model == "dubins":
        if model is None:
            raise ValueError("a car leg needs the model for its κ")
        new = replace(new, kappa=car_kappa(model.speed, model.sigma, scale * shrink))
    return new, 1.0 / shrink


def wall_push(sigma: float, bound: float, law_length: float) -> float:
    r"""Canonical magnitude of the law's field outside D^δ: 4× the saturating one.

    The input is u = σ²λc/ℓ in world units with ℓ_δ = ℓ/λ the law table's scale, so it
    saturates at B_eff when |c| ≥ B_eff ℓ_δ/σ²:

    .. math:: P = 4\, B_{\mathrm{eff}}\, \ell_\delta / \sigma^2

    with ``law_length`` = ℓ_δ (0, no push, when B_eff is infinite).
    """
    if not math.isfinite(bound):
        return 0.0
    return WALL_PUSH_FACTOR * bound * law_length / sigma**2


def with_wall_push(table, magnitude: float):
    """The law's table: control at nodes outside its domain scaled to ``magnitude``.

    Keeps each exterior node's direction (the inward extension of ∇log g); nodes inside
    D^δ (and in the goal) are unchanged; ``magnitude`` 0 leaves the table as it is, and
    so does a car table (its field is a turn rate).
    """
    import numpy as np

    from navtool.core.tables import Table

    if table.leg.model == "dubins" or magnitude <= 0:
        return table
    d = table.leg.dim
    pts = table.grid.nodes().reshape(-1, d)
    outside = ~table.leg.domain().contains(pts)
    c = table.control.reshape(d, -1).copy()
    norm = np.sqrt(np.sum(c * c, axis=0))
    scale = np.where(outside & (norm > 0), magnitude / np.maximum(norm, 1e-300), 1.0)
    c *= scale
    meta = dict(table.meta)
    meta["wall_push"] = float(magnitude)
    return Table(table.leg, table.grid, table.g, c.reshape(table.control.shape), meta)
