"""``navtool plan MISSION``: waypoints, maximal domains and tables → plan.json."""

from __future__ import annotations

from pathlib import Path

import click

from navtool.cli.common import console, err_console, print_json, quiet, safe_text
from navtool.cli.options import json_option, plot_option, tables_option
from navtool.io import limits as _limits

__all__ = ["plan"]


def _not_nan(value: float) -> float:
    if value != value:  # NaN passes click's range check
        raise click.BadParameter("expected a number >= 1, got nan")
    return value


@click.command()
@click.argument("mission", type=click.Path(dir_okay=False, path_type=Path))
@click.option("-o", "--output", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Where to write plan.json (default: MISSION's name with .plan.json, "
                   "in the current folder).")
@plot_option("Draw obstacles, path, waypoints, goal sets and domains to this image.")
@json_option("Print the plan as JSON on stdout.")
@tables_option()
@click.option("--max-obstacles", type=click.IntRange(min=0), show_default=True,
              default=_limits.MAX_OBSTACLES, help="Budget: explicit obstacles in the mission.")
@click.option("--max-map-cells", type=click.IntRange(min=1), show_default=True,
              default=_limits.MAX_MAP_CELLS, help="Budget: cells (rows × columns) of the map.")
@click.option("--max-extent-ratio", type=click.FloatRange(min=1.0), show_default=True,
              default=_limits.MAX_EXTENT_RATIO, callback=lambda c, p, v: _not_nan(v),
              help="Budget: workspace extent over clearance (OMPL's motion-check work).")
@click.option("--max-memory", type=click.IntRange(min=1), show_default=True,
              default=_limits.MAX_MEMORY_BYTES,
              help="Budget: bytes of memory planning may need (estimated up front).")
def plan(mission: Path, output: Path | None, plot: Path | None, as_json: bool,
         tables_dir: Path | None, max_obstacles: int, max_map_cells: int,
         max_extent_ratio: float, max_memory: int) -> None:
    """Plan MISSION (a navtool.mission/1 TOML file).

    Budgets (docs/hostile-input.md) are checked when the mission is read; beyond one
    the mission is refused with one line naming the limit and its flag.
    """
    import navtool
    from navtool.io.outputs import check_output

    out = output or Path(mission.stem + ".plan.json")
    check_output(out, option="-o", inputs=[mission])
    if plot is not None:
        check_output(plot, option="--plot", inputs=[mission], others=[out], image=True)
    limits = _limits.Limits(max_obstacles=max_obstacles, max_map_cells=max_map_cells,
                            max_extent_ratio=max_extent_ratio, max_memory_bytes=max_memory)
    m = navtool.load_mission(mission, limits=limits)
    show = not quiet() and not as_json
    if show:
        with err_console().status("planning …") as status:
            result = navtool.plan(m, tables=tables_dir,
                                  progress=lambda msg: status.update(msg + " …"))
    else:
        result = navtool.plan(m, tables=tables_dir)
    result.save(out)
    if plot is not None:
        result.draw(plot)
    if as_json:
        print_json(result.data)
        return
    if quiet():
        return
    _print_legs(result, out, plot)


def _print_legs(result, out: Path, plot: Path | None) -> None:
    """Print the legs as a table.

    Narrow terminals (< 100 columns) drop the 'from' column (leg i starts where leg
    i − 1 ends) and the domain's angle, and shorten the headers. Ids are never cut.
    """
    from navtool.cli.common import is_narrow, new_table

    p = result.data
    c = console()
    narrow = is_narrow(c)
    t = new_table(c, f"{safe_text(p['mission']['name'] or p['mission']['file'])}: "
                     f"{len(p['legs'])} legs")
    kappa = any("kappa_ratio" in leg["table"] for leg in p["legs"])
    cols = ["leg"] + ([] if narrow else ["from"]) + [
        "to", "r" if narrow else "goal r",
        "domain a×b p" if narrow else "domain (semi-axes, p, angle)", "table"] + (
        ["κ×"] if kappa else []) + ["E\\[cost]" if narrow else "E\\[cost] = −log g"]
    ids = max(len(leg["table"]["id"]) for leg in p["legs"])
    for col in cols:
        left = col in ("table", "from", "to")
        t.add_column(col, justify="left" if left else "right",
                     no_wrap=narrow or col == "table",
                     min_width=ids if col == "table" else None)

    def pt(v):
        return "(" + ", ".join(f"{x:.3g}" for x in v) + ")"

    for leg in p["legs"]:
        dom = leg["domain"]
        if narrow:  # the angle is in plan.json and in the picture
            shape = "×".join(f"{a:.3g}" for a in dom["semi_axes"]) + f" p{dom['exponent']:g}"
        else:
            shape = "×".join(f"{a:.3g}" for a in dom["semi_axes"]) + f", p={dom['exponent']:g}"
            if "angle" in dom:
                shape += f", {dom['angle']:.2f} rad"
        cost = leg.get("expected_cost")
        row = [str(leg["index"])] + ([] if narrow else [pt(leg["start"]["center"])]) + [
            pt(leg["goal"]["center"]), f"{leg['goal']['radius']:.3g}", shape,
            safe_text(leg["table"]["id"])]
        if kappa:
            ratio = leg["table"].get("kappa_ratio")
            row.append("" if ratio is None else f"{ratio:.2f}")
        row.append("" if cost is None else f"{cost:.3f}")
        t.add_row(*row)
    c.print(t)
    c.print(f"OMPL {result.ompl_seconds:.2f} s, domain fitting {result.fitting_seconds:.2f} s; "
            f"wrote {safe_text(out)}" + (f" and {safe_text(plot)}" if plot else ""))
