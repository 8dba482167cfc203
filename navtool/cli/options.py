"""Options every command shares, defined once (as rasterio's ``rio/options.py``).

``--json`` (print the result as JSON on stdout), ``--tables`` (the catalog folder) and
``--plot`` (a picture, its format checked from the suffix before anything is
computed or written).
"""

from __future__ import annotations

from pathlib import Path

import click

from navtool.io.outputs import IMAGE_SUFFIXES

__all__ = ["json_option", "tables_option", "plot_option", "PLOT_SUFFIXES"]

#: Picture formats matplotlib's Agg backend writes (one list: navtool.io.outputs).
PLOT_SUFFIXES = IMAGE_SUFFIXES


def _plot_path(ctx, param, value: Path | None) -> Path | None:
    if value is None:
        return None
    if value.suffix.lower() not in PLOT_SUFFIXES:
        raise click.BadParameter(f"unknown picture format {value.suffix or '(none)'!r}; "
                                 "expected one of " + ", ".join(PLOT_SUFFIXES))
    return value


def json_option(help: str = "Print the result as JSON on stdout."):
    """``--json``: the result as JSON on stdout (passed as ``as_json``)."""
    return click.option("--json", "as_json", is_flag=True, help=help)


def tables_option(help: str = "Catalog folder (default: $NAVTOOL_TABLES or the shipped "
                              "tables/)."):
    """``--tables DIR``: the catalog folder (passed as ``tables_dir``)."""
    return click.option("--tables", "tables_dir",
                        type=click.Path(file_okay=False, path_type=Path), default=None,
                        help=help)


def plot_option(help: str):
    """``--plot FILE``: a picture, its format checked by suffix (passed as ``plot``)."""
    return click.option("--plot", type=click.Path(dir_okay=False, path_type=Path),
                        default=None, callback=_plot_path, help=help)
