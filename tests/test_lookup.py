"""lookupscalar / lookupnominal on TOML tables (PCRaster's lookup semantics)."""

from __future__ import annotations

import numpy as np
import pytest

from maplang import Field, lookupnominal, lookupscalar, nominal, read_table
from maplang.errors import InputError
from tests.conftest import make_grid


@pytest.fixture
def zones():
    g = make_grid((2, 3), cellsize=1.0)
    a = np.array([[1, 2, 3], [2, 1, -1]])
    return Field.from_numpy(a, like=g, scale="nominal", mask=a < 0)


def test_read_table_and_scalar_lookup(tmp_path, zones):
    p = tmp_path / "t.toml"
    p.write_text("[zones.1]\nc = 4000\nphi = 30.0\n[zones.2]\nc = 2000.0\n[zones.3]\nc = 1.5\n")
    table = read_table(p, "zones")
    assert table == {1: {"c": 4000, "phi": 30.0}, 2: {"c": 2000.0}, 3: {"c": 1.5}}
    c = lookupscalar(table, "c", zones)
    np.testing.assert_array_equal(c.values, [[4000.0, 2000.0, 1.5], [2000.0, 4000.0, np.nan]])
    phi = lookupscalar(table, "phi", zones)  # zones 2, 3 lack phi: MV there
    np.testing.assert_array_equal(np.isnan(phi.values), [[0, 1, 1], [1, 0, 1]])
    with pytest.raises(InputError, match=r"ids \[2, 3\] have no 'phi'"):
        lookupscalar(table, "phi", zones, missing="error")
    with pytest.raises(InputError, match=r"ids \[3\] have no row"):
        lookupscalar({1: {"c": 1.0}, 2: {"c": 2.0}}, "c", zones, missing="error")


def test_nominal_lookup(zones):
    out = lookupnominal({1: {"u": 10}, 2: {"u": 20}}, "u", zones)
    assert out.scale.name == "NOMINAL"
    np.testing.assert_array_equal(out.mask, [[0, 0, 1], [0, 0, 1]])
    np.testing.assert_array_equal(out.values[~out.mask], [10, 20, 20, 10])
    with pytest.raises(InputError, match="not an integer"):
        lookupnominal({1: {"u": 1.5}}, "u", zones)


def test_bad_tables(tmp_path, zones):
    with pytest.raises(InputError, match="no such file"):
        read_table(tmp_path / "none.toml")
    (tmp_path / "b.toml").write_text("[zones.a]\nc = 1\n")
    with pytest.raises(InputError, match="'a' is not an integer"):
        read_table(tmp_path / "b.toml", "zones")
    with pytest.raises(InputError, match="not a finite number"):
        lookupscalar({1: {"c": "x"}, 2: {"c": 1.0}, 3: {"c": 1.0}}, "c", zones)
    with pytest.raises(TypeError):
        lookupscalar({1: {"c": 1.0}}, "c", nominal(zones).values)
