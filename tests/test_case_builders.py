"""SYNTHETIC thesis cases (scripts/build_synthetic_cases.py): determinism (bit-identical rebuilds,
the committed data/<case>/ files are what the builder makes), volumes, zones, points, CRS, the
terrain's shape (hollow, sinuous incised channel, slope break, roughness), and that the cases
are the best feasible rows of their back-analysis tables (scripts/backanalysis.py)."""

from __future__ import annotations

import csv
import json
import tomllib
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from conftest import load_script

from maplang import readmap

ROOT = Path(__file__).resolve().parents[1]
VOLUMES = {"peringalam": 437.0, "kaipalli": 2276.25}  # thesis Table 4.2


B = load_script("scripts/build_synthetic_cases.py")
CASES = sorted(B.CASES)


@pytest.mark.parametrize("name", CASES)
def test_volumes_zones_points(name):
    g = B.CASES[name]
    dem, rel, ero, zones, grid, meta = B.build(g)
    ca = g.cellsize**2
    assert g.cellsize == 2.0 and dem.size <= 20_000
    assert rel.min() >= 0 and ero.min() >= 0
    assert rel.sum() * ca == pytest.approx(VOLUMES[name], rel=1e-12)
    assert meta["release_volume_m3"] == pytest.approx(VOLUMES[name], rel=1e-12)
    assert meta["erodible_volume_m3"] == pytest.approx(ero.sum() * ca)
    assert meta["synthetic"] is True and "SYNTHETIC" in meta["note"]
    cols = np.broadcast_to(np.arange(dem.shape[1]), dem.shape)
    means = [cols[zones == z].mean() for z in (1, 2, 3)]
    assert means[0] < means[1] < means[2]
    assert set(np.unique(zones[rel > 0])) == {1}
    assert set(np.unique(zones[ero > 0])) == {2}
    d, r = meta["points"]["D"], meta["points"]["R"]
    assert zones[d["row"], d["col"]] == 3
    assert zones[r["row"], r["col"]] == 2 and zones[r["row"], r["col"] + 1] == 3
    assert grid.index(d["x"], d["y"]) == (d["row"], d["col"])
    assert not grid.is_geographic and grid.is_square
    assert grid.crs.axis_info[0].unit_name == "metre"


@pytest.mark.parametrize("name", CASES)
def test_terrain_shape(name):
    g = replace(B.CASES[name], rough_rms=0.0)  # the smooth terrain under the roughness
    dem, rel, ero, zones, grid, meta = B.build(g)
    delta = B.THESIS[name]["delta"]
    theta = lambda s: float(B.slope_angle(np.array([s]), g)[0])
    # source hollow on a 35-50 deg slope, channel steeper than delta, gentle floor beyond
    assert all(35.0 <= theta(s) <= 50.0 for s in np.linspace(0, g.s_channel, 15))
    assert all(theta(s) > delta for s in np.linspace(g.s_channel, g.s_break - 10, 20))
    assert theta(g.s_break + g.fan_concavity + 5) < 10.0
    z = B.longitudinal_profile(np.array([0.0, g.s_channel, g.s_break]), g)
    assert z[0] > z[1] > z[2] == pytest.approx(100.0)
    # sinuous channel: the centreline meanders by about the amplitude, straight at both ends
    s = np.linspace(g.s_channel, g.s_break, 400)
    yc = B.centreline(s, g)
    assert abs(yc[0]) < 1e-9 and abs(yc[-1]) < 1e-9
    assert 0.7 * g.sinuosity_amplitude < np.abs(yc).max() <= g.sinuosity_amplitude
    # incised: on a channel cross-section the centreline lies below the banks by most of
    # the incision depth; convergent hollow: elevation rises away from the axis on both sides
    j = int((g.s_channel + 0.25 * g.len_channel) / g.cellsize)
    sc = (j + 0.5) * g.cellsize
    ic = int(round((g.half_width - float(B.centreline(np.array([sc]), g)[0])) / g.cellsize - 0.5))
    bank = int(round(g.channel_width / g.cellsize))
    col = dem[:, j]
    assert min(col[ic - bank], col[ic + bank]) - col[ic] > 0.5 * g.incision_depth
    jh = int(0.5 * g.len_hollow / g.cellsize)
    mid = g.shape[0] // 2
    assert np.all(np.diff(dem[mid:, jh]) > 0) and np.all(np.diff(dem[:mid, jh]) < 0)


