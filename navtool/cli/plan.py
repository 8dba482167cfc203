"""``navtool plan MISSION``: waypoints, maximal domains and tables → plan.json."""

from __future__ import annotations

from pathlib import Path

import click

from navtool.cli.common import console, err_console, print_json, quiet, safe_text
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
@click.option("--plot", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Draw obstacles, path, waypoints, goal sets and domains to this image.")
@click.option("--json", "as_json", is_flag=True, help="Print the plan as JSON on stdout.")
@click.option("--tables", "tables_dir", type=click.Path(file_okay=False, path_type=Path),
              default=None, help="Catalog folder (default: the shipped tables/).")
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
    from navtool.io.catalog_file import Catalog
    from navtool.io.mission import load_mission
    from navtool.io.outputs import check_output
    from navtool.io.plan_file import write_plan
    from navtool.planning import plan_mission

    out = output or Path(mission.stem + ".plan.json")
    check_output(out, option="-o", inputs=[mission])
    if plot is not None:
        check_output(plot, option="--plot", inputs=[mission, out], image=True)
    limits = _limits.Limits(max_obstacles=max_obstacles, max_map_cells=max_map_cells,
                            max_extent_ratio=max_extent_ratio, max_memory_bytes=max_memory)
    m = load_mission(mission, limits)
    catalog = Catalog.open(tables_dir)
    from navtool.errors import GeometryError, PlanningError

    show = not quiet() and not as_json
    try:
        if show:
            with err_console().status("planning …") as status:
                result = plan_mission(m, catalog,
                                      progress=lambda msg: status.update(msg + " …"))
        else:
            result = plan_mission(m, catalog)
    except (PlanningError, GeometryError) as exc:
        # like every other failure, say which mission it is about
        raise type(exc)(f"{mission}: {exc}") from None
    write_plan(result.plan, out)
    if plot is not None:
        from navtool.io.pictures import draw_plan

        draw_plan(result.plan, plot, result.free_geometry)
    if as_json:
        print_json(result.plan)
        return
    if quiet():
        return
    _print_legs(result, out, plot)


def _print_legs(result, out: Path, plot: Path | None) -> None:
    from rich.table import Table as RichTable

    p = result.plan
    t = RichTable(title=f"{safe_text(p['mission']['name'] or p['mission']['file'])}: "
                        f"{len(p['legs'])} legs")
    for col in ("leg", "from", "to", "goal r", "domain (semi-axes, p, angle)", "table",
                "E[cost] = −log g"):
        t.add_column(col, justify="left" if col in ("table", "from", "to") else "right")

    def pt(v):
        return "(" + ", ".join(f"{x:.3g}" for x in v) + ")"

    for leg in p["legs"]:
        dom = leg["domain"]
        shape = "×".join(f"{a:.3g}" for a in dom["semi_axes"]) + f", p={dom['exponent']:g}"
        if "angle" in dom:
            shape += f", {dom['angle']:.2f} rad"
        tab = safe_text(leg["table"]["id"])
        if "kappa_ratio" in leg["table"]:
            tab += f" (κ×{leg['table']['kappa_ratio']:.2f})"
        cost = leg.get("expected_cost")
        t.add_row(str(leg["index"]), pt(leg["start"]["center"]), pt(leg["goal"]["center"]),
                  f"{leg['goal']['radius']:.3g}", shape, tab,
                  "" if cost is None else f"{cost:.3f}")
    c = console()
    c.print(t)
    c.print(f"OMPL {result.ompl_seconds:.2f} s, domain fitting {result.fitting_seconds:.2f} s; "
            f"wrote {safe_text(out)}" + (f" and {safe_text(plot)}" if plot else ""))
