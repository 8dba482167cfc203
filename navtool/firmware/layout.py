"""The numbers a firmware needs, computed once from the placed legs of a plan.

Per leg i the generated C evaluates, in single precision (d = q_pos − c_i):

* the domain level F(q) = Σ_k |(Rᵢᵀ d)_k / a_ik|^p (superellipse, docs/design.md §3), as
  ``level_matrix`` = Rᵢᵀ / a_ik row by row;
* the goal test ‖q_pos − q_i‖² ≤ εᵢ² (closed ball);
* the grid coordinates x_k = (λ_k (Rᵢᵀ d)_k / ℓᵢ − lower_k) / h_k (λ the law's lookup
  scale, 1 for the paper's law; core/control.py), as ``grid_matrix`` =
  λ_k Rᵢᵀ / (ℓᵢ h_k) and ``grid_offset`` = −lower_k / h_k; the car's heading axis uses
  x_θ = (θ − angleᵢ − lower_θ) / h_θ, wrapped modulo the node count;
* the input u* = σ² Rᵢ Λ c / ℓᵢ (integrator) or ω* = σ² c (car), eq. (5), as ``gain``.

All of it is computed in float64 here and rounded once to float32 when printed. Tables
are deduplicated by content hash, so legs that share a table share its C array.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from navtool.core.models import DubinsCar, SingleIntegrator
from navtool.core.tables import PlacedTable, Table
from navtool.errors import InputError

__all__ = ["LegLayout", "TableLayout", "FirmwareLayout", "build_layout", "QUANTIZE_MODES"]

QUANTIZE_MODES = (None, "u16")
_U16_MAX = 65535
_MAX_HALF_POWER = 8  # even integer exponents up to 16 use repeated squaring


@dataclass(frozen=True, eq=False)
class TableLayout:
    """One table as the firmware stores it.

    Attributes
    ----------
    table
        The source table.
    sha256
        Its content hash.
    values
        Field values node-major, shape ``(nodes, m)``: float32, or uint16 codes.
    scale, offset
        Per field: value = offset + scale · code (quantized); 1 and 0 otherwise.
    """

    table: Table
    sha256: str
    values: np.ndarray
    scale: np.ndarray
    offset: np.ndarray

    @property
    def count(self) -> tuple[int, ...]:
        """Nodes per grid axis."""
        return self.table.grid.shape

    @property
    def strides(self) -> tuple[int, ...]:
        """C-order strides in nodes."""
        out, s = [], 1
        for c in reversed(self.count):
            out.append(s)
            s *= c
        return tuple(reversed(out))

    @property
    def nbytes(self) -> int:
        """Bytes of the stored field array."""
        return int(self.values.nbytes)

    def dequantized(self) -> np.ndarray:
        """Stored fields as float64 values, shape ``(m, *grid.shape)``."""
        vals = self.offset[None, :] + self.scale[None, :] * self.values.astype(np.float64)
        m = self.values.shape[1]
        return np.moveaxis(vals.reshape(*self.count, m), -1, 0)


@dataclass(frozen=True, eq=False)
class LegLayout:
    """The per-leg constants of the generated code (see the module docstring)."""

    placed: PlacedTable
    table_index: int
    center: np.ndarray
    level_matrix: np.ndarray
    exponent: float
    half_power: int
    goal_center: np.ndarray
    goal_radius: float
    grid_matrix: np.ndarray
    grid_offset: np.ndarray
    heading_shift: float
    heading_scale: float
    gain: np.ndarray


@dataclass(frozen=True, eq=False)
class FirmwareLayout:
    """Everything :func:`navtool.firmware.generate.generate_firmware` prints."""

    model: SingleIntegrator | DubinsCar
    control_rate: float
    quantize: str | None
    tables: tuple[TableLayout, ...]
    legs: tuple[LegLayout, ...]

    @property
    def is_car(self) -> bool:
        """Whether the vehicle is the Dubins car."""
        return isinstance(self.model, DubinsCar)

    @property
    def space_dim(self) -> int:
        """Number of position coordinates."""
        return int(self.model.spatial_dim)

    @property
    def grid_dim(self) -> int:
        """Axes of every table grid (car: x, y, θ)."""
        return int(self.model.state_dim)

    @property
    def num_fields(self) -> int:
        """Control-field components per node (m)."""
        return int(self.model.input_dim)

    @property
    def table_bytes(self) -> int:
        """Bytes of all stored field arrays."""
        return sum(t.nbytes for t in self.tables)

    def table_bytes_as(self, storage: str | None) -> int:
        """Bytes the same field arrays take stored as ``"u16"`` codes or float32 (None)."""
        width = 2 if storage == "u16" else 4
        return sum(int(t.values.size) * width for t in self.tables)

    @property
    def leg_bytes(self) -> int:
        """Bytes of the per-leg descriptors (as laid out on a 32-bit MCU)."""
        n, g, m = self.space_dim, self.grid_dim, self.num_fields
        leg_words = n + n * n + 2 + n + 1 + n * n + n + 2 + m * m + 1 + 3 * g + 2 * m
        return 4 * leg_words * len(self.legs)


def _quantize_u16(control: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per-field affine uint16 codes: value ≈ offset + scale·code, |error| ≤ scale/2."""
    m = control.shape[0]
    flat = control.reshape(m, -1)
    lo = flat.min(axis=1)
    hi = flat.max(axis=1)
    span = hi - lo
    # round the affine map to float32 first, so the C code's constants are the ones used
    offset = lo.astype(np.float32).astype(np.float64)
    scale = np.where(span > 0, span / _U16_MAX, 1.0).astype(np.float32).astype(np.float64)
    codes = np.rint((flat - offset[:, None]) / scale[:, None])
    codes = np.clip(codes, 0, _U16_MAX).astype(np.uint16)
    return np.ascontiguousarray(codes.T), scale, offset


