"""Write files whole or not at all: a temporary file beside the target, then a rename.

Every file navtool writes goes through :func:`atomic_write`, which also applies the
output rule of :mod:`navtool.io.outputs` (a symbolic link is followed and the file it
points to is replaced; an existing target that is not a regular file is refused). On
any exception — including :class:`navtool.errors.Interrupted` from SIGINT/SIGTERM — the
temporary file is removed and the target is left as it was.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Callable
from pathlib import Path

from navtool.errors import InputError
from navtool.interrupts import deferred
from navtool.io.outputs import resolve_output

__all__ = ["atomic_write", "atomic_write_text", "atomic_write_bytes", "current_umask",
           "signals_deferred", "finish_cleanup"]

#: Hold SIGINT/SIGTERM back for a few statements (:func:`navtool.interrupts.deferred`):
#: between creating a temporary file and recording its name, and around renames.
signals_deferred = deferred


def finish_cleanup(cleanup: Callable[[], None]) -> None:
    """Run ``cleanup`` to its end even if an Interrupted arrives meanwhile; then re-raise.

    A signal that arrives while a cleanup runs raises in the middle of it
    (``shutil.rmtree`` and ``Path.unlink`` are Python code). The command line raises
    :class:`navtool.errors.Interrupted` for the first signal only, so the cleanup is run
    again and the interruption is passed on afterwards.
    """
    from navtool.errors import Interrupted

    pending: Interrupted | None = None
    for _ in range(3):
        try:
            cleanup()
            break
        except Interrupted as exc:
            pending = exc
    if pending is not None:
        raise pending


def current_umask() -> int:
    """The process umask (read without changing it for longer than one call)."""
    umask = os.umask(0)
    os.umask(umask)
    return umask


def atomic_write(path: str | Path, writer: Callable[[Path], None]) -> None:
    """Call ``writer(tmp_path)`` to fill a temporary file, then rename it onto ``path``.

    Raises
    ------
    navtool.errors.InputError
        The target exists and is not a regular file, or its folder cannot be created or
        written (one line naming the file and the reason, e.g. "Permission denied").
    """
    target = resolve_output(path)
    umask = current_umask()
    tmp_path: Path | None = None
    try:
        try:
            target.parent.mkdir(parents=True, exist_ok=True)
            with signals_deferred():
                fd, name = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp",
                                            dir=target.parent)
                tmp_path = Path(name)
                os.close(fd)
        except OSError as exc:
            raise InputError(f"cannot write into folder {target.parent}: "
                             f"{exc.strerror or exc}", file=str(path)) from None
        try:
            writer(tmp_path)
            # mkstemp makes 0600 files; give the result the usual permissions
            os.chmod(tmp_path, 0o666 & ~umask)
            with signals_deferred():
                os.replace(tmp_path, target)
                tmp_path = None
        except OSError as exc:
            raise InputError(f"cannot write: {exc.strerror or exc}", file=str(path)) \
                from None
    finally:
        if tmp_path is not None:
            finish_cleanup(lambda: tmp_path.unlink(missing_ok=True))


def atomic_write_bytes(path: str | Path, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically."""
    atomic_write(path, lambda p: p.write_bytes(data))


def atomic_write_text(path: str | Path, text: str) -> None:
    """Write UTF-8 ``text`` to ``path`` atomically."""
    atomic_write_bytes(path, text.encode("utf-8"))
