"""Where navtool may write: the output rule, checked before any work is done.

The rule (docs/hostile-input.md, "Output paths"):

* an output that does not exist is created (its missing folders too), with the usual
  permissions (0666 & ~umask for files, 0777 & ~umask for folders);
* an existing output that is a **regular file** is replaced atomically (a temporary file
  in the same folder, then a rename): readers never see a half-written file;
* a **symbolic link** is followed: the file it points to (after every link in the chain)
  is the output, replaced as above, and the link itself stays. A link that points to
  something that is not a regular file falls under the next point;
* an existing output that is **not a regular file** — a folder, a FIFO, a device, a
  socket — is refused (firmware: the output must be a folder, and the files inside it
  must be regular files or absent);
* an output that is **the same file as an input** (same device and inode, or the same
  path after following links) is refused, so ``navtool plan m.toml -o m.toml`` cannot
  destroy the mission;
* an output whose folder cannot be created or written is refused up front (one line
  naming the folder), not after minutes of planning;
* a picture's type comes from its suffix, which must be one of :data:`IMAGE_SUFFIXES`.

Every refusal is a :class:`navtool.errors.InputError` naming the path and the option.
"""

from __future__ import annotations

import os
import stat
from collections.abc import Iterable
from pathlib import Path

from navtool.errors import InputError

__all__ = ["IMAGE_SUFFIXES", "resolve_output", "check_output", "check_output_folder",
           "same_file"]

#: Picture formats matplotlib's Agg backend writes (``--plot FILE``'s suffix).
IMAGE_SUFFIXES = (".png", ".pdf", ".svg", ".svgz", ".eps", ".ps", ".jpg", ".jpeg", ".tif",
                  ".tiff", ".webp")


def _fail(path: str | Path, option: str | None, message: str) -> InputError:
    """``-o out.json: message`` (the option and the path as the user gave them)."""
    return InputError(message, file=f"{option} {path}" if option else str(path))


def _kind(mode: int) -> str:
    if stat.S_ISREG(mode):
        return "a regular file"
    if stat.S_ISDIR(mode):
        return "a folder"
    if stat.S_ISFIFO(mode):
        return "a FIFO (named pipe)"
    if stat.S_ISCHR(mode) or stat.S_ISBLK(mode):
        return "a device"
    if stat.S_ISSOCK(mode):
        return "a socket"
    return "not a regular file"


def resolve_output(path: str | Path, option: str | None = None) -> Path:
    """The file a write to ``path`` replaces: links followed, non-regular targets refused.

    Raises
    ------
    InputError
        The path (after links) exists and is not a regular file.
    """
    p = Path(path)
    target = Path(os.path.realpath(p)) if p.is_symlink() else p
    try:
        mode = os.stat(target).st_mode
    except FileNotFoundError:
        return target
    except OSError as exc:
        raise _fail(path, option, f"cannot use as output: {exc.strerror or exc}") \
            from None
    if not stat.S_ISREG(mode):
        raise _fail(path, option, f"exists and is {_kind(mode)}; expected a regular file "
                    "to replace or a new file name")
    return target


def same_file(a: str | Path, b: str | Path) -> bool:
    """Whether two paths name the same file (inode, or the same real path)."""
    try:
        return os.path.samefile(a, b)
    except OSError:
        return os.path.realpath(a) == os.path.realpath(b)


def _writable_folder(folder: Path, path: str | Path, option: str | None) -> None:
    """The nearest existing ancestor of ``folder`` must be a folder we can write into."""
    probe = folder if str(folder) else Path(".")
    while not probe.exists():
        if probe.is_symlink():  # a dangling link as a folder
            raise _fail(path, option, f"folder {probe} is a broken symbolic link")
        parent = probe.parent
        if parent == probe:
            break
        probe = parent
    if not probe.is_dir():
        raise _fail(path, option, f"{probe} is not a folder")
    if not os.access(probe, os.W_OK | os.X_OK):
        raise _fail(path, option, f"cannot write into folder {probe} (permission denied)")


def check_output(path: str | Path, *, option: str, inputs: Iterable[str | Path] = (),
                 image: bool = False, others: Iterable[str | Path] = ()) -> Path:
    """Check an output file before any work is done; return the file to write.

    Parameters
    ----------
    path
        The output as given on the command line.
    option
        The option that named it (``"-o"``, ``"--plot"``), for the message.
    inputs
        Files the command reads: the output may not be any of them.
    others
        The command's other outputs: the output may not be any of them either.
    image
        The output is a picture: its suffix must be one of :data:`IMAGE_SUFFIXES`.

    Raises
    ------
    InputError
        Any point of the module's rule is violated.
    """
    target = resolve_output(path, option)
    suffix = Path(path).suffix  # the picture's type is the name's, as written
    if image and suffix.lower() not in IMAGE_SUFFIXES:
        raise _fail(path, option, f"unknown picture type {suffix or '(no suffix)'!r}; "
                    f"expected one of {', '.join(s[1:] for s in IMAGE_SUFFIXES)}")
    for inp in inputs:
        if inp is not None and same_file(target, inp):
            raise _fail(path, option, f"is the input file {inp}; choose another output")
    for other in others:
        if other is not None and same_file(target, other):
            raise _fail(path, option, f"is also the output {other}; choose another name")
    _writable_folder(target.parent, path, option)
    return target


def check_output_folder(path: str | Path, *, option: str | None,
                        names: Iterable[str] = ()) -> Path:
    """Check an output folder (firmware) before any work is done; return it.

    The folder may be absent (it is created) or an existing folder (a link to one is
    followed); each of ``names`` inside it must be absent or a regular file (links
    inside the folder are refused: the files are replaced by renames).
    """
    p = Path(path)
    folder = Path(os.path.realpath(p)) if p.is_symlink() else p
    if folder.exists() or folder.is_symlink():
        try:
            mode = os.stat(folder).st_mode
        except OSError as exc:
            raise _fail(path, option, f"cannot use as output: {exc.strerror or exc}") \
                from None
        if not stat.S_ISDIR(mode):
            raise _fail(path, option, f"exists and is {_kind(mode)}, not a folder")
        for name in names:
            f = folder / name
            if f.is_symlink():
                raise _fail(path, option, f"{name} in the folder is a symbolic link; "
                            "expected a regular file to replace (or none)")
            if f.exists() and not f.is_file():
                raise _fail(path, option, f"{name} in the folder is "
                            f"{_kind(os.stat(f).st_mode)}; expected a regular file to "
                            "replace (or none)")
        _writable_folder(folder, path, option)
    else:
        _writable_folder(folder.parent, path, option)
    return folder
