"""Nav2 map images other than PGM — PNG, BMP, GIF, TIFF, JPEG — read with Pillow.

Nav2's map_server reads its image through GraphicsMagick
(``nav2_map_server/src/map_io.cpp``, ``loadMapFromFile``); this module reproduces what
that code does in Nav2 Jazzy and later, up to the classification, which is shared with
the PGM reader (:mod:`navtool.io.maps`):

1. The image becomes one gray value per pixel. Gray images (Pillow modes ``1``, ``L``,
   ``LA``, ``I;16``, ``I``) are used as they are (16-bit ones with maximum 65535, as
   navtool's 16-bit PGM); colour images (``RGB``, ``RGBA``, palette ``P``) are
   converted as GraphicsMagick's grayscale conversion does, by Rec. 601 luma in
   integer arithmetic, gray = ⌊(306 R + 601 G + 117 B) / 1024⌋ (exact for R = G = B; a
   16-bit-quantum GraphicsMagick build can differ by one level, which matters only
   for a pixel exactly at a threshold).
2. The gray value v (maximum M) is classified like a PGM pixel: shade s = v/M,
   p = 1 − s (s with ``negate``), then the ``trinary``, ``scale`` or ``raw`` rule.
3. Alpha (``LA``, ``RGBA``, a palette or gray image with transparency): in the
   ``trinary`` and ``scale`` modes every pixel whose alpha is below 255 (not fully
   opaque) is unknown; ``raw`` ignores alpha.

Nav2 Humble (the older per-pixel code) differs in two ways: a colour pixel's shade is
the plain mean (R + G + B)/3, and in trinary mode alpha is averaged in as a fourth
channel (255 − alpha) rather than making the cell unknown. Maps whose pixels are gray
and opaque — every map Nav2's map_saver writes in trinary mode — read the same in both.

Only the first frame of a multi-frame file is read (as GraphicsMagick's ``Image(file)``
does). Images above :data:`MAX_IMAGE_PIXELS` are refused before their pixels are
decoded.
"""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np

from navtool.errors import FormatError, InputError

__all__ = ["IMAGE_SUFFIXES", "MAX_IMAGE_PIXELS", "read_map_image", "classify_map_image"]

#: Suffix → Pillow format name of the images read here (PGM goes to navtool.io.maps).
IMAGE_SUFFIXES = {".png": "PNG", ".bmp": "BMP", ".gif": "GIF", ".tif": "TIFF",
                  ".tiff": "TIFF", ".jpg": "JPEG", ".jpeg": "JPEG"}
#: Largest image read (pixels): 100 million, a 10,000 × 10,000 map.
MAX_IMAGE_PIXELS = 100_000_000

_GRAY_MODES = {"1", "L", "LA", "I;16", "I;16B", "I;16L", "I"}
_COLOUR_MODES = {"RGB", "RGBA", "P", "PA"}


def _luma(rgb: np.ndarray) -> np.ndarray:
    r, g, b = (rgb[..., k].astype(np.uint32) for k in range(3))
    return ((306 * r + 601 * g + 117 * b) >> 10).astype(np.uint16)


def read_map_image(path: str | Path, max_cells: int | None = None
                   ) -> tuple[np.ndarray, int, np.ndarray | None]:
    """Read a map image as gray values and alpha.

    Parameters
    ----------
    path
        A PNG, BMP, GIF, TIFF or JPEG file (by suffix, see :data:`IMAGE_SUFFIXES`).
    max_cells
        The map-cell budget (``navtool plan --max-map-cells``), checked on the image's
        size before its pixels are decoded.

    Returns
    -------
    gray : numpy.ndarray
        ``(height, width)`` uint16 gray values, row 0 the top row (file order).
    maxval : int
        255, or 65535 for 16-bit gray images.
    alpha : numpy.ndarray or None
        ``(height, width)`` uint8 alpha when the image has transparency, else ``None``.

    Raises
    ------
    InputError
        Unknown suffix, unreadable or malformed file, an image mode that is not gray or
        RGB(A)/palette (e.g. CMYK, floating point), or more than
        :data:`MAX_IMAGE_PIXELS` pixels.
    """
    from PIL import Image, UnidentifiedImageError

    path = Path(path)
    fmt = IMAGE_SUFFIXES.get(path.suffix.lower())
    if fmt is None:
        raise InputError(f"unsupported image type {path.suffix or '(no suffix)'!r}; "
                         "expected .pgm, " + ", ".join(sorted(IMAGE_SUFFIXES)),
                         file=str(path))
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error", Image.DecompressionBombWarning)
            with Image.open(path, formats=[fmt]) as im:
                w, h = im.size
                if w < 1 or h < 1 or w * h > MAX_IMAGE_PIXELS:
                    raise FormatError(f"image of {w}x{h} pixels; expected 1 to "
                                      f"{MAX_IMAGE_PIXELS:,} pixels", file=str(path))
                if max_cells is not None:
                    from navtool.io.limits import Limits

                    Limits(max_map_cells=max_cells).check_map_cells(
                        h, w, file=str(path), field="header")
                im.seek(0)
                im.load()
                mode = im.mode
                has_alpha = "A" in im.getbands() or "transparency" in im.info
                if mode in _GRAY_MODES:
                    if mode == "1":
                        im = im.convert("L")
                    if mode in ("LA",) or (has_alpha and mode in ("L", "1")):
                        la = np.asarray(im.convert("LA"))
                        return la[..., 0].astype(np.uint16), 255, la[..., 1].copy()
                    data = np.asarray(im)
                    if mode.startswith("I"):
                        if data.min() < 0 or data.max() > 65535:
                            raise FormatError("32-bit gray values outside 0..65535",
                                              file=str(path))
                        return data.astype(np.uint16), 65535, None
                    return data.astype(np.uint16), 255, None
                if mode in _COLOUR_MODES:
                    if has_alpha:
                        rgba = np.asarray(im.convert("RGBA"))
                        return _luma(rgba), 255, rgba[..., 3].copy()
                    return _luma(np.asarray(im.convert("RGB"))), 255, None
                raise FormatError(f"image mode {mode!r} is not supported; expected a gray "
                                  "or RGB(A)/palette image", file=str(path))
    except (UnidentifiedImageError, Image.DecompressionBombError,
            Image.DecompressionBombWarning) as exc:
        raise FormatError(f"not a readable {fmt} image ({exc})", file=str(path)) from None
    except (OSError, SyntaxError, ValueError, EOFError) as exc:
        if isinstance(exc, InputError):
            raise
        reason = getattr(exc, "strerror", None) or str(exc) or type(exc).__name__
        raise FormatError(f"cannot read the {fmt} image ({reason})", file=str(path)) \
            from None


def classify_map_image(path: str | Path, mode: str, negate: bool, occupied_thresh: float,
                       free_thresh: float, max_cells: int | None = None) -> np.ndarray:
    """Occupancy values of an image, row 0 the top row (module docstring).

    Returns
    -------
    numpy.ndarray
        int8 ``(height, width)``: 0 free, 100 occupied, −1 unknown, 1..99 (scale/raw).
    """
    from navtool.io.maps import UNKNOWN, _classify_nav2

    gray, maxval, alpha = read_map_image(path, max_cells)
    cells = _classify_nav2(gray, maxval, mode, negate, occupied_thresh, free_thresh)
    if alpha is not None and mode != "raw":
        cells[alpha < 255] = UNKNOWN
    return cells
