"""SIGINT and SIGTERM as :class:`navtool.errors.Interrupted`, and short sections that defer it.

:func:`raise_on_signals` installs the handlers (the command line does, for the run of a
command): the first SIGINT or SIGTERM raises ``Interrupted`` in the main thread; later
ones are ignored while that first one unwinds, so a second Ctrl-C cannot cut a cleanup
short (SIGKILL still stops the process).

:func:`deferred` marks a few statements that must not be split — creating a temporary
file and recording its name, the final rename, the renames of a set of files into a
folder. A signal that arrives inside is remembered and raised when the outermost such
section ends. The deferral is done by the handler itself, not by the signal mask, so it
holds whatever threads the process runs (numba, thread pools): Python runs signal
handlers in the main thread only, and the handler checks the flag.
"""

from __future__ import annotations

import signal
import threading
from collections.abc import Iterator
from contextlib import contextmanager

from navtool.errors import Interrupted

__all__ = ["HANDLED_SIGNALS", "raise_on_signals", "deferred"]

#: The signals turned into :class:`Interrupted`.
HANDLED_SIGNALS = (signal.SIGINT, signal.SIGTERM)


class _State:
    """What the handler knows: deferred-section depth, the signal held, the one raised."""

    def __init__(self) -> None:
        self.depth = 0
        self.pending: int | None = None
        self.fired: int | None = None


_state = _State()


def _handler(signum, frame) -> None:
    if _state.fired is not None:  # the first signal is unwinding: do not interrupt it
        return
    if _state.depth > 0:
        if _state.pending is None:
            _state.pending = signum
        return
    _state.fired = signum
    raise Interrupted(signum)


@contextmanager
def raise_on_signals() -> Iterator[None]:
    """Install the handlers for the duration of the block, then restore the old ones.

    Outside the main thread (where Python cannot install signal handlers) the block
    runs with the handlers it has.
    """
    global _state
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    outer = _state
    _state = _State()
    previous = {s: signal.getsignal(s) for s in HANDLED_SIGNALS}
    for s in HANDLED_SIGNALS:
        signal.signal(s, _handler)
    try:
        yield
    finally:
        for s, old in previous.items():
            signal.signal(s, old if old is not None else signal.SIG_DFL)
        _state = outer


@contextmanager
def deferred() -> Iterator[None]:
    """Hold SIGINT/SIGTERM back for a few statements; raise a held one at the end.

    A no-op outside the main thread (no handler can interrupt that thread) and when the
    handlers of :func:`raise_on_signals` are not installed.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    state = _state
    state.depth += 1
    try:
        yield
    finally:
        state.depth -= 1
        if state.depth == 0 and state.pending is not None and state.fired is None:
            signum, state.pending = state.pending, None
            state.fired = signum
            raise Interrupted(signum)
