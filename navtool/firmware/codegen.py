"""Straight-line C for the controller's hot path, specialised to the plan's dimensions.

Loops over 2–3 coordinates and 2ⁿ grid corners cost more in loop overhead than in
arithmetic at -O2, so the generator writes them out: the state, grid and input
dimensions are known when the firmware is generated. The functions printed here are

* ``navtool_abs_pow`` — |y|^p (repeated squaring for even integer p, else ``powf``);
* ``navtool_in_goal`` — ‖q_pos − q_i‖² ≤ εᵢ²;
* ``navtool_interpolate`` — the multilinear rule of
  :func:`navtool.core.grid.interpolate_kernel` (clamp on spatial axes, wrap in heading),
  evaluated as a chain of lerps v₀ + w (v₁ − v₀), axis by axis;
* ``navtool_step`` — the switching rule and the law (see ``navtool_controller.h``).
"""

from __future__ import annotations

from navtool.firmware.layout import FirmwareLayout

__all__ = ["hot_path"]


def _abs_pow(layout: FirmwareLayout) -> str:
    powers = {leg.half_power for leg in layout.legs}
    if len(powers) == 1 and (hp := powers.pop()) > 0:
        body = ["    float a2 = y * y;"]
        expr = " * ".join(["a2"] * hp)
        body.append(f"    (void)leg;\n    return {expr};")
        note = f"p = {2 * hp} on every leg: |y|^p = (y^2)^{hp}"
    else:
        body = [
            "    float a = fabsf(y);",
            "    if (leg->half_power > 0) {",
            "        float a2 = a * a;",
            "        float r = a2;",
            "        int i;",
            "        for (i = 1; i < leg->half_power; ++i) {",
            "            r *= a2;",
            "        }",
            "        return r;",
            "    }",
            "    return powf(a, leg->exponent);",
        ]
        note = "repeated squaring for even integer p, powf otherwise"
    return ("/* |y|^p (" + note + "). */\n"
            "static float navtool_abs_pow(float y, const navtool_leg *leg)\n{\n"
            + "\n".join(body) + "\n}\n")


def _in_goal(n: int) -> str:
    terms = []
    lines = []
    for k in range(n):
        lines.append(f"    float e{k} = q[{k}] - leg->goal_center[{k}];")
        terms.append(f"e{k} * e{k}")
    test = " + ".join(terms)
    return ("static int navtool_in_goal(const navtool_leg *leg, "
            "const float q[NAVTOOL_STATE_DIM])\n"
            "{\n" + "\n".join(lines) + f"\n    return {test} <= leg->goal_radius2;\n}}\n")


def _axis(k: int, heading: bool) -> str:
    if heading:
        return f"""    {{ /* axis {k}: heading, periodic (wrap modulo the node count) */
        int n = leg->count[{k}];
        float nf = leg->top[{k}] + 1.0f;
        float v = x[{k}];
        int i;
        v -= nf * floorf(v / nf);
        if (!(v >= 0.0f) || !(v < nf)) {{
            v = 0.0f; /* rounding at the wrap point, or |theta| beyond float resolution */
        }}
        i = (int)v;
        if (i > n - 1) {{
            i = n - 1;
        }}
        w{k} = v - (float)i;
        s{k} = (i == n - 1) ? -(n - 1) * leg->stride[{k}] : leg->stride[{k}];
        base += i * leg->stride[{k}];
    }}"""
    return f"""    {{ /* axis {k}: clamp x into [0, count - 1], the cell into [0, count - 2] */
        float v = x[{k}];
        int i;
        if (!(v > 0.0f)) {{
            v = 0.0f;
        }}
        if (v > leg->top[{k}]) {{
            v = leg->top[{k}];
        }}
        i = (int)v;
        if (i > leg->count[{k}] - 2) {{
            i = leg->count[{k}] - 2;
        }}
        w{k} = v - (float)i;
        s{k} = leg->stride[{k}];
        base += i * leg->stride[{k}];
    }}"""


