"""Generate the switched controller of a plan as C99 source (``navtool export-firmware``).

The generated ``navtool_step`` implements, per call, the leg-switching rule of the
stochastic hybrid system of paper §IV-A (advance i → i+1 while q ∈ Ḡᵢ) and the law
u = sat(u*), u* = Σ Σᵀ Gᵀ ∇log gᵢ (eq. 5), with gᵢ's control field read from a table by
the multilinear rule of :func:`navtool.core.grid.interpolate_kernel`. The Python
reference of the same rule is :func:`navtool.firmware.reference.reference_step`.

Output is deterministic: no timestamps, every float printed once from its float32 value
with ``%.9g`` (which round-trips float32 exactly), every text from the mission passed
through :func:`navtool.firmware.sanitize.safe_comment`.
"""

from __future__ import annotations

import re
from importlib import resources

import numpy as np

from navtool import __version__
from navtool.core.models import DubinsCar
from navtool.core.tables import PlacedTable
from navtool.firmware.codegen import hot_path
from navtool.firmware.layout import FirmwareLayout, LegLayout, TableLayout, build_layout
from navtool.firmware.sanitize import safe_comment

__all__ = ["generate_firmware", "render_firmware", "c_float", "OUTPUT_FILES"]

OUTPUT_FILES = ("navtool_controller.h", "navtool_controller.c", "README.md")
_PER_LINE = 8
_FIELD = re.compile(r"@[A-Z_]+@")


def c_float(value: float) -> str:
    """A C float literal that parses back to ``float32(value)`` exactly.

    Examples
    --------
    >>> c_float(3.0), c_float(0.1), c_float(-2.5e-7)
    ('3.0f', '0.100000001f', '-2.49999999e-07f')
    """
    v = float(np.float32(value))
    if not np.isfinite(v):
        raise ValueError(f"cannot print non-finite {value!r} as a C float")
    if v != 0.0 and abs(v) < float(np.finfo(np.float32).tiny):
        v = 0.0
    text = f"{v:.9g}"
    if not any(ch in text for ch in ".en"):
        text += ".0"
    return text + "f"


def _c_list(values) -> str:
    return "{" + ", ".join(c_float(v) for v in np.ravel(values)) + "}"


def _c_matrix(mat: np.ndarray) -> str:
    return "{" + ", ".join(_c_list(row) for row in np.atleast_2d(mat)) + "}"


def _template(name: str) -> str:
    return resources.files("navtool.firmware").joinpath("templates", name).read_text("ascii")


def _fill(text: str, values: dict[str, str]) -> str:
    for key, val in values.items():
        text = text.replace(f"@{key}@", val)
    leftover = _FIELD.findall(text)
    if leftover:
        raise RuntimeError(f"unfilled template fields {sorted(set(leftover))}")
    return text


def _table_array(index: int, t: TableLayout, quantized: bool) -> str:
    ctype = "uint16_t" if quantized else "float"
    flat = t.values.ravel()
    if quantized:
        items = [str(int(v)) for v in flat.tolist()]
    else:
        items = [c_float(v) for v in flat.tolist()]
    lines = [
        "    " + ", ".join(items[i:i + _PER_LINE]) + ","
        for i in range(0, len(items), _PER_LINE)
    ]
    count = " x ".join(str(c) for c in t.count)
    head = (f"/* table {index}: id {safe_comment(t.table.id, 60)}, sha256 {t.sha256[:16]}, "
            f"grid {count}, {t.values.shape[1]} field(s) per node */")
    return (f"{head}\nstatic const {ctype} navtool_table_{index}_data[{flat.size}] = {{\n"
            + "\n".join(lines) + "\n};\n")


def _leg_entry(index: int, leg: LegLayout, layout: FirmwareLayout) -> str:
    table = layout.tables[leg.table_index]
    gm = leg.grid_matrix
    count = ", ".join(str(c) for c in table.count)
    stride = ", ".join(str(s * table.values.shape[1]) for s in table.strides)
    return (
        f"    {{ /* leg {index}: table {leg.table_index} "
        f"({safe_comment(table.table.id, 60)}), scale {leg.placed.transform.scale:.9g} */\n"
        f"        .center = {_c_list(leg.center)},\n"
        f"        .level_matrix = {_c_matrix(leg.level_matrix)},\n"
        f"        .exponent = {c_float(leg.exponent)},\n"
        f"        .half_power = {leg.half_power},\n"
        f"        .goal_center = {_c_list(leg.goal_center)},\n"
        f"        .goal_radius2 = {c_float(leg.goal_radius ** 2)},\n"
        f"        .grid_matrix = {_c_matrix(gm)},\n"
        f"        .grid_offset = {_c_list(leg.grid_offset)},\n"
        f"        .heading_shift = {c_float(leg.heading_shift)},\n"
        f"        .heading_scale = {c_float(leg.heading_scale)},\n"
        f"        .gain = {_c_matrix(leg.gain)},\n"
        f"        .data = navtool_table_{leg.table_index}_data,\n"
        f"        .count = {{{count}}},\n"
        f"        .stride = {{{stride}}},\n"
        f"        .top = {_c_list([c - 1 for c in table.count])},\n"
        f"        .scale = {_c_list(table.scale)},\n"
        f"        .offset = {_c_list(table.offset)}\n"
        f"    }}"
    )


