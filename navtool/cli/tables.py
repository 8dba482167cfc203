"""``navtool tables``: build, list, show and evaluate success-function tables."""

from __future__ import annotations

import csv
import fnmatch
import io
import math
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
from navtool.errors import InputError

_SHOWN_CHARS = 300  # longest metadata value `tables show` prints

__all__ = ["tables"]

_tables_option = tables_option()


@click.group()
def tables() -> None:
    """Build, list, show and evaluate success-function tables."""


def _resolve_table(ref: str, tables_dir: Path | None):
    """A table from a catalog id or a path to a .npz file."""
    from navtool.io.catalog_file import Catalog
    from navtool.io.table_file import load_table

    if ref.endswith(".npz") or Path(ref).is_file():
        return load_table(ref)
    return Catalog.open(tables_dir).load(ref)


@tables.command("build")
@click.option("--spec", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Solve one user-defined canonical leg (navtool.tablespec/1 TOML).")
@click.option("-o", "--output", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Output .npz for --spec.")
@click.option("--only", default=None, help="Rebuild only catalog ids matching this glob.")
@_tables_option
@json_option("Print what was built as JSON.")
def build(spec: Path | None, output: Path | None, only: str | None, tables_dir: Path | None,
          as_json: bool) -> None:
    """Regenerate the shipped catalog deterministically, or solve one --spec leg."""
    from navtool.core.catalog import build_table, default_catalog
    from navtool.io.table_file import save_table

    if spec is not None:
        if output is None:
            raise click.UsageError("--spec needs -o/--output FILE.npz")
        from navtool.io.outputs import check_output
        from navtool.io.tablespec import load_tablespec

        check_output(output, option="-o", inputs=[spec])
        ts = load_tablespec(spec)
        if not quiet() and not as_json:
            err_console().print(f"solving {safe_text(ts.id)} ({ts.leg.model}, {ts.cells} "
                                "cells) …")
        table = build_table(ts)
        digest = save_table(table, output)
        row = _row(ts.id, table, digest, output)
        if as_json:
            print_json(row)
        elif not quiet():
            console().print(f"wrote {safe_text(output)} (sha256 {digest[:12]}…, residual "
                            f"{table.meta.get('residual', float('nan')):.1e})")
        return
    if output is not None:
        raise click.UsageError("-o/--output goes with --spec; the catalog is written to --tables")
    from navtool.io.catalog_file import Catalog, CatalogEntry, default_tables_dir

    directory = tables_dir or default_tables_dir()
    specs = default_catalog()
    try:
        existing = {e.id: e for e in Catalog.open(directory).entries}
    except InputError:
        existing = {}
    todo = [s for s in specs if only is None or fnmatch.fnmatch(s.id, only)]
    if not todo:
        raise click.BadParameter(f"no catalog id matches {only!r}", param_hint="--only")
    entries = dict(existing)
    rows = []
    with progress_bar("building tables", len(todo), enabled=not quiet() and not as_json) as upd:
        for i, ts in enumerate(todo):
            table = build_table(ts)
            fname = f"{ts.id}.npz"
            digest = save_table(table, directory / fname)
            err = table.meta.get("error_estimate")
            entries[ts.id] = CatalogEntry(ts.id, fname, digest, ts.leg, ts.cells,
                                          ts.heading_cells,
                                          None if err is None or not math.isfinite(err)
                                          else float(err))
            rows.append(_row(ts.id, table, digest, directory / fname))
            upd(i + 1)
    order = [s.id for s in specs] + sorted(set(entries) - {s.id for s in specs})
    Catalog(directory, [entries[k] for k in order if k in entries]).write()
    if as_json:
        print_json(rows)
    elif not quiet():
        _print_rows(rows, f"built {len(rows)} table(s) in {directory}")


def _row(ident, table, digest, path) -> dict:
    leg = table.leg
    meta = table.meta
    return {
        "id": ident, "model": leg.model, "dim": leg.dim, "semi_axes": list(leg.semi_axes),
        "exponent": leg.exponent, "goal_center": list(leg.goal_center),
        "goal_radius": leg.goal_radius, "kappa": leg.kappa, "grid": list(table.grid.count),
        "residual": meta.get("residual"), "error_estimate": meta.get("error_estimate"),
        "seconds": meta.get("seconds"), "sha256": digest,
        "bytes": Path(path).stat().st_size if Path(path).exists() else None,
    }


def _print_rows(rows, title) -> None:
    """Print tables as rows; ids are never cut.

    Narrow terminals drop the model (the id's prefix says it) and the seconds column
    when no row has a time.
    """
    from navtool.cli.common import is_narrow, new_table

    c = console()
    narrow = is_narrow(c)
    timed = any(r.get("seconds") is not None for r in rows)
    cols = [col for col in ("id", "model", "shape", "κ", "grid", "error", "seconds", "size")
            if not (narrow and (col == "model" or (col == "seconds" and not timed)))]
    t = new_table(c, title)
    for col in cols:
        t.add_column(col, justify="right" if col not in ("id", "model") else "left",
                     no_wrap=col == "id")
    for r in rows:
        shape = "×".join(f"{a:g}" for a in r["semi_axes"]) + f" p={r['exponent']:g}"
        err = r.get("error_estimate")
        size = "" if r.get("bytes") is None else f"{r['bytes'] / 1e6:.2f} MB"
        values = {
            "id": safe_text(r["id"]), "model": safe_text(r["model"]), "shape": shape,
            "κ": "" if r.get("kappa") is None else f"{r['kappa']:g}",
            "grid": "×".join(map(str, r["grid"])), "error": "" if err is None
            else f"{err:.1e}",
            "seconds": "" if r.get("seconds") is None else f"{r['seconds']:.2f}",
            "size": size.replace(" MB", "M") if narrow else size,
        }
        t.add_row(*(values[col] for col in cols))
    c.print(t)


@tables.command("list")
@_tables_option
@json_option("Print the catalog as JSON.")
def list_tables(tables_dir: Path | None, as_json: bool) -> None:
    """List the tables of the catalog."""
    from navtool.io.catalog_file import Catalog

    cat = Catalog.open(tables_dir)
    rows = []
    for e in cat.entries:
        path = cat.directory / e.file
        rows.append({
            "id": e.id, "model": e.leg.model, "dim": e.leg.dim,
            "semi_axes": list(e.leg.semi_axes), "exponent": e.leg.exponent,
            "goal_center": list(e.leg.goal_center), "goal_radius": e.leg.goal_radius,
            "kappa": e.leg.kappa,
            "grid": [e.cells] + ([e.heading_cells] if e.heading_cells else []),
            "error_estimate": e.error_estimate, "sha256": e.sha256, "seconds": None,
            "bytes": path.stat().st_size if path.exists() else None,
        })
    if as_json:
        print_json(rows)
    else:
        total = sum(r["bytes"] or 0 for r in rows)
        _print_rows(rows, f"{len(rows)} tables in {safe_text(cat.directory)} "
                          f"({total / 1e6:.1f} MB)")


@tables.command("show")
@click.argument("table")
@_tables_option
@json_option("Print the metadata as JSON.")
@plot_option("Draw g and the control field to this image file.")
def show(table: str, tables_dir: Path | None, as_json: bool, plot: Path | None) -> None:
    """Show a table's metadata (TABLE: a catalog id or a .npz path)."""
    if plot is not None:
        from navtool.io.outputs import check_output

        check_output(plot, option="--plot", inputs=[table] if Path(table).exists() else [],
                     image=True)
    tab = _resolve_table(table, tables_dir)
    meta = dict(tab.meta)
    if as_json:
        print_json(meta)
    else:
        from navtool.cli.common import new_table
        from navtool.io.reading import quoted

        c = console()
        t = new_table(c, f"table {safe_text(tab.id)}", show_header=False)
        t.add_column("key", no_wrap=True, style="bold")
        t.add_column("value", overflow="fold")
        for k in sorted(meta):
            value = meta[k]
            text = value if isinstance(value, str) else json_text(value)
            if len(text) > _SHOWN_CHARS:
                text = quoted(text, _SHOWN_CHARS)
            t.add_row(safe_text(k), safe_text(text))
        c.print(t)
    if plot is not None:
        from navtool.io.pictures import draw_table

        draw_table(tab, plot)
        if not quiet() and not as_json:
            console().print(f"wrote {safe_text(plot)}")


def json_text(value) -> str:
    """A metadata value as compact JSON text."""
    import json

    return json.dumps(value, ensure_ascii=False, separators=(", ", ": "))


@tables.command("eval")
@click.argument("table")
@click.option("--points", type=click.Path(dir_okay=False, path_type=Path), required=True,
              help="CSV of canonical points with a header x[,y[,z]] or x,y,theta.")
@click.option("-o", "--output", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Write the CSV here (default: stdout).")
@_tables_option
@json_option("Print JSON instead of CSV.")
def evaluate(table: str, points: Path, output: Path | None, tables_dir: Path | None,
             as_json: bool) -> None:
    """Evaluate g and ∇log g of a table at canonical points."""
    import numpy as np

    from navtool.io.atomic import atomic_write_text

    if output is not None:
        from navtool.io.outputs import check_output

        check_output(output, option="-o",
                     inputs=[points] + ([Path(table)] if Path(table).exists() else []))
    tab = _resolve_table(table, tables_dir)
    cols = ["x", "y", "z"][: tab.leg.dim] if tab.leg.model != "dubins" else ["x", "y", "theta"]
    pts = _read_points(points, cols)
    g = tab.evaluate(pts)[0]
    grad = tab.grad_log_g(pts)
    names = cols + ["g"] + [f"dlogg_d{c}" for c in cols]
    data = np.column_stack([pts, g, grad])
    if as_json:
        print_json([dict(zip(names, map(float, row), strict=True)) for row in data])
        return
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(names)
    for row in data:
        w.writerow([repr(float(v)) for v in row])
    if output is None:
        click.echo(buf.getvalue(), nl=False)
    else:
        atomic_write_text(output, buf.getvalue())


def _read_points(path: Path, cols: list[str]):
    import numpy as np

    from navtool.io.reading import quoted, read_capped

    file = str(path)
    try:
        text = read_capped(path, "points").decode("utf-8")
    except UnicodeDecodeError as exc:
        raise InputError(f"not UTF-8 text (byte {exc.start})", file=file) from None
    try:
        rows = list(csv.reader(io.StringIO(text)))
    except csv.Error as exc:
        raise InputError(f"not a CSV file ({quoted(str(exc), 60)})", file=file) from None
    if not rows:
        raise InputError(f"empty; expected a header row {','.join(cols)}", file=file)
    header = [h.strip() for h in rows[0]]
    if header != cols:
        raise InputError(f"expected the header {','.join(cols)}, got "
                         f"{quoted(','.join(header), 60)}", file=file, field="header")
    out = []
    for i, row in enumerate(rows[1:], start=2):
        if not row or all(not c.strip() for c in row):
            continue
        if len(row) != len(cols):
            raise InputError(f"expected {len(cols)} values", file=file, field=f"line {i}")
        try:
            vals = [float(c) for c in row]
        except ValueError:
            raise InputError("expected numbers", file=file, field=f"line {i}") from None
        if not all(math.isfinite(v) for v in vals):
            raise InputError("expected finite numbers", file=file, field=f"line {i}")
        out.append(vals)
    if not out:
        raise InputError("no points", file=file)
    return np.asarray(out, dtype=float)
