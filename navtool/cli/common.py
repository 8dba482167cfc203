"""Shared pieces of the command line: consoles, JSON output, progress bars."""

from __future__ import annotations

import json
import sys
from contextlib import contextmanager

import click

__all__ = ["console", "err_console", "print_json", "progress_bar", "quiet", "NARROW",
           "is_narrow", "new_table"]

#: Terminal width below which tables use their narrow layout (80-column terminals).
NARROW = 100


def console():
    """A rich console on stdout."""
    from rich.console import Console

    return Console()


def err_console():
    """A rich console on stderr (progress and notes, so stdout stays clean for --json)."""
    from rich.console import Console

    return Console(stderr=True)


def is_narrow(con) -> bool:
    """Whether ``con`` (a rich Console) is narrower than :data:`NARROW` columns."""
    return con.width < NARROW


def new_table(con, title: str | None = None, **kwargs):
    """A rich Table; on a narrow console with light borders and one-space padding."""
    from rich import box
    from rich.table import Table

    if is_narrow(con):
        kwargs.setdefault("box", box.SIMPLE_HEAD)
        kwargs.setdefault("padding", (0, 1))
        kwargs.setdefault("pad_edge", False)
        kwargs.setdefault("show_edge", False)
        kwargs.setdefault("collapse_padding", True)
    return Table(title=title, **kwargs)


def quiet() -> bool:
    """Whether -q was given."""
    ctx = click.get_current_context(silent=True)
    return bool(ctx and ctx.find_root().obj and ctx.find_root().obj.get("quiet"))


def print_json(data) -> None:
    """Print JSON to stdout."""
    sys.stdout.write(json.dumps(data, indent=1, allow_nan=False) + "\n")


@contextmanager
def progress_bar(description: str, total: float, enabled: bool = True):
    """A rich progress bar on stderr; yields ``update(done, total=None)``."""
    if not enabled:
        yield lambda done, total=None: None
        return
    from rich.progress import (
        BarColumn,
        Progress,
        TaskProgressColumn,
        TextColumn,
        TimeElapsedColumn,
    )

    with Progress(
        TextColumn("[bold]{task.description}"), BarColumn(), TaskProgressColumn(),
        TimeElapsedColumn(), console=err_console(), transient=True,
    ) as progress:
        task = progress.add_task(description, total=total)

        def update(done, total=None):
            if total is not None:
                progress.update(task, total=total)
            progress.update(task, completed=done)

        yield update