def _model_text(layout: FirmwareLayout) -> str:
    m = layout.model
    if isinstance(m, DubinsCar):
        return f"stochastic Dubins car, v = {m.speed:.9g}, sigma = {m.sigma:.9g}"
    return f"single integrator in {m.dim}-D, sigma = {m.sigma:.9g}"


def _bound_text(layout: FirmwareLayout) -> tuple[str, str, str]:
    bound = layout.model.input_bound
    if not np.isfinite(bound):
        return "none (unbounded)", "3.40282347e+38f", "0"
    if layout.is_car:
        return f"|omega| <= {bound:.9g} (clipped)", c_float(bound), "2"
    return f"|u| <= {bound:.9g} (radial projection)", c_float(bound), "1"


def _readme(layout: FirmwareLayout, mission: str, source: str) -> str:
    model = layout.model
    bound_text = _bound_text(layout)[0]
    rows = []
    for i, leg in enumerate(layout.legs):
        dom = leg.placed.domain()
        rows.append(
            f"| {i} | {leg.table_index} | "
            + ", ".join(f"{v:.6g}" for v in dom.center) + " | "
            + ", ".join(f"{v:.6g}" for v in dom.semi_axes) + f" | {leg.exponent:.6g} | "
            + ", ".join(f"{v:.6g}" for v in leg.goal_center) + f" | {leg.goal_radius:.6g} |"
        )
    trows = []
    for i, t in enumerate(layout.tables):
        count = " x ".join(str(c) for c in t.count)
        step = ""
        if layout.quantize == "u16":
            step = " | " + ", ".join(f"{s:.3g}" for s in t.scale)
        trows.append(f"| {i} | {safe_comment(t.table.id, 60)} | {count} | {t.nbytes}{step} |")
    qhead = " | quantization step per field" if layout.quantize == "u16" else ""
    qsep = " | ---" if layout.quantize == "u16" else ""
    storage = ("uint16 codes, value = offset + scale * code per field (adds at most scale/2 "
               "per field before the gain)" if layout.quantize == "u16" else "float32")
    heading_note = ", heading in rad" if layout.is_car else ""
    return f"""# navtool controller firmware: {mission or "unnamed mission"}

Generated by navtool {__version__} (`navtool export-firmware`) from {source or "a plan"}.
Do not edit: regenerate from the plan.

Vehicle: {_model_text(layout)}; input bound: {bound_text};
state dimension {model.state_dim}, input dimension {model.input_dim}, {len(layout.legs)} leg(s);
call `navtool_step` at {layout.control_rate:.9g} Hz (`NAVTOOL_CONTROL_RATE_HZ`).

## Usage

```c
#include "navtool_controller.h"

navtool_state s;
navtool_init(&s);
for (;;) {{                       /* every 1/NAVTOOL_CONTROL_RATE_HZ seconds */
    float q[NAVTOOL_STATE_DIM];  /* state estimate, world frame{heading_note} */
    float u[NAVTOOL_INPUT_DIM];
    read_state(q);
    int status = navtool_step(&s, q, u);
    if (status == NAVTOOL_ACTIVE) apply_input(u);
    else if (status == NAVTOOL_ARRIVED) {{ stop(); break; }}
    else {{ stop(); handle_fault(s.leg); }}  /* outside the leg's domain, or bad q */
}}
```

Build: add `navtool_controller.c` to the project, compile as C99 and link with the
math library (`-lm` on a hosted system). Cortex-M4F:
`arm-none-eabi-gcc -std=c99 -O2 -mcpu=cortex-m4 -mthumb -mfpu=fpv4-sp-d16
-mfloat-abi=hard -c navtool_controller.c`. Add `-ffp-contract=off` (the default under
`-std=c99`) for results bit-identical to the host build: GNU modes fuse multiply-adds.

## What `navtool_step` does

At every call: (1) mission done (`s.leg == NAVTOOL_NUM_LEGS`): `u = 0`, `NAVTOOL_ARRIVED`;
(2) a component of `q` NaN or infinite: `u = 0`, `NAVTOOL_FAULT`, leg unchanged;
(3) while `q` is in the current leg's goal set (closed ball `|pos - q_i| <= eps_i`, any
heading), advance the leg; past the last one: `u = 0`, `NAVTOOL_ARRIVED`;
(4) `q` on or outside the current domain (`F(q) >= 1`): `u = 0`, `NAVTOOL_FAULT` (not
latched); (5) otherwise `u = sat(u*)` (paper eq. 5), `NAVTOOL_ACTIVE`.
No heap, no recursion, no I/O; every loop is bounded; table indices are clamped (spatial
axes) or wrapped (heading) so no input can read outside a table.

## Legs

| leg | table | domain centre | semi-axes | exponent | goal centre | goal radius |
| --- | --- | --- | --- | --- | --- | --- |
{chr(10).join(rows)}

## Memory

Tables are `static const` (flash), stored as {storage}.

| table | id | grid | bytes{qhead} |
| --- | --- | --- | ---{qsep} |
{chr(10).join(trows)}

Tables: {layout.table_bytes} bytes; leg descriptors: {layout.leg_bytes} bytes;
no RAM besides `navtool_state` (4 bytes) and under 100 bytes of stack
(`-fstack-usage` on the Cortex-M4F at -O2: 8 to 56 bytes for `navtool_step`, plus
`floorf`/`powf` where used).
Code size depends on the compiler: `arm-none-eabi-size navtool_controller.o`.
"""


