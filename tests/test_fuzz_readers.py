"""Property-based fuzzing of every reader: a result or a NavtoolError, never another exception.

For each file format — mission TOML, Nav2 map YAML, PGM, MovingAI map and scenario,
plan.json, table .npz, certificate.json, catalog.json, table spec — hypothesis feeds
the reader (a) a valid file with one to three of its values replaced, deleted or
wrapped by hostile ones (huge and long integers, NaN and infinities, markup and control
characters, deep nesting, wrong types), serialised in the format's own syntax, and (b)
the valid file's bytes with random insertions, deletions and replacements. The
property: the reader returns, or raises a :class:`navtool.errors.NavtoolError` whose
message is one line; nothing else.

Bounds: every example has a deadline (hypothesis ``deadline``), the examples are few
and derandomised (``make test`` stays fast and repeatable), and memory is bounded by the
readers' own caps (every input here is a few kB; the caps keep declared sizes — a PGM
header of 10⁹ pixels, an .npy header of 10¹² floats — from being allocated), checked by
the peak resident memory after each reader's run.
"""

from __future__ import annotations

import copy
import io
import json
import math
import resource
import tempfile
import tomllib
import zipfile
from datetime import timedelta
from pathlib import Path

import numpy as np
import pytest
import yaml
from click.testing import CliRunner
from conftest import REPO, annulus_table
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from test_cli_plan import mission_text

from navtool.cli.main import cli
from navtool.errors import NavtoolError
from navtool.io.certificate_file import read_certificate
from navtool.io.maps import load_movingai_map, load_movingai_scen, load_nav2_map, read_pgm
from navtool.io.mission import load_mission
from navtool.io.plan_file import load_placed_legs
from navtool.io.table_file import load_table, save_table

FUZZ = settings(max_examples=200, deadline=timedelta(seconds=4), derandomize=True,
                database=None, suppress_health_check=[HealthCheck.too_slow,
                                                      HealthCheck.data_too_large])
_PEAK_GROWTH = 512 * 2**20  # a reader's run may not raise the process's peak RSS more


def _peak() -> int:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024


@pytest.fixture(autouse=True)
def bounded_memory():
    before = _peak()
    yield
    assert _peak() - before < _PEAK_GROWTH, "a reader allocated far more than its input"


def accepts_or_refuses(read, path: Path):
    """The property: a result, or a NavtoolError with a one-line message."""
    try:
        return read(path)
    except NavtoolError as exc:
        text = str(exc)
        assert "\n" not in text and len(text) < 2000, text[:300]
        return None


# ------------------------------------------------------------------ strategies
_TEXT = st.text(alphabet=st.characters(blacklist_categories=("Cs",)), max_size=12)
_HOSTILE_TEXT = st.sampled_from(["[/]", "[bold]x[/bold]", "\x1b[2J", "\x00", "\u202e",
                                 "$\\frac{", "../../etc/passwd", "NaN", "1e-1", "-0",
                                 "x" * 300, "", " "])
_SCALARS = (st.none() | st.booleans()
            | st.integers(min_value=-2**70, max_value=2**70)
            | st.sampled_from([10**400, -(10**40), 2**64, 0, -1, 1])
            | st.floats(allow_nan=True, allow_infinity=True)
            | st.sampled_from([1e300, -1e300, 1e-300, 5e-324, -0.0])
            | _TEXT | _HOSTILE_TEXT)
_VALUES = st.recursive(_SCALARS, lambda inner: st.lists(inner, max_size=4)
                       | st.dictionaries(_TEXT, inner, max_size=3), max_leaves=8)


def _deep(depth: int):
    out: list = []
    for _ in range(depth):
        out = [out]
    return out


_REPLACEMENTS = _VALUES | st.integers(min_value=60, max_value=200).map(_deep)


def _paths(doc, prefix=()):
    """Every key path of a JSON-like document (the root is the empty path)."""
    out = [prefix]
    if isinstance(doc, dict):
        for k, v in doc.items():
            out += _paths(v, prefix + (k,))
    elif isinstance(doc, list):
        for i, v in enumerate(doc[:6]):
            out += _paths(v, prefix + (i,))
    return out


@st.composite
def mutated(draw, doc):
    """``doc`` with 1–3 values replaced, deleted, or wrapped in a list."""
    doc = copy.deepcopy(doc)
    for _ in range(draw(st.integers(1, 3))):
        paths = [p for p in _paths(doc) if p]
        if not paths:
            break
        path = draw(st.sampled_from(paths))
        parent = doc
        for key in path[:-1]:
            parent = parent[key]
        key = path[-1]
        op = draw(st.sampled_from(["set", "set", "delete", "wrap"]))
        if op == "delete":
            del parent[key]
        elif op == "wrap":
            parent[key] = [parent[key]]
        else:
            parent[key] = draw(_REPLACEMENTS)
    return doc


