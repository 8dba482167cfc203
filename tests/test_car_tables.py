"""Car tables at a leg's own κ: the catalog within the κ tolerance, else solved and cached."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from navtool.core.catalog import KAPPA_TOLERANCE, kappa_close_enough
from navtool.io.catalog_file import Catalog
from navtool.io.table_cache import car_table_for


@pytest.fixture
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("NAVTOOL_CACHE_DIR", str(tmp_path / "cache"))
    return tmp_path / "cache"


@pytest.fixture(scope="module")
def catalog():
    return Catalog.open()


def _car_shape(catalog):
    return next(s for s in catalog.shapes("dubins", 2) if s.semi_axes[1] == 1.0)


def test_tolerance_rule():
    assert kappa_close_enough(0.5, 0.5)
    assert kappa_close_enough(0.5, 0.5 * math.exp(0.9 * KAPPA_TOLERANCE))
    assert not kappa_close_enough(0.5, 0.5 * math.exp(1.1 * KAPPA_TOLERANCE))
    assert not kappa_close_enough(1.5, 0.88)  # the car corridor's case in issue 12
    with pytest.raises(ValueError):
        kappa_close_enough(0.0, 1.0)


def test_catalog_table_within_tolerance(catalog, cache):
    shape = _car_shape(catalog)
    table, source = car_table_for(catalog, shape, 0.5 * math.exp(0.5 * KAPPA_TOLERANCE))
    assert source == "catalog"
    assert table.leg.kappa == 0.5 and table.id == "car-b1-p4-k0p5"
    assert not cache.exists()  # nothing solved


def test_own_kappa_solved_then_cached(catalog, cache):
    shape = _car_shape(catalog)
    kappa = 0.88
    table, source = car_table_for(catalog, shape, kappa, cells=32, heading_cells=16)
    assert source == "solved"
    assert table.leg == replace(shape, kappa=kappa)
    assert table.meta["kappa"] == kappa and table.grid.shape == (33, 33, 16)
    again, source2 = car_table_for(catalog, shape, kappa, cells=32, heading_cells=16)
    assert source2 == "cache"
    assert again.content_sha256() == table.content_sha256()
    assert np.array_equal(again.g, table.g)
    # no catalog: always the leg's own table
    alone, source3 = car_table_for(None, shape, kappa, cells=32, heading_cells=16)
    assert source3 == "cache" and alone.content_sha256() == table.content_sha256()


def test_rejects_non_car_legs(catalog):
    shape = catalog.shapes("single-integrator", 2)[0]
    with pytest.raises(ValueError):
        car_table_for(catalog, shape, 1.0)
    with pytest.raises(ValueError):
        car_table_for(catalog, _car_shape(catalog), -1.0)