def render_firmware(layout: FirmwareLayout, *, mission_name: str = "",
                    source_note: str = "") -> dict[str, str]:
    """Print a computed :class:`~navtool.firmware.layout.FirmwareLayout` as C and Markdown."""
    mission = safe_comment(mission_name)
    source = safe_comment(source_note)
    quantized = layout.quantize == "u16"
    bound_text, bound_literal, saturation = _bound_text(layout)
    summary = ", ".join(
        f"{i}: {safe_comment(t.table.id, 40)} ({t.nbytes} B)" for i, t in enumerate(layout.tables)
    )
    values = {
        "VERSION": safe_comment(__version__),
        "MISSION": mission,
        "SOURCE": source,
        "MODEL_TEXT": _model_text(layout),
        "STATE_DIM": str(layout.grid_dim),
        "INPUT_DIM": str(layout.num_fields),
        "NUM_LEGS": str(len(layout.legs)),
        "CONTROL_RATE": c_float(layout.control_rate),
        "BOUND_TEXT": bound_text,
        "INPUT_BOUND": bound_literal,
        "TABLE_SUMMARY": summary,
        "SPACE_DIM": str(layout.space_dim),
        "GRID_DIM": str(layout.grid_dim),
        "NUM_FIELDS": str(layout.num_fields),
        "NUM_TABLES": str(len(layout.tables)),
        "HEADING_AXIS": "2" if layout.is_car else "-1",
        "QUANTIZED": "1" if quantized else "0",
        "SATURATION": saturation,
        "SAMPLE_TYPE": "uint16_t" if quantized else "float",
        "TABLE_DATA": "\n".join(
            _table_array(i, t, quantized) for i, t in enumerate(layout.tables)),
        "LEGS": ",\n".join(_leg_entry(i, leg, layout) for i, leg in enumerate(layout.legs)),
        "HOT_PATH": hot_path(layout),
    }
    header = _fill(_template("navtool_controller.h.in"), values)
    source_c = _fill(_template("navtool_controller.c.in"), values)
    readme = _readme(layout, mission, source)
    out = {"navtool_controller.h": header, "navtool_controller.c": source_c,
           "README.md": readme}
    for name, text in out.items():
        text.encode("ascii")  # generated text is ASCII by construction; fail loudly if not
        if name != "README.md" and ("??" in text or "\\" in text):
            raise RuntimeError(f"{name}: generated C contains a trigraph or backslash")
    return out


def generate_firmware(legs: list[PlacedTable], *, control_rate: float,
                      quantize: str | None = None, mission_name: str = "",
                      source_note: str = "") -> dict[str, str]:
    """C99 source of the switched controller of a plan.

    Parameters
    ----------
    legs
        Placed legs in mission order (all with the same vehicle model).
    control_rate
        Rate (Hz) at which the controller is meant to run; recorded in the header.
    quantize
        ``None``: float32 control fields. ``"u16"``: uint16 codes with a per-field
        scale and offset (see :func:`navtool.firmware.quantize.quantization_error`).
    mission_name, source_note
        Free text for comments and ``NAVTOOL_MISSION_NAME``; sanitised.

    Returns
    -------
    dict
        File name → text for ``navtool_controller.h``, ``navtool_controller.c`` and
        ``README.md``. The same input always gives byte-identical text.

    Raises
    ------
    navtool.errors.InputError
        When the legs cannot be turned into one controller (see
        :func:`navtool.firmware.layout.build_layout`).
    """
    layout = build_layout(legs, control_rate=control_rate, quantize=quantize)
    return render_firmware(layout, mission_name=mission_name, source_note=source_note)
