"""Runout Monte Carlo (models/runout_mc.py): aggregates against NumPy on a tiny SYNTHETIC case,
bit-identical results across serial / 2 processes / Dask, determinism, the Latin-hypercube
design, and the summary helpers against scipy/NumPy."""

from __future__ import annotations

import csv
import importlib.util
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import load_script
from scipy import stats

from maplang import Field, readmap
from maplang.framework.runner import RunOptions, run_model

ROOT = Path(__file__).resolve().parents[1]
MODEL = ROOT / "models" / "runout_mc.py"
B = load_script("scripts/build_synthetic_cases.py")
runout_mc = load_script("models/runout_mc.py")

MAPS = (
    "p_reach",
    "p_depth_0_2",
    "p_depth_2_4",
    "p_depth_4_6",
    "p_depth_gt_6",
    "h_max_mean",
    "h_max_sd",
    "v_max_mean",
    "v_max_sd",
)

# a tiny SYNTHETIC valley of the builder's kind: 8 m cells, 10 x 30 cells; short runs
TINY = B.tiny_geometry()


@pytest.fixture(scope="module")
def tiny_case(tmp_path_factory):
    base = tmp_path_factory.mktemp("tiny")
    folder = B.write_case(TINY, base)
    meta = json.loads((folder / "case.json").read_text())
    d, r = meta["points"]["D"], meta["points"]["R"]
    toml = base / "tiny.toml"
    toml.write_text(f"""
[parameters]
case_name = "tiny SYNTHETIC"
dem = "{folder / "dem.tif"}"
release = "{folder / "release.tif"}"
erodible = "{folder / "erodible.tif"}"
zones = "{folder / "zones.tif"}"
points = "D:{d["x"]}:{d["y"]};R:{r["x"]}:{r["y"]}"
observed_depth_D = 1.0
scheme = "fv"
t_end = 15.0
dt_report = 1.0
figures = false

[uncertain]
xi = {{ dist = "truncnormal", mean = 250.0, sd = 15.0, min = 100.0, max = 600.0 }}
delta = {{ dist = "truncnormal", mean = 30.0, sd = 4.0, min = 0.0, max = 40.0 }}
""")
    return toml, folder, meta


def run(toml, out, samples=5, seed=3, **kw):
    opts = RunOptions(samples=samples, seed=seed, out=str(out), config=str(toml), quiet=True, **kw)
    assert run_model(MODEL, opts) == 0
    return out


def read_rows(out):
    with open(out / "samples.csv", newline="") as f:
        return list(csv.DictReader(f))


def outputs(out):
    maps = {m: readmap(out / f"{m}.tif").values.copy() for m in MAPS}
    return maps, (out / "samples.csv").read_text()


def assert_same(a, b):
    for m in MAPS:
        np.testing.assert_array_equal(a[0][m], b[0][m], err_msg=m)
    assert a[1] == b[1]


