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

import os
import shutil
import tempfile
from pathlib import Path

import click

__all__ = ["export_firmware", "write_directory_atomically"]


def write_directory_atomically(files: dict[str, str], output: Path) -> None:
    """Write ``files`` into ``output`` so that no file is ever half written.

    The files are written into a temporary folder ``.NAME.*`` beside ``output`` first; a
    new ``output`` is that folder renamed (with the usual permissions, 0777 & ~umask),
    an existing one receives the files by atomic renames, done with SIGINT/SIGTERM held
    back so an interruption leaves either all old or all new files. The temporary
    folder is removed on every exit, :class:`navtool.errors.Interrupted` included.

    Raises
    ------
    navtool.errors.InputError
        ``output`` breaks the output rule of :mod:`navtool.io.outputs`, or cannot be
        written.
    """
    from navtool.errors import InputError
    from navtool.io.atomic import current_umask, signals_deferred
    from navtool.io.outputs import check_output_folder

    output = check_output_folder(output, option="-o", names=files)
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
            for name, text in files.items():
                path = staging / name
                with open(path, "w", encoding="ascii", newline="\n") as fh:
                    fh.write(text)
                    fh.flush()
                    os.fsync(fh.fileno())
                os.chmod(path, 0o666 & ~umask)
            os.chmod(staging, 0o777 & ~umask)  # mkdtemp makes 0700 folders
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
            shutil.rmtree(staging, ignore_errors=True)


@click.command("export-firmware")
@click.argument("plan", type=click.Path(dir_okay=False, path_type=Path))
@click.option("-o", "--output", required=True, type=click.Path(path_type=Path),
              help="Folder for navtool_controller.h/.c and README.md (created).")
@click.option("--quantize", type=click.Choice(["u16"]), default=None,
              help="Store control fields as uint16 with a per-field scale and offset.")
@click.option("--json", "as_json", is_flag=True, help="Print the figures as JSON.")
@click.option("--no-measure", is_flag=True,
              help="Do not compile to measure code size and time per step.")
@click.option("--tables", "tables_dir", type=click.Path(file_okay=False, path_type=Path),
              default=None, help="Catalog folder (default: $NAVTOOL_TABLES or the shipped "
                                 "tables/).")
def export_firmware(plan: Path, output: Path, quantize: str | None, as_json: bool,
                    no_measure: bool, tables_dir: Path | None) -> None:
    """Write the controller of PLAN as C99 (no heap, no I/O, tables in flash)."""
    from navtool.cli.common import quiet
    from navtool.firmware.figures import firmware_figures
    from navtool.firmware.generate import OUTPUT_FILES, generate_firmware
    from navtool.io.outputs import check_output_folder
    from navtool.io.plan_file import load_placed_legs, plan_sha256

    check_output_folder(output, option="-o", names=OUTPUT_FILES)
    plan_data, _model, rate, legs = load_placed_legs(plan, tables_dir)
    mission = plan_data.get("mission", {})
    name = mission.get("name") if isinstance(mission, dict) else None
    note = f"plan {plan.name}, sha256 {plan_sha256(plan)[:16]}"
    files = generate_firmware(legs, control_rate=rate, quantize=quantize,
                              mission_name=str(name or plan.stem), source_note=note)
    write_directory_atomically(files, output)
    fig = firmware_figures(legs, files, quantize, measure=not no_measure)
    fig["output"] = str(output)
    fig["files"] = sorted(files)
    if as_json:
        from navtool.cli.common import print_json

        print_json(fig)
        return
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
