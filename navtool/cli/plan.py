"""``navtool plan MISSION``: waypoints, maximal domains and tables → plan.json."""

from __future__ import annotations

from pathlib import Path

import click

from navtool.cli.common import console, err_console, print_json, quiet
from navtool.cli.options import json_option, plot_option, tables_option

__all__ = ["plan"]


@click.command()
@click.argument("mission", type=click.Path(dir_okay=False, path_type=Path))
@click.option("-o", "--output", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Where to write plan.json (default: MISSION's name with .plan.json, "
                   "in the current folder).")
@plot_option("Draw obstacles, path, waypoints, goal sets and domains to this image.")
@json_option("Print the plan as JSON on stdout.")
@tables_option()
def plan(mission: Path, output: Path | None, plot: Path | None, as_json: bool,
         tables_dir: Path | None) -> None:
    """Plan MISSION (a navtool.mission/1 TOML file)."""
    import navtool

    m = navtool.load_mission(mission)
    show = not quiet() and not as_json
    if show:
        with err_console().status("planning …") as status:
            result = navtool.plan(m, tables=tables_dir,
                                  progress=lambda msg: status.update(msg + " …"))
    else:
        result = navtool.plan(m, tables=tables_dir)
    out = output or Path(mission.stem + ".plan.json")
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
    t = new_table(c, f"{p['mission']['name'] or p['mission']['file']}: {len(p['legs'])} legs")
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
            leg["table"]["id"]]
        if kappa:
            ratio = leg["table"].get("kappa_ratio")
            row.append("" if ratio is None else f"{ratio:.2f}")
        row.append("" if cost is None else f"{cost:.3f}")
        t.add_row(*row)
    c.print(t)
    c.print(f"OMPL {result.ompl_seconds:.2f} s, domain fitting {result.fitting_seconds:.2f} s; "
            f"wrote {out}" + (f" and {plot}" if plot else ""))