def test_aggregates_match_numpy(tiny_case, tmp_path):
    toml, folder, meta = tiny_case
    out = run(toml, tmp_path / "mc", samples=5)
    rows = read_rows(out)
    assert [r["status"] for r in rows] == ["ok"] * 5
    # rerun every sample's simulation directly and aggregate with NumPy
    model = runout_mc.RunoutMC()
    for k, v in {
        "dem": folder / "dem.tif",
        "release": folder / "release.tif",
        "erodible": folder / "erodible.tif",
        "zones": folder / "zones.tif",
        "t_end": 15.0,
        "scheme": "fv",
    }.items():
        setattr(model, k, str(v) if isinstance(v, Path) else v)
    model.points = ""
    model.premcloop()
    hmax, vmax, hfin, dvol = [], [], [], []
    for r in rows:
        model.xi, model.delta = float(r["xi"]), float(r["delta"])
        res = model.run_once()
        hmax.append(res.h_max)
        vmax.append(res.v_max)
        hfin.append(res.h_final)
        dvol.append(np.nansum(np.where(model.dep_zone.values == 1, res.h_final, 0.0)) * 64.0)
    hmax, vmax, hfin = np.array(hmax), np.array(vmax), np.array(hfin)
    off = np.isnan(hmax[0])
    ref = {
        "p_reach": (np.nan_to_num(hmax) >= 0.1).mean(0),
        "h_max_mean": hmax.mean(0),
        "h_max_sd": hmax.std(0, ddof=1),
        "v_max_mean": vmax.mean(0),
        "v_max_sd": vmax.std(0, ddof=1),
    }
    edges = [0.1, 2.0, 4.0, 6.0, 1e6]
    for j, name in enumerate(("0_2", "2_4", "4_6", "gt_6")):
        lo, hi = edges[j], edges[j + 1]
        ref[f"p_depth_{name}"] = ((hfin >= lo) & (hfin < hi)).mean(0)
    for name, want in ref.items():
        got = readmap(out / f"{name}.tif").values
        np.testing.assert_allclose(
            got, np.where(off, np.nan, want), rtol=1e-10, atol=1e-12, err_msg=name
        )
    # per-sample table: scalars against the arrays
    dr, dc = meta["points"]["D"]["row"], meta["points"]["D"]["col"]
    rr, rc = meta["points"]["R"]["row"], meta["points"]["R"]["col"]
    for i, r in enumerate(rows):
        assert float(r["h_max"]) == pytest.approx(np.nanmax(hmax[i]), rel=1e-12)
        assert float(r["v_max"]) == pytest.approx(np.nanmax(vmax[i]), rel=1e-12)
        assert float(r["h_max_D"]) == pytest.approx(hmax[i, dr, dc], rel=1e-12, abs=1e-15)
        assert float(r["v_max_R"]) == pytest.approx(vmax[i, rr, rc], rel=1e-12, abs=1e-15)
        assert float(r["deposit_volume"]) == pytest.approx(dvol[i], rel=1e-12, abs=1e-12)
        assert float(r["mass_error"]) < 1e-10
    # the release reaches its own cells in every sample; the probability maps are in [0, 1]
    p = readmap(out / "p_reach.tif").values
    rel = readmap(folder / "release.tif").values
    assert np.all(p[rel >= 0.1] == 1.0)
    assert np.nanmin(p) >= 0 and np.nanmax(p) <= 1
    # summaries exist and hold the fitted normal of the table's column
    summ = json.loads((out / "summary.json").read_text())
    row = next(t for t in summ["table"] if t["output"] == "h_max")
    mu, sd = stats.norm.fit(np.nanmax(hmax.reshape(5, -1), axis=1))
    assert row["mean"] == pytest.approx(mu) and row["sd"] == pytest.approx(sd, abs=1e-12)
    assert (out / "summary.md").read_text().startswith("# Monte Carlo runout summary")
    assert {z["map"] for z in summ["zones"]} >= {"p_reach", "p_depth_0_2", "p_depth_gt_6"}


def test_same_across_executors(tiny_case, tmp_path):
    toml = tiny_case[0]
    serial = outputs(run(toml, tmp_path / "serial", samples=4, seed=7))
    assert_same(
        serial,
        outputs(run(toml, tmp_path / "procs", samples=4, seed=7, executor="processes", workers=2)),
    )
    if importlib.util.find_spec("distributed") is None:
        pytest.skip("dask.distributed is not installed (optional extra maplang[dask])")
    from distributed import LocalCluster

    with LocalCluster(
        n_workers=2, threads_per_worker=1, processes=False, dashboard_address=None
    ) as cluster:
        got = outputs(
            run(
                toml,
                tmp_path / "dask",
                samples=4,
                seed=7,
                executor="dask",
                scheduler=cluster.scheduler_address,
            )
        )
    assert_same(serial, got)