def _table_layout(table: Table, sha: str, quantize: str | None) -> TableLayout:
    control = np.asarray(table.control, dtype=np.float64)
    m = control.shape[0]
    if quantize == "u16":
        codes, scale, offset = _quantize_u16(control)
        return TableLayout(table, sha, codes, scale, offset)
    vals = control.reshape(m, -1).T.astype(np.float32)
    vals[np.abs(vals) < np.finfo(np.float32).tiny] = 0.0  # no subnormal literals
    return TableLayout(table, sha, np.ascontiguousarray(vals), np.ones(m), np.zeros(m))


def _check_inputs(legs: list[PlacedTable], control_rate: float, quantize: str | None) -> None:
    if not legs:
        raise InputError("a firmware needs at least one leg", field="legs")
    if quantize not in QUANTIZE_MODES:
        raise InputError(f"quantize must be one of {QUANTIZE_MODES}, got {quantize!r}",
                         field="quantize")
    if not (np.isfinite(control_rate) and control_rate > 0):
        raise InputError(f"control rate must be a positive number, got {control_rate!r}",
                         field="control_rate")
    model = legs[0].model
    if not isinstance(model, SingleIntegrator | DubinsCar):
        raise InputError(f"unsupported vehicle model {type(model).__name__}", field="model")
    want = "dubins" if isinstance(model, DubinsCar) else "single-integrator"
    for i, placed in enumerate(legs):
        where = f"legs[{i}]"
        if placed.model != model:
            raise InputError("every leg must use the same vehicle model", field=where)
        leg, grid = placed.law.leg, placed.law.grid
        if leg.model != want or leg.dim != model.spatial_dim:
            raise InputError(f"table {placed.law.id!r} is for {leg.model} in {leg.dim}-D, "
                             f"the vehicle is {want} in {model.spatial_dim}-D", field=where)
        if placed.transform.dim != model.spatial_dim:
            raise InputError("the placement has the wrong dimension", field=where)
        if grid.ndim != model.state_dim:
            raise InputError(f"table grid has {grid.ndim} axes, expected {model.state_dim}",
                             field=where)
        for k in range(grid.ndim):
            heading = want == "dubins" and k == 2
            if grid.periodic[k] != heading:
                raise InputError(f"grid axis {k} periodic={grid.periodic[k]}, expected "
                                 f"{heading}", field=where)
        if want == "dubins":
            period = grid.count[2] * grid.spacing[2]
            if abs(period - 2 * np.pi) > 1e-9 * 2 * np.pi:
                raise InputError(f"heading axis covers {period}, not 2π", field=where)
        ctrl = np.asarray(placed.law.control)
        if not np.all(np.isfinite(ctrl)):
            raise InputError(f"table {placed.law.id!r} has non-finite control values",
                             field=where)
        gain = model.sigma**2 * (1.0 if want == "dubins"
                                 else placed.law_scale / placed.transform.scale)
        if np.max(np.abs(ctrl)) * gain * model.input_dim > 1e30:
            raise InputError("control values too large for single precision", field=where)
        if np.prod(grid.shape) * model.input_dim >= 2**31:
            raise InputError("table too large for 32-bit indices", field=where)