@st.composite
def byte_mutated(draw, data: bytes):
    """``data`` with a few random insertions, deletions and replacements."""
    buf = bytearray(data)
    for _ in range(draw(st.integers(1, 6))):
        pos = draw(st.integers(0, max(0, len(buf) - 1)))
        op = draw(st.sampled_from(["insert", "delete", "replace", "truncate"]))
        chunk = draw(st.binary(min_size=1, max_size=8) | st.sampled_from(
            [b"[", b"{", b"\x00", b"\xff", b"9" * 30, b"-", b"e999", b"&a", b"*a"]))
        if op == "insert":
            buf[pos:pos] = chunk
        elif op == "delete":
            del buf[pos:pos + len(chunk)]
        elif op == "replace":
            buf[pos:pos + len(chunk)] = chunk
        else:
            del buf[pos:]
    return bytes(buf)


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v if x is not None) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{json.dumps(str(k), ensure_ascii=False)} = {_toml_value(x)}"
                               for k, x in v.items() if x is not None) + "}"
    raise TypeError(type(v))


def to_toml(doc: dict) -> str:
    """A TOML document of inline values (None dropped: TOML has no null)."""
    return "".join(f"{json.dumps(str(k), ensure_ascii=False)} = {_toml_value(v)}\n"
                   for k, v in doc.items() if v is not None)


def _write(folder: Path, name: str, data: bytes | str) -> Path:
    path = folder / name
    path.write_bytes(data if isinstance(data, bytes) else data.encode("utf-8"))
    return path


# ------------------------------------------------------------------ mission TOML
MISSION_DOC = tomllib.loads(mission_text())


@FUZZ
@given(doc=mutated(MISSION_DOC))
def test_fuzz_mission_values(doc):
    with tempfile.TemporaryDirectory() as tmp:
        accepts_or_refuses(load_mission, _write(Path(tmp), "m.toml", to_toml(doc)))


@FUZZ
@given(data=byte_mutated(mission_text().encode()))
def test_fuzz_mission_bytes(data):
    with tempfile.TemporaryDirectory() as tmp:
        accepts_or_refuses(load_mission, _write(Path(tmp), "m.toml", data))


# ------------------------------------------------------------ Nav2 YAML and PGM
def _p5(size: int = 12) -> bytes:
    return f"P5\n{size} {size}\n255\n".encode() + bytes([254]) * (size * size)


NAV2_DOC = {"image": "room.pgm", "resolution": 0.5, "origin": [0.0, 0.0, 0.0],
            "negate": 0, "occupied_thresh": 0.65, "free_thresh": 0.196, "mode": "trinary"}


def _nav2(tmp: Path, yaml_bytes: bytes):
    _write(tmp, "room.pgm", _p5())
    return accepts_or_refuses(load_nav2_map, _write(tmp, "room.yaml", yaml_bytes))


@FUZZ
@given(doc=mutated(NAV2_DOC))
def test_fuzz_nav2_yaml_values(doc):
    with tempfile.TemporaryDirectory() as tmp:
        _nav2(Path(tmp), yaml.safe_dump(doc, allow_unicode=True).encode())


@FUZZ
@given(data=byte_mutated(yaml.safe_dump(NAV2_DOC).encode()))
def test_fuzz_nav2_yaml_bytes(data):
    with tempfile.TemporaryDirectory() as tmp:
        _nav2(Path(tmp), data)


@st.composite
def pgm_files(draw):
    magic = draw(st.sampled_from([b"P5", b"P2", b"P6", b"P5", b"P2"]))
    width = draw(st.integers(0, 40) | st.sampled_from([10**5, 10**9, 10**12]))
    height = draw(st.integers(0, 40) | st.sampled_from([10**5, 10**9]))
    maxval = draw(st.integers(0, 70000))
    head = magic + b"\n" + draw(st.sampled_from([b"", b"# comment\n"])) + \
        f"{width} {height}\n{maxval}\n".encode()
    n = min(width * height, 2000)
    if magic == b"P2":
        values = draw(st.lists(st.integers(-5, 10**22), min_size=0, max_size=n + 2))
        body = " ".join(map(str, values)).encode()
    else:
        body = draw(st.binary(max_size=2 * n + 4))
    return head + body


@FUZZ
@given(data=pgm_files() | byte_mutated(_p5()))
def test_fuzz_pgm(data):
    with tempfile.TemporaryDirectory() as tmp:
        result = accepts_or_refuses(read_pgm, _write(Path(tmp), "x.pgm", data))
        if result is not None:
            img, maxval = result
            assert img.ndim == 2 and int(img.max()) <= maxval


