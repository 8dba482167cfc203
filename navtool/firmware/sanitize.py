r"""Make mission text safe to put into generated C source.

Text that comes from a mission or a plan (the mission name, file paths, table ids) ends
up in C comments and one string literal. It must not be able to end a comment (``*/``),
start a preprocessor line (a newline), splice lines (a backslash), form a trigraph
(``??/``), end the string (a double quote) or carry bytes a compiler might read in
another encoding (non-ASCII). The rule is an allow-list: printable ASCII without
``* ? \\ " ` @`` survives, everything else becomes ``_``; the result is truncated.
"""

from __future__ import annotations

import re

__all__ = ["safe_comment", "safe_identifier", "SAFE_CHARACTERS"]

#: Characters allowed in generated comments and string literals.
SAFE_CHARACTERS = frozenset(
    "abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789"
    " _-.,:;()[]{}<>+=#%&!~^|'$/"
)

_IDENTIFIER_RUN = re.compile(r"[^A-Za-z0-9_]+")


def safe_comment(text: object, max_length: int = 120) -> str:
    r"""Text reduced to the allow-list, for a C comment or string literal.

    Parameters
    ----------
    text
        Any value; it is converted with ``str``.
    max_length
        Longest result (characters); longer text is cut and ends in ``...``.

    Returns
    -------
    str
        Printable ASCII from :data:`SAFE_CHARACTERS` only; cannot contain ``*/``,
        ``/*`` (no ``*``), ``//`` followed by a newline (no newlines), ``??``, ``\\``
        or ``"``.

    Examples
    --------
    >>> safe_comment('evil */ x; /* ??/ "q"')
    'evil _/ x; /_ __/ _q_'
    """
    out = "".join(ch if ch in SAFE_CHARACTERS else "_" for ch in str(text))
    if len(out) > max_length:
        out = out[: max(0, max_length - 3)] + "..."
    return out


def safe_identifier(text: object, prefix: str = "navtool_", max_length: int = 48) -> str:
    """A C identifier built from text: ``[A-Za-z0-9_]`` only, never starting with a digit.

    Examples
    --------
    >>> safe_identifier("corridor p=4 / v2")
    'navtool_corridor_p_4_v2'
    """
    core = _IDENTIFIER_RUN.sub("_", str(text)).strip("_")[:max_length]
    ident = prefix + core
    if not ident or ident[0].isdigit():
        ident = "n_" + ident
    return ident
