"""Figures of a generated firmware: bytes of tables and code, time and size per target.

Used by ``navtool export-firmware`` and ``benchmarks/bench_firmware.py``. Compiling is
optional: without gcc (or arm-none-eabi-gcc) the entries say "skipped" and why.
Host time is CPU time (``CLOCK_THREAD_CPUTIME_ID``) of a C loop over many states, so
other processes on a loaded machine do not count; it is still a host figure, not a
microcontroller one (see :func:`navtool.firmware.build.run_on_qemu` for that).
"""

from __future__ import annotations

import shutil

from navtool.core.tables import PlacedTable
from navtool.firmware import build

__all__ = ["firmware_figures"]


def firmware_figures(legs: list[PlacedTable], files: dict[str, str], quantize: str | None,
                     measure: bool = True) -> dict:
    """Bytes of tables and code, host ns/step and Cortex-M4F sizes (where tools exist)."""
    import numpy as np

    from navtool.firmware.layout import build_layout
    from navtool.firmware.quantize import quantization_error, sample_states

    layout = build_layout(legs, control_rate=1.0, quantize=quantize)
    fig: dict = {
        "legs": len(layout.legs),
        "tables": len(layout.tables),
        "quantize": quantize or "float32",
        "table_bytes": layout.table_bytes,
        "descriptor_bytes": layout.leg_bytes,
        "source_bytes": {name: len(text) for name, text in files.items()},
    }
    # the flash the same tables take in either storage (identical tables stored once)
    fig["table_bytes_by_storage"] = {"float32": layout.table_bytes_as(None),
                                     "u16": layout.table_bytes_as("u16")}
    if quantize:
        q = quantization_error(legs, quantize=quantize, rng=np.random.default_rng(0))
        fig["quantization"] = {"max_error": q["max_error"], "bound": q["max_bound"],
                               "samples_per_leg": q["samples_per_leg"], "seed": 0}
    if not measure:
        return fig
    scratch = build.scratch_dir()
    try:
        build.write_files(files, scratch)
        if build.find_tool("gcc"):
            try:
                fig["host"] = build.host_code_size(scratch)
                host = build.HostController(build.compile_host_library(scratch))
                states = sample_states(legs[0], 2000, np.random.default_rng(0))
                fig["host"]["ns_per_step"] = min(host.bench_ns(states, 0, 100)
                                                 for _ in range(3))
                fig["host"]["timing"] = "CPU time of a C loop over 2000 states of leg 0, best of 3"
            except build.FirmwareBuildError as exc:
                fig["host"] = {"error": str(exc).splitlines()[0]}
        else:
            fig["host"] = {"skipped": "gcc not found"}
        if build.find_tool("arm-none-eabi-gcc"):
            try:
                fig["cortex_m4f"] = build.arm_object_size(scratch)
            except build.FirmwareBuildError as exc:
                fig["cortex_m4f"] = {"error": str(exc).splitlines()[0]}
        else:
            fig["cortex_m4f"] = {"skipped": "arm-none-eabi-gcc not found"}
    finally:
        shutil.rmtree(scratch, ignore_errors=True)
    return fig
