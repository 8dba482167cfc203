"""``navtool certify PLAN``: closed-loop Monte Carlo under bounded inputs, exact bounds.

Exit codes: 0 — certified (PASS, or no ``--require`` given); 1 — error; 3 — FAIL (the
requirement is shown not met at the stated confidence); 4 — undecided (``--paths`` ran
out before the sequential rule could decide).
"""

from __future__ import annotations

import sys
from pathlib import Path

import click

from navtool.cli.common import (
    console,
    err_console,
    print_json,
    progress_bar,
    quiet,
    safe_text,
)
from navtool.io.limits import DT_RANGE

__all__ = ["certify", "EXIT_FAIL", "EXIT_UNDECIDED"]

EXIT_FAIL = 3
EXIT_UNDECIDED = 4


def _probability(ctx, param, value):
    if value is None:
        return None
    if not 0.0 < value < 1.0:  # NaN fails too
        raise click.BadParameter("expected a probability strictly between 0 and 1")
    return value


def _step(ctx, param, value):
    if value is None:
        return None
    lo, hi = DT_RANGE
    if not lo <= value <= hi:  # NaN and ±inf fail too
        raise click.BadParameter(f"expected a step from {lo:g} to {hi:g} seconds, got {value}")
    return value


@click.command()
@click.argument("plan", type=click.Path(dir_okay=False, path_type=Path))
@click.option("--paths", type=click.IntRange(min=1, max=10**9), default=4000,
              show_default=True,
              help="End-to-end paths (and the most per worst-start candidate).")
@click.option("--seed", type=click.IntRange(min=0, max=2**128 - 1), default=1,
              show_default=True,
              help="Root seed of every random stream.")
@click.option("-o", "--output", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="certificate.json to write (default: PLAN's name with .certificate.json).")
@click.option("--require", type=float, default=None, callback=_probability,
              help="Required mission success probability: PASS/FAIL on the lower bound.")
@click.option("--confidence", type=float, default=0.95, show_default=True,
              callback=_probability, help="Confidence of every interval and of the bound.")
@click.option("--workers", type=click.IntRange(min=1, max=256), default=None,
              help="Threads for the simulation (results do not depend on it).")
@click.option("--dt", type=float, default=None, callback=_step,
              help="Euler–Maruyama step [s] (default: from Σ, the domains and the rate).")
@click.option("--grid/--no-grid", default=True, show_default=True,
              help="Also solve the closed-loop PDE of every leg (the grid's number).")
@click.option("--grid-cells", type=click.IntRange(min=16, max=1024), default=128,
              show_default=True, help="Cells of the closed-loop grid along the leg axis.")
