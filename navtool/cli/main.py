"""The ``navtool`` command group: plan, certify, export-firmware, export-nav2, tables.

Heavy modules are imported inside the commands, so ``navtool --help`` is instant.
Every :class:`navtool.errors.NavtoolError` becomes a one-line message and exit code 1;
bad arguments exit 2 (click's usage errors). SIGINT and SIGTERM raise
:class:`navtool.errors.Interrupted` while a command runs (:mod:`navtool.cli.signals`):
cleanups run, one line ``navtool: interrupted (SIGTERM)`` goes to stderr and the exit
code is 130 (SIGINT) or 143 (SIGTERM) — never click's "Aborted!" and exit 1.
"""

from __future__ import annotations

import logging
import sys
import warnings
from collections.abc import Iterator
from contextlib import contextmanager

import click

from navtool import __version__
from navtool.cli.common import plain_text
from navtool.cli.signals import raise_on_signals
from navtool.errors import Interrupted, NavtoolError

__all__ = ["cli"]


@contextmanager
def _numeric_warnings_logged() -> Iterator[None]:
    """Numerical RuntimeWarnings (numpy's overflow, divide, invalid) become debug logs.

    They are diagnostics for developers, shown with ``-vv``; a successful run prints
    only its results. (The test suite runs the commands with RuntimeWarnings as errors,
    so their sources are fixed, not hidden.)
    """
    log = logging.getLogger("navtool.numerics")
    with warnings.catch_warnings():
        shown = warnings.showwarning

        def show(message, category, filename, lineno, file=None, line=None):
            if issubclass(category, RuntimeWarning):
                log.debug("%s:%s: %s: %s", filename, lineno, category.__name__, message)
            else:
                shown(message, category, filename, lineno, file, line)

        warnings.showwarning = show
        yield


class _Group(click.Group):
    """A group that turns navtool's errors and signals into clean one-line failures."""

    def invoke(self, ctx: click.Context):
        with raise_on_signals(), _numeric_warnings_logged():
            try:
                return super().invoke(ctx)
            except NavtoolError as exc:
                raise click.ClickException(plain_text(exc)) from None
            except Interrupted as exc:
                click.echo(f"navtool: {plain_text(exc.message())}", err=True)
                raise click.exceptions.Exit(exc.exit_code) from None


class _LazyGroup(_Group):
    """Subcommands are imported only when used (or listed by --help)."""

    _commands = {
        "plan": ("navtool.cli.plan", "plan"),
        "certify": ("navtool.cli.certify", "certify"),
        "export-firmware": ("navtool.cli.export_firmware", "export_firmware"),
        "export-nav2": ("navtool.cli.export_nav2", "export_nav2"),
        "tables": ("navtool.cli.tables", "tables"),
    }
    _help = {
        "plan": "Plan a mission: OMPL waypoints, maximal domains, tables → plan.json.",
        "certify": "Certify a plan by closed-loop Monte Carlo with exact bounds.",
        "export-firmware": "Write the controller of a plan as C99 for a small processor.",
        "export-nav2": "Write a plan's waypoints, path and keepout mask for Nav2 (ROS 2).",
        "tables": "Build, list, show and evaluate success-function tables.",
    }

    def list_commands(self, ctx):
        return list(self._commands)

    def get_command(self, ctx, name):
        if name not in self._commands:
            return None
        import importlib

        module, attr = self._commands[name]
        return getattr(importlib.import_module(module), attr)

    def format_commands(self, ctx, formatter):
        rows = [(name, self._help[name]) for name in self._commands]
        with formatter.section("Commands"):
            formatter.write_dl(rows)


@click.group(cls=_LazyGroup, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="navtool")
@click.option("-v", "--verbose", count=True, help="More log output (repeatable).")
@click.option("-q", "--quiet", is_flag=True, help="Only errors and results.")
@click.pass_context
def cli(ctx: click.Context, verbose: int, quiet: bool) -> None:
    """Plan and certify missions for robots whose motion is random."""
    level = logging.ERROR if quiet else (logging.WARNING, logging.INFO, logging.DEBUG)[
        min(verbose, 2)
    ]
    logging.basicConfig(level=level, format="%(levelname)s %(name)s: %(message)s",
                        stream=sys.stderr)
    ctx.ensure_object(dict)
    ctx.obj["quiet"] = quiet
    ctx.obj["verbose"] = verbose


if __name__ == "__main__":  # pragma: no cover
    cli()
