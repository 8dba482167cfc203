"""``navtool export-nav2 PLAN -o DIR``: waypoints, path and keepout mask for Nav2 (ROS 2).

Writes the files of :mod:`navtool.io.nav2_export` into DIR, whole or not at all. The
mask lies on the grid of the mission's map; the mission is the file the plan names
(checked by its sha256), or ``--mission FILE`` when it has moved.
"""

from __future__ import annotations

from pathlib import Path

import click

from navtool.cli.options import json_option

__all__ = ["export_nav2"]


@click.command("export-nav2")
@click.argument("plan", type=click.Path(dir_okay=False, path_type=Path))
@click.option("-o", "--output", required=True, type=click.Path(path_type=Path),
              help="Folder for the Nav2 files (created).")
@click.option("--mission", "mission_file", type=click.Path(dir_okay=False, path_type=Path),
              default=None, help="The plan's mission file (default: the one the plan names).")
@click.option("--resolution", type=click.FloatRange(min=0, min_open=True), default=None,
              help="Mask cell side [m] for a mission without a map (default 0.05).")
@json_option("Print what was written as JSON.")
def export_nav2(plan: Path, output: Path, mission_file: Path | None,
                resolution: float | None, as_json: bool) -> None:
    """Write PLAN's waypoints, path and keepout mask as Nav2 files."""
    import navtool
    from navtool.cli.common import console, print_json, quiet

    summary = navtool.export_nav2(navtool.Plan.from_file(plan), output,
                                  mission=mission_file, resolution=resolution)
    if as_json:
        print_json(summary)
    elif not quiet():
        m = summary["mask"]
        console().print(f"wrote {len(summary['files'])} files to {output}: "
                        f"{summary['waypoints']} waypoints, keepout mask "
                        f"{m['cols']}×{m['rows']} at {m['resolution']:g} m "
                        f"({m['free_cells']:,} free cells)", markup=False, highlight=False)
