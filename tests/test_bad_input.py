"""Bad input never gives a traceback or a silent wrong result.

A table of bad inputs run through the real command line, ``python -m maplang MODEL.py ...``,
for every model (runout, runout_mc, initiation, postanalysis, column_collapse): each must end
with exit status 2, a message of one or two lines that names the input, no Python traceback,
and no output file left behind (only ``run.json``, marked failed). A second table calls the
library directly. Then: a full disk (a small tmpfs, when running as root), damaged and
mismatched Monte Carlo run state, ``--on-error continue`` with every sample failing,
``--workers`` above the CPU count, and a SIGKILL of a 2-worker run (no process left).
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import rasterio
from affine import Affine

import maplang
from maplang import Field, Grid, InputError, readmap, report

REPO = Path(__file__).resolve().parents[1]
ENV = {**os.environ, "NUMBA_THREADING_LAYER": "omp", "OMP_WAIT_POLICY": "passive"}
ENV.pop("MAPLANG_DEBUG", None)

CRS = "EPSG:32633"
T = Affine(10.0, 0.0, 500000.0, 0.0, -10.0, 5000120.0)  # 12 x 12 cells of 10 m
SHAPE = (12, 12)


# ---------------------------------------------------------------------------------------------
# input files
# ---------------------------------------------------------------------------------------------
def _tif(path, data, transform=T, crs=CRS, nodata=-9999.0, **extra):
    data = np.asarray(data)
    bands = data if data.ndim == 3 else data[None]
    with rasterio.open(
        path,
        "w",
        driver="GTiff",
        height=bands.shape[1],
        width=bands.shape[2],
        count=bands.shape[0],
        dtype=bands.dtype.name,
        crs=crs,
        transform=transform,
        nodata=nodata,
        **extra,
    ) as dst:
        dst.write(bands)
    return path


def _dump(path, step, atoms, columns="id type x y z radius", truncate=False):
    lines = [
        "ITEM: TIMESTEP",
        str(step),
        "ITEM: NUMBER OF ATOMS",
        str(len(atoms)),
        "ITEM: BOX BOUNDS pp pp pp",
        "0 0.1",
        "0 0.02",
        "0 0.1",
        f"ITEM: ATOMS {columns}",
    ]
    lines += [" ".join(str(v) for v in a) for a in atoms]
    if truncate:
        lines = lines[:-2]
    Path(path).write_text("\n".join(lines) + "\n")
    return path


def build_inputs(d: Path) -> dict:
    """Every input file the tables use, under folder ``d``; returns name -> path string."""
    d.mkdir(parents=True, exist_ok=True)
    rows, cols = np.mgrid[0 : SHAPE[0], 0 : SHAPE[1]]
    dem = (200.0 - 5.0 * rows - 0.5 * cols).astype("float64")
    rel = np.zeros(SHAPE)
    rel[1:4, 4:7] = 2.0
    f = {}
    f["dem"] = _tif(d / "dem.tif", dem)
    f["release"] = _tif(d / "release.tif", rel)
    f["zones"] = _tif(d / "zones.tif", np.full(SHAPE, 3, "int32"), nodata=-1)
    f["other_grid"] = _tif(d / "other_grid.tif", rel, transform=T * Affine.translation(3, 0))
    f["two_bands"] = _tif(d / "two_bands.tif", np.stack([dem, dem]))
    f["geographic"] = _tif(
        d / "geographic.tif", dem, transform=Affine(1e-4, 0, 15.0, 0, -1e-4, 45.0), crs="EPSG:4326"
    )
    f["rotated"] = _tif(d / "rotated.tif", dem, transform=T * Affine.rotation(20.0))
    f["nonsquare"] = _tif(d / "nonsquare.tif", dem, transform=Affine(10, 0, 500000, 0, -5, 5e6))
    one_huge = dem.copy()
    one_huge[5, 5] = 1e300
    f["one_huge"] = _tif(d / "one_huge.tif", one_huge)
    f["all_huge"] = _tif(d / "all_huge.tif", 1e300 + dem * 1e285)
    inf = dem.copy()
    inf[2, 3] = np.inf
    f["inf"] = _tif(d / "inf.tif", inf)
    high = dem.copy()
    high[7, 2] = 12000.0
    f["too_high"] = _tif(d / "too_high.tif", high)
    prob = np.full(SHAPE, 0.5)
    prob[0, 0] = 2.0
    f["prob_bad"] = _tif(d / "prob_bad.tif", prob)
    # ESRI ASCII grids with a bad cell size
    body = "\n".join(" ".join(f"{v:.1f}" for v in row) for row in dem) + "\n"
    for name, cs in (("neg_cellsize", "-10"), ("zero_cellsize", "0"), ("nan_cellsize", "nan")):
        p = d / f"{name}.asc"
        p.write_text(
            f"ncols 12\nnrows 12\nxllcorner 500000\nyllcorner 5000000\ncellsize {cs}\n" + body
        )
        f[name] = p
    # truncated / corrupt files
    with rasterio.open(
        d / "full.map", "w", driver="PCRaster", height=12, width=12, count=1,
        dtype="float32", crs=CRS, transform=T, PCRASTER_VALUESCALE="VS_SCALAR",
    ) as dst:  # fmt: skip
        dst.write(dem.astype("float32"), 1)
    for src, name in (("full.map", "truncated.map"), ("dem.tif", "truncated.tif")):
        b = (d / src).read_bytes()
        (d / name).write_bytes(b[: len(b) // 2])
        f[name.replace(".", "_")] = d / name
    asc = (d / "neg_cellsize.asc").read_text().replace("cellsize -10", "cellsize 10")
    (d / "truncated.asc").write_text(asc[: len(asc) // 2])
    f["truncated_asc"] = d / "truncated.asc"
    (d / "garbage.tif").write_bytes(b"this is not a raster\n" * 20)
    f["garbage"] = d / "garbage.tif"
    # polygon files
    (d / "bad.geojson").write_text('{"type": "FeatureCollection", "features": [ {')
    f["bad_polygons"] = d / "bad.geojson"
    pts = {
        "type": "FeatureCollection",
        "features": [
            {"type": "Feature", "properties": {},
             "geometry": {"type": "Point", "coordinates": [500050.0, 5000050.0]}}
        ],
    }  # fmt: skip
    (d / "points.geojson").write_text(json.dumps(pts))
    f["point_polygons"] = d / "points.geojson"
    # initiation zone tables, rain series
    (d / "zones.toml").write_text(
        "[zones.3]\ncohesion = 2000.0\nphi = 30.0\ngamma_s = 18000.0\nks = 1e-5\nd0 = 1e-5\n"
    )
    f["zone_table"] = d / "zones.toml"
    (d / "bad_zones.toml").write_text("[zones.3\ncohesion = = 1\n")
    f["bad_toml"] = d / "bad_zones.toml"
    (d / "bad_reference.json").write_text('{"thesis": {"table_4_3": ')
    f["bad_json"] = d / "bad_reference.json"
    (d / "rain.csv").write_text("start_h,end_h,intensity\n0,2,abc\n")
    f["bad_rain"] = d / "rain.csv"
    # granular dumps
    atoms = [(i + 1, 1, 0.01 * (i % 5), 0.01, 0.005 * (i // 5), 0.002) for i in range(10)]
    _dump(d / "dump_0.txt", 0, atoms)
    _dump(d / "dump_100.txt", 100, atoms)
    f["dumps"] = d / "dump_*.txt"
    _dump(d / "trunc_dump.txt", 0, atoms, truncate=True)
    _dump(d / "dump.txt", 0, atoms)
    f["trunc_dump"] = d / "trunc_dump.txt"
    _dump(d / "noradius_0.txt", 0, [a[:5] for a in atoms], columns="id type x y z")
    _dump(d / "noradius_100.txt", 100, [a[:5] for a in atoms], columns="id type x y z")
    f["noradius_dumps"] = d / "noradius_*.txt"
    (d / "a_file").write_text("not a folder\n")
    f["a_file"] = d / "a_file"
    (d / "folder.tif").mkdir()
    f["folder_tif"] = d / "folder.tif"
    f["missing"] = d / "missing.tif"
    return {k: str(v) for k, v in f.items()}


# ---------------------------------------------------------------------------------------------
# the command-line table: (id, model, arguments, what the message must name)
# ---------------------------------------------------------------------------------------------
RUNOUT = "models/runout.py"
MC = "models/runout_mc.py"
INIT = "models/initiation.py"
POST = "models/postanalysis.py"
COLL = "models/column_collapse.py"


def _runout(**kw):
    base = {"dem": "{dem}", "release": "{release}", "t_end": "2"}
    base.update(kw)
    return [a for k, v in base.items() for a in ("--set", f"{k}={v}")]


def _mc(**kw):
    base = {"dem": "{dem}", "release": "{release}", "t_end": "2", "figures": "false"}
    base.update(kw)
    sets = [a for k, v in base.items() for a in ("--set", f"{k}={v}")]
    return ["--samples", "2", "--quiet", *sets]


def _init(**kw):
    base = {"dem": "{dem}", "zones": "{zones}", "zone_table": "{zone_table}"}
    base.update(kw)
    return ["--steps", "2"] + [a for k, v in base.items() for a in ("--set", f"{k}={v}")]


def _post(**kw):
    base = {"figures": "false"}
    base.update(kw)
    return [a for k, v in base.items() for a in ("--set", f"{k}={v}")]


def _coll(**kw):
    base = {"dumps": "{dumps}"}
    base.update(kw)
    return [a for k, v in base.items() for a in ("--set", f"{k}={v}")]


CLI_CASES = [
    # runout: the DEM
    ("runout-dem-missing", RUNOUT, _runout(dem="{missing}"), ["missing.tif"]),
    ("runout-dem-not-a-raster", RUNOUT, _runout(dem="{garbage}"), ["garbage.tif"]),
    (
        "runout-dem-negative-cellsize",
        RUNOUT,
        _runout(dem="{neg_cellsize}"),
        ["neg_cellsize.asc", "cell size"],
    ),
    ("runout-dem-zero-cellsize", RUNOUT, _runout(dem="{zero_cellsize}"), ["zero_cellsize.asc"]),
    (
        "runout-dem-nan-cellsize",
        RUNOUT,
        _runout(dem="{nan_cellsize}"),
        ["nan_cellsize.asc", "not finite"],
    ),
    (
        "runout-dem-truncated-map",
        RUNOUT,
        _runout(dem="{truncated_map}"),
        ["truncated.map", "truncated"],
    ),
    ("runout-dem-truncated-tif", RUNOUT, _runout(dem="{truncated_tif}"), ["truncated.tif", "GDAL"]),
    ("runout-dem-truncated-asc", RUNOUT, _runout(dem="{truncated_asc}"), ["truncated.asc"]),
    ("runout-dem-two-bands", RUNOUT, _runout(dem="{two_bands}"), ["two_bands.tif", "2 bands"]),
    ("runout-dem-one-cell-1e300", RUNOUT, _runout(dem="{one_huge}"), ["one_huge.tif", "row 5"]),
    ("runout-dem-all-cells-1e300", RUNOUT, _runout(dem="{all_huge}"), ["all_huge.tif"]),
    ("runout-dem-infinite-cell", RUNOUT, _runout(dem="{inf}"), ["inf.tif", "non-finite"]),
    (
        "runout-dem-implausible-elevation",
        RUNOUT,
        _runout(dem="{too_high}"),
        ["too_high.tif", "elevation", "row 7, col 2"],
    ),
    (
        "runout-dem-geographic",
        RUNOUT,
        _runout(dem="{geographic}"),
        ["geographic.tif", "geographic"],
    ),
    ("runout-dem-rotated", RUNOUT, _runout(dem="{rotated}"), ["rotated.tif", "rotated (20 deg"]),
    ("runout-dem-nonsquare", RUNOUT, _runout(dem="{nonsquare}"), ["dem", "non-square"]),
    ("runout-dem-is-a-folder", RUNOUT, _runout(dem="{tmp}"), ["dem"]),
    # runout: the other inputs
    ("runout-release-other-grid", RUNOUT, _runout(release="{other_grid}"), ["different grids"]),
    ("runout-release-truncated", RUNOUT, _runout(release="{truncated_tif}"), ["truncated.tif"]),
    (
        "runout-release-polygons-malformed",
        RUNOUT,
        _runout(release="{bad_polygons}", release_thickness="1"),
        ["bad.geojson"],
    ),
    (
        "runout-release-polygons-missing",
        RUNOUT,
        _runout(release="{tmp}/nothing.geojson", release_thickness="1"),
        ["nothing.geojson"],
    ),
    ("runout-erodible-other-grid", RUNOUT, _runout(erodible="{other_grid}"), ["different grids"]),
    ("runout-erodible-missing", RUNOUT, _runout(erodible="{missing}"), ["missing.tif"]),
    ("runout-points-off-grid", RUNOUT, _runout(points="A:0:0"), ["points", "A"]),
    ("runout-bad-crs-setting", RUNOUT, _runout(crs="EPSG:nonsense"), ["crs", "nonsense"]),
    ("runout-out-is-a-file", RUNOUT, _runout() + ["--out", "{a_file}"], ["a_file", "not a folder"]),
    # runout_mc
    ("mc-dem-truncated-map", MC, _mc(dem="{truncated_map}"), ["truncated.map"]),
    ("mc-dem-one-cell-1e300", MC, _mc(dem="{one_huge}"), ["one_huge.tif"]),
    ("mc-dem-geographic", MC, _mc(dem="{geographic}"), ["geographic.tif"]),
    (
        "mc-release-other-grid",
        MC,
        _mc(release="{other_grid}"),
        ["release", "other_grid.tif", "different grids"],
    ),
    ("mc-zones-other-grid", MC, _mc(zones="{other_grid}"), ["zones", "other_grid.tif"]),
    (
        "mc-zones-without-deposition-code",
        MC,
        _mc(zones="{zones}", deposition_code="7"),
        ["zones", "zones.tif"],
    ),
    (
        "mc-observed-dod-other-grid",
        MC,
        _mc(observed_dod="{other_grid}"),
        ["observed_dod", "other_grid.tif"],
    ),
    ("mc-erodible-two-bands", MC, _mc(erodible="{two_bands}"), ["two_bands.tif"]),
    ("mc-bad-elevation-range", MC, _mc(elevation_range="9000,-500"), ["elevation_range"]),
    ("mc-reference-not-json", MC, _mc(reference="{bad_json}"), ["bad_reference.json"]),
    ("mc-reference-missing", MC, _mc(reference="{bad_json}.gone"), ["bad_reference.json.gone"]),
    # initiation
    ("init-dem-truncated-map", INIT, _init(dem="{truncated_map}"), ["truncated.map"]),
    ("init-dem-negative-cellsize", INIT, _init(dem="{neg_cellsize}"), ["neg_cellsize.asc"]),
    ("init-dem-geographic", INIT, _init(dem="{geographic}"), ["geographic.tif"]),
    ("init-zones-other-grid", INIT, _init(zones="{other_grid}"), ["zones", "other_grid.tif"]),
    ("init-zone-table-bad-toml", INIT, _init(zone_table="{bad_toml}"), ["bad_zones.toml"]),
    ("init-rain-series-bad", INIT, _init(rain_series="{bad_rain}"), ["rain.csv"]),
    (
        "init-depth-raster-other-grid",
        INIT,
        _init(depth="{other_grid}"),
        ["depth", "other_grid.tif"],
    ),
    # postanalysis
    (
        "post-pre-and-dod-other-grids",
        POST,
        _post(pre="{dem}", dod="{other_grid}"),
        ["other_grid.tif", "dem.tif"],
    ),
    ("post-pre-truncated", POST, _post(pre="{truncated_tif}", post="{dem}"), ["truncated.tif"]),
    (
        "post-probability-out-of-range",
        POST,
        _post(dod="{release}", probability="{prob_bad}"),
        ["prob_bad.tif"],
    ),
    ("post-path-malformed", POST, _post(dod="{release}", path="1 2, x y"), ["path"]),
    (
        "post-path-vector-malformed",
        POST,
        _post(dod="{release}", path="{bad_polygons}"),
        ["bad.geojson"],
    ),
    ("post-post-without-pre", POST, _post(post="{dem}"), ["pre"]),
    ("post-no-input", POST, _post(), ["no input raster"]),
    ("post-dod-one-cell-1e300", POST, _post(dod="{one_huge}"), ["one_huge.tif"]),
    # column_collapse
    ("collapse-no-dump-matches", COLL, _coll(dumps="{tmp}/nothing_*.txt"), ["nothing_"]),
    ("collapse-dump-truncated", COLL, _coll(dumps="{trunc_dump}"), ["trunc_dump.txt"]),
    (
        "collapse-dump-missing-column",
        COLL,
        _coll(dumps="{noradius_dumps}"),
        ["noradius_0.txt", "radius"],
    ),
    (
        "collapse-single-snapshot",
        COLL,
        _coll(dumps="{tmp}/dump.txt"),
        ["dump.txt", "two snapshots"],
    ),
    ("collapse-column-types-bad", COLL, _coll(column_types="a,b"), ["column_types"]),
    ("collapse-z-floor-bad", COLL, _coll(z_floor="low"), ["z_floor"]),
    ("collapse-not-a-dump", COLL, _coll(dumps="{garbage}"), ["garbage.tif"]),
    # the command line itself
    ("cli-unknown-parameter", RUNOUT, _runout(nonsense="1"), ["nonsense"]),
    ("cli-config-missing", RUNOUT, ["--config", "{tmp}/none.toml"], ["none.toml"]),
]


def run_cli(model, args, out, cwd=REPO, python=sys.executable, timeout=300):
    cmd = [python, "-m", "maplang", model, *args]
    if "--out" not in args:
        cmd += ["--out", str(out)]
    return subprocess.run(cmd, cwd=cwd, env=ENV, capture_output=True, text=True, timeout=timeout)


def fill(args, files: dict, tmp: Path) -> list[str]:
    return [a.format(tmp=tmp, **files) for a in args]


@pytest.fixture(scope="module")
def inputs(tmp_path_factory):
    d = tmp_path_factory.mktemp("bad_inputs")
    return d, build_inputs(d)


def left_outputs(out: Path) -> list[str]:
    """Files a failed run left in ``out`` besides run.json (and its own run state)."""
    if not out.is_dir():
        return []
    return sorted(
        str(p.relative_to(out))
        for p in out.rglob("*")
        if p.is_file() and p.name != "run.json" and ".maplang" not in p.parts
    )


@pytest.mark.parametrize(("model", "args", "names"), [c[1:] for c in CLI_CASES],
                         ids=[c[0] for c in CLI_CASES])  # fmt: skip
def test_bad_input_cli(inputs, tmp_path, model, args, names):
    d, files = inputs
    out = tmp_path / "out"
    proc = run_cli(model, fill(args, files, d), out)
    err = proc.stderr
    assert proc.returncode == 2, err
    assert "Traceback" not in err, err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    first = next(i for i, ln in enumerate(lines) if ln.startswith("maplang: error:"))
    assert len(lines) - first <= 2, err  # one or two lines, and nothing after them
    for name in names:
        assert name.format(**files) in err, (name, err)
    assert left_outputs(out) == [], err
    run_json = out / "run.json"
    if run_json.exists():  # the run had started: it is marked failed
        assert json.loads(run_json.read_text())["status"] == "failed"


def test_table_covers_every_model():
    models = {c[1] for c in CLI_CASES}
    assert models == {RUNOUT, MC, INIT, POST, COLL}
    assert len(CLI_CASES) + len(LIBRARY_CASES) >= 40


# ---------------------------------------------------------------------------------------------
# the library table: (id, call, exception class, what the message must name)
# ---------------------------------------------------------------------------------------------
def _grid_cellsize(t):
    return Grid(SHAPE, t, CRS).cellsize


LIBRARY_CASES = [
    (
        "readmap-negative-cellsize",
        lambda f: readmap(f["neg_cellsize"]),
        maplang.GeoreferenceError,
        ["neg_cellsize.asc"],
    ),
    (
        "readmap-truncated-map",
        lambda f: readmap(f["truncated_map"]),
        maplang.RasterReadError,
        ["truncated.map", "implies 832"],
    ),
    (
        "readmap-truncated-tif",
        lambda f: readmap(f["truncated_tif"]),
        maplang.RasterReadError,
        ["truncated.tif"],
    ),
    (
        "readmap-two-bands",
        lambda f: readmap(f["two_bands"]),
        maplang.RasterReadError,
        ["two_bands.tif"],
    ),
    (
        "readmap-all-1e300",
        lambda f: readmap(f["all_huge"]),
        maplang.RasterValueError,
        ["all_huge.tif", "144 cell(s)"],
    ),
    ("readmap-garbage", lambda f: readmap(f["garbage"]), maplang.RasterReadError, ["garbage"]),
    (
        "check-elevation-range",
        lambda f: maplang.io.check_elevation(readmap(f["too_high"]), "dem"),
        maplang.RasterValueError,
        ["dem", "12000"],
    ),
    (
        "grid-rotated-cellsize",
        lambda f: _grid_cellsize(T * Affine.rotation(20.0)),
        maplang.GeoreferenceError,
        ["rotated", "20 deg"],
    ),
    (
        "grid-nonsquare-cellsize",
        lambda f: _grid_cellsize(Affine(10, 0, 0, 0, -5, 0)),
        maplang.GeoreferenceError,
        ["non-square", "10 x 5"],
    ),
    (
        "grid-zero-cellsize",
        lambda f: Grid.from_origin(0, 0, 0.0, SHAPE),
        maplang.GeoreferenceError,
        ["cellsize"],
    ),
    (
        "grid-bad-crs",
        lambda f: Grid(SHAPE, T, "EPSG:nonsense"),
        maplang.GeoreferenceError,
        ["EPSG:nonsense"],
    ),
    (
        "report-into-a-file",
        lambda f: report(readmap(f["dem"]), Path(f["a_file"]) / "x.tif"),
        maplang.OutputWriteError,
        ["x.tif", "a_file is a file, not a folder"],
    ),
    (
        "report-onto-a-folder",
        lambda f: report(readmap(f["dem"]), f["folder_tif"]),
        maplang.OutputWriteError,
        ["folder.tif", "is a folder"],
    ),
]


@pytest.mark.parametrize(("call", "cls", "names"), [c[1:] for c in LIBRARY_CASES],
                         ids=[c[0] for c in LIBRARY_CASES])  # fmt: skip
def test_bad_input_library(inputs, call, cls, names):
    d, files = inputs
    before = sorted(p.name for p in d.iterdir())
    with pytest.raises(cls) as e:
        call(files)
    assert isinstance(e.value, InputError)
    for name in names:
        assert name in str(e.value), (name, str(e.value))
    assert sorted(p.name for p in d.iterdir()) == before  # no temp or partial file left


def test_missing_crs_warns_and_crs_setting_states_it(inputs):
    d, files = inputs
    p = Path(d) / "nocrs.tif"
    _tif(p, np.ones(SHAPE), crs=None)
    with pytest.warns(UserWarning, match="nocrs.tif has no CRS"):
        f = readmap(p)
    assert f.grid.crs is None
    f = readmap(p, crs="EPSG:32643")
    assert f.grid.crs.to_epsg() == 32643


# ---------------------------------------------------------------------------------------------
# disk full
# ---------------------------------------------------------------------------------------------
@pytest.fixture
def full_disk(tmp_path):
    """A 96 KiB tmpfs with 24 KiB free: room for run.json and CSVs, not for a raster."""
    if os.geteuid() != 0 or shutil.which("mount") is None:
        pytest.skip("a small tmpfs needs root")
    mnt = tmp_path / "full"
    mnt.mkdir()
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=96k", "tmpfs", str(mnt)],
                       capture_output=True, text=True)  # fmt: skip
    if r.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs: {r.stderr.strip()}")
    try:
        (mnt / "filler").write_bytes(b"\0" * (72 * 1024))
        yield mnt
    finally:
        subprocess.run(["umount", str(mnt)], check=False)


def test_report_on_a_full_disk_leaves_no_file(full_disk):
    g = Grid.from_origin(500000.0, 5000000.0, 10.0, (200, 200), CRS)
    f = Field.from_numpy(np.random.default_rng(0).random((200, 200)), like=g)
    target = full_disk / "dem_final.tif"
    with pytest.raises(maplang.OutputWriteError) as e:
        report(f, target)
    msg = str(e.value)
    assert str(target) in msg and ".tmp" not in msg
    assert sorted(p.name for p in full_disk.iterdir()) == ["filler"]
    with pytest.raises(maplang.OutputWriteError, match="dem.json.*full"):
        maplang.atomic.atomic_write_text(full_disk / "dem.json", "x" * 100_000)
    assert sorted(p.name for p in full_disk.iterdir()) == ["filler"]


def test_cli_run_on_a_full_disk_exits_2_naming_the_output(inputs, full_disk):
    d, files = inputs
    big = Path(d) / "big_dem.tif"
    rows = np.arange(120)[:, None] * -0.5 + np.zeros((120, 120)) + 300.0
    _tif(big, rows + np.random.default_rng(1).random((120, 120)))
    rel = np.zeros((120, 120))
    rel[5:10, 50:60] = 1.0
    _tif(Path(d) / "big_rel.tif", rel)
    out = full_disk / "run"
    args = ["--set", f"dem={big}", "--set", f"release={Path(d) / 'big_rel.tif'}",
            "--set", "t_end=1", "--out", str(out)]  # fmt: skip
    proc = run_cli(RUNOUT, args, out)
    assert proc.returncode == 2, proc.stderr
    assert "Traceback" not in proc.stderr
    last = proc.stderr.strip().splitlines()[-1]  # (libtiff prints its own "No space" lines)
    assert last.startswith(f"maplang: error: cannot write {out}/") and ".tif" in last, last
    assert "disk full" in last and ".tmp" not in last
    assert left_outputs(out) == []  # mass_balance.csv, written before, is removed too
    assert json.loads((out / "run.json").read_text())["status"] == "failed"


# ---------------------------------------------------------------------------------------------
# Monte Carlo run state, failed samples, workers, orphans
# ---------------------------------------------------------------------------------------------
SMALL_MC = '''
import time
from maplang import *


class Small(StaticModel, MonteCarloModel):
    """Reads a map, adds the sampled a; fails when a > limit."""

    a = Parameter(1.0, range=(0.0, 10.0), dist=Uniform(0.0, 2.0), help="offset")
    limit = Parameter(5.0, help="fail above this")
    dem = Parameter("dem.tif", help="input map")
    sleep = Parameter(0.0, help="seconds per sample")

    def initial(self):
        time.sleep(self.sleep)
        if self.a > self.limit:
            raise ValueError("a above the limit")
        self.collect(self.readmap(self.dem) + self.a, "z")
'''


@pytest.fixture
def small_mc(tmp_path, inputs):
    d, files = inputs
    model = tmp_path / "small.py"
    model.write_text(SMALL_MC)
    dem = tmp_path / "dem.tif"
    shutil.copy(files["dem"], dem)
    return model, dem


def _mc_args(model, dem, out, *extra):
    return [str(model), "--samples", "6", "--quiet", "--checkpoint-every", "0",
            "--set", f"dem={dem}", "--out", str(out), *extra]  # fmt: skip


def _cli(args, **kw):
    return subprocess.run([sys.executable, "-m", "maplang", *args], cwd=REPO, env=ENV,
                          capture_output=True, text=True, timeout=300, **kw)  # fmt: skip


def test_resume_after_input_changed_is_refused_listing_only_that(small_mc, tmp_path):
    model, dem = small_mc
    out = tmp_path / "o"
    assert _cli(_mc_args(model, dem, out)).returncode == 0
    with rasterio.open(dem, "r+") as dst:  # same name, other contents
        dst.write(dst.read(1) + 1.0, 1)
    proc = _cli(_mc_args(model, dem, out, "--resume"))
    assert proc.returncode == 2, proc.stderr
    assert "input file of dem changed" in proc.stderr and "Traceback" not in proc.stderr
    assert "parameters" not in proc.stderr  # only the differing key is listed
    assert len(proc.stderr.strip().splitlines()) <= 2


def test_damaged_checkpoint_is_reported_and_the_run_recovers(small_mc, tmp_path):
    model, dem = small_mc
    ref, out = tmp_path / "ref", tmp_path / "o"
    assert _cli(_mc_args(model, dem, ref)).returncode == 0
    assert _cli(_mc_args(model, dem, out)).returncode == 0
    ckpt = out / ".maplang" / "checkpoint.npz"
    ckpt.write_bytes(ckpt.read_bytes()[:100])  # truncated: BadZipFile on main
    (out / "z_mean.tif").unlink()
    proc = _cli(_mc_args(model, dem, out, "--resume"))
    assert proc.returncode == 0, proc.stderr
    assert f"checkpoint {ckpt} is damaged" in proc.stderr and "Traceback" not in proc.stderr
    np.testing.assert_array_equal(readmap(out / "z_mean.tif").values,
                                  readmap(ref / "z_mean.tif").values)  # fmt: skip


def test_damaged_fingerprint_exits_2_naming_the_file(small_mc, tmp_path):
    model, dem = small_mc
    out = tmp_path / "o"
    assert _cli(_mc_args(model, dem, out)).returncode == 0
    fp = out / ".maplang" / "fingerprint.json"
    fp.write_text("{not json")
    proc = _cli(_mc_args(model, dem, out, "--resume"))
    assert proc.returncode == 2 and str(fp) in proc.stderr and "Traceback" not in proc.stderr


def test_every_sample_failing_under_continue_gives_the_summary_and_exit_3(small_mc, tmp_path):
    model, dem = small_mc
    out = tmp_path / "o"
    proc = _cli(_mc_args(model, dem, out, "--on-error", "continue", "--set", "limit=-1"))
    assert proc.returncode == 3, proc.stderr
    assert "all 6 samples failed" in proc.stderr and "Traceback" not in proc.stderr
    rows = (out / "samples.csv").read_text().splitlines()
    assert len(rows) == 7 and all(",failed," in r for r in rows[1:])


def test_workers_above_cpu_count_are_capped_with_a_warning(small_mc, tmp_path):
    model, dem = small_mc
    out = tmp_path / "o"
    proc = _cli(_mc_args(model, dem, out, "--workers", "1000"))
    assert proc.returncode == 0, proc.stderr
    ncpu = len(os.sched_getaffinity(0))
    assert f"--workers 1000 is more than the {ncpu} CPUs" in proc.stderr
    assert json.loads((out / "run.json").read_text())["monte_carlo"]["workers"] == ncpu


def _descendants(pid: int) -> set[int]:
    children = {}
    for p in Path("/proc").iterdir():
        if p.name.isdigit():
            try:
                ppid = int((p / "stat").read_text().rsplit(")", 1)[1].split()[1])
            except (OSError, IndexError, ValueError):
                continue
            children.setdefault(ppid, set()).add(int(p.name))
    out, todo = set(), [pid]
    while todo:
        for c in children.get(todo.pop(), ()):
            if c not in out:
                out.add(c)
                todo.append(c)
    return out


def _running(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (OSError, IndexError):
        return False
    return state != "Z"


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_sigkill_of_a_two_worker_run_leaves_no_process(small_mc, tmp_path):
    model, dem = small_mc
    out = tmp_path / "o"
    args = _mc_args(model, dem, out, "--workers", "2", "--set", "sleep=1.0")
    args[2] = "40"  # --samples
    proc = subprocess.Popen([sys.executable, "-m", "maplang", *args], cwd=REPO, env=ENV,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)  # fmt: skip
    try:
        deadline = time.monotonic() + 120
        family = set()
        while time.monotonic() < deadline:  # until the fork server has forked 2 workers
            family = _descendants(proc.pid)
            # a sample has finished: its record, or the checkpoint that replaces records
            done = (out / ".maplang" / "checkpoint.npz").exists() or list(
                (out / ".maplang" / "samples").glob("*.npz")
            )
            if len(family) >= 4 and done:
                break
            time.sleep(0.2)
        assert len(family) >= 4, "the workers did not start"
        family = _descendants(proc.pid)
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=10)
        time.sleep(5.0)
        left = [p for p in family if _running(p)]
        assert left == [], f"processes left after SIGKILL of the parent: {left}"
    finally:
        if proc.poll() is None:
            proc.kill()
        for p in family:  # do not leave them running should the test fail
            if _running(p):
                os.kill(p, signal.SIGKILL)


def test_debug_shows_the_traceback_and_keeps_exit_2(inputs, tmp_path):
    d, files = inputs
    args = fill(_runout(dem="{neg_cellsize}"), files, d) + ["--debug"]
    proc = run_cli(RUNOUT, args, tmp_path / "out")
    assert proc.returncode == 2
    assert "Traceback" in proc.stderr and "GeoreferenceError" in proc.stderr


@pytest.mark.parametrize("bad", ["garbage", "missing"])
@pytest.mark.parametrize("model", [RUNOUT, MC])
def test_a_run_that_fails_on_its_inputs_leaves_nothing(inputs, tmp_path, model, bad):
    """A DEM that is not a raster, or no such file: exit 2 before anything is written, so no
    run.json and none of the --out folders the run created; an --out folder that was there
    stays, empty."""
    d, files = inputs
    dem = "{" + bad + "}"
    args = fill(_runout(dem=dem) if model == RUNOUT else _mc(dem=dem), files, d)
    out = tmp_path / "fresh" / "out"
    proc = run_cli(model, args, out)
    assert proc.returncode == 2, proc.stderr
    assert f"{bad}.tif" in proc.stderr
    assert not (tmp_path / "fresh").exists()
    kept = tmp_path / "kept"
    kept.mkdir()
    proc = run_cli(model, args, kept)
    assert proc.returncode == 2, proc.stderr
    assert kept.is_dir() and list(kept.iterdir()) == []


def test_a_failed_run_removes_what_it_wrote_and_marks_run_json(inputs, tmp_path):
    """postanalysis writes observed_footprint.tif before it reads the bad
    probability map; the failed run must not leave them, and run.json says why."""
    d, files = inputs
    out = tmp_path / "out"
    out.mkdir()
    (out / "notes.txt").write_text("kept: not written by the run\n")
    proc = run_cli(POST, fill(_post(dod="{release}", probability="{prob_bad}"), files, d), out)
    assert proc.returncode == 2, proc.stderr
    assert left_outputs(out) == ["notes.txt"]
    info = json.loads((out / "run.json").read_text())
    assert info["status"] == "failed" and "prob_bad.tif" in info["error"]
    assert "observed_footprint.tif" in info["removed_outputs"]


def test_cli_missing_crs_warns_naming_the_file_and_set_crs_states_it(inputs, tmp_path):
    d, files = inputs
    dod = tmp_path / "dod_nocrs.tif"
    rel = readmap(files["release"]).values
    _tif(dod, rel, crs=None)
    proc = run_cli(POST, fill(_post(dod=str(dod)), files, d), tmp_path / "a")
    assert proc.returncode == 0, proc.stderr
    assert f"maplang: warning: {dod} has no CRS" in proc.stderr
    written = readmap(tmp_path / "a" / "observed_footprint.tif", crs="EPSG:4326")
    assert written.grid.crs.to_epsg() == 4326  # written without CRS, as it was read
    args = fill(_post(dod=str(dod), crs="EPSG:32633"), files, d)
    proc = run_cli(POST, args, tmp_path / "b")
    assert proc.returncode == 0, proc.stderr
    assert "no CRS" not in proc.stderr
    assert readmap(tmp_path / "b" / "observed_footprint.tif").grid.crs.to_epsg() == 32633


def test_model_file_with_a_syntax_error_exits_2_naming_the_line(tmp_path):
    model = tmp_path / "broken.py"
    model.write_text("from maplang import *\n\nclass M(StaticModel)\n    pass\n")
    proc = _cli([str(model), "--out", str(tmp_path / "o")])
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert f"{model} has a syntax error at line 3" in proc.stderr


def test_a_sample_failing_on_a_bad_input_exits_2(small_mc, tmp_path):
    model, dem = small_mc
    out = tmp_path / "o"
    args = _mc_args(model, dem, out)
    args[args.index(f"dem={dem}")] = f"dem={tmp_path / 'gone.tif'}"
    proc = _cli(args)
    assert proc.returncode == 2, proc.stderr
    assert "gone.tif" in proc.stderr and "Traceback" not in proc.stderr


def test_damaged_sample_record_is_named_and_dropped(tmp_path):
    from maplang.framework.resume import RunState, SampleResult

    state = RunState(tmp_path)
    state.reset()
    good = SampleResult(1, {"a": 0.5}, "ok", {"v": 1.0})
    state.write_record(good)
    state.write_record(SampleResult(2, {"a": 0.7}, "ok", {"v": 2.0}))
    bad = state.samples_dir / "2.npz"
    bad.write_bytes(bad.read_bytes()[:50])
    with pytest.raises(maplang.ResumeError, match=f"sample record {bad} is damaged"):
        state.read_record(2)
    dropped = state.drop_damaged_records()
    assert [p for p, _ in dropped] == [bad] and not bad.exists()
    assert state.recorded_samples() == {1} and state.read_record(1).scalars == {"v": 1.0}
