r"""Indoor maps as GeoJSON: obstacle or free-space polygons, in lon/lat or in metres.

A mission names the file with ``workspace.geojson = "office.geojson"``
(docs/mission-format.md). The file is a GeoJSON ``FeatureCollection`` (or one
``Feature``) whose features are ``Polygon`` or ``MultiPolygon`` (holes allowed); any
other geometry is an error, so nothing in the file is silently ignored.

Roles. A feature's ``properties.role`` is ``"obstacle"`` or ``"free"``; features without
one take ``workspace.geojson_role`` (default ``"obstacle"``). The workspace is the
mission's ``bounds`` if given, else the bounding box of all features; when free
features exist, everything in the workspace outside their union is an obstacle too
(so a file of rooms and corridors describes the free space), and obstacle features are
subtracted from it as well.

Coordinate reference (the ``crs`` rule):

* no ``crs`` member — RFC 7946: WGS 84 longitude, latitude in degrees;
* ``"crs": {"type": "name", "properties": {"name": N}}`` (the GeoJSON 2008 member) with
  N one of :data:`LONLAT_CRS_NAMES` — the same; with N = ``"navtool:metres"`` — plain
  metres, x east and y north, used as they are (the mission's own frame);
* any other ``crs`` is an error (reproject to lon/lat or to metres first).

Projection of lon/lat. Points (λ, φ) are mapped to the local east-north-up tangent
plane of the WGS 84 ellipsoid at the origin (λ₀, φ₀) (height 0): geodetic → Earth-
centred Cartesian (a = 6 378 137 m, f = 1/298.257223563),

.. math:: X = N(φ)\cos φ\cos λ,\; Y = N(φ)\cos φ\sin λ,\; Z = N(φ)(1 − e^2)\sin φ,
          \quad N(φ) = a/\sqrt{1 − e^2\sin^2 φ},

then x = east, y = north components of (X, Y, Z) − (X₀, Y₀, Z₀) (the up component is
dropped: the plane is tangent at the origin, and over the :data:`MAX_LONLAT_EXTENT`
allowed its horizontal distortion is below 1e-5 relative). The origin is
``workspace.geojson_origin = [lon, lat]``, default the south-west corner (least lon,
least lat) of the features' bounding box; mission coordinates (start, goal, bounds)
are metres in that frame.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import shapely

from navtool.errors import FormatError, InputError

__all__ = [
    "LONLAT_CRS_NAMES",
    "METRES_CRS_NAME",
    "MAX_LONLAT_EXTENT",
    "GeoJSONMap",
    "lonlat_to_enu",
    "load_geojson_map",
    "geojson_from_mission",
]

LONLAT_CRS_NAMES = ("urn:ogc:def:crs:OGC:1.3:CRS84", "urn:ogc:def:crs:OGC::CRS84",
                    "http://www.opengis.net/def/crs/OGC/1.3/CRS84", "EPSG:4326",
                    "urn:ogc:def:crs:EPSG::4326")
METRES_CRS_NAME = "navtool:metres"
#: Largest span (m) of a lon/lat map: 20 km.
MAX_LONLAT_EXTENT = 20_000.0
_MAX_BYTES = 64 * 2**20

_A = 6378137.0
_F = 1.0 / 298.257223563
_E2 = _F * (2.0 - _F)


@dataclass(frozen=True, eq=False)
class GeoJSONMap:
    """Polygons read from a GeoJSON file, in metres.

    Attributes
    ----------
    source
        The file.
    obstacles
        Union of the obstacle features (may be empty).
    free
        Union of the free-space features, or ``None`` when there are none.
    crs
        ``"lonlat"`` or ``"metres"``.
    origin
        (lon, lat) of the projection origin (lon/lat files), else ``None``.
    """

    source: Path
    obstacles: shapely.MultiPolygon
    free: shapely.MultiPolygon | None
    crs: str
    origin: tuple[float, float] | None

    def extent(self) -> shapely.Polygon:
        """Bounding box of all features."""
        parts = [g for g in (self.obstacles, self.free) if g is not None and not g.is_empty]
        return shapely.box(*shapely.union_all(parts).bounds)

    def obstacle_geometry(self, workspace: shapely.Polygon) -> shapely.MultiPolygon:
        """Everything blocked inside ``workspace``: obstacles and the complement of free."""
        blocked = self.obstacles
        if self.free is not None:
            blocked = shapely.union(blocked, shapely.difference(workspace, self.free))
        blocked = shapely.intersection(blocked, workspace)
        return _multipolygon(blocked)


def _multipolygon(geom) -> shapely.MultiPolygon:
    parts = [g for g in shapely.get_parts(geom) if isinstance(g, shapely.Polygon)
             and not g.is_empty and g.area > 0]
    return shapely.MultiPolygon(parts)


def lonlat_to_enu(lonlat: np.ndarray, origin: tuple[float, float]) -> np.ndarray:
    """WGS 84 (lon, lat) degrees ``(N, 2)`` → local east, north metres at ``origin``."""
    p = np.atleast_2d(np.asarray(lonlat, dtype=float))

    def ecef(lon, lat):
        lam, phi = np.radians(lon), np.radians(lat)
        n = _A / np.sqrt(1.0 - _E2 * np.sin(phi) ** 2)
        return (n * np.cos(phi) * np.cos(lam), n * np.cos(phi) * np.sin(lam),
                n * (1.0 - _E2) * np.sin(phi))

    x, y, z = ecef(p[:, 0], p[:, 1])
    x0, y0, z0 = ecef(np.float64(origin[0]), np.float64(origin[1]))
    dx, dy, dz = x - x0, y - y0, z - z0
    lam0, phi0 = math.radians(origin[0]), math.radians(origin[1])
    east = -math.sin(lam0) * dx + math.cos(lam0) * dy
    north = (-math.sin(phi0) * math.cos(lam0) * dx - math.sin(phi0) * math.sin(lam0) * dy
             + math.cos(phi0) * dz)
    return np.column_stack([east, north])


def _fail(path: Path, field: str | None, message: str) -> FormatError:
    return FormatError(message, file=str(path), field=field)


def _ring(path: Path, ring, where: str) -> np.ndarray:
    if not isinstance(ring, list) or len(ring) < 4:
        raise _fail(path, where, "expected a closed ring of at least 4 positions")
    out = []
    for k, pos in enumerate(ring):
        if not (isinstance(pos, list) and len(pos) in (2, 3) and all(
                isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)
                for v in pos)):
            raise _fail(path, f"{where}[{k}]", "expected a position [x, y] of finite "
                        "numbers")
        out.append(pos[:2])
    arr = np.asarray(out, dtype=float)
    if not np.array_equal(arr[0], arr[-1]):
        raise _fail(path, where, "ring is not closed (first and last positions differ)")
    return arr


def _polygons(path: Path, geom, where: str) -> list[list[np.ndarray]]:
    if not isinstance(geom, dict):
        raise _fail(path, where, "expected a geometry object")
    kind = geom.get("type")
    coords = geom.get("coordinates")
    if kind == "Polygon":
        polys = [coords]
    elif kind == "MultiPolygon":
        if not isinstance(coords, list):
            raise _fail(path, f"{where}.coordinates", "expected a list of polygons")
        polys = coords
    else:
        raise _fail(path, f"{where}.type", f"geometry {kind!r} is not supported; expected "
                    "Polygon or MultiPolygon (give walls and furniture as polygons)")
    out = []
    for i, rings in enumerate(polys):
        w = f"{where}.coordinates" + (f"[{i}]" if kind == "MultiPolygon" else "")
        if not isinstance(rings, list) or not rings:
            raise _fail(path, w, "expected a list of rings (exterior, then holes)")
        out.append([_ring(path, r, f"{w}[{k}]") for k, r in enumerate(rings)])
    return out


def load_geojson_map(path: str | Path, *, origin: tuple[float, float] | None = None,
                     default_role: str = "obstacle") -> GeoJSONMap:
    """Read a GeoJSON indoor map (module docstring: roles, ``crs``, projection).

    Parameters
    ----------
    path
        The ``.geojson`` / ``.json`` file.
    origin
        (lon, lat) of the projection origin for lon/lat files (default: the south-west
        corner of the features' bounding box); an error for a file in metres.
    default_role
        Role of features without ``properties.role``: ``"obstacle"`` or ``"free"``.

    Returns
    -------
    GeoJSONMap
        The polygons in metres.

    Raises
    ------
    InputError
        Unreadable or malformed file, an unknown ``crs``, unsupported geometry,
        invalid polygons (named by feature index), lon/lat out of range or spanning
        more than :data:`MAX_LONLAT_EXTENT`.
    """
    from navtool.io.reading import parse_json, read_capped

    path = Path(path)
    # a regular file, read with a cap; strict JSON (docs/hostile-input.md)
    doc = parse_json(read_capped(path, "GeoJSON map", _MAX_BYTES), path, "GeoJSON map")
    if not isinstance(doc, dict) or doc.get("type") not in ("FeatureCollection", "Feature"):
        raise _fail(path, "type", "expected a GeoJSON FeatureCollection or Feature")
    crs = _crs(path, doc.get("crs"))
    features = doc.get("features") if doc["type"] == "FeatureCollection" else [doc]
    if not isinstance(features, list) or not features:
        raise _fail(path, "features", "expected a non-empty list of features")
    parts: dict[str, list[shapely.Polygon]] = {"obstacle": [], "free": []}
    rings_by_feature = []
    for k, feat in enumerate(features):
        where = f"features[{k}]" if doc["type"] == "FeatureCollection" else "(feature)"
        if not isinstance(feat, dict) or feat.get("type") != "Feature":
            raise _fail(path, where, "expected a Feature object")
        props = feat.get("properties") or {}
        if not isinstance(props, dict):
            raise _fail(path, f"{where}.properties", "expected an object or null")
        role = props.get("role", default_role)
        if role not in ("obstacle", "free"):
            raise _fail(path, f"{where}.properties.role",
                        f"expected 'obstacle' or 'free', got {str(role)[:40]!r}")
        rings_by_feature.append((where, role, _polygons(path, feat.get("geometry"),
                                                        f"{where}.geometry")))
    if crs == "lonlat":
        allpts = np.vstack([r for _, _, polys in rings_by_feature for p in polys for r in p])
        if np.any(np.abs(allpts[:, 0]) > 180) or np.any(np.abs(allpts[:, 1]) > 90):
            raise _fail(path, "crs", "coordinates outside lon [-180, 180], lat [-90, 90]; "
                        "a map in metres needs \"crs\": {\"type\": \"name\", "
                        f"\"properties\": {{\"name\": \"{METRES_CRS_NAME}\"}}}}")
        if origin is None:
            origin = (float(allpts[:, 0].min()), float(allpts[:, 1].min()))
        enu = lonlat_to_enu(allpts, origin)
        span = float(np.max(np.ptp(enu, axis=0)))
        if span > MAX_LONLAT_EXTENT:
            raise _fail(path, None, f"the features span {span / 1000:.1f} km; a lon/lat "
                        f"map may span at most {MAX_LONLAT_EXTENT / 1000:g} km (the "
                        "tangent-plane projection is for buildings and sites)")
    elif origin is not None:
        raise InputError("geojson_origin applies to lon/lat files; this one is in metres",
                         file=str(path), field="crs")

    def project(xy: np.ndarray) -> np.ndarray:
        return lonlat_to_enu(xy, origin) if crs == "lonlat" else xy

    for where, role, polys in rings_by_feature:
        for i, rings in enumerate(polys):
            poly = shapely.Polygon(project(rings[0]), [project(r) for r in rings[1:]])
            if not poly.is_valid or poly.area <= 0:
                raise _fail(path, f"{where}.geometry", f"polygon {i} is not valid "
                            f"({shapely.is_valid_reason(poly)})")
            parts[role].append(poly)
    obstacles = _multipolygon(shapely.union_all(parts["obstacle"])) if parts["obstacle"] \
        else shapely.MultiPolygon()
    free = _multipolygon(shapely.union_all(parts["free"])) if parts["free"] else None
    return GeoJSONMap(path, obstacles, free, crs,
                      None if origin is None else (float(origin[0]), float(origin[1])))


def _crs(path: Path, crs) -> str:
    if crs is None:
        return "lonlat"
    name = crs.get("properties", {}).get("name") if isinstance(crs, dict) and \
        crs.get("type") == "name" and isinstance(crs.get("properties"), dict) else None
    if name in LONLAT_CRS_NAMES:
        return "lonlat"
    if name == METRES_CRS_NAME:
        return "metres"
    shown = str(name)[:60] if name is not None else "not a named crs"
    raise _fail(path, "crs", f"unsupported crs ({shown}); expected no crs (lon/lat, RFC "
                f"7946), {LONLAT_CRS_NAMES[0]!r}, 'EPSG:4326' or {METRES_CRS_NAME!r}")


def geojson_from_mission(ck, ws: dict, mission_path: Path) -> GeoJSONMap:
    """Read the ``workspace.geojson*`` keys of a mission (used by navtool.io.mission).

    ``ck`` is the mission reader's checker (typed access raising InputError with the
    dotted key); errors in the GeoJSON file are reported as ``workspace.geojson``.
    """
    rel = ck.string(ws["geojson"], "workspace.geojson")
    path = Path(rel) if Path(rel).is_absolute() else mission_path.parent / rel
    if not path.is_file():
        raise ck.fail("workspace.geojson", f"GeoJSON file {path} does not exist")
    origin = None
    if "geojson_origin" in ws:
        v = ck.vector(ws["geojson_origin"], "workspace.geojson_origin", 2, " (lon, lat)")
        if abs(v[0]) > 180 or abs(v[1]) > 90:
            raise ck.fail("workspace.geojson_origin", f"expected lon in [-180, 180] and "
                          f"lat in [-90, 90], got {v.tolist()}")
        origin = (float(v[0]), float(v[1]))
    role = ck.string(ws.get("geojson_role", "obstacle"), "workspace.geojson_role")
    if role not in ("obstacle", "free"):
        raise ck.fail("workspace.geojson_role", f"expected 'obstacle' or 'free', got "
                      f"{role[:40]!r}")
    try:
        return load_geojson_map(path, origin=origin, default_role=role)
    except InputError as exc:
        raise InputError(f"bad GeoJSON map: {exc}", file=str(mission_path),
                         field="workspace.geojson") from exc
