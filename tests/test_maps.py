"""Map readers: Nav2 YAML + PGM and MovingAI, classification, exact geometry, errors."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import shapely
from conftest import MAPS

from navtool.errors import FormatError, InputError
from navtool.io.maps import (
    FREE,
    OCCUPIED,
    UNKNOWN,
    OccupancyGrid,
    blocked_rectangles,
    load_map,
    load_movingai_map,
    load_movingai_scen,
    load_nav2_map,
    movingai_cell_center,
    occupancy_to_geometry,
    read_pgm,
)

TB3 = MAPS / "turtlebot3_world" / "map.yaml"
DEPOT = MAPS / "nav2_depot" / "depot.yaml"
ARENA = MAPS / "movingai_arena" / "arena.map"
ARENA_SCEN = MAPS / "movingai_arena" / "arena.map.scen"

# the maps in ../shared/maps beside the clone; every reader is also tested on maps the
# project generates (the ``generated_maps`` fixture), so a clone without them tests all
needs_maps = pytest.mark.skipif(not MAPS.is_dir(),
                                reason="../shared/maps not present beside the clone")


def raw_p5(path: Path) -> np.ndarray:
    """Independent P5 reader: the last width*height bytes (8-bit, no trailing data)."""
    data = path.read_bytes()
    tokens = [t for t in data[:200].split(b"\n") if not t.startswith(b"#")]
    w, h = map(int, tokens[1].split())
    return np.frombuffer(data[-w * h:], dtype=np.uint8).reshape(h, w)


def rule(value: int, occ_t: float, free_t: float) -> int:
    """The Nav2 trinary rule for one 8-bit pixel (negate 0)."""
    p = (255 - value) / 255
    if p > occ_t:
        return OCCUPIED
    if p < free_t:
        return FREE
    return UNKNOWN


@pytest.mark.parametrize("yaml_path, image, occ_t, free_t, origin", [
    pytest.param(TB3, "map.pgm", 0.65, 0.196, (-10.0, -10.0), marks=needs_maps),
    pytest.param(DEPOT, "depot.pgm", 0.65, 0.25, (0.0, 0.0), marks=needs_maps),
    ("office", "office.pgm", 0.65, 0.196, (0.0, 0.0)),
    ("cluttered", "cluttered-7.pgm", 0.65, 0.196, (0.0, 0.0)),
])
def test_nav2_classification_matches_rule(yaml_path, image, occ_t, free_t, origin,
                                          generated_maps):
    yaml_path = generated_maps.get(yaml_path, yaml_path)
    grid = load_nav2_map(yaml_path)
    img = raw_p5(yaml_path.parent / image)
    h, w = img.shape
    assert grid.data.shape == (h, w)
    assert grid.resolution == 0.05
    assert grid.origin[:2] == origin
    assert len(np.unique(grid.data)) >= 2
    expected = np.vectorize(lambda v: rule(int(v), occ_t, free_t))(img)[::-1]
    np.testing.assert_array_equal(grid.data, expected)
    # cell counts straight from the pixel values
    for value in np.unique(img):
        n = int(np.sum(img == value))
        assert int(np.sum(grid.data == rule(int(value), occ_t, free_t))) >= n
    assert grid.data.size == h * w
    # a few pixels by hand: image (x, y) with y from the top is row h - 1 - y
    rng = np.random.default_rng(7)
    for x, y in zip(rng.integers(0, w, 20), rng.integers(0, h, 20), strict=True):
        assert grid.data[h - 1 - y, x] == rule(int(img[y, x]), occ_t, free_t)


@needs_maps
def test_turtlebot_counts():
    grid = load_nav2_map(TB3)
    img = raw_p5(TB3.parent / "map.pgm")
    assert int(np.sum(grid.data == OCCUPIED)) == int(np.sum(img == 0))
    assert int(np.sum(grid.data == FREE)) == int(np.sum(img == 254))
    # 205 reads p = 50/255 = 0.19608 > free_thresh 0.196: unknown
    assert int(np.sum(grid.data == UNKNOWN)) == int(np.sum(img == 205))


@needs_maps
def test_depot_205_is_free():
    grid = load_nav2_map(DEPOT)
    img = raw_p5(DEPOT.parent / "depot.pgm")
    # free_thresh 0.25 > 0.19608: the 205 pixels are free in this map
    assert int(np.sum(grid.data == FREE)) == int(np.sum(img == 205) + np.sum(img == 254))
    assert int(np.sum(grid.data == UNKNOWN)) == 0


@pytest.mark.parametrize("path", [pytest.param(p, marks=needs_maps) for p in (TB3, DEPOT, ARENA)]
                         + ["office", "cluttered", "movingai"])
def test_geometry_area_and_membership(path, generated_maps):
    grid = load_map(generated_maps.get(path, path))
    geo = occupancy_to_geometry(grid)
    mask = grid.blocked_mask()
    rho2 = grid.resolution ** 2
    assert geo.is_valid
    assert geo.area == pytest.approx(mask.sum() * rho2, rel=1e-9)
    # cell centres: blocked inside, free outside (exact: centres are half a cell from edges)
    rng = np.random.default_rng(3)
    r = rng.integers(0, grid.rows, 3000)
    c = rng.integers(0, grid.cols, 3000)
    centres = grid.to_world(np.column_stack([c + 0.5, r + 0.5]))
    inside = shapely.contains_xy(geo, centres[:, 0], centres[:, 1])
    np.testing.assert_array_equal(inside, mask[r, c])
    # the extent is the map's rectangle
    lo = np.array(grid.origin[:2])
    assert grid.extent().bounds == pytest.approx(
        (*lo, *(lo + grid.resolution * np.array([grid.cols, grid.rows]))))


@pytest.mark.parametrize("path", [pytest.param(TB3, marks=needs_maps), "office"])
def test_unknown_not_occupied_option(path, generated_maps):
    grid = load_nav2_map(generated_maps.get(path, path))
    assert np.any(grid.data == UNKNOWN)
    geo = occupancy_to_geometry(grid, unknown_is_occupied=False)
    assert geo.area == pytest.approx(np.sum(grid.data == OCCUPIED) * 0.05 ** 2, rel=1e-9)


def test_blocked_rectangles_cover_exactly():
    rng = np.random.default_rng(11)
    mask = rng.random((40, 57)) < 0.4
    rects = blocked_rectangles(mask)
    paint = np.zeros(mask.shape, dtype=int)
    for c0, r0, c1, r1 in rects:
        paint[r0:r1, c0:c1] += 1
    np.testing.assert_array_equal(paint, mask.astype(int))  # disjoint and covering


@pytest.mark.parametrize("which", [pytest.param("arena", marks=needs_maps), "generated"])
def test_movingai_map_and_scen(which, generated_maps):
    if which == "arena":
        path, scen_path = ARENA, ARENA_SCEN
    else:
        path, scen_path = generated_maps["movingai"], generated_maps["movingai_scen"]
    grid = load_movingai_map(path)
    lines = path.read_text().splitlines()
    h, w = int(lines[1].split()[1]), int(lines[2].split()[1])
    rows = lines[4:]
    assert grid.data.shape == (h, w)
    blocked_chars = sum(ch in "@OTW" for line in rows for ch in line)
    assert 0 < blocked_chars < h * w
    assert int(np.sum(grid.data == OCCUPIED)) == blocked_chars
    assert int(np.sum(grid.data == FREE)) == h * w - blocked_chars
    # first text line is the top row
    for x in range(w):
        assert (grid.data[h - 1, x] == OCCUPIED) == (rows[0][x] in "@OTW")
    scen = load_movingai_scen(scen_path)
    assert len(scen) == len(scen_path.read_text().splitlines()) - 1
    for s in scen:
        assert (s.width, s.height) == (w, h)
        for x, y in (s.start, s.goal):
            assert rows[y][x] in ".GS"
            p = movingai_cell_center(grid, x, y)
            row, col, inside = grid.cell_index(p[None])
            assert inside[0] and grid.data[row[0], col[0]] == FREE
    scaled = load_map(path, cell_size=0.5, origin=(1.0, 2.0))
    assert scaled.extent().bounds == pytest.approx((1.0, 2.0, 1.0 + w / 2, 2.0 + h / 2))


def write_map(tmp: Path, pixels: np.ndarray, yaml_extra: str = "", magic: str = "P5") -> Path:
    h, w = pixels.shape
    if magic == "P5":
        data = f"P5\n{w} {h}\n255\n".encode() + pixels.astype(np.uint8).tobytes()
    else:
        data = (f"P2\n# plain\n{w} {h}\n255\n" + "\n".join(
            " ".join(str(int(v)) for v in row) for row in pixels) + "\n").encode()
    (tmp / "m.pgm").write_bytes(data)
    y = tmp / "m.yaml"
    y.write_text("image: m.pgm\nresolution: 0.1\norigin: [1.0, 2.0, 0.0]\nnegate: 0\n"
                 "occupied_thresh: 0.65\nfree_thresh: 0.25\n" + yaml_extra)
    return y


def test_p2_equals_p5_and_modes(tmp_path):
    pixels = np.array([[0, 100, 128, 200], [254, 255, 50, 191]])
    a = tmp_path / "a"
    b = tmp_path / "b"
    a.mkdir()
    b.mkdir()
    g5 = load_nav2_map(write_map(a, pixels))
    g2 = load_nav2_map(write_map(b, pixels, magic="P2"))
    np.testing.assert_array_equal(g5.data, g2.data)
    img, maxval = read_pgm(b / "m.pgm")
    np.testing.assert_array_equal(img, pixels)
    assert maxval == 255
    # trinary by hand: p = (255 - v)/255; p > .65 ⇔ v < 89.25; p < .25 ⇔ v > 191.25
    expected = np.array([[100, -1, -1, 0], [0, 0, 100, -1]])[::-1]
    np.testing.assert_array_equal(g5.data, expected)
    neg = load_nav2_map(write_map(a, pixels, "mode: trinary\n").with_name("m.yaml"))
    assert neg.data.shape == (2, 4)
    (a / "m.yaml").write_text((a / "m.yaml").read_text().replace("negate: 0", "negate: 1"))
    gneg = load_nav2_map(a / "m.yaml")  # p = v/255
    np.testing.assert_array_equal(gneg.data, np.array([[0, -1, -1, 100], [100, 100, 0, 100]])[::-1])
    (a / "m.yaml").write_text((a / "m.yaml").read_text().replace("negate: 1", "negate: 0")
                              + "mode: raw\n")
    graw = load_nav2_map(a / "m.yaml")
    np.testing.assert_array_equal(graw.data, np.array([[0, 100, -1, -1], [-1, -1, 50, -1]])[::-1])
    (a / "m.yaml").write_text((a / "m.yaml").read_text().replace("mode: raw", "mode: scale"))
    gs = load_nav2_map(a / "m.yaml")
    p = (255 - 128) / 255
    assert gs.data[1, 2] == round((p - 0.25) / 0.4 * 100)
    assert gs.data[0, 3] == round(((255 - 191) / 255 - 0.25) / 0.4 * 100)


def test_rotated_origin(tmp_path):
    pixels = np.full((3, 5), 254)
    pixels[0, 0] = 0
    grid = load_nav2_map(write_map(tmp_path, pixels), origin=(1.0, 2.0, np.pi / 2))
    geo = occupancy_to_geometry(grid)
    assert geo.area == pytest.approx(0.01, rel=1e-9)
    # image (0, 0) is the top-left pixel = cell (col 0, row 2); rotated by +90°
    cx, cy = 1.0 - 0.1 * 2.5, 2.0 + 0.1 * 0.5
    assert shapely.contains_xy(geo, cx, cy)
    assert grid.extent().area == pytest.approx(0.15, rel=1e-9)


@pytest.mark.parametrize("mutate, field", [
    (lambda d: d[:-7], "data"),                                    # truncated pixels
    (lambda d: d + b"xx", "data"),                                 # trailing bytes
    (lambda d: b"P6" + d[2:], "header"),                           # bad magic
    (lambda d: d.replace(b"4 2", b"4 x", 1), "header"),            # bad width/height
    (lambda d: d.replace(b"255", b"70000", 1), "header"),          # bad maxval
    (lambda d: d[:7], "header"),                                   # header cut short
])
def test_broken_pgm(tmp_path, mutate, field):
    y = write_map(tmp_path, np.full((2, 4), 254))
    pgm = tmp_path / "m.pgm"
    pgm.write_bytes(mutate(pgm.read_bytes()))
    with pytest.raises(InputError) as exc:
        load_nav2_map(y)
    assert str(pgm) in str(exc.value)
    assert exc.value.field == field


@pytest.mark.parametrize("edit, field", [
    (lambda t: t.replace("image: m.pgm", "image: nothere.pgm"), "image"),
    (lambda t: t.replace("resolution: 0.1\n", ""), "resolution"),
    (lambda t: t.replace("resolution: 0.1", "resolution: -1"), "resolution"),
    (lambda t: t.replace("resolution: 0.1", "resolution: fast"), "resolution"),
    (lambda t: t.replace("origin: [1.0, 2.0, 0.0]", "origin: [1.0, 2.0]"), "origin"),
    (lambda t: t + "colour: red\n", "colour"),
    (lambda t: t + "mode: fancy\n", "mode"),
    (lambda t: t.replace("free_thresh: 0.25", "free_thresh: 0.9"), "free_thresh"),
    (lambda t: t.replace("negate: 0", "negate: 3"), "negate"),
    (lambda t: "image: [unclosed\n", None),
])
def test_broken_yaml(tmp_path, edit, field):
    y = write_map(tmp_path, np.full((2, 4), 254))
    y.write_text(edit(y.read_text()))
    with pytest.raises(InputError) as exc:
        load_nav2_map(y)
    assert str(y) in str(exc.value)
    assert exc.value.field == field


def test_missing_files(tmp_path, generated_maps):
    with pytest.raises(InputError, match="file not found"):
        load_nav2_map(tmp_path / "none.yaml")
    with pytest.raises(InputError, match="unknown map type"):
        load_map(tmp_path / "x.png")
    with pytest.raises(InputError, match="MovingAI"):
        load_map(generated_maps["office"], cell_size=2.0)


@pytest.mark.parametrize("text, field", [
    ("type octile\nheight 2\nwidth 3\nmap\n...\n..\n", "map"),
    ("type octile\nheight 2\nwidth 3\nmap\n...\n.X.\n", "map"),
    ("type octile\nheight 3\nwidth 3\nmap\n...\n...\n", "map"),
    ("type octile\nwidth 3\nmap\n...\n", "height"),
    ("type octile\nheight two\nwidth 3\nmap\n...\n", "header"),
])
def test_broken_movingai(tmp_path, text, field):
    p = tmp_path / "bad.map"
    p.write_text(text)
    with pytest.raises(FormatError) as exc:
        load_movingai_map(p)
    assert exc.value.field == field and str(p) in str(exc.value)


def test_broken_scen(tmp_path):
    p = tmp_path / "bad.scen"
    p.write_text("version 1\n0\tmaps/a.map\t49\t49\t1\t11\n")
    with pytest.raises(FormatError, match="9"):
        load_movingai_scen(p)
    p.write_text("version 7\n")
    with pytest.raises(FormatError, match="version"):
        load_movingai_scen(p)


def test_in_memory_grid():
    g = OccupancyGrid(np.array([[0, 100], [-1, 0]], dtype=np.int8), 2.0, (0.0, 0.0, 0.0))
    assert occupancy_to_geometry(g).area == pytest.approx(8.0)
    assert occupancy_to_geometry(g, unknown_is_occupied=False).area == pytest.approx(4.0)


def test_sixteen_bit_pgm(tmp_path):
    pixels = np.array([[0, 30000, 65535]], dtype=">u2")
    p = tmp_path / "w.pgm"
    p.write_bytes(b"P5\n3 1\n65535\n" + pixels.tobytes())
    img, maxval = read_pgm(p)
    assert maxval == 65535
    np.testing.assert_array_equal(img, [[0, 30000, 65535]])
    (tmp_path / "w.yaml").write_text("image: w.pgm\nresolution: 1\norigin: [0, 0, 0]\n"
                                     "occupied_thresh: 0.65\nfree_thresh: 0.25\n")
    # p = 1 − v/65535: 1 → occupied, 0.542 → unknown, 0 → free
    np.testing.assert_array_equal(load_nav2_map(tmp_path / "w.yaml").data, [[100, -1, 0]])


def test_office_map_is_regenerated_by_its_script(tmp_path):
    import subprocess
    import sys

    repo = Path(__file__).resolve().parents[1]
    subprocess.run([sys.executable, str(repo / "scripts" / "draw_indoor_map.py"),
                    str(tmp_path)], check=True, capture_output=True)
    for name in ("office.pgm", "office.yaml"):
        assert (tmp_path / name).read_bytes() == (repo / "missions" / "maps" / name).read_bytes()
    grid = load_nav2_map(repo / "missions" / "maps" / "office.yaml")
    assert grid.data.shape == (160, 240)
    assert int(np.sum(grid.data == UNKNOWN)) == 30 * 16  # the 1.5 m x 0.8 m unscanned patch


def test_generated_scenario_lengths_are_octile_shortest_paths(generated_maps):
    """The .scen lengths against scipy's Dijkstra on a graph built here (8-neighbour
    moves, diagonal only when both side cells are passable: MovingAI's rule)."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import dijkstra

    lines = generated_maps["movingai"].read_text().splitlines()
    rows = lines[4:]
    h, w = len(rows), len(rows[0])
    ok = np.array([[ch in ".GS" for ch in line] for line in rows])
    src, dst, cost = [], [], []
    for y in range(h):
        for x in range(w):
            if not ok[y, x]:
                continue
            for dx, dy in ((1, 0), (0, 1), (1, 1), (1, -1)):
                nx, ny = x + dx, y + dy
                if not (0 <= nx < w and 0 <= ny < h and ok[ny, nx]):
                    continue
                if dx and dy and not (ok[y, nx] and ok[ny, x]):
                    continue
                src.append(y * w + x)
                dst.append(ny * w + nx)
                cost.append(np.sqrt(2.0) if dx and dy else 1.0)
    graph = coo_matrix((cost, (src, dst)), shape=(h * w, h * w)).tocsr()
    scen = load_movingai_scen(generated_maps["movingai_scen"])
    assert len(scen) == 8
    for s in scen:
        d = dijkstra(graph, directed=False, indices=s.start[1] * w + s.start[0])
        assert s.optimal_length == pytest.approx(d[s.goal[1] * w + s.goal[0]], abs=1e-7)
        assert s.bucket == int(s.optimal_length // 4)
        assert ok[s.start[1], s.start[0]] and ok[s.goal[1], s.goal[0]]


def test_generated_maps_are_reproducible(tmp_path, generated_maps):
    from navtool.io.map_factory import cluttered_map, movingai_map

    again = cluttered_map(7, folder=tmp_path)
    for suffix in (".yaml", ".pgm"):
        assert again.with_suffix(suffix).read_bytes() == \
            generated_maps["cluttered"].with_suffix(suffix).read_bytes()
    m, sc = movingai_map(7, folder=tmp_path)
    assert m.read_bytes() == generated_maps["movingai"].read_bytes()
    assert sc.read_bytes() == generated_maps["movingai_scen"].read_bytes()
    other = cluttered_map(8, folder=tmp_path)
    assert other.with_suffix(".pgm").read_bytes() != again.with_suffix(".pgm").read_bytes()
    # the corner zones are free and joined by a passage (label of the eroded free space)
    from scipy import ndimage

    from navtool.io.map_factory import cluttered_corners

    grid = load_map(again)
    free = ndimage.binary_erosion(grid.data == FREE, iterations=6)
    labels, _ = ndimage.label(free)
    (sx, sy), (gx, gy) = cluttered_corners(15.0)
    a = labels[int(sy / 0.05), int(sx / 0.05)]
    assert a != 0 and a == labels[int(gy / 0.05), int(gx / 0.05)]
    assert 0.15 < float(np.mean(grid.data == OCCUPIED)) < 0.3
