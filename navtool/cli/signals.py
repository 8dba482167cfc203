"""SIGINT and SIGTERM become :class:`navtool.errors.Interrupted` while a command runs.

The command group (navtool.cli.main) runs every command inside
:func:`navtool.interrupts.raise_on_signals`; the rule is in docs/hostile-input.md and in
:mod:`navtool.interrupts`: the first signal raises ``Interrupted`` in the main thread, so
every ``finally`` / ``except BaseException`` cleanup runs, and the group prints one line,
``navtool: interrupted (SIGTERM)``, and exits with 128 + the signal number (130, 143).
"""

from __future__ import annotations

from navtool.interrupts import HANDLED_SIGNALS, deferred, raise_on_signals

__all__ = ["HANDLED_SIGNALS", "raise_on_signals", "deferred"]
