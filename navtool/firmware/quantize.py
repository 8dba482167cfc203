"""The error that uint16 storage of the control fields adds to the applied input.

A field f with range [lo, hi] is stored as codes k ∈ {0, …, 65535} with
f ≈ offset + scale·k, scale = (hi − lo)/65535, so every node is off by at most scale/2.
Multilinear interpolation is a convex combination of nodes, so the interpolated field is
off by at most scale/2 too; the gain K (integrator σ²R/ℓ, ‖K‖₂ = σ²/ℓ; car σ²) and the
saturation (a projection onto a convex set, hence 1-Lipschitz) then give

    ‖u_u16 − u_float‖₂ ≤ ‖K‖₂ · ½ · (Σ_f scale_f²)^½.

:func:`quantization_error` measures the left side on random states of every domain and
reports the bound next to it.
"""

from __future__ import annotations

import numpy as np

from navtool.core.models import DubinsCar
from navtool.core.tables import PlacedTable, Table
from navtool.firmware.layout import build_layout

__all__ = ["quantization_error", "sample_states"]


def sample_states(placed: PlacedTable, count: int, rng: np.random.Generator) -> np.ndarray:
    """Uniform random world states in a leg's domain (car: any heading in [0, 2π)).

    Rejection sampling in the canonical bounding box [−a_k, a_k].
    """
    leg = placed.table.leg
    semi = np.asarray(leg.semi_axes, dtype=np.float64)
    dom = leg.domain()
    chunks: list[np.ndarray] = []
    have = 0
    while have < count:
        pts = rng.uniform(-semi, semi, size=(2 * count + 16, leg.dim))
        pts = pts[dom.contains(pts)]
        chunks.append(pts)
        have += pts.shape[0]
    pos = placed.transform.to_world(np.concatenate(chunks)[:count])
    if isinstance(placed.model, DubinsCar):
        theta = rng.uniform(0.0, 2 * np.pi, size=(count, 1))
        return np.hstack([pos, theta])
    return pos


def quantization_error(legs: list[PlacedTable], *, quantize: str = "u16",
                       samples_per_leg: int = 2000,
                       rng: np.random.Generator | None = None) -> dict:
    """Measured and bounded max ‖u_quantized − u_float‖₂ over random states per leg.

    Both inputs are computed in float64 by :meth:`PlacedTable.input`, once with the
    table's own field and once with the field the firmware stores (decoded), so the
    figure isolates the quantisation from float32 rounding.

    Parameters
    ----------
    legs
        Placed legs in mission order.
    quantize
        The storage mode (``"u16"``).
    samples_per_leg
        Random states per leg (uniform in the leg's domain).
    rng
        Random generator; ``None`` means ``numpy.random.default_rng(0)``.

    Returns
    -------
    dict
        ``{"mode", "samples_per_leg", "seed", "max_error", "max_bound", "legs": [{"leg",
        "table", "max_error", "bound", "max_input"}]}`` (JSON-ready).
    """
    seed = None
    if rng is None:
        seed = 0
        rng = np.random.default_rng(seed)
    layout = build_layout(legs, control_rate=1.0, quantize=quantize)
    decoded: dict[int, Table] = {}
    rows = []
    for i, leg in enumerate(layout.legs):
        tl = layout.tables[leg.table_index]
        if leg.table_index not in decoded:
            t = tl.table
            decoded[leg.table_index] = Table(t.leg, t.grid, t.g, tl.dequantized(), t.meta)
        placed = leg.placed
        twin = PlacedTable(placed.table, placed.transform, placed.model,
                           decoded[leg.table_index], placed.law_scale)
        q = sample_states(placed, samples_per_leg, rng)
        u_float = placed.input(q)
        u_quant = twin.input(q)
        err = float(np.max(np.linalg.norm(u_quant - u_float, axis=1)))
        gain_norm = float(np.linalg.norm(leg.gain, 2))
        bound = gain_norm * 0.5 * float(np.sqrt(np.sum(tl.scale**2)))
        rows.append({
            "leg": i,
            "table": tl.table.id,
            "max_error": err,
            "bound": bound,
            "max_input": float(np.max(np.linalg.norm(u_float, axis=1))),
        })
    return {
        "mode": quantize,
        "samples_per_leg": samples_per_leg,
        "seed": seed,
        "max_error": max(r["max_error"] for r in rows),
        "max_bound": max(r["bound"] for r in rows),
        "legs": rows,
    }