def test_roughness_is_seeded_multiscale():
    g = B.CASES["peringalam"]
    a = B.roughness(g.shape, g)
    assert np.array_equal(a, B.roughness(g.shape, g))
    assert not np.array_equal(a, B.roughness(g.shape, replace(g, rough_seed=1)))
    assert a.mean() == pytest.approx(0.0, abs=1e-12) and a.std() == pytest.approx(g.rough_rms)
    spec = np.abs(np.fft.rfft2(a)) ** 2
    ky = np.fft.fftfreq(g.shape[0], g.cellsize)[:, None]
    kx = np.fft.rfftfreq(g.shape[1], g.cellsize)[None, :]
    k = np.hypot(kx, ky)
    low = spec[(k > 1 / 60) & (k < 1 / 30)].mean()
    high = spec[(k > 1 / 8) & (k < 1 / 5)].mean()
    assert low > 20 * high  # red (k^-beta) spectrum: long wavelengths carry most relief
    assert spec[(k > 0) & (k < 0.9 / g.rough_lmax)].max() < 1e-20  # nothing beyond rough_lmax


@pytest.mark.parametrize("name", CASES)
def test_builder_is_deterministic_and_matches_committed_data(name, tmp_path):
    first = B.build(B.CASES[name])
    second = B.build(B.CASES[name])
    for a, b in zip(first[:4], second[:4], strict=True):
        assert np.array_equal(a, b)
    folder = B.write_case(B.CASES[name], tmp_path, map_deposit=True)
    committed = ROOT / "data" / name
    for f in ("dem", "release", "erodible", "zones"):
        a = readmap(folder / f"{f}.tif")
        b = readmap(committed / f"{f}.tif")
        assert a.grid.crs == b.grid.crs
        np.testing.assert_array_equal(
            a.values,
            b.values,
            err_msg=f"data/{name}/{f}.tif is not what the builder makes: rebuild it with "
            "scripts/build_synthetic_cases.py (the mapped zone follows the solver's numerics)",
        )
    assert json.loads((folder / "case.json").read_text()) == json.loads(
        (committed / "case.json").read_text()
    )


@pytest.mark.parametrize("name", CASES)
def test_deposition_zone_is_the_back_analysed_deposit(name):
    # the committed zone 3 is the mapped deposit: the valley-floor cells where the
    # back-analysed run (thesis mean parameters, the case's scheme) leaves >= 0.1 m, and only
    # those; zones 1 and 2 are the geometric ones
    BA = load_script("scripts/backanalysis.py")
    g = B.CASES[name]
    geometric = B.build(g)[3]
    committed = readmap(ROOT / "data" / name / "zones.tif").values
    hf = BA.run_case(g, BA.SOLVER[name], keep_final=True)["h_final"]
    floor = geometric == 3
    dep = committed == 3
    assert np.array_equal(committed[~floor], geometric[~floor])
    assert dep.sum() > 50 and not (dep & ~floor).any()
    assert hf[dep].min() >= B.MAPPED_DEPTH
    assert not (hf[floor & ~dep] >= B.MAPPED_DEPTH).any()
    meta = json.loads((ROOT / "data" / name / "case.json").read_text())
    assert meta["zone_cells"]["deposition"] == dep.sum()
    d = meta["points"]["D"]
    assert dep[d["row"], d["col"]]


@pytest.mark.parametrize("name", CASES)
def test_case_is_the_best_feasible_backanalysis_row(name):
    rows = list(csv.DictReader(open(ROOT / "data" / name / "backanalysis.csv", newline="")))
    assert len(rows) >= 8
    feasible = [r for r in rows if float(r["penalty"]) == 0.0]
    assert feasible, "no run of the back-analysis stopped by the rule inside the domain"
    best = min(feasible, key=lambda r: float(r["J"]))
    assert best["stop_reason"] != "t_end" and float(best["edge"]) < 0.01
    g = B.CASES[name]
    searched = [k for k in rows[0] if k in B.CaseGeometry.__dataclass_fields__]
    assert searched
    for k in searched:
        assert getattr(g, k) == pytest.approx(float(best[k])), k
    # the table is the search with the case file's scheme; solver numerics a grid searched
    # (massmov2d's smoothing) are set in the case file
    case = tomllib.loads((ROOT / "models" / "cases" / f"{name}.toml").read_text())["parameters"]
    table = (ROOT / "data" / name / "backanalysis.md").read_text()
    assert f"scheme {case['scheme']}," in table
    for k in ("smoothing",):
        if k in best:
            assert case[k] == pytest.approx(float(best[k])), k


