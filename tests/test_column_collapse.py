"""Column-collapse pipeline on the project's own LIGGGHTS dumps (data/column_collapse/):
independent recomputation of energies from the raw text, physical consistency, the
published runout law, the DSL model (in-process and through ``python -m maplang``), the deck
generator, and (slow) a tiny LIGGGHTS collapse from deck to summary."""

from __future__ import annotations

import json
import math
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import load_script

from maplang import StaticFramework, readmap
from maplang.analysis import analyse_collapse, lube2005_runout, read_dumps

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "data" / "column_collapse"
_decks = load_script("scripts/liggghts_decks.py")
CollapseCase, all_cases = _decks.CollapseCase, _decks.all_cases

Z_FLOOR = 0.003  # top of the frozen base layer in the committed runs


def raw_snapshot(path):
    """Independent parse: np.loadtxt of the atom block, columns from the header."""
    lines = Path(path).read_text().splitlines()
    names = lines[8].split()[2:]
    arr = np.loadtxt(path, skiprows=9, ndmin=2)
    return {n: arr[:, k] for k, n in enumerate(names)}


@pytest.fixture(scope="module")
def rigid():
    snaps = read_dumps(str(DATA / "a0.88_rigid" / "dump_*.txt"))
    return snaps, analyse_collapse(snaps, L_i=0.03, z_floor=Z_FLOOR)


@pytest.fixture(scope="module")
def erodible():
    snaps = read_dumps(str(DATA / "a0.88_erodible" / "dump_*.txt"))
    return snaps, analyse_collapse(snaps, L_i=0.03, z_floor=Z_FLOOR)


