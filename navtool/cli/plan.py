"""``navtool plan MISSION``: waypoints, maximal domains, tables and laws → plan.json.

With ``--require P`` the plan is designed to be certified (docs/law.md): plan, certify,
raise the margins of the legs that lose paths, repeat; plan.json and certificate.json
are written and the exit code is certify's: 0 PASS, 1 error, 3 FAIL, 4 undecided.
"""

from __future__ import annotations

import sys
from pathlib import Path

import click

from navtool.cli.common import (
    console,
    err_console,
    plain_text,
    print_json,
    progress_bar,
    quiet,
    safe_text,
    stages,
)
from navtool.cli.options import json_option, plot_option, tables_option
from navtool.io import limits as _limits

__all__ = ["plan"]


def _not_nan(value: float) -> float:
    if value != value:  # NaN passes click's range check
        raise click.BadParameter("expected a number >= 1, got nan")
    return value


def _probability(ctx, param, value):
    if value is None:
        return None
    if not 0.0 < value < 1.0:
        raise click.BadParameter("expected a probability strictly between 0 and 1")
    return value


@click.command()
@click.argument("mission", type=click.Path(dir_okay=False, path_type=Path))
@click.option("-o", "--output", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Where to write plan.json (default: MISSION's name with .plan.json, "
                   "in the current folder).")
@plot_option("Draw obstacles, path, waypoints, goal sets and domains to this image.")
@json_option("Print the plan as JSON on stdout.")
@tables_option()
@click.option("--require", type=float, default=None, callback=_probability,
              help="Design the plan for this end-to-end success and certify it.")
@click.option("--confidence", type=float, default=0.95, show_default=True,
              callback=_probability, help="With --require: confidence of the verdict.")
@click.option("--paths", type=click.IntRange(min=1, max=10**9), default=4096,
              show_default=True, help="With --require: path budget of each round.")
@click.option("--seed", type=click.IntRange(min=0, max=2**63 - 1), default=1,
              show_default=True, help="With --require: root seed (round r: seed + r - 1).")
@click.option("--rounds", type=click.IntRange(min=1, max=16), default=4, show_default=True,
              help="With --require: most plan → certify → repair rounds.")
@click.option("--workers", type=click.IntRange(min=1, max=1024), default=None,
              help="With --require: simulation threads (results do not depend on it).")
@click.option("--certificate", "cert_path", type=click.Path(dir_okay=False, path_type=Path),
              default=None, help="With --require: certificate.json to write (default: the "
                                 "plan's name with .certificate.json).")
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
         tables_dir: Path | None, require: float | None, confidence: float, paths: int,
         seed: int, rounds: int, workers: int | None, cert_path: Path | None,
         max_obstacles: int, max_map_cells: int, max_extent_ratio: float,
         max_memory: int) -> None:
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
    if require is not None:
        cert_out = cert_path or out.with_name(out.name.removesuffix(".json")
                                              .removesuffix(".plan") + ".certificate.json")
        check_output(cert_out, option="--certificate", inputs=[mission], others=[out, plot])
    limits = _limits.Limits(max_obstacles=max_obstacles, max_map_cells=max_map_cells,
                            max_extent_ratio=max_extent_ratio, max_memory_bytes=max_memory)
    show = not quiet() and not as_json
    m = navtool.load_mission(mission, limits=limits)
    if require is None:
        with stages("planning", enabled=show) as say:
            result = navtool.plan(m, tables=tables_dir, progress=say)
            say(f"writing {out}")
    else:
        con = err_console()

        def say(msg: str) -> None:
            if not quiet():
                con.print(safe_text(msg), highlight=False)

        with progress_bar("sampling paths", paths, enabled=show) as update:
            result = navtool.plan(m, tables=tables_dir, require=require,
                                  confidence=confidence, paths=paths, seed=seed,
                                  rounds=rounds, workers=workers, output=out, progress=say,
                                  sample_progress=lambda done, total: update(done, total))
    result.save(out)
    cert_out = None
    if require is not None:
        cert_out = cert_path or out.with_name(out.name.removesuffix(".json")
                                              .removesuffix(".plan") + ".certificate.json")
        result.certificate.save(cert_out)
    if plot is not None:
        result.draw(plot)
    if as_json:
        print_json(result.data if require is None else
                   {"plan": result.data, "certificate": result.certificate.data})
    elif not quiet():
        _print_legs(result, out, plot)
        if require is not None:
            _print_verdict(result, cert_out)
    if require is not None:
        req = result.requirement
        if req["decision"] != "PASS":
            click.echo(f"navtool: {plain_text(req['infeasible'])}", err=True)
            sys.exit(3 if req["decision"] == "FAIL" else 4)


def _print_verdict(result, cert_out: Path) -> None:
    req = result.requirement
    m = result.certificate.data["mission"]
    style = {"PASS": "bold green", "FAIL": "bold red"}.get(req["decision"], "bold yellow")
    c = console()
    c.print(f"requirement P ≥ {req['required']:g}: [{style}]{req['decision']}[/] after "
            f"{len(req['rounds'])} round(s); success ≥ {m['lower_bound']:.4f} at "
            f"confidence {req['confidence']:g} overall ({m['paths']} paths in the last "
            f"round)")
    err_console().print(f"wrote {safe_text(cert_out)}", highlight=False)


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