def test_objective_penalises_t_end_and_the_edge():
    BA = load_script("scripts/backanalysis.py")
    tg = {"h_D": (5.0, 1.0, ""), "deposit_volume": (1000.0, 1.0, "")}
    out = {"h_D": 4.0, "deposit_volume": 1100.0, "stop_reason": "energy", "edge": 0.0}
    j, pen = BA.objective(out, tg)
    assert pen == 0.0 and j == pytest.approx(0.2**2 + 0.1**2)
    assert BA.objective({**out, "stop_reason": "t_end"}, tg)[1] == 10.0
    assert BA.objective({**out, "edge": 0.5}, tg)[1] == 10.0


def test_tiny_geometry_for_ci():
    g = B.tiny_geometry()
    dem, rel, ero, zones, grid, meta = B.build(g)
    assert dem.size <= 400 and rel.sum() * g.cellsize**2 == pytest.approx(300.0)
    assert (zones == 3).any() and (ero > 0).any()


def test_stream_and_scour_pool_options():
    """The optional incised stream lowers the floor by its depth along its axis, across the
    whole valley; a scour pool is the same cut closed beyond its length."""
    g0 = replace(B.CASES["peringalam"], rough_rms=0.0)
    g = replace(g0, stream_depth=7.0, stream_width=10.0, stream_slope=0.0)
    base = B.build(g0)[0]
    j = int(B.stream_centre(g) // g.cellsize)
    cut = base[:, j] - B.build(g)[0][:, j]
    assert cut == pytest.approx(np.full(g.shape[0], 7.0), abs=1e-9)  # the bed of the stream
    assert B.stream_centre(g) - 0.5 * g.stream_width - g.stream_bank_run == pytest.approx(g.s_break)
    jb = int((g.s_break - 1.0) // g.cellsize)  # upstream of the west bank: untouched
    assert np.array_equal(B.build(g)[0][:, jb], base[:, jb])
    pool = replace(g, pool_length=4.0)
    cut_pool = base[:, j] - B.build(pool)[0][:, j]
    y = g.half_width - (np.arange(g.shape[0]) + 0.5) * g.cellsize
    assert cut_pool[np.abs(y) < 2.0] == pytest.approx(7.0, abs=1e-9)
    assert np.all(cut_pool[np.abs(y) > 2.0 + g.stream_bank_run] == 0.0)
    assert np.all(np.diff(cut_pool[y >= 0]) >= 0)  # deepening towards the pool's axis


def test_floor_erodible_fill_option():
    g0 = B.CASES["peringalam"]
    g = replace(g0, floor_erodible_depth=3.0, floor_erodible_length=20.0, floor_erodible_width=8.0)
    _, _, e0, zones, _, _ = B.build(g0)
    _, _, e1, _, _, meta = B.build(g)
    extra = e1 - e0
    assert extra.max() == pytest.approx(3.0, rel=0.05) and extra.min() >= 0.0
    assert set(np.unique(zones[extra > 0])) == {3}
    cols = np.nonzero(extra.any(axis=0))[0]
    s = (cols + 0.5) * g.cellsize
    assert s.min() >= g.s_break and s.max() < g.s_break + 20.0
    assert meta["erodible_volume_m3"] > B.build(g0)[5]["erodible_volume_m3"]


def test_backanalysis_stages_merge(tmp_path):
    """A later search stage joins the table: names a stage did not search hold the values its
    runs used (the committed case's geometry, the scheme's default smoothing)."""
    BA = load_script("scripts/backanalysis.py")
    out = dict.fromkeys(
        ("deposit_volume", "h_D", "h_dep_max", "h_max_path", "v_max", "entrained", "t"), 1.0
    )
    out.update(stop_reason="energy", moving_end=0.1, edge=0.0)
    first = [{"erodible_depth": 1.0, **out, "J": 1.0, "penalty": 0.0}]
    BA.write_tables("peringalam", first, ["erodible_depth"], tmp_path)
    second = [{"smoothing": 0.05, **out, "J": 0.5, "penalty": 0.0}]
    rows, names = BA._merge("peringalam", tmp_path / "backanalysis.csv", second, ["smoothing"])
    assert names == ["erodible_depth", "smoothing"]
    assert [r["stage"] for r in rows] == [1.0, 2.0]
    assert rows[0]["smoothing"] == 0.2  # RunoutParameters' default
    assert rows[1]["erodible_depth"] == B.CASES["peringalam"].erodible_depth
    assert rows[0]["erodible_depth"] == 1.0 and rows[0]["stop_reason"] == "energy"
