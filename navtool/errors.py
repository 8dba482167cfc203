"""Errors raised by navtool: one root, subclasses that also inherit a builtin.

The command-line layer turns every :class:`NavtoolError` into a one-line message and
exit code 1. Messages name the file, the field (a dotted key path) and what was
expected, so the user can fix the input without reading code.
"""

from __future__ import annotations

import signal

__all__ = [
    "NavtoolError",
    "InputError",
    "FormatError",
    "GeometryError",
    "PlanningError",
    "SolverError",
    "TableError",
    "LimitError",
    "Interrupted",
]


class NavtoolError(Exception):
    """Root of every error navtool raises on purpose."""


class InputError(NavtoolError, ValueError):
    """A user file or value is invalid.

    Parameters
    ----------
    message
        What was expected.
    file
        The file that holds the bad value, if any.
    field
        Dotted key path of the bad value inside the file (``"vehicle.sigma"``).
    """

    def __init__(self, message: str, file: str | None = None, field: str | None = None):
        self.file = file
        self.field = field
        self.detail = message
        parts = []
        if file:
            parts.append(str(file))
        if field:
            parts.append(field)
        prefix = ": ".join(parts)
        super().__init__(f"{prefix}: {message}" if prefix else message)


class FormatError(InputError):
    """A file is malformed, truncated, of another format or of an unknown version."""


class GeometryError(NavtoolError, ValueError):
    """A geometric requirement cannot be met (e.g. no domain fits a narrow passage)."""


class PlanningError(NavtoolError, RuntimeError):
    """The motion planner found no path within its budget."""


class SolverError(NavtoolError, RuntimeError):
    """A numerical solve failed to converge to the requested tolerance."""


class TableError(InputError):
    """A success-function table is missing, corrupted or does not match its metadata."""


class LimitError(InputError):
    """An input exceeds a documented budget (see :mod:`navtool.io.limits`).

    Too many obstacles, map cells, digits, nesting levels or bytes, or a workspace too
    large for its clearance; the message names the limit and the flag that raises it.
    """


class Interrupted(BaseException):
    """The process received SIGINT or SIGTERM (raised by the command line's handlers).

    A ``BaseException``, like ``KeyboardInterrupt``: ``except Exception`` does not stop
    it, while every ``finally`` and ``except BaseException`` cleanup runs (temporary
    files are removed, see :mod:`navtool.io.atomic`). A command may catch it to save
    its state, set :attr:`note` (e.g. ``"checkpoint written to run.ckpt"``) and re-raise;
    the command group then prints ``navtool: interrupted (SIGTERM); <note>`` on stderr
    and exits with :attr:`exit_code`.

    Parameters
    ----------
    signal_number
        The signal received (``signal.SIGINT`` or ``signal.SIGTERM``).
    note
        Optional text appended to the one-line message.

    Attributes
    ----------
    exit_code
        128 + the signal number, the shell's convention: 130 for SIGINT, 143 for SIGTERM.
    """

    def __init__(self, signal_number: int, note: str | None = None):
        self.signal_number = int(signal_number)
        self.exit_code = 128 + self.signal_number
        self.note = note
        super().__init__(f"interrupted ({self.signal_name})")

    @property
    def signal_name(self) -> str:
        """``"SIGINT"``, ``"SIGTERM"``, … (``"signal N"`` for an unknown number)."""
        try:
            return signal.Signals(self.signal_number).name
        except ValueError:
            return f"signal {self.signal_number}"

    def message(self) -> str:
        """The one line the command group prints (without the ``navtool:`` prefix)."""
        text = f"interrupted ({self.signal_name})"
        return f"{text}; {self.note}" if self.note else text