def test_energies_match_independent_recomputation(rigid):
    snaps, res = rigid
    for k in (0, len(snaps) // 2, -1):
        raw = raw_snapshot(snaps[k].path)
        m = 4.0 / 3.0 * np.pi * raw["radius"] ** 3 * 2650.0
        v2 = raw["vx"] ** 2 + raw["vy"] ** 2 + raw["vz"] ** 2
        w2 = raw["omegax"] ** 2 + raw["omegay"] ** 2 + raw["omegaz"] ** 2
        assert res.series["ke_trans"][k] == pytest.approx(0.5 * np.sum(m * v2), rel=1e-12)
        assert res.series["ke_rot"][k] == pytest.approx(
            0.5 * np.sum(0.4 * m * raw["radius"] ** 2 * w2), rel=1e-12
        )
        assert res.series["pe"][k] == pytest.approx(
            np.sum(m * 9.81 * (raw["z"] - Z_FLOOR)), rel=1e-12
        )
        col = raw["type"] == 1
        assert res.series["cn_mean"][k] == pytest.approx(raw["c_cn"][col].mean())


def test_rigid_collapse_is_physical_and_near_lube(rigid):
    snaps, res = rigid
    s, se = res.summary, res.series
    assert s["n_column"] == int((raw_snapshot(snaps[0].path)["type"] == 1).sum())
    assert s["n_bed"] == 0 and s["bed_grains_entrained"] == 0
    assert abs(s["aspect_ratio"] - 0.88) < 0.03  # deck cut the column to H_i = 0.88 L_i
    assert se["e_diss"][0] == pytest.approx(0.0, abs=1e-12 * s["E_0"])
    assert s["e_diss_final_norm"] > 0.3  # most released energy is dissipated
    assert s["pe_final_norm"] < 1.0 and s["ke_peak"] > 0
    assert se["T"][0] == 0.0 and np.all(np.diff(se["T"]) > 0)
    assert s["L_f"] > s["L_i"] and s["H_f"] <= s["H_i"] + 1e-12
    assert 3.0 < s["cn_initial"] < 6.5 and s["cn_min"] < s["cn_initial"]
    assert s["at_rest"]
    # external reference: Lube et al. 2005, linear regime 1.2 a (within 40 %)
    lube = lube2005_runout(s["aspect_ratio"])["applies"]
    assert abs(s["runout_norm"] - lube) < 0.4 * lube
    # the front grows (never shrinks by more than a grain) while the column spreads
    front = se["front_x"]
    assert front[-1] == pytest.approx(s["L_f"])
    assert np.all(np.diff(front) > -2 * s["d_mean"])


def test_thickness_raster_conserves_volume(rigid):
    snaps, res = rigid
    raw = raw_snapshot(snaps[-1].path)
    vol = np.sum(4.0 / 3.0 * np.pi * raw["radius"] ** 3)
    th = res.plan["deposit_thickness"]
    cell = th.grid.cellsize
    assert cell == pytest.approx(res.summary["cell"])
    assert 0.9 * res.summary["d_mean"] < cell < 1.1 * res.summary["d_mean"]
    inside = raw["x"] < th.grid.bounds[2]
    assert inside.all()
    assert np.sum(th.values) * cell * cell * 0.57 == pytest.approx(vol, rel=1e-12)
    prof = res.profile["profile_thickness"]
    assert prof.grid.shape[0] == 1
    np.testing.assert_allclose(
        prof.values[0], th.values.sum(axis=0) / th.grid.nrows, rtol=1e-9, atol=1e-15
    )


def test_erodible_bed_counts_and_entrainment(erodible):
    snaps, res = erodible
    raw0, raw1 = raw_snapshot(snaps[0].path), raw_snapshot(snaps[-1].path)
    s = res.summary
    assert s["n_bed"] == int((raw0["type"] == 2).sum()) > 0
    # independent entrainment count: ids matched, |displacement| > d with y minimum image
    o0, o1 = np.argsort(raw0["id"]), np.argsort(raw1["id"])
    b0 = raw0["type"][o0] == 2
    d = np.column_stack([raw1[c][o1] - raw0[c][o0] for c in "xyz"])[b0]
    width = snaps[0].box_length[1]
    d[:, 1] -= width * np.round(d[:, 1] / width)
    want = int((np.sqrt((d**2).sum(1)) > s["d_mean"]).sum())
    assert s["bed_grains_entrained"] == want
    assert s["L_f"] > s["L_i"]


def test_model_in_process_writes_outputs(tmp_path):
    m = load_script("models/column_collapse.py").ColumnCollapse()
    m.dumps = str(DATA / "a0.88_rigid" / "dump_*.txt")
    m.L_i = 0.03
    m.z_floor = "0.003"
    StaticFramework(m, out=tmp_path, quiet=True).run()
    summ = json.loads((tmp_path / "summary.json").read_text())
    for key in (
        "aspect_ratio",
        "L_f",
        "H_f",
        "runout_norm",
        "cn_initial",
        "cn_min",
        "cn_final",
        "ke_peak",
        "t_rest",
        "bed_grains_entrained",
    ):
        assert key in summ
    header = (tmp_path / "series.csv").read_text().splitlines()[0].split(",")
    assert header[:9] == [
        "t",
        "T",
        "ke_trans",
        "ke_rot",
        "pe",
        "e_diss",
        "cn_mean",
        "v_mean_norm",
        "front_x",
    ]
    f = readmap(tmp_path / "deposit_thickness.tif")
    assert f.grid.crs is not None and f.grid.crs.axis_info[0].unit_name == "metre"
    assert float(np.nanmax(f.values)) > 0
    with pytest.raises(ValueError, match="column_types"):
        m.column_types = "1,x"
    with pytest.raises(ValueError, match="column_types.*at least 1"):
        m.column_types = ""


def test_model_cli(tmp_path):
    out = tmp_path / "cli"
    cmd = [
        sys.executable,
        "-m",
        "maplang",
        str(ROOT / "models" / "column_collapse.py"),
        "--set",
        f"dumps={DATA / 'a0.88_erodible' / 'dump_*.txt'}",
        "--set",
        "L_i=0.03",
        "--set",
        "z_floor=0.003",
        "--out",
        str(out),
        "--quiet",
    ]
    proc = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT)
    assert proc.returncode == 0, proc.stderr
    summ = json.loads((out / "summary.json").read_text())
    assert summ["n_bed"] > 0 and math.isfinite(summ["runout_norm"])
    bad = subprocess.run(
        cmd[:4] + ["--set", f"dumps={tmp_path / 'none_*.txt'}", "--out", str(tmp_path / "x")],
        capture_output=True,
        text=True,
    )
    assert bad.returncode != 0 and "no file matches" in bad.stderr


def _cli(*sets, out):
    cmd = [sys.executable, "-m", "maplang", str(ROOT / "models" / "column_collapse.py")]
    for item in (f"dumps={DATA / 'a0.88_rigid' / 'dump_*.txt'}", "L_i=0.03", *sets):
        cmd += ["--set", item]
    return subprocess.run(cmd + ["--out", str(out), "--quiet"], capture_output=True, text=True)


