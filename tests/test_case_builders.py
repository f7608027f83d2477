"""SYNTHETIC thesis cases (scripts/build_synthetic_cases.py): volumes, zones, points, CRS, slopes,
and that the committed data/<case>/ files are what the builder makes."""

from __future__ import annotations

import json
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from conftest import load_script

from maplang import readmap

ROOT = Path(__file__).resolve().parents[1]
B = load_script("scripts/build_synthetic_cases.py")

VOLUMES = {"peringalam": 437.0, "kaipalli": 2276.25}  # thesis Table 4.2


@pytest.mark.parametrize("name", sorted(B.CASES))
def test_volumes_zones_points(name):
    g = B.CASES[name]
    dem, rel, ero, zones, grid, meta = B.build(g)
    ca = g.cellsize**2
    assert rel.min() >= 0 and ero.min() >= 0
    assert rel.sum() * ca == pytest.approx(VOLUMES[name], rel=1e-12)
    assert ero.sum() * ca == pytest.approx(g.erodible_volume, rel=1e-12)
    assert meta["release_volume_m3"] == pytest.approx(VOLUMES[name], rel=1e-12)
    assert meta["synthetic"] is True and "SYNTHETIC" in meta["note"]
    # zones ordered downslope: initiation, scour, deposition (mean column grows)
    cols = np.broadcast_to(np.arange(dem.shape[1]), dem.shape)
    means = [cols[zones == z].mean() for z in (1, 2, 3)]
    assert means[0] < means[1] < means[2]
    # release in the initiation zone, erodible layer in the scour zone only
    assert set(np.unique(zones[rel > 0])) == {1}
    assert set(np.unique(zones[ero > 0])) == {2}
    # points: D in the deposition zone on the valley axis, R at the channel's end
    d, r = meta["points"]["D"], meta["points"]["R"]
    assert zones[d["row"], d["col"]] == 3
    assert zones[r["row"], r["col"]] == 2 and zones[r["row"], r["col"] + 1] == 3
    assert grid.index(d["x"], d["y"]) == (d["row"], d["col"])
    axis = dem.shape[0] // 2
    assert np.argmin(dem[:, d["col"]]) in (axis - 1, axis)
    # projected CRS in metres, square cells
    assert not grid.is_geographic and grid.is_square
    assert grid.crs.axis_info[0].unit_name == "metre"


@pytest.mark.parametrize("name", sorted(B.CASES))
def test_longitudinal_slopes(name):
    g = B.CASES[name]
    s = np.array([10.0, g.s_scour + 20.0, g.s_deposit + 5.0, g.s_counter + 5.0])
    z = B.longitudinal_profile(s, g)
    zs = B.longitudinal_profile(s + 1.0, g)
    slopes = np.degrees(np.arctan(-(zs - z)))
    np.testing.assert_allclose(slopes, [g.slope_source, g.slope_scour, g.slope_deposit,
                                        -g.slope_counter], atol=1e-9)
    # steep source and channel, gentle deposition
    assert g.slope_source > g.slope_scour > math.degrees(math.atan(0.5)) > g.slope_deposit


def test_release_scales_with_geometry():
    g = replace(B.CASES["peringalam"], cellsize=6.0, release_volume=100.0, erodible_volume=50.0)
    dem, rel, ero, zones, grid, meta = B.build(g)
    assert rel.sum() * 36.0 == pytest.approx(100.0)
    assert ero.sum() * 36.0 == pytest.approx(50.0)
    assert grid.shape == g.shape


@pytest.mark.parametrize("name", sorted(B.CASES))
def test_committed_data_match_builder(name, tmp_path):
    folder = B.write_case(B.CASES[name], tmp_path)
    committed = ROOT / "data" / name
    for f in ("dem", "release", "erodible", "zones"):
        a = readmap(folder / f"{f}.tif")
        b = readmap(committed / f"{f}.tif")
        assert a.grid.crs == b.grid.crs
        np.testing.assert_array_equal(a.values, b.values, err_msg=f"{name}/{f}.tif")
    assert json.loads((folder / "case.json").read_text()) == json.loads(
        (committed / "case.json").read_text())
