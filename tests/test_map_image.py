"""Nav2 maps with PNG, BMP, GIF, TIFF images (Pillow): the same cells as their PGM twin.

Each image is written from a gray (or colour) array whose PGM equivalent is read by the
PGM reader; both must classify to the same cells, in every mode (trinary, scale, raw)
and with negate. Colour pixels go through Rec. 601 luma computed here by hand; alpha
below 255 makes a cell unknown (trinary and scale) as Nav2's map_io.cpp does.
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import MAPS
from PIL import Image

from navtool.errors import InputError
from navtool.io import map_image
from navtool.io.map_factory import cluttered_map, office_map
from navtool.io.maps import FREE, OCCUPIED, UNKNOWN, load_nav2_map

MODES = [("trinary", 0), ("trinary", 1), ("scale", 0), ("scale", 1), ("raw", 0)]


def write_yaml(folder, stem, image, mode="trinary", negate=0, occ=0.65, free=0.196):
    path = folder / f"{stem}.yaml"
    path.write_text(f"image: {image}\nmode: {mode}\nresolution: 0.05\n"
                    f"origin: [-1.0, 2.0, 0.0]\nnegate: {negate}\n"
                    f"occupied_thresh: {occ}\nfree_thresh: {free}\n")
    return path


def write_pgm(path, gray: np.ndarray, maxval: int = 255) -> None:
    h, w = gray.shape
    dtype = np.uint8 if maxval < 256 else np.dtype(">u2")
    path.write_bytes(f"P5\n{w} {h}\n{maxval}\n".encode() + gray.astype(dtype).tobytes())


def twin(folder, stem, image_name, gray, maxval=255, **yaml_kw):
    """(cells from the image, cells from the PGM of ``gray``)."""
    write_pgm(folder / f"{stem}-twin.pgm", gray, maxval)
    a = load_nav2_map(write_yaml(folder, stem, image_name, **yaml_kw))
    b = load_nav2_map(write_yaml(folder, f"{stem}-twin", f"{stem}-twin.pgm", **yaml_kw))
    assert a.origin == b.origin == (-1.0, 2.0, 0.0) and a.resolution == b.resolution
    return a.data, b.data


def gradient() -> np.ndarray:
    """Every 8-bit value, 16 x 16, plus a second copy flipped (non-symmetric image)."""
    g = np.arange(256, dtype=np.uint8).reshape(16, 16)
    return np.hstack([g, g[::-1, ::-1]])


@pytest.mark.parametrize("mode, negate", MODES)
@pytest.mark.parametrize("suffix", [".png", ".bmp", ".gif", ".tif"])
def test_gray_images_equal_their_pgm(tmp_path, suffix, mode, negate):
    gray = gradient()
    name = f"g{suffix}"
    Image.fromarray(gray).save(tmp_path / name)
    a, b = twin(tmp_path, "g", name, gray, mode=mode, negate=negate)
    np.testing.assert_array_equal(a, b)
    assert len(np.unique(a)) >= 3


@pytest.mark.parametrize("mode, negate", MODES)
def test_sixteen_bit_png_equals_sixteen_bit_pgm(tmp_path, mode, negate):
    gray = (gradient().astype(np.uint16) * 257 + np.arange(32, dtype=np.uint16)) \
        .astype(np.uint16)
    Image.fromarray(gray).save(tmp_path / "g16.png")
    a, b = twin(tmp_path, "g16", "g16.png", gray, maxval=65535, mode=mode, negate=negate)
    np.testing.assert_array_equal(a, b)


def test_bilevel_and_palette_images(tmp_path):
    gray = np.where(gradient() > 100, 255, 0).astype(np.uint8)
    Image.fromarray(gray).convert("1").save(tmp_path / "b.png")
    a, b = twin(tmp_path, "b", "b.png", gray)
    np.testing.assert_array_equal(a, b)
    assert set(np.unique(a).tolist()) == {FREE, OCCUPIED}
    Image.fromarray(gradient()).convert("P").save(tmp_path / "p.png")  # gray palette
    a, b = twin(tmp_path, "p", "p.png", gradient())
    np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("mode, negate", MODES)
def test_colour_pixels_use_rec601_luma(tmp_path, mode, negate):
    rng = np.random.default_rng(5)
    rgb = rng.integers(0, 256, size=(24, 40, 3), dtype=np.uint8)
    rgb[:4] = np.array([[0, 0, 0], [255, 255, 255], [205, 205, 205], [254, 254, 254]]
                       )[:, None, :]  # exact grays: luma is the value itself
    Image.fromarray(rgb).save(tmp_path / "c.png")
    r, g, b = (rgb[..., k].astype(int) for k in range(3))
    luma = np.array([[(306 * r[i, j] + 601 * g[i, j] + 117 * b[i, j]) // 1024
                      for j in range(rgb.shape[1])] for i in range(rgb.shape[0])])
    assert np.array_equal(luma[:4, 0], [0, 255, 205, 254])
    a, t = twin(tmp_path, "c", "c.png", luma.astype(np.uint8), mode=mode, negate=negate)
    np.testing.assert_array_equal(a, t)


@pytest.mark.parametrize("mode", ["trinary", "scale", "raw"])
def test_alpha_below_255_is_unknown_except_in_raw(tmp_path, mode):
    gray = gradient()
    alpha = np.full(gray.shape, 255, dtype=np.uint8)
    alpha[::3, ::2] = 0
    alpha[1::5, :] = 254
    Image.fromarray(np.dstack([gray, alpha])).save(tmp_path / "la.png")
    rgba = np.dstack([gray, gray, gray, alpha])
    Image.fromarray(rgba).save(tmp_path / "rgba.png")
    for name in ("la.png", "rgba.png"):
        a, b = twin(tmp_path, name[:-4], name, gray, mode=mode)
        want = b.copy()
        if mode != "raw":
            want[alpha[::-1] < 255] = UNKNOWN  # map rows are the image's, flipped
        np.testing.assert_array_equal(a, want)
        assert mode == "raw" or np.sum(a == UNKNOWN) >= np.sum(alpha < 255)


def test_palette_transparency_is_unknown(tmp_path):
    gray = np.zeros((8, 8), dtype=np.uint8)
    gray[:, 4:] = 254
    im = Image.fromarray(gray).convert("P")
    index_of_black = im.getpixel((0, 0))
    im.save(tmp_path / "t.png", transparency=index_of_black)
    grid = load_nav2_map(write_yaml(tmp_path, "t", "t.png"))
    assert np.all(grid.data[:, :4] == UNKNOWN) and np.all(grid.data[:, 4:] == FREE)


@pytest.mark.parametrize("maker", ["office", "cluttered"])
def test_generated_maps_as_png(tmp_path, maker):
    yaml_path = office_map(tmp_path) if maker == "office" else \
        cluttered_map(4, size=6.0, folder=tmp_path)
    pgm = load_nav2_map(yaml_path)
    img = np.asarray(Image.open(yaml_path.with_suffix(".pgm")))
    Image.fromarray(img).save(tmp_path / "m.png")
    Image.fromarray(np.dstack([img] * 3)).save(tmp_path / "m.bmp")
    for name in ("m.png", "m.bmp"):
        text = yaml_path.read_text().replace(yaml_path.with_suffix(".pgm").name, name)
        other = tmp_path / f"{name}.yaml"
        other.write_text(text)
        grid = load_nav2_map(other)
        np.testing.assert_array_equal(grid.data, pgm.data)
        assert grid.origin == pgm.origin and grid.resolution == pgm.resolution


@pytest.mark.skipif(not MAPS.is_dir(), reason="../shared/maps not present beside the clone")
def test_turtlebot_map_as_png(tmp_path):
    yaml_path = MAPS / "turtlebot3_world" / "map.yaml"
    pgm = load_nav2_map(yaml_path)
    Image.open(yaml_path.with_name("map.pgm")).save(tmp_path / "map.png")
    (tmp_path / "map.yaml").write_text(yaml_path.read_text().replace("map.pgm", "map.png"))
    np.testing.assert_array_equal(load_nav2_map(tmp_path / "map.yaml").data, pgm.data)


def test_bad_images_are_one_clear_error(tmp_path, monkeypatch):
    (tmp_path / "bad.png").write_bytes(b"\x89PNG\r\n\x1a\n" + b"\0" * 40)
    with pytest.raises(InputError, match=r"bad\.yaml: image: bad\.png: .*PNG"):
        load_nav2_map(write_yaml(tmp_path, "bad", "bad.png"))
    (tmp_path / "x.xyz").write_bytes(b"")
    with pytest.raises(InputError, match="unsupported image type '.xyz'"):
        load_nav2_map(write_yaml(tmp_path, "x", "x.xyz"))
    # a PNG file named .bmp is read only as BMP: refused
    Image.fromarray(gradient()).save(tmp_path / "png.bmp", format="PNG")
    with pytest.raises(InputError, match="BMP"):
        load_nav2_map(write_yaml(tmp_path, "pb", "png.bmp"))
    Image.new("CMYK", (4, 4)).save(tmp_path / "cmyk.tif")
    with pytest.raises(InputError, match="mode 'CMYK' is not supported"):
        load_nav2_map(write_yaml(tmp_path, "cmyk", "cmyk.tif"))
    Image.fromarray(gradient()).save(tmp_path / "big.png")
    monkeypatch.setattr(map_image, "MAX_IMAGE_PIXELS", 100)
    with pytest.raises(InputError, match="image of 32x16 pixels"):
        load_nav2_map(write_yaml(tmp_path, "big", "big.png"))
