"""``navtool certify PLAN``: closed-loop Monte Carlo under bounded inputs, anytime-valid bounds.

Exit codes: 0 — done (PASS, or no ``--require`` given); 1 — error; 3 — FAIL (the
end-to-end success from the start is shown below the requirement at the stated
confidence); 4 — undecided (``--paths`` ran out before either was shown); 130/143 —
interrupted by SIGINT/SIGTERM (the finished blocks are kept in a checkpoint that
``--resume`` continues).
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
from navtool.cli.options import json_option, plot_option, tables_option
from navtool.io.limits import DT_RANGE

__all__ = ["certify", "EXIT_FAIL", "EXIT_UNDECIDED"]

EXIT_FAIL = 3
EXIT_UNDECIDED = 4

#: Options a resumed run takes from the certificate it continues.
_RESUMED = ("seed", "confidence", "require", "dt", "composable")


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
              help="Budget of end-to-end paths (rounded up to blocks of 256).")
@click.option("--seed", type=click.IntRange(min=0, max=2**63 - 1), default=1,
              show_default=True, help="Root seed of every random stream.")
@click.option("-o", "--output", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="certificate.json to write (default: PLAN's name with .certificate.json).")
@click.option("--require", type=float, default=None, callback=_probability,
              help="Required mission success: PASS/FAIL from the end-to-end stream.")
@click.option("--confidence", type=float, default=0.95, show_default=True,
              callback=_probability, help="Confidence of every bound and of the verdict.")
@click.option("--workers", type=click.IntRange(min=1, max=1024), default=None,
              help="Threads for the simulation (results do not depend on it).")
@click.option("--dt", type=float, default=None, callback=_step,
              help="Euler–Maruyama step [s] (default: from Σ, the domains and the rate).")
@click.option("--grid/--no-grid", default=True, show_default=True,
              help="Also solve the closed-loop PDE of every leg (the grid's number).")
@click.option("--grid-cells", type=click.IntRange(min=16, max=1024), default=128,
              show_default=True, help="Cells of the closed-loop grid along the leg axis.")
@click.option("--composable/--no-composable", default=True, show_default=True,
              help="Also bound every leg from sampled starts on the previous goal set.")
@click.option("--resume", "resume", type=click.Path(dir_okay=False, path_type=Path),
              default=None, help="Continue the run of this certificate or checkpoint.")
@click.option("--timings", is_flag=True, help="Record wall-clock seconds in the certificate.")
@plot_option("Draw sample paths over the plan and input histories to this image.")
@json_option("Print the certificate as JSON.")
@tables_option()
@click.pass_context
def certify(ctx: click.Context, plan: Path, paths: int, seed: int, output: Path | None,
            require: float | None, confidence: float, workers: int | None, dt: float | None,
            grid: bool, grid_cells: int, composable: bool, resume: Path | None,
            timings: bool, plot: Path | None, as_json: bool, tables_dir: Path | None) -> None:
    """Certify PLAN (plan.json) by simulating the bounded-input closed loop."""
    import navtool
    from navtool.api import resume_settings
    from navtool.io.certificate_file import checkpoint_path
    from navtool.io.outputs import check_output

    the_plan = navtool.Plan.from_file(plan)
    if resume is not None:
        stored = resume_settings(resume, the_plan, tables_dir)
        for name in _RESUMED:
            given = ctx.get_parameter_source(name) != click.core.ParameterSource.DEFAULT
            if given and ctx.params[name] != stored[name]:
                raise click.BadParameter(
                    f"the run to resume used {stored[name]!r}; a resumed run keeps its "
                    "options", param_hint=f"--{name}")
        seed = stored["seed"]
        if ctx.get_parameter_source("paths") == click.core.ParameterSource.DEFAULT:
            paths = stored["paths"]
        if output is None:
            output = Path(stored["output"] or resume)
    out = output or Path(plan.name.removesuffix(".json").removesuffix(".plan")
                         + ".certificate.json")
    check_output(out, option="-o", inputs=[plan])
    if plot is not None:
        check_output(plot, option="--plot", inputs=[plan], others=[out], image=True)
    show = not quiet() and not as_json
    cp = checkpoint_path(out)
    try:
        with progress_bar("sampling paths", paths, enabled=show) as update:
            cert = navtool.certify(the_plan, paths=paths, seed=seed, confidence=confidence,
                                   require=require, workers=workers, dt=dt, grid=grid,
                                   grid_cells=grid_cells, composable=composable,
                                   resume=resume, checkpoint=cp, output=out,
                                   timings=timings, tables=tables_dir,
                                   progress=lambda done, total: update(done, total))
    except BaseException as exc:  # noqa: B036 — say where the finished blocks are
        if getattr(exc, "checkpoint", None) is None:
            raise
        note = (f"{exc.partial_paths} end-to-end paths kept in {exc.checkpoint}; continue "
                f"with `navtool certify {plan} --resume {exc.checkpoint}`")
        if hasattr(exc, "exit_code"):
            exc.note = note
            raise
        click.echo(f"navtool: interrupted; {note}", err=True)
        sys.exit(130)
    cert.save(out)
    if resume is not None and resume != out and resume == cp:
        resume.unlink(missing_ok=True)  # the checkpoint is now the certificate
    if plot is not None:
        cert.draw(plot, the_plan, tables=tables_dir)
    doc = cert.data
    if as_json:
        print_json(doc)
    elif not quiet():
        _print(doc, out, plot)
    decision = doc["mission"]["decision"]
    if decision == "FAIL":
        sys.exit(EXIT_FAIL)
    if (require if resume is None else stored["require"]) is not None and \
            decision != "PASS":
        sys.exit(EXIT_UNDECIDED)


def _fmt(x, spec=".4f") -> str:
    return "" if x is None else format(x, spec)


def _print(doc: dict, out: Path, plot: Path | None) -> None:
    from navtool.cli.common import is_narrow, new_table

    conf = doc["confidence"]
    c = console()
    narrow = is_narrow(c)
    t = new_table(c, f"certificate ({doc['paths']} paths, seed {doc['seed']}, "
                     f"step {doc['step']:.2g} s, confidence {conf:g})")
    # narrow terminals: shorter headers, the median time only, no wrapping
    cols = (("leg", "success", "exit/to", "comp≥", "grid h", "E\\[cost]", "t50 s",
             "|u|max", "sat") if narrow else
            ("leg", "success (from arrivals)", "exits / timeouts", "composable ≥",
             "grid h (min)", "E\\[cost]", "time q50 / q90 \\[s]", "max |u|", "saturated"))
    spec = ".3f" if narrow else ".4f"
    for col in cols:
        t.add_column(col, justify="right", no_wrap=narrow)
    for leg in doc["legs"]:
        s = leg["success_from_arrivals"]
        g = leg.get("grid_closed_loop") or {}
        tt = leg["time_to_goal"]
        cost = leg["control_cost"]
        f = leg["failures"]
        t.add_row(
            str(leg["index"]),
            f"{_fmt(s['estimate'], spec)} [{_fmt(s['lower'], spec)},"
            f"{'' if narrow else ' '}{_fmt(s['upper'], spec)}]",
            f"{f['exits']}/{f['timeouts']}" if narrow else f"{f['exits']} / {f['timeouts']}",
            _fmt((leg.get("composable") or {}).get("lower_bound"), spec),
            _fmt(g.get("success_min_dense"), spec),
            "" if cost.get("mean") is None else f"{cost['mean']:.3g}",
            "" if tt.get("q50") is None else
            f"{tt['q50']:.3g}" if narrow else f"{tt['q50']:.3g} / {tt['q90']:.3g}",
            f"{leg['max_input']:.3g}", f"{leg['saturated_share']:.0%}",
        )
    c.print(t)
    m = doc["mission"]
    e = m["success"]
    c.print(f"mission: end-to-end success {_fmt(e['estimate'])} "
            f"[{_fmt(m['lower_bound'])}, {_fmt(m['upper_bound'])}] — "
            f"success ≥ {_fmt(m['lower_bound'])} at confidence {conf:g} from this start "
            "(anytime-valid)", markup=False)
    comp = doc.get("composable")
    if comp:
        c.print(f"composable bound (any hand-over, over {comp['candidates']} sampled "
                f"starts): ≥ {comp['lower_bound']:.4f}", markup=False)
    if m.get("required") is not None:
        verdict = m.get("decision") or "UNDECIDED"
        style = {"PASS": "bold green", "FAIL": "bold red"}.get(verdict, "bold yellow")
        c.print(f"requirement P ≥ {m['required']}: [{style}]{verdict}[/] "
                f"({m['paths']} paths)")
    err_console().print(f"wrote {safe_text(out)}" + (f" and {safe_text(plot)}" if plot else ""),
                        highlight=False)
