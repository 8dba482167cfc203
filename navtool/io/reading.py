"""Reading untrusted files: size caps, one parser per syntax, structure limits.

Every reader of navtool goes through these functions, so a hostile file fails the same
way whatever its format (docs/hostile-input.md):

* :func:`read_capped` reads a **regular file** with a byte cap: a folder is "is a
  folder", ``/dev/zero`` or a FIFO "is not a regular file", a file over the cap of its
  kind (:data:`navtool.io.limits.MAX_FILE_BYTES`) is refused before it is read whole;
* :func:`parse_toml`, :func:`parse_json` and :func:`parse_yaml` turn every parser
  failure — syntax, Python's 4300-digit integer limit, nesting deep enough to exhaust
  the parser's recursion — into a :class:`navtool.errors.FormatError`; JSON's ``NaN``
  and ``Infinity`` and numbers that overflow to ±inf are refused;
* :func:`check_structure` then walks the parsed document once (iteratively, each
  shared YAML node once) and refuses integers of more than
  :data:`~navtool.io.limits.MAX_INT_DIGITS` digits and more than
  :data:`~navtool.io.limits.MAX_NESTING` levels, naming the key path;
* :func:`quoted` shortens any value echoed in a message to about 80 characters.
"""

from __future__ import annotations

import json
import math
import os
import stat
import sys
import tomllib
from pathlib import Path
from typing import Any

from navtool.errors import FormatError, InputError, LimitError
from navtool.io.limits import MAX_FILE_BYTES, MAX_INT_DIGITS, MAX_NESTING

__all__ = ["check_regular_file", "read_capped", "parse_toml", "parse_json", "parse_yaml",
           "check_structure", "quoted", "int_digits"]

_QUOTE_CHARS = 80


def quoted(value: Any, limit: int = _QUOTE_CHARS) -> str:
    """``repr(value)`` cut to about ``limit`` characters (``…`` and the full length)."""
    if isinstance(value, list | tuple | dict | set):
        kind = type(value).__name__
        return f"a {kind} of {len(value)}"
    if isinstance(value, int) and not isinstance(value, bool) and int_digits(value) > 40:
        return f"an integer of {int_digits(value)} digits"
    text = repr(value)
    if len(text) > limit:
        return f"{text[:limit]}… ({len(text)} characters)"
    return text


def int_digits(value: int) -> int:
    """Decimal digits of ``|value|`` (without converting a huge integer to text)."""
    n = abs(int(value))
    if n < 10**18:
        return len(str(n))
    digits = int(n.bit_length() * math.log10(2))  # = floor(log10 n) or one less
    return digits + 1 if n >= 10**digits else digits


def _kind(mode: int) -> str:
    if stat.S_ISCHR(mode) or stat.S_ISBLK(mode):
        return "a device"
    if stat.S_ISFIFO(mode):
        return "a FIFO (named pipe)"
    if stat.S_ISSOCK(mode):
        return "a socket"
    return "not a regular file"


def check_regular_file(path: str | Path, kind: str) -> os.stat_result:
    """``os.stat`` of ``path`` if it is a regular file (links followed), else InputError.

    "file not found", "is a folder", "is a device, not a regular file", … naming
    ``kind`` (what the file should be).
    """
    path = Path(path)
    try:
        st = os.stat(path)
    except FileNotFoundError:
        raise InputError(f"{kind} file not found", file=str(path)) from None
    except OSError as exc:
        raise InputError(f"cannot read {kind} file: {exc.strerror or exc}",
                         file=str(path)) from None
    if stat.S_ISDIR(st.st_mode):
        raise InputError(f"is a folder; expected a {kind} file", file=str(path))
    if not stat.S_ISREG(st.st_mode):
        raise InputError(f"is {_kind(st.st_mode)}, not a regular file; expected a {kind} "
                         "file", file=str(path))
    return st


def read_capped(path: str | Path, kind: str, max_bytes: int | None = None) -> bytes:
    """The bytes of a regular file, at most ``max_bytes`` of them.

    Parameters
    ----------
    path
        The file.
    kind
        What the file should be (``"mission"``, ``"plan"``, …): names the cap in
        :data:`~navtool.io.limits.MAX_FILE_BYTES` and the messages.
    max_bytes
        Override of the cap (e.g. derived from a map's cell limit).

    Raises
    ------
    InputError
        Missing, a folder, not a regular file, unreadable.
    LimitError
        Larger than the cap.
    """
    path = Path(path)
    cap = MAX_FILE_BYTES[kind] if max_bytes is None else int(max_bytes)
    check_regular_file(path, kind)
    try:
        # non-blocking open, then fstat of what was opened: a file swapped for a FIFO
        # after the check above cannot make the read wait forever
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_NOCTTY", 0))
    except OSError as exc:
        raise InputError(f"cannot read {kind} file: {exc.strerror or exc}",
                         file=str(path)) from None
    with os.fdopen(fd, "rb") as fh:
        st = os.fstat(fh.fileno())
        if not stat.S_ISREG(st.st_mode):
            raise InputError(f"is {_kind(st.st_mode)}, not a regular file; expected a "
                             f"{kind} file", file=str(path))
        if st.st_size > cap:
            raise LimitError(f"{kind} file of {st.st_size:,} bytes exceeds the limit of "
                             f"{cap:,} bytes", file=str(path))
        try:  # what fstat saw, and one byte more to notice growth
            data = fh.read(st.st_size + 1)
        except OSError as exc:
            raise InputError(f"cannot read {kind} file: {exc.strerror or exc}",
                             file=str(path)) from None
    if len(data) > st.st_size:
        raise InputError(f"{kind} file changed while it was read", file=str(path))
    return data


