"""SIGINT and SIGTERM become :class:`navtool.errors.Interrupted` while a command runs.

The rule (docs/hostile-input.md): the first SIGINT or SIGTERM raises ``Interrupted`` in
the main thread, so every ``finally`` / ``except BaseException`` cleanup runs — the
temporary file of an atomic write is removed, a firmware staging folder is deleted,
pre-existing outputs are left as they were — and the command group prints one line,
``navtool: interrupted (SIGTERM)``, and exits with 128 + the signal number (130, 143).
Further signals that arrive while that cleanup runs are ignored, so a second Ctrl-C
cannot cut the cleanup short (SIGKILL still stops the process at once).
"""

from __future__ import annotations

import signal
import threading
from collections.abc import Iterator
from contextlib import contextmanager

from navtool.errors import Interrupted

__all__ = ["HANDLED_SIGNALS", "raise_on_signals"]

#: The signals turned into :class:`Interrupted`.
HANDLED_SIGNALS = (signal.SIGINT, signal.SIGTERM)


@contextmanager
def raise_on_signals() -> Iterator[None]:
    """Install the handlers for the duration of the block, then restore the old ones.

    Outside the main thread (where Python cannot install signal handlers) the block
    runs with the handlers it has.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    fired: list[int] = []

    def handler(signum, frame):
        if fired:  # cleanup of the first signal is running: do not interrupt it
            return
        fired.append(signum)
        raise Interrupted(signum)

    previous = {s: signal.getsignal(s) for s in HANDLED_SIGNALS}
    for s in HANDLED_SIGNALS:
        signal.signal(s, handler)
    try:
        yield
    finally:
        for s, old in previous.items():
            signal.signal(s, old if old is not None else signal.SIG_DFL)
