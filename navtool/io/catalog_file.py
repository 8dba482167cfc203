"""The table catalog on disk: ``tables/catalog.json`` plus one ``.npz`` per table.

``catalog.json`` (format ``navtool.catalog/1``) lists for every table its id, file name,
its content hash (sha256 of the metadata and the arrays, see
:func:`navtool.io.table_file.table_sha256`), its canonical leg, resolution and estimated
error. Tables are loaded lazily, each checked against the hash the catalog records and
against the catalog's id and leg.
"""

from __future__ import annotations

import json
import logging
import os
import re
from dataclasses import dataclass, field
from pathlib import Path

from navtool.core.catalog import TableSpec, geometry_key, nearest_kappa
from navtool.core.tables import CanonicalLeg, Table
from navtool.errors import FormatError, TableError
from navtool.io.atomic import atomic_write_text
from navtool.io.reading import parse_json, quoted, read_capped
from navtool.io.table_file import TABLE_ID, canonical_leg_from_json, load_table

_HEX64 = re.compile(r"[0-9a-f]{64}")
_FILE_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]{0,250}\.npz")

_log = logging.getLogger(__name__)

__all__ = ["CATALOG_FORMAT", "CatalogEntry", "Catalog", "default_tables_dir"]

CATALOG_FORMAT = "navtool.catalog/1"


def default_tables_dir() -> Path:
    """``$NAVTOOL_TABLES`` if set, else the ``tables/`` folder of the source tree."""
    env = os.environ.get("NAVTOOL_TABLES")
    if env:
        return Path(env)
    return Path(__file__).resolve().parents[2] / "tables"


@dataclass(frozen=True)
class CatalogEntry:
    """One table of the catalog."""

    id: str
    file: str
    sha256: str
    leg: CanonicalLeg
    cells: int
    heading_cells: int
    error_estimate: float | None

    def to_json(self) -> dict:
        """JSON-ready form."""
        out = TableSpec(self.id, self.leg, self.cells, self.heading_cells).to_json()
        out.update({"file": self.file, "sha256": self.sha256,
                    "error_estimate": self.error_estimate})
        return out


