"""The table catalog on disk: ``tables/catalog.json`` plus one ``.npz`` per table.

``catalog.json`` (format ``navtool.catalog/1``) lists for every table its id, file name,
the sha256 of its arrays, its canonical leg, resolution and estimated error. Tables are
loaded lazily, each checked against the hash the catalog records.
"""

from __future__ import annotations

import json
import logging
import os
from dataclasses import dataclass, field
from pathlib import Path

from navtool.core.catalog import TableSpec, geometry_key, nearest_kappa
from navtool.core.tables import CanonicalLeg, Table
from navtool.errors import FormatError, TableError
from navtool.io.atomic import atomic_write_text
from navtool.io.table_file import load_table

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
        """Read and validate ``catalog.json`` of ``directory`` (default: shipped tables)."""
        directory = Path(directory) if directory is not None else default_tables_dir()
        path = directory / "catalog.json"
        if not path.is_file():
            raise FormatError(
                "catalog not found (run `navtool tables build`)", file=str(path)
            )
        try:
            data = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise FormatError(f"not valid JSON ({exc})", file=str(path)) from None
        if not isinstance(data, dict) or data.get("format") != CATALOG_FORMAT:
            raise FormatError(f"expected {CATALOG_FORMAT!r}", file=str(path), field="format")
        tables = data.get("tables")
        if not isinstance(tables, list):
            raise FormatError("expected a list", file=str(path), field="tables")
        entries = []
        for i, item in enumerate(tables):
            where = f"tables[{i}]"
            try:
                entries.append(
                    CatalogEntry(
                        id=str(item["id"]),
                        file=str(item["file"]),
                        sha256=str(item["sha256"]),
                        leg=CanonicalLeg.from_json(item["leg"]),
                        cells=int(item["cells"]),
                        heading_cells=int(item.get("heading_cells", 0)),
                        error_estimate=(
                            None if item.get("error_estimate") is None
                            else float(item["error_estimate"])
                        ),
                    )
                )
            except (KeyError, TypeError, ValueError) as exc:
                raise FormatError(f"invalid entry ({exc})", file=str(path), field=where) from None
            if "/" in entries[-1].file or entries[-1].file.startswith("."):
                raise FormatError("file must be a plain name", file=str(path), field=where)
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
            self._cache[table_id] = load_table(self.directory / entry.file, entry.sha256)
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