def test_deterministic_and_lhs_design(tiny_case, tmp_path):
    toml = tiny_case[0]
    a = outputs(run(toml, tmp_path / "a", samples=4, seed=11))
    b = outputs(run(toml, tmp_path / "b", samples=4, seed=11))
    assert_same(a, b)
    c_rows = read_rows(run(toml, tmp_path / "c", samples=4, seed=12))
    a_rows = read_rows(tmp_path / "a")
    assert [r["xi"] for r in a_rows] != [r["xi"] for r in c_rows]
    # Latin hypercube: one sample per equal-probability stratum of each truncated normal
    n = 4
    for name, (mu, sd, lo, hi) in {"xi": (250, 15, 100, 600), "delta": (30, 4, 0, 40)}.items():
        v = np.array([float(r[name]) for r in a_rows])
        assert np.all((v >= lo) & (v <= hi))
        u = stats.truncnorm.cdf(v, (lo - mu) / sd, (hi - mu) / sd, loc=mu, scale=sd)
        assert sorted(np.floor(u * n).astype(int)) == list(range(n))


def test_summarise_against_scipy():
    rng = np.random.default_rng(1)
    hd = rng.normal(5.0, 0.5, 200)
    vol = rng.normal(1500.0, 100.0, 200)
    rows = [
        {"status": "ok", "h_max_D": str(a), "deposit_volume": str(b), "xi": "250", "delta": "34"}
        for a, b in zip(hd, vol, strict=True)
    ]
    rows.append(
        {"status": "ok", "h_max_D": "nan", "deposit_volume": "", "xi": "250", "delta": "34"}
    )
    ref = {"h_max_D": {"mean": 5.39, "sd": 0.49}, "p_h_D_ge_observed": 0.35}
    s = runout_mc.summarise(rows, ref, observed_depth_D=5.2)
    t = {r["output"]: r for r in s["table"]}
    assert set(t) == {"h_max_D", "deposit_volume"}  # columns absent from the rows are skipped
    mu, sd = stats.norm.fit(hd)
    assert t["h_max_D"]["n"] == 200
    assert t["h_max_D"]["mean"] == pytest.approx(mu) and t["h_max_D"]["sd"] == pytest.approx(sd)
    assert t["h_max_D"]["sd_ddof1"] == pytest.approx(hd.std(ddof=1))
    assert t["h_max_D"]["p95"] == pytest.approx(np.percentile(hd, 95))
    assert t["h_max_D"]["thesis_mean"] == 5.39
    p = s["p_h_max_D_ge_observed"]
    assert p["empirical"] == pytest.approx((hd >= 5.2).mean())
    assert p["normal_fit"] == pytest.approx(1 - stats.norm.cdf(5.2, mu, sd))
    assert p["thesis"] == 0.35


def test_zone_statistics_against_numpy():
    from conftest import make_grid

    g = make_grid((5, 6))
    rng = np.random.default_rng(2)
    p = rng.random((5, 6))
    p[0, 0] = np.nan
    zone = np.zeros((5, 6), np.uint8)
    zone[:, 2:] = 1
    maps = {"p_reach": Field.from_numpy(p, like=g), "h_max_mean": Field.from_numpy(p, like=g)}
    rows = runout_mc.zone_statistics(maps, Field.from_numpy(zone == 1, like=g), level=0.8)
    assert [r["map"] for r in rows] == ["p_reach"]  # only probability maps
    sel = p[:, 2:]
    assert rows[0]["zone_cells"] == sel.size
    assert rows[0]["share"] == pytest.approx((sel >= 0.8).mean())


def test_bad_zone_code_names_file(tiny_case, tmp_path):
    toml = tiny_case[0]
    opts = RunOptions(
        samples=2,
        out=str(tmp_path / "bad"),
        config=str(toml),
        quiet=True,
        set=["deposition_code=9"],
    )
    with pytest.raises(ValueError, match="zones .*deposition code 9"):
        run_model(MODEL, opts)


