"""Options every command shares, defined once (as rasterio's ``rio/options.py``).

``--json`` (print the result as JSON on stdout), ``--tables`` (the catalog folder),
``--plot`` (a picture, its format checked from the suffix before anything is
computed or written), and ``--engine`` / ``--scheduler`` (where the tasks run).

``--engine auto`` (default, or ``$NAVTOOL_ENGINE``): a Dask LocalCluster of one
single-threaded worker process per core, started and closed by the command, when this
machine has more than one core; the in-process threads otherwise, or with
``--workers 1``. ``--engine threads`` forces the in-process engine, ``--engine dask`` the
LocalCluster. ``--scheduler ADDRESS`` (or ``$NAVTOOL_SCHEDULER``) runs the tasks on the
workers of an existing ``dask scheduler`` (docs/distributed.md). No result depends on
the choice.
"""

from __future__ import annotations

import re
from pathlib import Path

import click

from navtool.exec import ENGINES, SCHEDULER_ENV
from navtool.io.outputs import IMAGE_SUFFIXES

__all__ = ["json_option", "tables_option", "plot_option", "PLOT_SUFFIXES",
           "engine_options", "open_cli_engine"]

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


_ADDRESS = re.compile(r"^(?:(tcp|tls|ucx|inproc)://)?(\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9_.-]+)"
                      r":(\d{1,5})$")


def _scheduler(ctx, param, value):
    if value is None or value == "":
        return None
    m = _ADDRESS.match(value.strip())
    if not m or not 0 < int(m.group(3)) < 65536:
        raise click.BadParameter(f"expected a scheduler address like tcp://host:8786, got "
                                 f"{value!r}")
    return value.strip() if m.group(1) else f"tcp://{value.strip()}"


def engine_options(command):
    """Add ``--engine`` and ``--scheduler`` to a click command."""
    command = click.option(
        "--scheduler", type=str, default=None, envvar=SCHEDULER_ENV, callback=_scheduler,
        help="Run on the workers of this Dask scheduler (tcp://host:port; "
             f"also ${SCHEDULER_ENV}).")(command)
    command = click.option(
        "--engine", type=click.Choice(ENGINES), default="auto", envvar="NAVTOOL_ENGINE",
        show_default=True,
        help="threads: this process; dask: a local Dask cluster, one worker process per "
             "core; auto: dask when there is more than one core (also $NAVTOOL_ENGINE).",
    )(command)
    return command


def open_cli_engine(ctx: click.Context, engine: str, scheduler: str | None,
                    workers: int | None):
    """:func:`navtool.exec.open_engine`, with conflicting options as usage errors.

    The command line wins over the environment: ``--scheduler`` over
    ``NAVTOOL_ENGINE=threads``, ``--engine threads`` over ``$NAVTOOL_SCHEDULER``.
    """
    from navtool.exec import open_engine

    cmd = click.core.ParameterSource.COMMANDLINE
    engine_cmd = ctx.get_parameter_source("engine") == cmd
    scheduler_cmd = ctx.get_parameter_source("scheduler") == cmd
    if scheduler is not None and engine == "threads":
        if engine_cmd and not scheduler_cmd:
            scheduler = None
        elif scheduler_cmd and not engine_cmd:
            engine = "dask"
        else:
            raise click.BadParameter("--scheduler runs on Dask workers; it does not go "
                                     "with --engine threads", param_hint="--scheduler")
    if scheduler is not None and workers is not None:
        raise click.BadParameter("the scheduler's own workers run the tasks; --workers "
                                 "sizes the embedded engine only", param_hint="--workers")
    return open_engine(engine, scheduler, workers)