def _interpolate(layout: FirmwareLayout) -> str:
    g, m = layout.grid_dim, layout.num_fields
    heading = 2 if layout.is_car else -1
    decl = [f"    float {', '.join(f'w{k}' for k in range(g))};",
            f"    int {', '.join(f's{k}' for k in range(g))};",
            "    int base = 0;",
            "    const navtool_sample *p;"]
    axes = [_axis(k, k == heading) for k in range(g)]
    # corner c has bit k set when it takes the upper node on axis k
    offs = []
    for c in range(1 << g):
        parts = [f"s{k}" for k in range(g) if (c >> k) & 1]
        offs.append(" + ".join(parts) if parts else "0")
    body = ["    p = leg->data + base;"]
    for f in range(m):
        vals = [f"(float)p[{o}{' + ' + str(f) if f else ''}]" if o != "0"
                else f"(float)p[{f}]" for o in offs]
        level = [f"v{f}_{c}" for c in range(1 << g)]
        body.append("    {")
        for c, expr in enumerate(vals):
            body.append(f"        float v{f}_{c} = {expr};")
        for k in range(g):
            nxt = []
            for j in range(len(level) // 2):
                a, b = level[2 * j], level[2 * j + 1]
                name = f"r{f}_{k}_{j}"
                body.append(f"        float {name} = {a} + w{k} * ({b} - {a});")
                nxt.append(name)
            level = nxt
        if layout.quantize == "u16":
            body.append(f"        out[{f}] = leg->offset[{f}] + leg->scale[{f}] * {level[0]};")
        else:
            body.append(f"        out[{f}] = {level[0]};")
        body.append("    }")
    return ("/* Multilinear interpolation (navtool.core.grid.interpolate_kernel). Whatever x\n"
            "   is, every index stays inside the table: clamped on spatial axes, wrapped in\n"
            "   heading. */\n"
            "static void navtool_interpolate(const navtool_leg *leg, "
            "const float x[NAVTOOL_GRID_DIM],\n"
            "                                float out[NAVTOOL_NUM_FIELDS])\n{\n"
            + "\n".join(decl) + "\n" + "\n".join(axes) + "\n" + "\n".join(body) + "\n}\n")


def _saturation(layout: FirmwareLayout) -> list[str]:
    m = layout.num_fields
    if layout.model.input_bound == float("inf"):
        return []
    if layout.is_car or m == 1:
        return [
            "    /* saturation: clip to [-B, B] */",
            *[f"    u{k} = (u{k} > NAVTOOL_INPUT_BOUND) ? NAVTOOL_INPUT_BOUND\n"
              f"         : (u{k} < -NAVTOOL_INPUT_BOUND) ? -NAVTOOL_INPUT_BOUND : u{k};"
              for k in range(m)],
        ]
    sq = " + ".join(f"u{k} * u{k}" for k in range(m))
    scaled = " + ".join(f"(u{k} / mx) * (u{k} / mx)" for k in range(m))
    absmax = f"fabsf(u{m - 1})"
    for k in range(m - 2, -1, -1):
        absmax = f"fmaxf(fabsf(u{k}), {absmax})"
    return [
        "    { /* saturation: radial projection onto |u| <= B, u *= B / max(|u|, B) */",
        f"        float n2 = {sq};",
        "        float r;",
        "        if (n2 <= FLT_MAX) { /* no branch on |u|: sqrtf(fl(B*B)) == B exactly, r == 1 */",
        "            float big = (n2 > NAVTOOL_INPUT_BOUND * NAVTOOL_INPUT_BOUND) ? n2"
        " : NAVTOOL_INPUT_BOUND * NAVTOOL_INPUT_BOUND;",
        "            r = NAVTOOL_INPUT_BOUND / sqrtf(big);",
        "        } else { /* |u|^2 overflowed: scale by the largest component first */",
        f"            float mx = {absmax};",
        f"            r = (NAVTOOL_INPUT_BOUND / mx) / sqrtf({scaled});",
        "        }",
        *[f"        u{k} *= r;" for k in range(m)],
        "    }",
    ]


def _step(layout: FirmwareLayout) -> str:
    n, g, m = layout.space_dim, layout.grid_dim, layout.num_fields
    zero = "\n".join(f"    u[{k}] = 0.0f;" for k in range(m))
    lines = [
        "static void navtool_zero(float u[NAVTOOL_INPUT_DIM])",
        "{",
        zero,
        "}",
        "",
        "int navtool_step(navtool_state *s, const float q[NAVTOOL_STATE_DIM], "
        "float u[NAVTOOL_INPUT_DIM])",
        "{",
        "    const navtool_leg *leg;",
        f"    float {', '.join(f'q{k}' for k in range(g))};",
        f"    float {', '.join(f'd{k}' for k in range(n))};",
        f"    float {', '.join(f'u{k}' for k in range(m))};",
        "    float x[NAVTOOL_GRID_DIM];",
        "    float c[NAVTOOL_NUM_FIELDS];",
        "    float level;",
        "    if (u == NULL) {",
        "        return NAVTOOL_FAULT;",
        "    }",
        "    if (s == NULL || q == NULL || s->leg < 0 || s->leg > NAVTOOL_NUM_LEGS) {",
        "        navtool_zero(u);",
        "        return NAVTOOL_FAULT;",
        "    }",
        "    if (s->leg == NAVTOOL_NUM_LEGS) {",
        "        navtool_zero(u);",
        "        return NAVTOOL_ARRIVED;",
        "    }",
        *[f"    q{k} = q[{k}];" for k in range(g)],
        "    if (!(" + " && ".join(f"fabsf(q{k}) <= FLT_MAX" for k in range(g)) + ")) {",
        "        navtool_zero(u);",
        "        return NAVTOOL_FAULT; /* NaN or infinite */",
        "    }",
        "    while (s->leg < NAVTOOL_NUM_LEGS && navtool_in_goal(&navtool_legs[s->leg], q)) {",
        "        ++s->leg;",
        "    }",
        "    if (s->leg == NAVTOOL_NUM_LEGS) {",
        "        navtool_zero(u);",
        "        return NAVTOOL_ARRIVED;",
        "    }",
        "    leg = &navtool_legs[s->leg];",
        *[f"    d{k} = q{k} - leg->center[{k}];" for k in range(n)],
    ]
    level_terms = []
    for k in range(n):
        dot = " + ".join(f"leg->level_matrix[{k}][{j}] * d{j}" for j in range(n))
        level_terms.append(f"navtool_abs_pow({dot}, leg)")
    lines.append("    level = " + "\n          + ".join(level_terms) + ";")
    lines += [
        "    if (!(level < 1.0f)) {",
        "        navtool_zero(u);",
        "        return NAVTOOL_FAULT; /* on or outside the wall (also NaN from overflow) */",
        "    }",
    ]
    for k in range(n):
        dot = " + ".join(f"leg->grid_matrix[{k}][{j}] * d{j}" for j in range(n))
        lines.append(f"    x[{k}] = leg->grid_offset[{k}] + {dot};")
    if layout.is_car:
        lines.append(f"    x[{n}] = (q{n} - leg->heading_shift) * leg->heading_scale;")
    lines.append("    navtool_interpolate(leg, x, c);")
    for k in range(m):
        dot = " + ".join(f"leg->gain[{k}][{j}] * c[{j}]" for j in range(m))
        lines.append(f"    u{k} = {dot};")
    lines += _saturation(layout)
    lines += [f"    u[{k}] = u{k};" for k in range(m)]
    lines += ["    return NAVTOOL_ACTIVE;", "}"]
    return "\n".join(lines) + "\n"


def hot_path(layout: FirmwareLayout) -> str:
    """The C functions ``navtool_abs_pow`` … ``navtool_step`` for this layout."""
    return "\n".join([_abs_pow(layout), _in_goal(layout.space_dim), _interpolate(layout),
                      _step(layout)])
