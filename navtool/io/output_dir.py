"""Write a set of files into a folder whole or not at all (firmware, Nav2 export).

Every file is written and flushed into a temporary folder beside the target first. A new
target folder is then that temporary folder renamed; an existing one receives the files
one atomic rename each (other files in it are left alone). On any failure or
interruption the temporary folder is removed and no file in the target is half written;
the renames are all done or none (signals held back, :mod:`navtool.io.atomic`).
"""

from __future__ import annotations

import os
import shutil
import tempfile
from collections.abc import Mapping
from pathlib import Path

from navtool.errors import InputError

__all__ = ["write_directory_atomically"]


def write_directory_atomically(files: Mapping[str, str | bytes], output: str | Path) -> None:
    """Write ``files`` (name → text or bytes) into the folder ``output``.

    The folder follows the output rule of :mod:`navtool.io.outputs` (a link to a folder
    is followed; the files it would replace must be regular files). A new folder gets
    the usual permissions (0777 & ~umask), files 0666 & ~umask. Creating the temporary
    folder and the final renames run with SIGINT/SIGTERM held back, so an interruption
    leaves all old or all new files; the temporary folder is removed on every exit,
    :class:`navtool.errors.Interrupted` included.

    Parameters
    ----------
    files
        Plain file names (no folders) and their contents; text is written as UTF-8,
        unchanged (no newline translation).
    output
        The folder (created with its parents when missing).

    Raises
    ------
    navtool.errors.InputError
        ``output`` breaks the output rule, or cannot be written.
    """
    from navtool.io.atomic import current_umask, finish_cleanup, signals_deferred
    from navtool.io.outputs import check_output_folder

    for name in files:
        if Path(name).name != name or name in ("", ".", ".."):
            raise ValueError(f"not a plain file name: {name!r}")
    output = check_output_folder(output, option=None, names=files)
    parent = output.parent if output.parent != Path("") else Path(".")
    umask = current_umask()
    staging: Path | None = None
    try:
        try:
            parent.mkdir(parents=True, exist_ok=True)
            with signals_deferred():
                staging = Path(tempfile.mkdtemp(prefix=f".{output.name}.", dir=parent))
        except OSError as exc:
            raise InputError(f"cannot write here ({exc.strerror})", file=str(output)) \
                from None
        try:
            os.chmod(staging, 0o777 & ~umask)  # mkdtemp makes 0700 folders
            for name, content in files.items():
                data = content.encode("utf-8") if isinstance(content, str) else bytes(content)
                with open(staging / name, "wb") as fh:
                    fh.write(data)
                    fh.flush()
                    os.fsync(fh.fileno())
            with signals_deferred():
                if not output.exists():
                    os.rename(staging, output)
                    staging = None
                else:
                    for name in files:
                        os.replace(staging / name, output / name)
        except OSError as exc:
            raise InputError(f"cannot write ({exc.strerror})", file=str(output)) from None
    finally:
        if staging is not None:
            finish_cleanup(lambda: shutil.rmtree(staging, ignore_errors=True))