def test_zone_share_counts_cells_exactly_at_the_level():
    """Probabilities are multiples of 1/n: cells at exactly 0.8 (8 of 10 samples) count."""
    from conftest import make_grid

    g = make_grid((2, 4))
    p = np.array([[8, 8, 7, 9], [10, 0, 8, 3]]) / 10.0  # as the aggregate computes them
    zone = np.array([[1, 1, 1, 1], [1, 1, 0, 0]], np.uint8)
    rows = runout_mc.zone_statistics(
        {"p_reach": Field.from_numpy(p, like=g)}, Field.from_numpy(zone == 1, like=g), level=0.8
    )
    assert rows[0]["zone_cells"] == 6
    assert rows[0]["share"] == 4 / 6  # 0.8, 0.8, 0.9, 1.0 of 0.8, 0.8, 0.7, 0.9, 1.0, 0.0


@pytest.mark.parametrize("scheme", ["massmov2d", "fv"])
def test_batches_equal_per_sample_runs(tiny_case, tmp_path, scheme):
    """Both schemes run batched (BatchRunoutSolver): aggregates and samples.csv are the same
    for any batch size and executor, and every sample's numbers are its one-sample run's."""
    toml, folder, meta = tiny_case
    mm = [f"scheme={scheme}"]
    b4 = outputs(run(toml, tmp_path / "b4", samples=6, seed=5, batch=4, set=mm))  # 4 + 2
    one = [f"scheme={scheme}", "batched=false"]  # the per-sample path: simulate() per sample
    assert_same(b4, outputs(run(toml, tmp_path / "one", samples=6, seed=5, batch=4, set=one)))
    procs = run(toml, tmp_path / "p", samples=6, seed=5, executor="processes", workers=2, set=mm)
    assert_same(b4, outputs(procs))  # default --batch (2 here: two jobs per worker)
    model = runout_mc.RunoutMC()
    for k, v in {
        "dem": folder / "dem.tif",
        "release": folder / "release.tif",
        "erodible": folder / "erodible.tif",
        "zones": folder / "zones.tif",
        "t_end": 15.0,
        "scheme": scheme,
    }.items():
        setattr(model, k, str(v) if isinstance(v, Path) else v)
    model.points = ""
    model.premcloop()
    assert model.batch_capable and model.batch_bytes_per_sample() > 0
    rows = read_rows(tmp_path / "b4")
    for r in rows:  # the per-sample path (simulate, one sample), compared exactly
        model.xi, model.delta = float(r["xi"]), float(r["delta"])
        res = model.run_once()
        assert float(r["t_end"]) == res.t and int(float(r["substeps"])) == res.n_substeps
        assert float(r["h_max"]) == np.nanmax(res.h_max)
        assert float(r["v_max"]) == np.nanmax(res.v_max)
        assert float(r["mass_error"]) == res.max_rel_mass_error
    assert len({r["substeps"] for r in rows}) > 1
    model.batched = False
    assert not model.batch_capable and model.batch_bytes_per_sample() is None


def test_batch_that_does_not_fit_is_refused(tiny_case, tmp_path, monkeypatch):
    from maplang import FrameworkError
    from maplang.framework import montecarlo

    opts = RunOptions(
        samples=4,
        out=str(tmp_path / "big"),
        config=str(tiny_case[0]),
        quiet=True,
        batch=10**8,
        set=["scheme=massmov2d"],
    )
    # 64 KiB available: the 4 samples (a batch of 10^8 holds only them) do not fit
    monkeypatch.setattr(montecarlo, "_available_memory", lambda: 2**16)
    with pytest.raises(FrameworkError, match=r"--batch 100000000 needs .* x 4 samples x .* KiB"):
        run_model(MODEL, opts)