# ------------------------------------------------------------------- MovingAI
_MAP = "type octile\nheight 4\nwidth 5\nmap\n.....\n.@@..\n..T..\n.....\n"
_SCEN = "version 1\n0\tx.map\t5\t4\t0\t0\t4\t3\t5.0\n1\tx.map\t5\t4\t1\t0\t3\t3\t3.4\n"


@st.composite
def movingai_maps(draw):
    h = draw(st.integers(0, 6) | st.just(10**12))
    w = draw(st.integers(0, 6))
    rows = draw(st.lists(st.text(alphabet=".@GSOTW x\t", max_size=8), max_size=7))
    head = draw(st.sampled_from(["type octile\n", "", "type x\n"]))
    return (head + f"height {h}\nwidth {w}\nmap\n" + "\n".join(rows) + "\n").encode()


@FUZZ
@given(data=movingai_maps() | byte_mutated(_MAP.encode()))
def test_fuzz_movingai_map(data):
    with tempfile.TemporaryDirectory() as tmp:
        accepts_or_refuses(load_movingai_map, _write(Path(tmp), "x.map", data))


@FUZZ
@given(data=byte_mutated(_SCEN.encode()))
def test_fuzz_movingai_scen(data):
    with tempfile.TemporaryDirectory() as tmp:
        accepts_or_refuses(load_movingai_scen, _write(Path(tmp), "x.scen", data))


# --------------------------------------------------------- plan and certificate
@pytest.fixture(scope="module")
def made(tmp_path_factory) -> dict:
    """A real plan (the 1-D particle mission) and its certificate."""
    tmp = tmp_path_factory.mktemp("made")
    plan, cert = tmp / "p.json", tmp / "c.json"
    r = CliRunner().invoke(cli, ["-q", "plan", str(REPO / "missions" / "particle_1d.toml"),
                                 "-o", str(plan)])
    assert r.exit_code == 0, r.output
    r = CliRunner().invoke(cli, ["-q", "certify", str(plan), "--paths", "256", "--no-grid",
                                 "-o", str(cert)])
    assert r.exit_code == 0, r.output
    return {"plan": json.loads(plan.read_text()), "cert": json.loads(cert.read_text())}


def _plan_reader(path: Path):
    return load_placed_legs(path)


def test_fuzz_plan_values(made):
    @FUZZ
    @given(doc=mutated(made["plan"]))
    def check(doc):
        with tempfile.TemporaryDirectory() as tmp:
            accepts_or_refuses(_plan_reader, _write(Path(tmp), "p.json", json.dumps(doc)))

    check()


def test_fuzz_plan_bytes(made):
    @FUZZ
    @given(data=byte_mutated(json.dumps(made["plan"], indent=1).encode()))
    def check(data):
        with tempfile.TemporaryDirectory() as tmp:
            accepts_or_refuses(_plan_reader, _write(Path(tmp), "p.json", data))

    check()


def test_fuzz_certificate(made):
    @FUZZ
    @given(doc=mutated(made["cert"]))
    def values(doc):
        with tempfile.TemporaryDirectory() as tmp:
            accepts_or_refuses(read_certificate, _write(Path(tmp), "c.json", json.dumps(doc)))

    @FUZZ
    @given(data=byte_mutated(json.dumps(made["cert"]).encode()))
    def raw(data):
        with tempfile.TemporaryDirectory() as tmp:
            accepts_or_refuses(read_certificate, _write(Path(tmp), "c.json", data))

    values()
    raw()


# -------------------------------------------------------------------- table .npz
def _table_members() -> dict[str, bytes]:
    with tempfile.TemporaryDirectory() as tmp:
        save_table(annulus_table(6), Path(tmp) / "t.npz")
        with zipfile.ZipFile(Path(tmp) / "t.npz") as z:
            return {i.filename: z.read(i.filename) for i in z.infolist()}


TABLE_MEMBERS = _table_members()
TABLE_META = json.loads(np.lib.format.read_array(io.BytesIO(TABLE_MEMBERS["meta.npy"]))
                        .tobytes())


def _zip(members: dict[str, bytes]) -> bytes:
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as z:
        for k, v in members.items():
            z.writestr(k, v)
    return buf.getvalue()


def _npy_bytes(arr) -> bytes:
    out = io.BytesIO()
    np.lib.format.write_array(out, arr, allow_pickle=arr.dtype.hasobject)
    return out.getvalue()


@FUZZ
@given(meta=mutated(TABLE_META))
def test_fuzz_table_metadata(meta):
    members = dict(TABLE_MEMBERS)
    try:
        text = json.dumps(meta)
    except (TypeError, ValueError):
        return
    members["meta.npy"] = _npy_bytes(np.frombuffer(text.encode(), np.uint8))
    with tempfile.TemporaryDirectory() as tmp:
        accepts_or_refuses(load_table, _write(Path(tmp), "t.npz", _zip(members)))


