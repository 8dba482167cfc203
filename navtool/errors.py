"""Errors raised by navtool: one root, subclasses that also inherit a builtin.

The command-line layer turns every :class:`NavtoolError` into a one-line message and
exit code 1. Messages name the file, the field (a dotted key path) and what was
expected, so the user can fix the input without reading code.
"""

from __future__ import annotations

__all__ = [
    "NavtoolError",
    "InputError",
    "FormatError",
    "GeometryError",
    "PlanningError",
    "SolverError",
    "TableError",
    "EngineError",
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


class EngineError(NavtoolError, RuntimeError):
    """The execution engine failed: a scheduler cannot be reached, workers are gone."""


class Interrupted(BaseException):
    """SIGINT or SIGTERM arrived: unwind (temporary files are removed), then exit.

    A ``BaseException`` like ``KeyboardInterrupt``, so ``except Exception`` does not
    swallow it and every ``finally`` runs. The command line prints one line (with
    ``note``, which a command may set, e.g. where a checkpoint went) and exits with
    :attr:`exit_code`: 128 + the signal number (130 for SIGINT, 143 for SIGTERM).
    """

    def __init__(self, signal_number: int, note: str | None = None):
        super().__init__(signal_number)
        self.signal_number = int(signal_number)
        self.note = note

    @property
    def exit_code(self) -> int:
        """128 + the signal number."""
        return 128 + self.signal_number
