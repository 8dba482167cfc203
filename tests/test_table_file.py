import json
import zipfile

import numpy as np
import pytest
from conftest import annulus_table

from navtool.errors import TableError
from navtool.io.table_file import load_table, save_table, table_bytes, table_sha256


def test_roundtrip_is_exact_in_float32_and_deterministic(tmp_path):
    t = annulus_table(32)
    p = tmp_path / "t.npz"
    digest = save_table(t, p)
    back = load_table(p, expected_sha256=digest)
    assert np.array_equal(back.g, t.g.astype(np.float32).astype(np.float64))
    assert back.leg == t.leg and back.grid == t.grid and back.id == t.id
    assert table_sha256(back) == digest == back.meta["sha256"]
    assert table_bytes(t) == table_bytes(annulus_table(32))
    assert p.read_bytes() == table_bytes(t)


def test_evaluate_matches_closed_form_on_nodes(exact_annulus):
    pts = np.array([[0.5, 0.0], [0.0, -0.3], [0.25, 0.25]])
    g, c = exact_annulus.evaluate(pts)
    r = np.hypot(pts[:, 0], pts[:, 1])
    # bilinear interpolation error of ln r on cells of h = 1/32: |g''| h²/8 / ln 10
    h = 2 / 64
    bound = (1 / 0.3**2) * h**2 / 4 / np.log(10)
    assert np.max(np.abs(g - np.log(1 / r) / np.log(10))) <= bound
    assert np.all(c[:, 0] * pts[:, 0] + c[:, 1] * pts[:, 1] < 0)  # ∇log g points inward


def _rewrite(src, dst, name, mutate):
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w") as zout:
        for item in zin.infolist():
            data = zin.read(item.filename)
            if item.filename == name:
                data = mutate(data)
            zout.writestr(item, data)


def test_corrupted_truncated_and_mismatched_files_are_rejected(tmp_path):
    t = annulus_table(16)
    good = tmp_path / "good.npz"
    digest = save_table(t, good)
    data = good.read_bytes()
    trunc = tmp_path / "trunc.npz"
    trunc.write_bytes(data[: len(data) // 2])
    with pytest.raises(TableError, match="trunc.npz.*not a readable table"):
        load_table(trunc)
    flipped = tmp_path / "flipped.npz"

    def flip(b):
        b = bytearray(b)
        b[-5] ^= 0x10
        return bytes(b)

    _rewrite(good, flipped, "g.npy", flip)
    with pytest.raises(TableError, match="flipped.npz: meta.sha256"):
        load_table(flipped)
    with pytest.raises(TableError, match="sha256"):
        load_table(good, expected_sha256="0" * 64)
    other = tmp_path / "other.npz"

    def refmt(b):
        arr = np.lib.format.read_array(__import__("io").BytesIO(b))
        meta = json.loads(arr.tobytes())
        meta["format"] = "navtool.table/99"
        out = __import__("io").BytesIO()
        np.lib.format.write_array(out, np.frombuffer(json.dumps(meta).encode(), np.uint8))
        return out.getvalue()

    _rewrite(good, other, "meta.npy", refmt)
    with pytest.raises(TableError, match="meta.format: expected 'navtool.table/2'"):
        load_table(other)
    assert load_table(good, digest).id == t.id


def test_pickled_arrays_are_never_loaded(tmp_path):
    p = tmp_path / "pickle.npz"
    np.savez(p, meta=np.array([{"a": 1}], dtype=object), g=np.zeros(3), control=np.zeros(3))
    with pytest.raises(TableError, match="pickle.npz"):
        load_table(p)
    with pytest.raises(TableError, match="not found"):
        load_table(tmp_path / "missing.npz")
