"""``navtool export-firmware``: write a plan's switched controller as C99.

    navtool export-firmware PLAN -o DIR [--quantize u16] [--json]

Writes ``navtool_controller.h``, ``navtool_controller.c`` and ``README.md`` into DIR,
whole or not at all: everything is generated and written into a temporary folder
first; a new DIR is then that folder renamed, an existing DIR receives the files by
atomic renames (other files in it are left alone). Prints the bytes of tables and code
and, when gcc is installed, the host time per ``navtool_step`` (and the Cortex-M4F sizes
when arm-none-eabi-gcc is); ``--quantize u16`` also prints the measured error the
uint16 storage adds to the input.
"""

from __future__ import annotations

from pathlib import Path

import click

from navtool.cli.options import json_option, tables_option
from navtool.io.output_dir import write_directory_atomically  # re-exported

__all__ = ["export_firmware", "write_directory_atomically"]


@click.command("export-firmware")
@click.argument("plan", type=click.Path(dir_okay=False, path_type=Path))
@click.option("-o", "--output", required=True, type=click.Path(path_type=Path),
              help="Folder for navtool_controller.h/.c and README.md (created).")
@click.option("--quantize", type=click.Choice(["u16"]), default=None,
              help="Store control fields as uint16 with a per-field scale and offset.")
@json_option("Print the figures as JSON.")
@click.option("--no-measure", is_flag=True,
              help="Do not compile to measure code size and time per step.")
@tables_option()
def export_firmware(plan: Path, output: Path, quantize: str | None, as_json: bool,
                    no_measure: bool, tables_dir: Path | None) -> None:
    """Write the controller of PLAN as C99 (no heap, no I/O, tables in flash)."""
    import navtool
    from navtool.firmware.generate import OUTPUT_FILES
    from navtool.io.outputs import check_output_folder

    check_output_folder(output, option="-o", names=OUTPUT_FILES)  # before any work
    fig = navtool.export_firmware(navtool.Plan.from_file(plan), output, quantize=quantize,
                                  measure=not no_measure, tables=tables_dir)
    if as_json:
        from navtool.cli.common import print_json

        print_json(fig)
        return
    from navtool.cli.common import quiet

    if not quiet():
        _print_figures(fig)


def _print_figures(fig: dict) -> None:
    from rich.table import Table

    from navtool.cli.common import console, safe_text

    out = console()
    t = Table(title=f"firmware written to {safe_text(fig['output'])}", show_header=False)
    t.add_row("legs / distinct tables", f"{fig['legs']} / {fig['tables']}")
    t.add_row("table storage", fig["quantize"])
    t.add_row("table bytes (flash)", f"{fig['table_bytes']:,}")
    by = fig.get("table_bytes_by_storage", {})
    if {"float32", "u16"} <= set(by):
        t.add_row("tables as float32 / u16", f"{by['float32']:,} / {by['u16']:,}")
    t.add_row("descriptor bytes (flash)", f"{fig['descriptor_bytes']:,}")
    if "quantization" in fig:
        qz = fig["quantization"]
        t.add_row("u16 error on u (measured / bound)",
                  f"{qz['max_error']:.3g} / {qz['bound']:.3g}")
    host = fig.get("host", {})
    if "code" in host:
        t.add_row("host code bytes (.text)", f"{host['code']:,}")
        t.add_row("host ns per navtool_step", f"{host['ns_per_step']:.1f}")
    elif host:
        t.add_row("host", safe_text(host.get("skipped") or host.get("error")))
    arm = fig.get("cortex_m4f", {})
    if "text" in arm:
        t.add_row("Cortex-M4F text / data / bss",
                  f"{arm['text']:,} / {arm['data']:,} / {arm['bss']:,}")
        t.add_row("Cortex-M4F code / rodata", f"{arm['code']:,} / {arm['rodata']:,}")
    elif arm:
        t.add_row("Cortex-M4F", safe_text(arm.get("skipped") or arm.get("error")))
    out.print(t)
