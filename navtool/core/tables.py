"""Success-function tables in memory: canonical legs, tables, and their placement.

A *canonical leg* (docs/design.md §3) is a domain centred at the origin with its major axis on
x (semi-axis 1), an exponent p, and a goal ball on the x-axis towards +x. A *table* is g
solved once on it, stored on a uniform node grid together with the control field
c = Gᵀ ∇log g in canonical coordinates (integrator: ∇log g; car: ∂θ log g).

A table is placed on a real leg by a similarity map (translate, rotate, scale by ℓ):

* integrator (Laplace's equation, Σ = σI): g_world(x) = g(φ⁻¹(x)) exactly, and
  u* = σ² ∇_x log g = σ² R c / ℓ;
* car: the same placement is exact only when the leg's κ = v/(σ² ℓ) equals the
  table's; selection takes the nearest κ and records the mismatch. The heading
  shifts by the rotation angle and u* = ω* = σ² ∂θ log g.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field

import numpy as np

from navtool.core.grid import UniformGrid, interpolate
from navtool.core.models import DubinsCar, SingleIntegrator
from navtool.core.superellipse import Superellipse
from navtool.core.transforms import Similarity

__all__ = ["CanonicalLeg", "Table", "PlacedTable", "wrap_angle"]

TWO_PI = 2.0 * np.pi


def wrap_angle(theta: np.ndarray) -> np.ndarray:
    """Wrap angles into [0, 2π)."""
    return np.mod(theta, TWO_PI)


@dataclass(frozen=True)
class CanonicalLeg:
    """The canonical problem a table solves.

    Parameters
    ----------
    model
        ``"single-integrator"`` or ``"dubins"``.
    dim
        Spatial dimension (1, 2 or 3; the car: 2).
    semi_axes
        Semi-axes of the canonical domain, the first equal to 1.
    exponent
        Superellipse exponent p ≥ 2 (1-D: 2, unused).
    goal_center
        Centre of the goal ball, shape ``(dim,)``.
    goal_radius
        Radius ε of the goal ball.
    kappa
        Car only: κ = v/(σ² ℓ) in canonical units (canonical speed, unit heading noise).
    """

    model: str
    dim: int
    semi_axes: tuple[float, ...]
    exponent: float
    goal_center: tuple[float, ...]
    goal_radius: float
    kappa: float | None = None

    def __post_init__(self) -> None:
        if self.model not in ("single-integrator", "dubins"):
            raise ValueError(f"unknown model {self.model!r}")
        if len(self.semi_axes) != self.dim or len(self.goal_center) != self.dim:
            raise ValueError("semi_axes and goal_center need one entry per dimension")
        if self.model == "dubins" and (self.dim != 2 or self.kappa is None or self.kappa <= 0):
            raise ValueError("a car leg is 2-D and needs kappa > 0")
        if self.goal_radius <= 0:
            raise ValueError("goal_radius must be > 0")
        if not self.domain().contains(np.asarray(self.goal_center)[None])[0]:
            raise ValueError("the goal centre must lie inside the domain")

    @property
    def state_dim(self) -> int:
        """Dimension of the table's state (car: x, y, θ)."""
        return 3 if self.model == "dubins" else self.dim

    @property
    def control_dim(self) -> int:
        """Number of control-field components (m)."""
        return 1 if self.model == "dubins" else self.dim

    def domain(self) -> Superellipse:
        """The canonical domain, centred at the origin, unrotated."""
        return Superellipse.make(np.zeros(self.dim), self.semi_axes, self.exponent)

    def to_json(self) -> dict:
        """JSON-ready description."""
        out = {
            "model": self.model,
            "dim": self.dim,
            "semi_axes": list(self.semi_axes),
            "exponent": self.exponent,
            "goal_center": list(self.goal_center),
            "goal_radius": self.goal_radius,
        }
        if self.kappa is not None:
            out["kappa"] = self.kappa
        return out

    @classmethod
    def from_json(cls, data: dict) -> CanonicalLeg:
        """Inverse of :meth:`to_json`."""
        return cls(
            model=str(data["model"]),
            dim=int(data["dim"]),
            semi_axes=tuple(float(v) for v in data["semi_axes"]),
            exponent=float(data["exponent"]),
            goal_center=tuple(float(v) for v in data["goal_center"]),
            goal_radius=float(data["goal_radius"]),
            kappa=None if data.get("kappa") is None else float(data["kappa"]),
        )