def test_off_notes_explain_only_the_rows_that_stay_off():
    # a 1:1 plane (45 deg) under a 1 m flow: the steady Voellmy speed on the path is
    # sqrt(xi h (sin t - tan d cos t)); a row within 25 % of the thesis gets no note
    from maplang import Grid

    mc = runout_mc
    g = Grid.from_origin(0.0, 30.0, 10.0, (3, 3))
    dem = Field.from_numpy(np.array([[20.0, 10, 0]] * 3), like=g)
    maps = {
        "p_reach": Field.from_numpy(np.ones((3, 3)), like=g),
        "h_max_mean": Field.from_numpy(np.ones((3, 3)), like=g),
    }
    row = dict(unit="m/s", thesis_sd=None)
    summary = {
        "table": [
            {**row, "output": "v_max", "description": "v_max", "mean": 4.0, "thesis_mean": 20.0},
            {**row, "output": "v_max_D", "description": "v at D", "mean": 5.0, "thesis_mean": 5.5},
            {
                **row,
                "output": "h_max_D",
                "description": "h at D",
                "unit": "m",
                "mean": 1.0,
                "thesis_mean": 5.0,
            },
        ],
        "sampled_xi": {"mean": 250.0},
        "sampled_delta": {"mean": 30.0},
    }
    notes = mc.off_notes(summary, {}, dem, maps)
    assert len(notes) == 2 and not any(n.startswith("v at D") for n in notes)
    t, d = np.radians(45.0), np.radians(30.0)
    u = np.sqrt(250.0 * 1.0 * (np.sin(t) - np.tan(d) * np.cos(t)))
    assert f"is {u:.1f} m/s" in notes[0] and "median slope 45 deg" in notes[0]
    need = 20.0**2 / (250.0 * (np.sin(t) - np.tan(d) * np.cos(t)))
    assert f"a {need:.1f} m thick flow" in notes[0]
    assert notes[1].startswith("h at D") and "Refining the grid" in notes[1]


def test_device_cuda_runs_the_batched_runout_in_the_cuda_simulator(tiny_case, tmp_path):
    """``--device cuda``: the batched fv sub-step runs as CUDA kernels (a thread per cell and
    sample; Numba's simulator here) and gives the CPU run's samples (reductions summed on the
    host: to 1e-9 relative)."""
    toml = tiny_case[0]
    rows = {}
    for dev in ("cpu", "cuda"):
        env = dict(os.environ, MAPLANG_FUSED_DEBUG="1")  # names each generated module
        if dev == "cuda":
            env["NUMBA_ENABLE_CUDASIM"] = "1"
        out = tmp_path / dev
        cmd = [sys.executable, "-m", "maplang", str(MODEL), "--config", str(toml),
               "--samples", "2", "--batch", "2", "--seed", "3", "--set", "t_end=1",
               "--quiet", "--out", str(out), "--device", dev]  # fmt: skip
        r = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True, timeout=900)
        assert r.returncode == 0, r.stderr[-3000:]
        assert json.loads((out / "run.json").read_text())["device"] == dev
        rows[dev] = read_rows(out)
        modules = [
            ln.split(": generated ")[1] for ln in r.stderr.splitlines() if ": generated " in ln
        ]
        sources = [Path(m).read_text() for m in modules]
        batched = [src for src in sources if "cuda.grid(3)" in src]  # a thread per cell and sample
        assert bool(batched) == (dev == "cuda"), modules
        assert all(("@cuda.jit" in src) == (dev == "cuda") for src in sources)
    assert len(rows["cpu"]) == 2
    moved = 0
    for a, b in zip(rows["cpu"], rows["cuda"], strict=True):
        assert a.keys() == b.keys()
        for k in a:
            try:
                x, y = float(a[k]), float(b[k])
            except ValueError:
                assert a[k] == b[k], k
                continue
            assert x == pytest.approx(y, rel=1e-9, abs=1e-12, nan_ok=True), k
            moved += k.startswith("v_max") and x > 0.0
    assert moved  # the flow moved in the 1 s simulated


def test_device_cuda_without_a_gpu_is_a_clear_error(tmp_path):
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_ENABLE_CUDASIM"}
    cmd = [sys.executable, "-m", "maplang", "models/runout.py", "--device", "cuda",
           "--out", str(tmp_path / "out")]  # fmt: skip
    r = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True, timeout=300)
    from numba import cuda

    if cuda.is_available():
        pytest.skip("this machine has a CUDA GPU")
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert r.stderr.startswith("maplang: error: --device cuda: numba.cuda finds no usable")
    assert not (tmp_path / "out").exists()
