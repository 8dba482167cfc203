"""Rewrite table files of format navtool.table/1 as navtool.table/2, without re-solving.

    .venv/bin/python scripts/rehash_tables.py [TABLES_DIR]

Format /1 hashed only the arrays and stored wall-clock solve times; /2 hashes the
metadata and the arrays together and stores no clock readings (docs/table-format.md).
For every entry of TABLES_DIR/catalog.json (default: the shipped tables/), the old file
is read (no pickle), its arrays are checked against the old hash recorded in the file
and in the catalog, the table is written again through navtool.io.table_file (which
drops the wall-clock keys), and the catalog entry gets the new content hash. Files
already in format /2 are left as they are. The result is what `navtool tables build`
writes for the same solutions.
"""

from __future__ import annotations

import hashlib
import json
import sys
from pathlib import Path

import numpy as np

from navtool.core.grid import UniformGrid
from navtool.core.tables import CanonicalLeg, Table
from navtool.io.catalog_file import CATALOG_FORMAT
from navtool.io.table_file import TABLE_FORMAT, load_table, save_table

REPO = Path(__file__).resolve().parents[1]


def _old_arrays_sha256(g: np.ndarray, control: np.ndarray) -> str:
    h = hashlib.sha256()
    for arr in (g, control):
        h.update(np.ascontiguousarray(arr, dtype="<f4").tobytes())
    return h.hexdigest()


def rehash(directory: Path) -> int:
    catalog_path = directory / "catalog.json"
    catalog = json.loads(catalog_path.read_text(encoding="utf-8"))
    if catalog.get("format") != CATALOG_FORMAT:
        raise SystemExit(f"{catalog_path}: not a {CATALOG_FORMAT} catalog")
    changed = 0
    for entry in catalog["tables"]:
        path = directory / entry["file"]
        with np.load(path, allow_pickle=False) as npz:
            meta = json.loads(npz["meta"].tobytes().decode("utf-8"))
            g, control = npz["g"], npz["control"]
        if meta.get("format") == TABLE_FORMAT:
            load_table(path, entry["sha256"])  # already rewritten: must check out
            continue
        if meta.get("format") != "navtool.table/1":
            raise SystemExit(f"{path}: unknown format {meta.get('format')!r}")
        old = _old_arrays_sha256(g, control)
        if old != meta["sha256"] or old != entry["sha256"]:
            raise SystemExit(f"{path}: arrays do not match the recorded hash; rebuild it")
        gj = meta["grid"]
        grid = UniformGrid(tuple(gj["lower"]), tuple(gj["spacing"]), tuple(gj["count"]),
                           tuple(gj["periodic"]))
        leg = CanonicalLeg.from_json(meta["leg"])
        body = {k: v for k, v in meta.items() if k not in ("format", "sha256")}
        table = Table(leg, grid, g.astype(np.float64), control.astype(np.float64), body)
        entry["sha256"] = save_table(table, path)
        load_table(path, entry["sha256"])
        changed += 1
    catalog_path.write_text(json.dumps(catalog, indent=1, sort_keys=True) + "\n")
    return changed


if __name__ == "__main__":
    folder = Path(sys.argv[1]) if len(sys.argv) > 1 else REPO / "tables"
    print(f"rewrote {rehash(folder)} table file(s) in {folder}")
