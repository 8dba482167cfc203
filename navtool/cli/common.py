"""Shared pieces of the command line: consoles, JSON output, progress bars, safe text."""

from __future__ import annotations

import json
import sys
import unicodedata
from contextlib import contextmanager

import click

__all__ = [
    "stages","console", "err_console", "print_json", "progress_bar", "quiet", "NARROW",
           "is_narrow", "new_table", "plain_text", "safe_text"]

#: Terminal width below which tables use their narrow layout (80-column terminals).
NARROW = 100


def plain_text(value: object) -> str:
    r"""``str(value)`` with every control character made visible, for the terminal.

    Control characters (Unicode category Cc: NUL, ESC, BEL, CR, LF, TAB, DEL, the C1
    range …), the line and paragraph separators U+2028/U+2029 and the bidirectional
    overrides and isolates (U+202A–U+202E, U+2066–U+2069, which reorder what the
    terminal shows) become ``\xNN`` / ``\uNNNN`` escapes, so text read from a file can
    neither move the cursor, change colours, ring the bell nor split a one-line message.
    """
    text = str(value)
    if text.isprintable():
        return text
    out = []
    for ch in text:
        code = ord(ch)
        if unicodedata.category(ch) in ("Cc", "Zl", "Zp") or 0x202A <= code <= 0x202E \
                or 0x2066 <= code <= 0x2069:
            out.append(f"\\x{code:02x}" if code < 0x100 else f"\\u{code:04x}")
        else:
            out.append(ch)
    return "".join(out)


def safe_text(value: object) -> str:
    """Text from a file (names, ids, paths, metadata) made safe for a rich console.

    :func:`plain_text`, then rich markup escaped (``[/]`` prints as itself instead of
    being read as a closing tag). Every string that does not come from navtool itself
    goes through this helper before it reaches ``Console.print`` or a rich table.
    """
    from rich.markup import escape

    return escape(plain_text(value))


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
def stages(title: str, enabled: bool = True):
    """Stage messages on stderr; yields ``say(message)``.

    On a terminal a rich spinner shows the current stage; otherwise (a pipe, a log
    file, CI) every stage is one line ``[   1.2 s] message`` as it starts, so a run
    stopped by a timeout still says where it was.
    """
    import time

    if not enabled:
        yield lambda _msg: None
        return
    con = err_console()
    t0 = time.perf_counter()
    if con.is_terminal:
        with con.status(f"{title} …") as status:
            yield lambda msg: status.update(safe_text(msg) + " …")
        return

    def say(msg: str) -> None:
        con.print(f"[{time.perf_counter() - t0:7.1f} s] {plain_text(msg)}", markup=False,
                  highlight=False, soft_wrap=True)

    yield say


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