@click.option("--plot", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Draw sample paths over the plan and input histories to this image.")
@click.option("--json", "as_json", is_flag=True, help="Print the certificate as JSON.")
@click.option("--tables", "tables_dir", type=click.Path(file_okay=False, path_type=Path),
              default=None, help="Catalog folder (default: the shipped tables/).")
def certify(plan: Path, paths: int, seed: int, output: Path | None, require: float | None,
            confidence: float, workers: int | None, dt: float | None, grid: bool,
            grid_cells: int, plot: Path | None, as_json: bool, tables_dir: Path | None) -> None:
    """Certify PLAN (plan.json) by simulating the bounded-input closed loop."""
    from navtool.core.certification import certify as run_certify
    from navtool.core.closed_loop import closed_loop_table
    from navtool.core.simulate import default_dt, default_time_cap
    from navtool.io.certificate_file import certificate_json, write_certificate
    from navtool.io.limits import check_simulation_step
    from navtool.io.outputs import check_output
    from navtool.io.plan_file import load_placed_legs, plan_sha256

    out = output or Path(plan.name.removesuffix(".json").removesuffix(".plan")
                         + ".certificate.json")
    check_output(out, option="-o", inputs=[plan])
    if plot is not None:
        check_output(plot, option="--plot", inputs=[plan, out], image=True)
    plan_dict, model, rate, legs = load_placed_legs(plan, tables_dir)
    check_simulation_step(dt if dt is not None else default_dt(legs, rate),
                          [default_time_cap(leg) for leg in legs], file=str(plan))
    start = plan_dict["start"]
    closed = None
    if grid:
        def closed(placed):
            return closed_loop_table(placed, cells=grid_cells)

    show = not quiet() and not as_json
    with progress_bar("sampling paths", paths, enabled=show) as update:
        cert = run_certify(legs, start, control_rate=rate, paths=paths, seed=seed,
                           confidence=confidence, require=require, workers=workers,
                           closed_loop_grid=closed, dt=dt,
                           progress=lambda done, total: update(done, total))
    doc = certificate_json(cert, plan_file=plan, plan_sha256=plan_sha256(plan), plan=plan_dict)
    write_certificate(doc, out)
    if plot is not None:
        _plot(plan_dict, doc, legs, rate, seed, plot, dt)
    if as_json:
        print_json(doc)
    elif not quiet():
        _print(doc, out, plot)
    decision = doc["mission"]["decision"]
    if decision == "FAIL":
        sys.exit(EXIT_FAIL)
    if require is not None and decision not in ("PASS", "FAIL"):
        sys.exit(EXIT_UNDECIDED)


def _plot(plan_dict, doc, legs, rate, seed, path, dt) -> None:
    """Re-simulate a few recorded paths (same seed) and draw them."""
    import numpy as np

    from navtool.core.simulate import simulate
    from navtool.io.pictures import draw_certificate

    x0 = np.asarray(plan_dict["start"], dtype=float)
    res = simulate(legs, np.repeat(x0[None], 16, axis=0), control_rate=rate, seed=seed,
                   record=16, dt=dt)
    trajs = [tr.states for tr in res.trajectories]
    inputs = [(tr.t, tr.inputs) for tr in res.trajectories]
    free = None
    if len(plan_dict["start"]) >= 2:
        try:
            from navtool.io.mission import load_mission

            free = getattr(load_mission(plan_dict["mission"]["file"]).free_space(),
                           "geometry", None)
        except Exception:  # the mission file may have moved: draw without obstacles
            free = None
    draw_certificate(plan_dict, doc, path, free, trajs, inputs)


def _print(doc: dict, out: Path, plot: Path | None) -> None:
    from rich.table import Table as RichTable

    conf = doc["confidence"]
    t = RichTable(title=f"certificate ({doc['paths']} paths, seed {doc['seed']}, "
                        f"step {doc['step']:.2g} s, {conf:.0%} intervals)")
    for col in ("leg", "success (from arrivals)", "worst start ≥", "grid h (worst)",
                "E[cost]", "time q50 / q90 [s]", "max |u|", "saturated"):
        t.add_column(col, justify="right")
    for leg in doc["legs"]:
        s = leg["success"]
        g = leg.get("grid_closed_loop") or {}
        tt = leg["time_to_goal"]
        cost = leg["control_cost"]
        t.add_row(
            str(leg["index"]),
            f"{s['estimate']:.4f} [{s['lower']:.4f}, {s['upper']:.4f}]",
            f"{leg['worst_start_lower_bound']:.4f}",
            "" if g.get("success_worst_candidate") is None
            else f"{g['success_worst_candidate']:.4f}",
            "" if cost.get("mean") is None else f"{cost['mean']:.3g}",
            "" if tt.get("q50") is None else f"{tt['q50']:.3g} / {tt['q90']:.3g}",
            f"{leg['max_input']:.3g}", f"{leg['saturated_share']:.0%}",
        )
    c = console()
    c.print(t)
    m = doc["mission"]
    e = m["success_end_to_end"]
    c.print(f"mission: end-to-end success {e['estimate']:.4f} "
            f"[{e['lower']:.4f}, {e['upper']:.4f}]; rigorous lower bound "
            f"{m['lower_bound']:.4f} at confidence {m['lower_bound_confidence']:.3f}")
    if m.get("required") is not None:
        verdict = m.get("decision") or "UNDECIDED"
        style = {"PASS": "bold green", "FAIL": "bold red"}.get(verdict, "bold yellow")
        c.print(f"requirement P ≥ {m['required']}: [{style}]{verdict}[/] "
                f"({m['paths_used']} paths)")
    err_console().print(f"wrote {safe_text(out)}" + (f" and {safe_text(plot)}" if plot else ""))
