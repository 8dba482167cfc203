"""Write a set of files into a folder whole or not at all (firmware, Nav2 export).

Every file is written and flushed into a temporary folder beside the target first. A new
target folder is then that temporary folder renamed; an existing one receives the files
one atomic rename each (other files in it are left alone). On any failure or
interruption the temporary folder is removed and no file in the target is half written.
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
        ``output`` exists and is not a folder, or cannot be written.
    """
    output = Path(output)
    if output.exists() and not output.is_dir():
        raise InputError("exists and is not a directory", file=str(output))
    for name in files:
        if Path(name).name != name or name in ("", ".", ".."):
            raise ValueError(f"not a plain file name: {name!r}")
    parent = output.parent if output.parent != Path("") else Path(".")
    try:
        parent.mkdir(parents=True, exist_ok=True)
        staging = Path(tempfile.mkdtemp(prefix=f".{output.name}.", dir=parent))
    except OSError as exc:
        raise InputError(f"cannot write here ({exc.strerror})", file=str(output)) from None
    try:
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(staging, 0o777 & ~umask)  # mkdtemp makes 0700 folders
        for name, content in files.items():
            data = content.encode("utf-8") if isinstance(content, str) else bytes(content)
            with open(staging / name, "wb") as fh:
                fh.write(data)
                fh.flush()
                os.fsync(fh.fileno())
        if not output.exists():
            os.rename(staging, output)
            return
        for name in files:
            os.replace(staging / name, output / name)
    except OSError as exc:
        raise InputError(f"cannot write ({exc.strerror})", file=str(output)) from None
    finally:
        shutil.rmtree(staging, ignore_errors=True)
