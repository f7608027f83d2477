"""Terrain post-analysis pipeline (analyse_case, models/postanalysis.py), synthetic and real."""

from __future__ import annotations

import importlib.util
import json
import math
from pathlib import Path

import numpy as np
import pytest
from conftest import shared_path

from maplang import Field, Grid, GridMismatchError, StaticFramework, readmap, report
from maplang.analysis.postanalysis import parse_vertices

CELL = 10.0
REPO = Path(__file__).resolve().parents[1]


def grid(shape=(20, 30)):
    return Grid.from_origin(5000.0, 9000.0, CELL, shape, crs="EPSG:32610")


@pytest.fixture
def case(tmp_path):
    """Plane tilted east; observed deposit prism and erosion prism; simulated shifted prism."""
    g = grid()
    x, y = np.meshgrid(g.xcoords(), g.ycoords())
    pre = 500.0 - 0.3 * (x - 5000.0)
    post = pre.copy()
    post[8:12, 5:9] -= 2.0  # erosion 4 x 4 cells, 2 m
    post[8:12, 15:23] += 1.5  # deposit 4 x 8 cells, 1.5 m
    sim = np.zeros(g.shape)
    sim[8:12, 5:9] = -2.0
    sim[8:12, 17:25] = 1.5  # deposit shifted 2 columns east
    prob = np.where(post != pre, 0.9, 0.1)
    prob[0, :] = 0.5
    zones = np.ones(g.shape, np.int32)
    zones[:, 12:] = 2
    files = {}
    for name, arr in (("pre", pre), ("post", post), ("sim", sim), ("prob", prob)):
        files[name] = report(Field.from_numpy(arr, like=g), tmp_path / f"{name}.tif")
    files["zones"] = report(Field.from_numpy(zones, like=g), tmp_path / "zones.tif")
    return g, files, tmp_path


def test_case_known_answers(case):
    g, f, tmp = case
    y = g.ycoords()[10]
    path = f"{g.xcoords()[2]} {y}, {g.xcoords()[28]} {y}"
    out = tmp / "out"
    s = analyse_case(
        out,
        pre=f["pre"],
        post=f["post"],
        simulated=f["sim"],
        probability=f["prob"],
        zones=f["zones"],
        path=path,
        figures=True,
        title="synthetic",
    )
    A = CELL * CELL
    v = s["observed_dod"]["volumes"]
    assert v["eroded_volume"] == pytest.approx(2.0 * 16 * A)
    assert v["deposited_volume"] == pytest.approx(1.5 * 32 * A)
    z = s["observed_dod"]["zones"]
    assert z[1]["eroded_volume"] == pytest.approx(2.0 * 16 * A) and z[1]["deposited_volume"] == 0
    assert z[2]["deposited_volume"] == pytest.approx(1.5 * 32 * A)
    c = s["footprint"]
    # observed 48 cells; simulated 48 cells; deposit overlap 4 x 6 = 24, erosion overlap 16
    assert (c["TP"], c["FP"], c["FN"]) == (40, 8, 8)
    assert c["TN"] == 600 - 56
    assert c["omega"] == pytest.approx((40 - 16) / 56)
    # probability 0.9 on every observed cell, 0.1/0.5 elsewhere: perfect separation
    assert s["roc"]["auc"] == pytest.approx(1.0)
    # path along row 10 from column 2: observed change ends at column 22, simulated at 24
    p = s["path"]
    x0 = g.xcoords()[2]
    assert p["observed"]["runout_length"] == pytest.approx(g.xcoords()[22] - x0, abs=CELL / 2)
    assert p["simulated"]["runout_length"] == pytest.approx(g.xcoords()[24] - x0, abs=CELL / 2)
    assert p["simulated"]["runout_length"] > p["observed"]["runout_length"]
    for name in (
        "dod.tif",
        "observed_footprint.tif",
        "simulated_footprint.tif",
        "confusion.tif",
        "profile.csv",
        "fig_confusion.png",
        "fig_roc.png",
        "fig_profile.png",
    ):
        assert (out / name).is_file(), name
    on_disk = json.loads((out / "scores.json").read_text())
    assert on_disk["footprint"]["TP"] == 40 and "fig_roc.png" in on_disk["figures"]
    cm = readmap(out / "confusion.tif")
    assert (cm.values == 1).sum() == 40 and (cm.values == 2).sum() == 8
    d = readmap(out / "dod.tif")
    np.testing.assert_allclose(d.values, readmap(f["post"]).values - readmap(f["pre"]).values)
    prof = np.loadtxt(out / "profile.csv", delimiter=",", skiprows=1)
    assert prof.shape[0] == len(np.arange(0, 26 * CELL + 1e-9, CELL))


def test_observed_mv_outside_affected_area_counts_as_no_change(case):
    g, f, tmp = case
    d = readmap(f["post"]) - readmap(f["pre"])
    clipped = np.where(d.values != 0, d.values, np.nan)  # clipped like the MSH DoD
    p = report(Field.from_numpy(clipped, like=g), tmp / "dod_clipped.tif")
    s = analyse_case(tmp / "o2", pre=f["pre"], dod=p, simulated=f["sim"], figures=False)
    assert (s["footprint"]["TP"], s["footprint"]["FP"], s["footprint"]["FN"]) == (40, 8, 8)
    assert s["observed_area"] == pytest.approx(48 * CELL * CELL)