@dataclass
class Catalog:
    """The catalog of one folder, with lazy, hash-checked table loading."""

    directory: Path
    entries: list[CatalogEntry]
    _cache: dict[str, Table] = field(default_factory=dict, repr=False)

    @classmethod
    def open(cls, directory: str | Path | None = None) -> Catalog:
        """Read and validate ``catalog.json`` of ``directory`` (default: shipped tables).

        Every entry's id, file name (a plain ``.npz`` name in the folder), sha256 (64
        lowercase hex digits), canonical leg and resolution is checked; ids are unique.
        """
        directory = Path(directory) if directory is not None else default_tables_dir()
        path = directory / "catalog.json"
        if not (path.exists() or path.is_symlink()):
            raise FormatError(
                "catalog not found (run `navtool tables build`)", file=str(path)
            )
        data = parse_json(read_capped(path, "catalog"), path, "catalog")
        if not isinstance(data, dict) or data.get("format") != CATALOG_FORMAT:
            raise FormatError(f"expected {CATALOG_FORMAT!r}", file=str(path), field="format")
        tables = data.get("tables")
        if not isinstance(tables, list):
            raise FormatError("expected a list", file=str(path), field="tables")
        entries = []
        seen: set[str] = set()
        for i, item in enumerate(tables):
            where = f"tables[{i}]"

            def fail(field: str, message: str, where=where) -> FormatError:
                return FormatError(message, file=str(path),
                                   field=f"{where}.{field}" if field else where)

            if not isinstance(item, dict):
                raise fail("", "expected an object")
            ident = item.get("id")
            if not isinstance(ident, str) or not TABLE_ID.fullmatch(ident):
                raise fail("id", f"expected a table id, got {quoted(ident, 40)}")
            if ident in seen:
                raise fail("id", f"duplicate id {ident!r}")
            seen.add(ident)
            file = item.get("file")
            if not isinstance(file, str) or not _FILE_NAME.fullmatch(file):
                raise fail("file", "expected a plain .npz file name in the catalog folder, "
                           f"got {quoted(file, 40)}")
            sha = item.get("sha256")
            if not isinstance(sha, str) or not _HEX64.fullmatch(sha):
                raise fail("sha256", "expected 64 lowercase hex digits")
            leg = canonical_leg_from_json(
                item.get("leg"), lambda f, m, fail=fail: fail(f"leg.{f}" if f else "leg", m))
            cells, heading = item.get("cells"), item.get("heading_cells", 0)
            for key, value, low in (("cells", cells, 1), ("heading_cells", heading, 0)):
                if isinstance(value, bool) or not isinstance(value, int) \
                        or not low <= value <= 1_000_000:
                    raise fail(key, f"expected an integer from {low} to 1000000")
            err = item.get("error_estimate")
            if err is not None and (isinstance(err, bool) or not isinstance(err, int | float)):
                raise fail("error_estimate", "expected a number or null")
            entries.append(CatalogEntry(ident, file, sha, leg, cells, heading,
                                        None if err is None else float(err)))
        return cls(directory, entries)

    def write(self) -> None:
        """Write ``catalog.json`` atomically."""
        data = {"format": CATALOG_FORMAT, "tables": [e.to_json() for e in self.entries]}
        atomic_write_text(self.directory / "catalog.json",
                          json.dumps(data, indent=1, sort_keys=True) + "\n")

    def entry(self, table_id: str) -> CatalogEntry:
        """The entry with id ``table_id``."""
        for e in self.entries:
            if e.id == table_id:
                return e
        raise TableError(f"no table {table_id!r} in the catalog",
                         file=str(self.directory / "catalog.json"))

    def load(self, table_id: str, expected_sha256: str | None = None) -> Table:
        """Load (once) and validate a table by id."""
        entry = self.entry(table_id)
        if expected_sha256 is not None and expected_sha256 != entry.sha256:
            raise TableError(
                f"table {table_id!r} in the catalog has sha256 {entry.sha256[:12]}…, "
                f"the plan expects {expected_sha256[:12]}… (rebuilt tables? re-plan)",
                file=str(self.directory / "catalog.json"),
            )
        if table_id not in self._cache:
            table = load_table(self.directory / entry.file, entry.sha256)
            if table.id != entry.id or table.leg != entry.leg:
                raise TableError(f"table file {entry.file} holds {table.id!r} on another "
                                 f"leg than the catalog's entry {entry.id!r}",
                                 file=str(self.directory / "catalog.json"))
            self._cache[table_id] = table
            _log.info("table %s: read %s (sha256 %s… verified)", table_id, entry.file,
                      entry.sha256[:12])
        else:
            _log.info("table %s: cache hit (already in memory)", table_id)
        return self._cache[table_id]

    def shapes(self, model: str, dim: int) -> list[CanonicalLeg]:
        """Distinct canonical geometries for a model (κ ignored), in catalog order."""
        seen: dict[tuple, CanonicalLeg] = {}
        for e in self.entries:
            if e.leg.model == model and e.leg.dim == dim:
                seen.setdefault(geometry_key(e.leg), e.leg)
        return list(seen.values())

    def select(self, shape: CanonicalLeg, kappa: float | None = None) -> tuple[CatalogEntry, float]:
        """The table for a geometry: exact for the integrator, nearest κ for the car.

        Returns the entry and κ_table/κ_leg (1.0 for the integrator).
        """
        key = geometry_key(shape)
        matches = [e for e in self.entries if geometry_key(e.leg) == key]
        if not matches:
            raise TableError("no table in the catalog has this geometry",
                             file=str(self.directory / "catalog.json"))
        if shape.model != "dubins":
            _log.debug("table %s: the one table of its geometry", matches[0].id)
            return matches[0], 1.0
        if kappa is None or not kappa > 0:
            raise ValueError("a car leg needs kappa > 0 to select a table")
        best, ratio = nearest_kappa([e.leg.kappa for e in matches], kappa)
        chosen = next(e for e in matches if e.leg.kappa == best)
        _log.info("table %s selected for κ = %.4g (nearest of %d, κ_table/κ_leg = %.3g)",
                  chosen.id, kappa, len(matches), ratio)
        return chosen, ratio