def _text(data: bytes, path: Path, what: str) -> str:
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise FormatError(f"{what} is not UTF-8 text (byte {exc.start})",
                          file=str(path)) from None


def parse_toml(data: bytes, path: str | Path, what: str = "file") -> dict:
    """Parse TOML bytes; every failure is a FormatError naming the file."""
    path = Path(path)
    text = _text(data, path, what)
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise FormatError(f"malformed TOML: {exc}", file=str(path)) from None
    except RecursionError:
        raise FormatError(f"nested more than {MAX_NESTING} levels deep (arrays or tables)",
                          file=str(path)) from None
    except ValueError:  # Python's limit on integer digits (sys.get_int_max_str_digits)
        raise LimitError(f"an integer of more than {sys.get_int_max_str_digits()} digits; "
                         f"at most {MAX_INT_DIGITS} allowed", file=str(path)) from None
    check_structure(doc, path)
    return doc


class _JSONLimit(ValueError):
    """Raised inside the JSON parser's hooks."""


def _json_int(text: str) -> int:
    digits = len(text.lstrip("-"))
    if digits > MAX_INT_DIGITS:
        raise _JSONLimit(f"an integer of {digits} digits (at most {MAX_INT_DIGITS})")
    return int(text)


def _json_float(text: str) -> float:
    value = float(text)
    if not math.isfinite(value):
        raise _JSONLimit(f"the number {quoted(text, 40)} overflows to infinity")
    return value


def _json_constant(name: str):
    raise _JSONLimit(f"{name} is not a JSON number (expected finite numbers)")


def parse_json(data: bytes, path: str | Path, what: str = "file") -> Any:
    """Parse JSON bytes strictly (no NaN/Infinity, bounded integers and nesting)."""
    path = Path(path)
    text = _text(data, path, what)
    try:
        doc = json.loads(text, parse_int=_json_int, parse_float=_json_float,
                         parse_constant=_json_constant)
    except _JSONLimit as exc:
        raise LimitError(f"not accepted JSON: {exc}", file=str(path)) from None
    except json.JSONDecodeError as exc:
        raise FormatError(f"not valid JSON (line {exc.lineno}: {exc.msg})",
                          file=str(path)) from None
    except RecursionError:
        raise FormatError(f"nested more than {MAX_NESTING} levels deep (lists or objects)",
                          file=str(path)) from None
    check_structure(doc, path)
    return doc


def parse_yaml(data: bytes, path: str | Path, what: str = "file") -> Any:
    """Parse YAML with ``yaml.safe_load`` (no tags that build Python objects)."""
    import yaml

    path = Path(path)
    text = _text(data, path, what)
    try:
        doc = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise FormatError(f"malformed YAML: {quoted(' '.join(str(exc).split()), 160)}",
                          file=str(path)) from None
    except RecursionError:
        raise FormatError(f"nested more than {MAX_NESTING} levels deep", file=str(path)) \
            from None
    except ValueError:  # an integer beyond Python's digit limit
        raise LimitError(f"an integer of more than {sys.get_int_max_str_digits()} digits; "
                         f"at most {MAX_INT_DIGITS} allowed", file=str(path)) from None
    check_structure(doc, path)
    return doc


def _key_path(parent: str, key: Any) -> str:
    if isinstance(key, int):
        return f"{parent}[{key}]"
    name = str(key) if isinstance(key, str) and len(str(key)) <= 40 else quoted(key, 40)
    return f"{parent}.{name}" if parent else name


def check_structure(doc: Any, path: str | Path, *, max_depth: int = MAX_NESTING,
                    max_int_digits: int = MAX_INT_DIGITS) -> None:
    """Refuse too deep nesting and too long integers anywhere in a parsed document.

    The walk is iterative and visits a shared node (a YAML alias) once, so a
    billion-laughs document costs its number of distinct nodes, not its expansion.

    Raises
    ------
    LimitError
        Naming the first offending key path.
    """
    seen: set[int] = set()
    stack: list[tuple[Any, str, int]] = [(doc, "", 0)]
    while stack:
        node, where, depth = stack.pop()
        if isinstance(node, bool):
            continue
        if isinstance(node, int):
            if int_digits(node) > max_int_digits:
                raise LimitError(f"an integer of {int_digits(node)} digits; at most "
                                 f"{max_int_digits} allowed", file=str(path),
                                 field=where or None)
            continue
        if isinstance(node, dict | list | tuple):
            if depth >= max_depth:
                field = where if len(where) <= 60 else where[:60] + "…"
                raise LimitError(f"nested more than {max_depth} levels deep",
                                 file=str(path), field=field or None)
            if id(node) in seen:
                continue
            seen.add(id(node))
            items = node.items() if isinstance(node, dict) else enumerate(node)
            for key, value in items:
                stack.append((value, _key_path(where, key), depth + 1))
                if isinstance(node, dict) and isinstance(key, int | tuple) \
                        and not isinstance(key, bool):
                    stack.append((key, where, depth + 1))
