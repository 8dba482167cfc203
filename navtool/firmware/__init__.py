"""The C99 firmware generator (``navtool export-firmware``) and its checks.

* :mod:`~navtool.firmware.generate` — :func:`generate_firmware`: placed legs → C files;
* :mod:`~navtool.firmware.layout` — the per-leg constants and table storage;
* :mod:`~navtool.firmware.codegen` — the straight-line hot path;
* :mod:`~navtool.firmware.reference` — the same rule in Python, vectorised;
* :mod:`~navtool.firmware.quantize` — the error of uint16 storage;
* :mod:`~navtool.firmware.sanitize` — mission text made safe for C;
* :mod:`~navtool.firmware.build`, :mod:`~navtool.firmware.figures` — compiling, sizing,
  timing (host gcc, arm-none-eabi-gcc, qemu), never part of the firmware.
"""

from navtool.firmware.generate import generate_firmware
from navtool.firmware.quantize import quantization_error

__all__ = ["generate_firmware", "quantization_error"]