def test_z_floor_number_or_auto_through_the_cli(tmp_path):
    """z_floor is a NumberOr: 'auto' (any case) estimates the floor, a number is used as given,
    anything else stops the run with exit 2 and one line naming the parameter."""
    given = _cli("z_floor=0.003", out=tmp_path / "given")
    assert given.returncode == 0, given.stderr
    auto = _cli("z_floor= Auto", out=tmp_path / "auto")
    assert auto.returncode == 0, auto.stderr
    z_given = json.loads((tmp_path / "given" / "summary.json").read_text())["z_floor"]
    z_auto = json.loads((tmp_path / "auto" / "summary.json").read_text())["z_floor"]
    assert z_given == 0.003
    snaps = read_dumps(str(DATA / "a0.88_rigid" / "dump_*.txt"))
    assert z_auto == pytest.approx(analyse_collapse(snaps, L_i=0.03).summary["z_floor"])
    assert z_auto != pytest.approx(0.003, abs=1e-5)
    for bad, why in (("floor", "expected a number (m) or 'auto'"), ("inf", "not a finite number")):
        proc = _cli(f"z_floor={bad}", out=tmp_path / bad)
        assert proc.returncode == 2, proc.stderr
        assert "Traceback" not in proc.stderr
        assert "parameter 'z_floor'" in proc.stderr and why in proc.stderr
        assert len(proc.stderr.strip().splitlines()) <= 2
        assert not (tmp_path / bad / "summary.json").exists()


def test_deck_generator():
    cases = all_cases()
    assert sorted({c.aspect_ratio for c in cases}) == [0.88, 2.64, 5.2, 8.86]
    assert {c.bed for c in cases} == {"rigid", "erodible"}
    for c in cases:
        deck = c.deck()
        assert "pair_style gran model hertz tangential history" in deck
        assert f"youngsModulus peratomtype {c.youngs} " in deck
        assert "boundary f p f" in deck
        assert "dump_*.txt id type x y z vx vy vz omegax omegay omegaz radius c_cn" in deck
        assert f"xplane {c.L_i}" in deck and "unfix gate" in deck
        assert ("insbed" in deck) == (c.bed == "erodible")
        assert c.H_i == pytest.approx(c.aspect_ratio * 10 * 0.003)
    # the committed decks are what the generator writes (those runs inserted each body in one
    # region; later runs split the insertion regions, which changes only the random packing)
    for name in ("a0.88_rigid", "a0.88_erodible"):
        committed = (DATA / name / "in.collapse").read_text()
        a, bed = name[1:].split("_")
        assert committed == CollapseCase(float(a), bed, split_insertion=False).deck()
    split = CollapseCase(8.86, "erodible").deck()
    slabs = [ln.split()[3:9] for ln in split.splitlines() if ln.startswith("region insreg")]
    z = np.array([[float(b[4]), float(b[5])] for b in slabs])
    assert len(slabs) > 1 and np.all(z[:, 1] - z[:, 0] <= 12 * 0.003 + 1e-12)
    np.testing.assert_allclose(z[1:, 0], z[:-1, 1])  # contiguous pieces of the column
    assert split.count("unfix ins") == split.count("insert/pack")
    with pytest.raises(ValueError, match="bed must be one of"):
        CollapseCase(1.0, "sand")
    smooth = CollapseCase(0.88, smooth=True).deck()
    assert "freeze" not in smooth and "coefficientFriction peratomtypepair 3 0.6 0.6 0.0" in smooth


@pytest.mark.slow
@pytest.mark.skipif(shutil.which("liggghts") is None, reason="needs the liggghts binary")
def test_tiny_liggghts_collapse(tmp_path):
    run_case = load_script("scripts/run_column_collapse.py").run_case

    case = CollapseCase(0.88, "rigid", li_grains=5, w_grains=3, t_max=4.0, dT=0.5)
    info = run_case(case, tmp_path)
    assert info["dumps"] >= 2
    snaps = read_dumps(str(tmp_path / case.name / "dump_*.txt"))
    res = analyse_collapse(snaps, L_i=case.L_i, z_floor=case.z_floor)
    assert res.summary["L_f"] > case.L_i
    assert res.summary["n_column"] == info["mobile_grains"]


def test_figures_and_table_from_committed_runs(tmp_path):
    figs = load_script("scripts/figures_column_collapse.py")

    figs.main([str(DATA), str(tmp_path)])
    for name in (
        "fig_runout_vs_a.png",
        "fig_coordination.png",
        "fig_energies.png",
        "fig_velocity.png",
        "fig_kinetic.png",
        "fig_dissipated_vs_a.png",
        "fig_height_vs_a.png",
        "fig_profiles.png",
    ):
        assert (tmp_path / name).stat().st_size > 1000
    table = (tmp_path / "summary_table.md").read_text().splitlines()
    assert len(table) == 2 + 2 and "a0.88_rigid" in table[2] and "a0.88_erodible" in table[3]
    # the table's Lube column is the law, not a copy of our value
    head = [h.strip() for h in table[0].strip("|").split("|")]
    row = [c.strip() for c in table[2].strip("|").split("|")]
    a = float(row[head.index("a")])
    assert float(row[head.index("Lube 1.2a")]) == pytest.approx(1.2 * a, rel=1e-2)
    assert figs.fit_prefactor(
        [1.0, 2.0, 4.0], [3.0, 3.0 * 2**0.9, 3.0 * 4**0.9], 0.9
    ) == pytest.approx(3.0)