def test_case_bad_input(case, tmp_path):
    g, f, tmp = case
    other = report(Field.from_numpy(np.zeros((5, 5)), like=grid((5, 5))), tmp / "small.tif")
    with pytest.raises(GridMismatchError, match=r"pre \(.*pre.tif\) and simulated \(.*small"):
        analyse_case(tmp / "x", pre=f["pre"], post=f["post"], simulated=other, figures=False)
    bad = report(Field.from_numpy(np.full(g.shape, 1.5), like=g), tmp / "badprob.tif")
    with pytest.raises(ValueError, match=r"badprob.tif.*\[0, 1\]"):
        analyse_case(tmp / "x", pre=f["pre"], post=f["post"], probability=bad, figures=False)
    with pytest.raises(ValueError, match="outside the map"):
        analyse_case(tmp / "x", pre=f["pre"], post=f["post"], path="0 0, 10 10", figures=False)
    with pytest.raises(ValueError, match="either post"):
        analyse_case(tmp / "x", pre=f["pre"], post=f["post"], dod=f["sim"])
    with pytest.raises(ValueError, match="no input raster"):
        analyse_case(tmp / "x")
    with pytest.raises(ValueError, match="vertices"):
        parse_vertices("1 2 3, 4")


def test_thalweg_path_with_ldd_file(case):
    g, f, tmp = case
    codes = np.full(g.shape, 6, np.uint8)  # everything drains east along its row
    lddf = report(Field.from_numpy(codes, like=g, scale="ldd"), tmp / "ldd.tif")
    start = f"{g.xcoords()[3]} {g.ycoords()[9]}"
    s = analyse_case(
        tmp / "o3",
        pre=f["pre"],
        post=f["post"],
        path="thalweg",
        ldd=lddf,
        start=start,
        figures=False,
    )
    p = s["path"]
    assert p["vertices"] == g.ncols - 3
    assert p["observed"]["runout_length"] == pytest.approx(
        g.xcoords()[22] - g.xcoords()[3], abs=CELL / 2
    )
    # travel angle on the 0.3 m/m plane: atan(0.3)
    assert p["observed"]["travel_angle_deg"] == pytest.approx(math.degrees(math.atan(0.3)))


def analyse_case(out, **inputs) -> dict:
    """Run models/postanalysis.py with ``inputs`` as parameters; its scores."""
    model = _load_model()()
    for k, v in inputs.items():
        setattr(model, k, str(v) if isinstance(v, Path) else v)
    StaticFramework(model, out=out, quiet=True).run()
    return model.scores


def _load_model():
    spec = importlib.util.spec_from_file_location(
        "postanalysis_model", REPO / "models" / "postanalysis.py"
    )
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod.PostAnalysis


def test_model_runs_in_static_framework(case):
    """The model file through the framework (what ``python -m maplang`` runs), in process."""
    from maplang import StaticFramework
    from maplang.framework.parameters import ParameterError

    g, f, tmp = case
    model = _load_model()()
    model.pre, model.post, model.simulated = str(f["pre"]), str(f["post"]), str(f["sim"])
    model.figures = False
    out = tmp / "fw"
    assert StaticFramework(model, out=out, quiet=True).run() == 0
    s = json.loads((out / "scores.json").read_text())
    assert s["footprint"]["TP"] == 40 and model.scores["footprint"]["FN"] == 8
    with pytest.raises(ParameterError, match="lod"):
        model.lod = -1.0


def test_msh2021_observed_dod_volumes_and_area(tmp_path):
    """Real data: volumes and footprint area of the observed DoD against a plain-NumPy read."""
    dod_file = shared_path("data", "msh2021", "DEM_of_Difference.asc")
    pre_file = shared_path("data", "msh2021", "pre_runout_DEM.asc")
    head = dict(line.split() for line in dod_file.read_text().splitlines()[:6])
    arr = np.loadtxt(dod_file, skiprows=6)
    arr[arr == float(head["NODATA_value"])] = np.nan
    A = float(head["cellsize"]) ** 2
    s = analyse_case(tmp_path, pre=pre_file, dod=dod_file, path="thalweg", figures=False)
    v = s["observed_dod"]["volumes"]
    assert v["eroded_volume"] == pytest.approx(-np.nansum(arr[arr < 0]) * A, rel=1e-6)
    assert v["deposited_volume"] == pytest.approx(np.nansum(arr[arr > 0]) * A, rel=1e-6)
    assert s["observed_area"] == pytest.approx(np.count_nonzero(np.abs(arr) > 0.1) * A)
    # the thalweg from the top of the scar follows the channel to the deposit
    p = s["path"]["observed"]
    assert p["reached"] and 500.0 < p["runout_length"] < s["path"]["length"]


def test_msh2021_script_scores_runout_outputs(tmp_path):
    """The MSH script reads a runout folder; the observed DoD scored as simulated is perfect."""
    dod_file = shared_path("data", "msh2021", "DEM_of_Difference.asc")
    spec = importlib.util.spec_from_file_location(
        "msh_script", REPO / "scripts" / "postanalysis_msh2021.py"
    )
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    d = readmap(dod_file)
    run = tmp_path / "runout"
    report(d, run / "dod.tif")
    report(abs(d), run / "h_max.tif")
    assert mod.main(["--out", str(tmp_path / "post"), "--runout", str(run)]) == 0
    s = json.loads((tmp_path / "post" / "summary.json").read_text())
    c = s["vs_runout"]["footprint"]
    assert c["FP"] == 0 and c["FN"] == 0 and c["omega"] == 1.0
    p = s["vs_runout"]["path"]
    assert p["thickness"]["runout_length"] == pytest.approx(p["observed"]["runout_length"])
    z = s["observed"]["observed_dod"]["zones"]
    total = s["observed"]["observed_dod"]["volumes"]["eroded_volume"]
    assert z["1"]["eroded_volume"] + z["2"]["eroded_volume"] == pytest.approx(total)