def build_layout(legs: list[PlacedTable], *, control_rate: float,
                 quantize: str | None = None) -> FirmwareLayout:
    """Validate the legs and compute the firmware's constants.

    Parameters
    ----------
    legs
        Placed legs in mission order, all with the same vehicle model.
    control_rate
        Rate (Hz) at which ``navtool_step`` is meant to be called.
    quantize
        ``None`` (float32 fields) or ``"u16"`` (uint16 codes with per-field scale/offset).

    Returns
    -------
    FirmwareLayout

    Raises
    ------
    navtool.errors.InputError
        Mixed models, wrong table shapes, non-finite values, a bad rate or mode.
    """
    _check_inputs(legs, control_rate, quantize)
    model = legs[0].model
    bound = float(legs[0].effective_bound)  # the law's hold cap may be below B
    if any(float(p.effective_bound) != bound for p in legs):
        raise InputError("every leg must share one input bound", field="legs")
    if bound < model.input_bound:
        model = replace(model, input_bound=bound)
    is_car = isinstance(model, DubinsCar)
    tables: list[TableLayout] = []
    index_by_key: dict[str, int] = {}
    out_legs = []
    for placed in legs:
        table = placed.law  # the table the law reads (the leg's own for the paper's law)
        sha = table.content_sha256()
        if sha not in index_by_key:
            index_by_key[sha] = len(tables)
            tables.append(_table_layout(table, sha, quantize))
        tf = placed.transform
        rot = tf.matrix
        ell = tf.scale
        leg = placed.table.leg  # the domain and goal are the leg's
        grid = table.grid
        n = leg.dim
        semi = ell * np.asarray(leg.semi_axes, dtype=np.float64)
        exponent = 2.0 if n == 1 else float(leg.exponent)
        half = exponent / 2.0
        half_power = int(half) if half == int(half) and 1 <= half <= _MAX_HALF_POWER else 0
        goal_c, goal_r = placed.goal()
        lower = np.asarray(grid.lower[:n], dtype=np.float64)
        spacing = np.asarray(grid.spacing[:n], dtype=np.float64)
        lam = np.full(n, float(placed.law_scale))  # the law reads its table at λy
        if is_car:
            gain = np.array([[model.sigma**2]])
            heading_shift = tf.angle + grid.lower[2]
            heading_scale = 1.0 / grid.spacing[2]
        else:
            gain = model.sigma**2 * rot * lam[None, :] / ell
            heading_shift, heading_scale = 0.0, 0.0
        out_legs.append(LegLayout(
            placed=placed,
            table_index=index_by_key[sha],
            center=np.asarray(tf.offset, dtype=np.float64),
            level_matrix=rot.T / semi[:, None],
            exponent=exponent,
            half_power=half_power,
            goal_center=np.asarray(goal_c, dtype=np.float64),
            goal_radius=float(goal_r),
            grid_matrix=rot.T * lam[:, None] / (ell * spacing[:, None]),
            grid_offset=-lower / spacing,
            heading_shift=float(heading_shift),
            heading_scale=float(heading_scale),
            gain=gain,
        ))
    return FirmwareLayout(model, float(control_rate), quantize, tuple(tables), tuple(out_legs))
