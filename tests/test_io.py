"""readmap/report: formats, round trips, georeference, nodata, atomic writes, bad input."""

from __future__ import annotations

import os

import numpy as np
import pytest
import rasterio
from conftest import make_grid, random_scalar, shared_path

import maplang as ml
from maplang import Field


def test_geotiff_round_trip_keeps_values_crs_nodata_and_tags(tmp_path, rng, grid):
    a = random_scalar(rng, grid)
    p = ml.report(a, tmp_path / "a", tags={"model": "test", "step": 3})
    assert p.name == "a.tif"
    b = ml.readmap(p)
    assert b.grid == a.grid and b.scale is a.scale
    np.testing.assert_array_equal(b.mask, a.mask)
    np.testing.assert_array_equal(b.values[~b.mask], a.values[~a.mask])  # float64, exact
    with rasterio.open(p) as src:
        assert src.crs.to_epsg() == 32633
        assert src.nodata == -9999.0
        assert src.tags()["model"] == "test" and src.tags()["step"] == "3"
        assert src.tags()["MAPLANG_VERSION"] == ml.__version__
        assert src.profile["compress"].lower() == "deflate"


@pytest.mark.parametrize(
    "conv,scale", [(ml.nominal, "nominal"), (ml.boolean, "boolean"), (ml.ordinal, "ordinal")]
)
def test_integer_scales_round_trip(tmp_path, rng, grid, conv, scale):
    f = conv(random_scalar(rng, grid, low=-3, high=3))
    g = ml.readmap(ml.report(f, tmp_path / f"{scale}.tif"))
    assert g.scale.value == scale
    np.testing.assert_array_equal(g.values, f.values)


def test_large_field_is_tiled(tmp_path, rng):
    g = make_grid((300, 280))
    p = ml.report(random_scalar(rng, g), tmp_path / "big.tif")
    with rasterio.open(p) as src:
        assert src.profile["tiled"] and src.profile["blockxsize"] == 256


def test_ascii_grid_with_and_without_nodata_line(tmp_path):
    header = "ncols 3\nnrows 2\nxllcorner 10\nyllcorner 20\ncellsize 5\n"
    (tmp_path / "with.asc").write_text(header + "NODATA_value -9999\n1 2 -9999\n4 5 6\n")
    (tmp_path / "without.asc").write_text(header + "1 2 3\n4 5 6.5\n")
    w = ml.readmap(tmp_path / "with.asc")
    assert w.mask.tolist() == [[False, False, True], [False, False, False]]
    assert w.grid.bounds == (10.0, 20.0, 25.0, 30.0)
    wo = ml.readmap(tmp_path / "without.asc")
    assert not wo.mask.any() and wo.values[1, 2] == 6.5


def test_real_ascii_dem_from_shared():
    f = ml.readmap(shared_path("data", "msh2021", "pre_runout_DEM.asc"))
    assert f.scale is ml.ValueScale.SCALAR
    assert f.grid.cellsize == pytest.approx(10.0, rel=1e-6)
    assert np.isfinite(f.values[~f.mask]).all() and (~f.mask).sum() > 1000


def test_pcraster_map_through_gdal(tmp_path, rng, grid):
    # GDAL's PCRaster driver writes CSF files; read one back with its value scale
    a = random_scalar(rng, grid)
    p = tmp_path / "a.map"
    data = a.to_numpy().astype(np.float32)
    with rasterio.open(
        p,
        "w",
        driver="PCRaster",
        width=grid.ncols,
        height=grid.nrows,
        count=1,
        dtype="float32",
        transform=grid.transform,
        nodata=np.nan,
        PCRASTER_VALUESCALE="VS_SCALAR",
    ) as dst:
        dst.write(data, 1)
    m = ml.readmap(p)
    assert m.scale is ml.ValueScale.SCALAR
    np.testing.assert_array_equal(m.mask, a.mask)
    np.testing.assert_allclose(m.values[~m.mask], data[~a.mask])


def test_missing_and_non_raster_files(tmp_path):
    with pytest.raises(FileNotFoundError, match="nope.tif"):
        ml.readmap(tmp_path / "nope.tif")
    bad = tmp_path / "notes.tif"
    bad.write_text("this is not a raster")
    with pytest.raises(ml.RasterReadError, match="notes.tif"):
        ml.readmap(bad)


def test_multiband_rejected(tmp_path, grid):
    p = tmp_path / "rgb.tif"
    with rasterio.open(p, "w", driver="GTiff", width=4, height=3, count=3, dtype="uint8") as dst:
        dst.write(np.zeros((3, 3, 4), np.uint8))
    with pytest.raises(ml.RasterReadError, match="3 bands"):
        ml.readmap(p)


def test_nan_and_nodata_in_input_both_become_mv(tmp_path, grid):
    a = np.ones(grid.shape, np.float32)
    a[0, 0], a[0, 1] = np.nan, -32768
    p = tmp_path / "in.tif"
    with rasterio.open(
        p,
        "w",
        driver="GTiff",
        width=grid.ncols,
        height=grid.nrows,
        count=1,
        dtype="float32",
        transform=grid.transform,
        nodata=-32768,
    ) as dst:
        dst.write(a, 1)
    f = ml.readmap(p)
    assert f.mask[0, 0] and f.mask[0, 1] and f.mask.sum() == 2


def test_report_is_atomic_and_keeps_old_file_on_failure(tmp_path, rng, grid, monkeypatch):
    p = ml.report(random_scalar(rng, grid), tmp_path / "h.tif")
    before = p.read_bytes()

    def boom(*args, **kwargs):
        raise RuntimeError("disk full")

    monkeypatch.setattr(rasterio.io.DatasetWriter, "write", boom)
    with pytest.raises(RuntimeError, match="disk full"):
        ml.report(random_scalar(rng, grid), p)
    assert p.read_bytes() == before
    assert [f for f in os.listdir(tmp_path) if f.endswith(".tmp")] == []


def test_report_rejects_non_field_and_sentinel_collision(tmp_path, grid):
    with pytest.raises(TypeError, match="expected a Field"):
        ml.report(np.zeros(grid.shape), tmp_path / "x.tif")
    f = Field.from_numpy(np.full(grid.shape, -9999.0), like=grid, nodata=None)
    with pytest.raises(ValueError, match="nodata"):
        ml.report(f, tmp_path / "x.tif")


def test_report_gives_normal_file_permissions(tmp_path, grid):
    p = ml.report(ml.spatial(1.0, grid), tmp_path / "perm.tif")
    umask = os.umask(0)
    os.umask(umask)
    assert os.stat(p).st_mode & 0o777 == 0o666 & ~umask