@dataclass(frozen=True, eq=False)
class Table:
    """g and the control field on a node grid over a canonical leg.

    Parameters
    ----------
    leg
        The canonical problem.
    grid
        Node grid: positions (and, for the car, a periodic heading axis in [0, 2π)).
    g
        Success function on the nodes, shape ``grid.shape``; 0 ≤ g ≤ 1.
    control
        Canonical control field c = Gᵀ∇log g, shape ``(m, *grid.shape)``. Nodes outside
        the domain or inside the goal hold values extended from the inside, so that
        multilinear interpolation is accurate up to the boundary.
    meta
        Solver facts: ``scheme``, ``solver``, ``residual``, ``error_estimate``, ...
    """

    leg: CanonicalLeg
    grid: UniformGrid
    g: np.ndarray
    control: np.ndarray
    meta: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.g.shape != self.grid.shape:
            raise ValueError(f"g has shape {self.g.shape}, grid {self.grid.shape}")
        if self.control.shape != (self.leg.control_dim, *self.grid.shape):
            raise ValueError(f"control has shape {self.control.shape}")

    @property
    def id(self) -> str:
        """Catalog identifier (``meta['id']``)."""
        return str(self.meta.get("id", "unnamed"))

    def content_sha256(self) -> str:
        """sha256 of the arrays alone (float32 LE, g then control): equal numbers.

        Used to share identical tables (e.g. in firmware). The hash that files, the
        catalog and plans record is :func:`navtool.io.table_file.table_sha256`, which
        covers the metadata too.
        """
        h = hashlib.sha256()
        for arr in (self.g, self.control):
            h.update(np.ascontiguousarray(arr, dtype="<f4").tobytes())
        return h.hexdigest()

    def evaluate(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """G and the control field at canonical states.

        Parameters
        ----------
        points
            Canonical states ``(N, state_dim)`` (car: x, y, θ).

        Returns
        -------
        g : numpy.ndarray
            Shape ``(N,)``, clipped to [0, 1]; 0 outside the domain, 1 in the goal.
        control : numpy.ndarray
            Shape ``(N, m)``: Gᵀ∇log g in canonical units.
        """
        pts = np.atleast_2d(np.asarray(points, dtype=float)).copy()
        if self.leg.model == "dubins":
            pts[:, 2] = wrap_angle(pts[:, 2])
        fields = np.concatenate([self.g[None], self.control], axis=0)
        vals = interpolate(self.grid, fields, pts)
        g = np.clip(vals[:, 0], 0.0, 1.0)
        pos = pts[:, : self.leg.dim]
        g = np.where(self.leg.domain().contains(pos), g, 0.0)
        in_goal = (
            np.linalg.norm(pos - np.asarray(self.leg.goal_center), axis=1)
            <= self.leg.goal_radius
        )
        g = np.where(in_goal, 1.0, g)
        return g, vals[:, 1:]

    def grad_log_g(self, points: np.ndarray) -> np.ndarray:
        """Full canonical ∇log g, shape ``(N, state_dim)``.

        Integrator: the stored field. Car: (∂x, ∂y) by central differences of the
        interpolated g over half a cell, ∂θ from the stored field.
        """
        pts = np.atleast_2d(np.asarray(points, dtype=float))
        g, c = self.evaluate(pts)
        if self.leg.model != "dubins":
            return c
        out = np.zeros((pts.shape[0], 3))
        out[:, 2] = c[:, 0]
        for k in range(2):
            h = 0.5 * self.grid.spacing[k]
            plus, minus = pts.copy(), pts.copy()
            plus[:, k] += h
            minus[:, k] -= h
            gp, _ = self.evaluate(plus)
            gm, _ = self.evaluate(minus)
            with np.errstate(divide="ignore", invalid="ignore"):
                out[:, k] = np.where(g > 0, (gp - gm) / (2 * h) / g, 0.0)
        return out


@dataclass(frozen=True, eq=False)
class PlacedTable:
    r"""A table placed on a real leg by a similarity map, with the law that drives it.

    ``table`` defines the leg: the domain D_i, the goal G_i and the paper's success
    function g (eq. 7–8), placed by ``transform``. The feedback law reads
    ``law_table`` (default: ``table``) at λ·y, y the canonical position in ``table``'s
    frame: the hold-aware law (:mod:`navtool.core.control`) uses the success function
    g_δ of the margin-shrunk domain D_i^δ — same centre, rotation and goal, semi-axes
    ℓa_k − δ — solved as its own canonical leg of scale ℓ_δ = ℓ(1 − δ/ℓ), so
    λ = ℓ/ℓ_δ and

    .. math:: u^* = \sigma^2 R\, \lambda\, c_\delta(\lambda y) / \ell

    (integrator; car: ω* = σ² ∂θ log g_δ(λy, θ)). λ = 1 and ``law_table = table`` is
    the paper's law on D_i itself.

    Parameters
    ----------
    table
        The canonical table of the leg's domain and goal.
    transform
        world = offset + ℓ R canonical (positions); θ_world = θ + angle (car).
    model
        The vehicle (its σ sets the law's gain u* = σ² ...).
    law_table
        The table the law reads (None: ``table``).
    law_scale
        λ ≥ 1: the law reads ``law_table`` at canonical position λ·y.
    input_cap
        The law's own cap on the input norm (the hold cap B_T of
        :func:`navtool.core.control.hold_bound`); the input is saturated at
        min(B, ``input_cap``).
    """

    table: Table
    transform: Similarity
    model: SingleIntegrator | DubinsCar
    law_table: Table | None = None
    law_scale: float = 1.0
    input_cap: float = float("inf")

    @property
    def effective_bound(self) -> float:
        """min(B, input_cap): where the applied input is saturated."""
        return min(float(self.model.input_bound), float(self.input_cap))

    def __post_init__(self) -> None:
        lam = float(self.law_scale)
        if not (np.isfinite(lam) and lam >= 1.0):
            raise ValueError(f"law_scale must be a finite number >= 1, got {lam}")
        if not float(self.input_cap) > 0:
            raise ValueError("input_cap must be > 0")
        law = self.law_table
        if law is not None and (law.leg.model != self.table.leg.model
                                or law.leg.dim != self.table.leg.dim):
            raise ValueError("the law table must be of the leg's model and dimension")

    @property
    def law(self) -> Table:
        """The table the law reads."""
        return self.table if self.law_table is None else self.law_table

    def law_canonical(self, q: np.ndarray) -> np.ndarray:
        """Where the law reads its table: λy for canonical positions y (heading as is)."""
        y = self.to_canonical(q)
        d = self.table.leg.dim
        y[:, :d] = y[:, :d] * float(self.law_scale)
        return y

    def law_success(self, q: np.ndarray) -> np.ndarray:
        """g_δ(λy) at world states: the law's own success function (its cost is −log)."""
        g, _ = self.law.evaluate(self.law_canonical(q))
        return g

    def law_field(self, y: np.ndarray) -> np.ndarray:
        """The law's canonical control field λ c_δ(λy) at canonical states ``y``, ``(N, m)``."""
        pts = np.atleast_2d(np.asarray(y, dtype=float)).copy()
        d = self.table.leg.dim
        lam = float(self.law_scale)
        pts[:, :d] = pts[:, :d] * lam
        _, c = self.law.evaluate(pts)
        if self.table.leg.model == "dubins":
            return c
        return c * lam

    def to_canonical(self, q: np.ndarray) -> np.ndarray:
        """Canonical states of world states ``(N, n)``."""
        q = np.atleast_2d(np.asarray(q, dtype=float))
        d = self.table.leg.dim
        pos = self.transform.to_canonical(q[:, :d])
        if self.table.leg.model == "dubins":
            theta = wrap_angle(q[:, 2] - self.transform.angle)
            return np.column_stack([pos, theta])
        return pos

    def domain(self) -> Superellipse:
        """The placed domain D_i in world coordinates."""
        leg = self.table.leg
        return Superellipse.make(
            self.transform.offset,
            tuple(self.transform.scale * a for a in leg.semi_axes),
            leg.exponent,
            rotation=self.transform.matrix,
        )

    def goal(self) -> tuple[np.ndarray, float]:
        """World centre and radius of the placed goal ball G_i."""
        leg = self.table.leg
        c = self.transform.to_world(np.asarray(leg.goal_center)[None])[0]
        return c, self.transform.scale * leg.goal_radius

    def success(self, q: np.ndarray) -> np.ndarray:
        """g_i at world states."""
        g, _ = self.table.evaluate(self.to_canonical(q))
        return g

    def optimal_input(self, q: np.ndarray) -> np.ndarray:
        """Unsaturated law input u* = Σ Σᵀ Gᵀ ∇log g_law at world states, ``(N, m)``."""
        c = self.law_field(self.to_canonical(q))
        sigma2 = self.model.sigma**2
        if self.table.leg.model == "dubins":
            return sigma2 * c
        return sigma2 * self.transform.gradient_to_world(c)

    def input(self, q: np.ndarray) -> np.ndarray:
        """The applied input sat(u*) at world states (saturated at :attr:`effective_bound`)."""
        from dataclasses import replace

        model = self.model
        if self.effective_bound < model.input_bound:
            model = replace(model, input_bound=self.effective_bound)
        return model.saturate(self.optimal_input(q))
