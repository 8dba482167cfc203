"""GeoJSON indoor maps: obstacle and free-space polygons, lon/lat and metres, errors.

Checked against missions written with explicit primitives (the same free space), the
projection against the WGS 84 radii of curvature computed here, and end to end through
the planner and the independent plan checker.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import shapely
from plan_checks import assert_plan_ok

from navtool.errors import InputError
from navtool.io.catalog_file import Catalog
from navtool.io.geojson_map import load_geojson_map, lonlat_to_enu
from navtool.io.maps import load_nav2_map, occupancy_to_geometry
from navtool.io.mission import load_mission
from navtool.planning import plan_mission

REPO = Path(__file__).resolve().parents[1]
METRES = {"type": "name", "properties": {"name": "navtool:metres"}}

MISSION = """format = "navtool.mission/1"
name = "geojson"

[workspace]
{workspace}
clearance = 0.1

[vehicle]
model = "single-integrator"
sigma = 0.1
input_bound = 1.0
control_rate = 20.0

[mission]
start = {start}
goal = {goal}
goal_radius = 0.2

[planner]
name = "rrtconnect"
iterations = 2000
"""


def feature(rings, role=None, multi=False):
    geom = {"type": "MultiPolygon" if multi else "Polygon", "coordinates": rings}
    props = {} if role is None else {"role": role}
    return {"type": "Feature", "properties": props, "geometry": geom}


def square(x0, y0, x1, y1):
    return [[[x0, y0], [x1, y0], [x1, y1], [x0, y1], [x0, y0]]]


def write(folder: Path, name: str, features, crs=METRES) -> Path:
    doc = {"type": "FeatureCollection", "features": features}
    if crs is not None:
        doc["crs"] = crs
    path = folder / name
    path.write_text(json.dumps(doc))
    return path


def mission(folder: Path, workspace: str, start=(1.0, 1.0), goal=(9.0, 9.0),
            name="m.toml") -> Path:
    path = folder / name
    path.write_text(MISSION.format(workspace=workspace, start=list(start), goal=list(goal)))
    return path


def same_free_space(a, b, lo, hi, n=4000, seed=1):
    pts = np.random.default_rng(seed).uniform(lo, hi, size=(n, 2))
    fa, fb = a.free_space().is_free(pts), b.free_space().is_free(pts)
    np.testing.assert_array_equal(fa, fb)
    assert 0.2 < fa.mean() < 0.98


def test_obstacles_in_metres_equal_explicit_boxes(tmp_path):
    write(tmp_path, "o.geojson", [feature(square(3, 3, 5, 6)),
                                  feature(square(6, 1, 7, 4), role="obstacle")])
    a = load_mission(mission(tmp_path, 'geojson = "o.geojson"\nbounds = [[0, 0], [10, 10]]'))
    b = load_mission(mission(tmp_path, "bounds = [[0, 0], [10, 10]]\nobstacles = ["
                             "{ box = { min = [3, 3], max = [5, 6] } },"
                             "{ box = { min = [6, 1], max = [7, 4] } } ]", name="b.toml"))
    assert a.map_path == tmp_path / "o.geojson" and a.vector_map.crs == "metres"
    same_free_space(a, b, (0, 0), (10, 10))


def test_free_space_polygons_make_everything_else_an_obstacle(tmp_path):
    # two rooms joined by a corridor, drawn as free space (default role "free")
    rooms = [feature(square(0, 0, 4, 4)), feature(square(6, 6, 10, 10)),
             feature([[[3, 3], [7, 6], [6.5, 6.7], [2.5, 3.7], [3, 3]]])]
    write(tmp_path, "f.geojson", rooms)
    a = load_mission(mission(tmp_path, 'geojson = "f.geojson"\ngeojson_role = "free"'))
    free = shapely.union_all([shapely.box(0, 0, 4, 4), shapely.box(6, 6, 10, 10),
                              shapely.Polygon([(3, 3), (7, 6), (6.5, 6.7), (2.5, 3.7)])])
    blocked = shapely.box(0, 0, 10, 10).difference(free)
    assert a.bounds.tolist() == [[0, 0], [10, 10]]
    assert a.map_geometry.area == pytest.approx(blocked.area, rel=1e-12)
    pts = np.random.default_rng(2).uniform(0, 10, size=(3000, 2))
    want = shapely.contains_xy(free.buffer(-0.1), pts[:, 0], pts[:, 1])
    near = np.abs(shapely.distance(free.boundary, shapely.points(pts)) - 0.1) < 1e-9
    got = a.free_space().is_free(pts)
    np.testing.assert_array_equal(got[~near], want[~near])
    # an obstacle feature inside a free room is subtracted from it
    write(tmp_path, "g.geojson", rooms + [feature(square(1, 1, 2, 2), role="obstacle")])
    g = load_mission(mission(tmp_path, 'geojson = "g.geojson"\ngeojson_role = "free"',
                             start=(0.5, 0.5), name="g.toml"))
    assert not g.free_space().is_free(np.array([[1.5, 1.5]]))[0]
    assert g.map_geometry.area == pytest.approx(blocked.area + 1.0, rel=1e-12)


def test_the_office_map_as_geojson_equals_the_map(tmp_path):
    office = load_nav2_map(REPO / "missions" / "maps" / "office.yaml")
    geom = occupancy_to_geometry(office)
    feats = []
    for poly in shapely.get_parts(geom):
        rings = [np.asarray(poly.exterior.coords).tolist()]
        rings += [np.asarray(r.coords).tolist() for r in poly.interiors]
        feats.append(feature(rings))
    write(tmp_path, "office.geojson", feats)
    ws = f"bounds = [[0.0, 0.0], [{office.cols * 0.05!r}, {office.rows * 0.05!r}]]"
    a = load_mission(mission(tmp_path, 'geojson = "office.geojson"\n' + ws,
                             start=(0.8, 2.4), goal=(11.0, 7.2)))
    b = load_mission(mission(tmp_path, f'map = "{REPO / "missions" / "maps" / "office.yaml"}"',
                             start=(0.8, 2.4), goal=(11.0, 7.2), name="map.toml"))
    same_free_space(a, b, (0, 0), (12, 8))


def test_lonlat_projection_matches_the_wgs84_radii():
    a, f = 6378137.0, 1 / 298.257223563
    e2 = f * (2 - f)
    for lat in (0.0, 47.37, -33.9, 70.0):
        phi = math.radians(lat)
        n = a / math.sqrt(1 - e2 * math.sin(phi) ** 2)          # prime vertical
        m = a * (1 - e2) / (1 - e2 * math.sin(phi) ** 2) ** 1.5  # meridian
        d = 1e-5  # degrees: ~1 m
        to_east, to_north = lonlat_to_enu(np.array([[8.5 + d, lat], [8.5, lat + d]]),
                                          (8.5, lat))
        assert to_east[0] == pytest.approx(n * math.cos(phi) * math.radians(d), rel=1e-6)
        assert abs(to_east[1]) < 1e-6  # the plane's curvature drop: ~ d²/2R
        assert to_north[1] == pytest.approx(m * math.radians(d), rel=1e-6)
        assert abs(to_north[0]) < 1e-9  # same meridian: no east component
    # 100 m squares stay 100 m squares to 1e-5 relative
    ex = 100 / (6378137.0 * math.cos(math.radians(47.37)) * math.pi / 180)
    pts = lonlat_to_enu(np.array([[8.5, 47.37], [8.5 + ex, 47.37]]), (8.5, 47.37))
    assert pts[1, 0] == pytest.approx(100.0, rel=2e-3)


def test_lonlat_file_default_origin_is_the_south_west_corner(tmp_path):
    lon0, lat0 = 8.5400, 47.3700
    dlon, dlat = 2e-4, 1e-4  # ~15 m x 11 m
    box = [[[lon0, lat0], [lon0 + dlon, lat0], [lon0 + dlon, lat0 + dlat],
            [lon0, lat0 + dlat], [lon0, lat0]]]
    pillar = [[[lon0 + 8e-5, lat0 + 4e-5], [lon0 + 1e-4, lat0 + 4e-5],
               [lon0 + 1e-4, lat0 + 6e-5], [lon0 + 8e-5, lat0 + 6e-5], [lon0 + 8e-5, lat0 + 4e-5]]]
    path = write(tmp_path, "site.geojson", [feature(box, role="free"), feature(pillar)],
                 crs=None)
    gm = load_geojson_map(path)
    assert gm.crs == "lonlat" and gm.origin == (lon0, lat0)
    x0, y0, x1, y1 = gm.extent().bounds
    assert (x0, y0) == (pytest.approx(0.0, abs=1e-6), pytest.approx(0.0, abs=1e-6))
    want = lonlat_to_enu(np.array([[lon0 + dlon, lat0 + dlat]]), (lon0, lat0))[0]
    assert x1 == pytest.approx(max(want[0], lonlat_to_enu(
        np.array([[lon0 + dlon, lat0]]), (lon0, lat0))[0, 0]))
    assert y1 == pytest.approx(want[1], rel=1e-9)
    # an explicit origin shifts the frame; the same file in EPSG:4326 reads the same
    other = load_geojson_map(path, origin=(lon0 - 1e-4, lat0))
    corners = lonlat_to_enu(np.asarray(box[0]), (lon0 - 1e-4, lat0))
    assert other.extent().bounds[:2] == pytest.approx(tuple(corners.min(axis=0)), abs=1e-9)
    assert other.extent().bounds[0] == pytest.approx(7.55, abs=0.01)  # 1e-4° east at 47.37°N
    epsg = write(tmp_path, "epsg.geojson", [feature(box, role="free"), feature(pillar)],
                 crs={"type": "name", "properties": {"name": "EPSG:4326"}})
    assert load_geojson_map(epsg).obstacles.equals(gm.obstacles)


def test_geojson_mission_plans_and_passes_the_check(tmp_path):
    write(tmp_path, "rooms.geojson", [
        feature(square(0, 0, 4, 3), role="free"), feature(square(3, 1, 7, 2), role="free"),
        feature(square(6, 0, 10, 3), role="free"), feature(square(8, 1.8, 8.6, 2.4))])
    path = mission(tmp_path, 'geojson = "rooms.geojson"', start=(1.0, 1.5), goal=(9.0, 0.8))
    m = load_mission(path)
    result = plan_mission(m, Catalog.open())
    assert_plan_ok(result.plan, m)
    assert len(result.plan["legs"]) >= 2


@pytest.mark.parametrize("body, workspace, needle", [
    ({"type": "FeatureCollection", "crs": {"type": "name", "properties": {
        "name": "EPSG:32632"}}, "features": [feature(square(0, 0, 1, 1))]}, "",
     "crs: unsupported crs (EPSG:32632)"),
    ({"type": "FeatureCollection", "crs": METRES, "features": [
        {"type": "Feature", "properties": {}, "geometry": {
            "type": "LineString", "coordinates": [[0, 0], [1, 1]]}}]}, "",
     "features[0].geometry.type: geometry 'LineString' is not supported"),
    ({"type": "FeatureCollection", "crs": METRES, "features": [
        feature([[[0, 0], [2, 2], [2, 0], [0, 2], [0, 0]]])]}, "",
     "features[0].geometry: polygon 0 is not valid (Self-intersection"),
    ({"type": "FeatureCollection", "features": [feature(square(0, 0, 500, 400))]}, "",
     "crs: coordinates outside lon [-180, 180]"),
    ({"type": "FeatureCollection", "crs": METRES, "features": [
        feature(square(0, 0, 10, 10), role="wall")]}, "",
     "features[0].properties.role: expected 'obstacle' or 'free', got 'wall'"),
    ({"type": "FeatureCollection", "crs": METRES, "features": [
        feature([[[0, 0], [10, 0], [10, 10], [0, 10]]])]}, "",
     "ring is not closed"),
    ({"type": "FeatureCollection", "crs": METRES, "features": [
        feature(square(0, 0, 10, 10), role="free")]}, "geojson_origin = [8.0, 47.0]",
     "geojson_origin applies to lon/lat files"),
    ({"type": "FeatureCollection", "features": []}, "", "features: expected a non-empty"),
    ({"type": "Topology"}, "", "type: expected a GeoJSON FeatureCollection"),
])
def test_bad_geojson_is_one_line_naming_the_field(tmp_path, body, workspace, needle):
    (tmp_path / "bad.geojson").write_text(json.dumps(body))
    path = mission(tmp_path, 'geojson = "bad.geojson"\n' + workspace)
    with pytest.raises(InputError) as info:
        load_mission(path)
    msg = str(info.value)
    assert msg.startswith(f"{path}: workspace.geojson: bad GeoJSON map: ")
    assert needle in msg and "\n" not in msg


def test_mission_key_errors(tmp_path):
    write(tmp_path, "o.geojson", [feature(square(3, 3, 5, 6))])
    office = REPO / "missions" / "maps" / "office.yaml"
    cases = [
        (f'geojson = "o.geojson"\nmap = "{office}"', "workspace.geojson: give workspace.map"),
        ('geojson_role = "free"\nbounds = [[0, 0], [10, 10]]',
         "workspace.geojson_role: only allowed together with workspace.geojson"),
        ('geojson = "o.geojson"\ngeojson_role = "rooms"', "expected 'obstacle' or 'free'"),
        ('geojson = "nope.geojson"', "does not exist"),
        ('geojson = "o.geojson"\ngeojson_origin = [200.0, 0.0]', "expected lon in"),
    ]
    for k, (ws, needle) in enumerate(cases):
        with pytest.raises(InputError) as info:
            load_mission(mission(tmp_path, ws, name=f"e{k}.toml"))
        assert needle in str(info.value), str(info.value)
    (tmp_path / "notjson.geojson").write_text("{")
    with pytest.raises(InputError, match="not valid JSON"):
        load_mission(mission(tmp_path, 'geojson = "notjson.geojson"', name="nj.toml"))