@st.composite
def table_members(draw):
    members = dict(TABLE_MEMBERS)
    name = draw(st.sampled_from(sorted(members)))
    choice = draw(st.sampled_from(["bytes", "shape", "dtype", "drop", "extra"]))
    if choice == "bytes":
        members[name] = draw(byte_mutated(members[name]))
    elif choice == "shape":
        shape = tuple(draw(st.lists(st.integers(0, 10**6) | st.just(10**12), min_size=0,
                                    max_size=4)))
        header = {"descr": "<f4", "fortran_order": False, "shape": shape}
        out = io.BytesIO()
        np.lib.format.write_array_header_1_0(out, header)
        members[name] = out.getvalue() + draw(st.binary(max_size=64))
    elif choice == "dtype":
        dtype = draw(st.sampled_from(["<f8", ">f4", "|u1", "<i4", "O", "<U3"]))
        arr = np.zeros(3, dtype=dtype) if dtype != "O" else np.array([{}], dtype=object)
        members[name] = _npy_bytes(arr)
    elif choice == "drop":
        members.pop(name)
    else:
        members["x.npy"] = _npy_bytes(np.zeros(2))
    return _zip(members)


@FUZZ
@given(data=table_members() | byte_mutated(_zip(TABLE_MEMBERS)))
def test_fuzz_table_archive(data):
    with tempfile.TemporaryDirectory() as tmp:
        accepts_or_refuses(load_table, _write(Path(tmp), "t.npz", data))


# ------------------------------------------------------- catalog and table spec
CATALOG_DOC = json.loads((REPO / "tables" / "catalog.json").read_text())
CATALOG_DOC["tables"] = CATALOG_DOC["tables"][:3]


@FUZZ
@given(doc=mutated(CATALOG_DOC))
def test_fuzz_catalog(doc):
    from navtool.io.catalog_file import Catalog

    with tempfile.TemporaryDirectory() as tmp:
        _write(Path(tmp), "catalog.json", json.dumps(doc))
        accepts_or_refuses(Catalog.open, Path(tmp))


SPEC_DOC = {"format": "navtool.tablespec/1", "id": "leg",
            "model": {"name": "single-integrator", "dim": 2},
            "domain": {"shape": "superellipse", "semi_axes": [1.0, 0.5], "exponent": 4.0},
            "goal": {"center": [0.5, 0.0], "radius": 0.1}, "grid": {"cells": 32}}


@FUZZ
@given(doc=mutated(SPEC_DOC))
def test_fuzz_tablespec(doc):
    from navtool.io.tablespec import load_tablespec

    with tempfile.TemporaryDirectory() as tmp:
        accepts_or_refuses(load_tablespec, _write(Path(tmp), "s.toml", to_toml(doc)))


# ------------------------------------------------- GeoJSON and image maps (Pillow)
GEOJSON_DOC = {
    "type": "FeatureCollection",
    "crs": {"type": "name", "properties": {"name": "navtool:metres"}},
    "features": [
        {"type": "Feature", "properties": {"role": "obstacle"},
         "geometry": {"type": "Polygon",
                      "coordinates": [[[1.0, 1.0], [2.0, 1.0], [2.0, 2.0], [1.0, 2.0],
                                       [1.0, 1.0]]]}},
        {"type": "Feature", "properties": {"role": "free"},
         "geometry": {"type": "Polygon",
                      "coordinates": [[[0.0, 0.0], [5.0, 0.0], [5.0, 4.0], [0.0, 4.0],
                                       [0.0, 0.0]]]}},
    ],
}


def _geojson_reader(path: Path):
    from navtool.io.geojson_map import load_geojson_map

    return load_geojson_map(path)


@FUZZ
@given(doc=mutated(GEOJSON_DOC))
def test_fuzz_geojson_values(doc):
    with tempfile.TemporaryDirectory() as tmp:
        accepts_or_refuses(_geojson_reader, _write(Path(tmp), "m.geojson", json.dumps(doc)))


def _png() -> bytes:
    from PIL import Image

    buf = io.BytesIO()
    Image.fromarray(np.full((10, 12), 254, dtype=np.uint8)).save(buf, format="PNG")
    return buf.getvalue()


@FUZZ
@given(data=byte_mutated(_png()))
def test_fuzz_map_image(data):
    from navtool.io.map_image import read_map_image

    with tempfile.TemporaryDirectory() as tmp:
        accepts_or_refuses(read_map_image, _write(Path(tmp), "m.png", data))
