"""models/initiation.py: TRIGRS tutorial via the model, Green–Ampt, SINMAP, PoF, bad input."""

from __future__ import annotations

import math
import shutil

import numpy as np
import pytest
from scipy import integrate, stats

from maplang import Field
from maplang.framework.runner import RunOptions, run_model
from maplang.io import readmap, report
from maplang.ops.stability import greenampt_front, greenampt_fs, infinite_slope_fs, sinmap_si
from tests.conftest import make_grid, shared_path

MODEL = "models/initiation.py"
CASE = "models/cases/trigrs_tutorial.toml"


@pytest.fixture(autouse=True)
def _repo_cwd(monkeypatch, request):
    monkeypatch.chdir(request.config.rootpath)


def _run(tmp_path, sets=(), config=CASE, steps=None):
    out = tmp_path / "out"
    run_model(
        MODEL, RunOptions(config=config, out=str(out), quiet=True, set=list(sets), steps=steps)
    )
    return out


def test_trigrs_tutorial_through_the_model(tmp_path):
    shared_path("reference", "trigrs-tutorial")
    out = _run(tmp_path)
    d = shared_path("reference", "trigrs-tutorial", "tutorial")
    for step, name in ((1, "fs_0004.tif"), (2, "fs_0005.tif")):
        fs = readmap(out / name).values
        ref = np.loadtxt(d / f"TRfs_min_tutorial_{step}.asc", skiprows=6)
        rel = np.abs(fs - ref) / ref
        # run-on by maplang's lddcreate (D8) instead of TopoIndex: a few cells differ
        assert np.count_nonzero(rel > 5e-4) <= 10
        assert np.all((fs < 1) == (ref < 1))
    ttf = readmap(out / "ttf_0005.tif").values
    fs5 = readmap(out / "fs_0005.tif").values
    assert np.all(np.isnan(ttf) == (fs5 >= 1))  # no cell fails before step 5 here
    assert np.nanmax(ttf) == 60.0


def test_greenampt_no_ponding_and_ponded_against_ode():
    g = make_grid((1, 2))
    beta = 35.0
    sl = Field.full(beta, g)
    ks, dth, sf = 1e-5, 0.2, 0.5
    # rain below K_s: F = R cos(beta) t
    f = greenampt_front(sl, Field.full(0.0, g), 7200.0, 4e-6, ks, dth, sf).values
    np.testing.assert_allclose(f, 4e-6 * math.cos(math.radians(beta)) * 7200.0, rtol=1e-12)
    # rain above K_s: compare with the ODE dF/dt = min(R cos, K_s (cos + S_f dtheta / F))
    r = 5e-5
    c = math.cos(math.radians(beta))

    def rhs(t, y):
        cap = ks * (c + sf * dth / max(y[0], 1e-12))
        return [min(r * c, cap)]

    t_end = 6 * 3600.0
    sol = integrate.solve_ivp(rhs, (0, t_end), [0.0], rtol=1e-10, atol=1e-12, max_step=5.0)
    f = greenampt_front(sl, Field.full(0.0, g), t_end, r, ks, dth, sf).values
    np.testing.assert_allclose(f, sol.y[0, -1], rtol=1e-4)
    # splitting the interval gives the same F (exact within a constant-rain period)
    f2 = Field.full(0.0, g)
    for _ in range(6):
        f2 = greenampt_front(sl, f2, 3600.0, r, ks, dth, sf)
    np.testing.assert_allclose(f2.values, f, rtol=1e-9)


def test_greenampt_fs_uses_suction_below_front_only():
    g = make_grid((1, 1))
    kw = dict(cohesion=3e3, phi=27.0, gamma_s=16e3)
    sl = Field.full(40.0, g)
    psi0 = -60e3 / 9.81e3
    fs, z, p = greenampt_fs(sl, 5.0, 1.0, psi0, **kw, strength="phib", nz=50)
    # the minimum is at the front (wetted, psi = 0) or at the base with suction
    at_front = infinite_slope_fs(sl, 1.0, 0.0, **kw).values[0, 0]
    b = math.radians(40.0)
    t = math.tan(math.radians(27.0))
    at_base = t / math.tan(b) + (3e3 + 60e3 * t) / (16e3 * 5 * math.sin(b) * math.cos(b))
    assert fs.values[0, 0] == pytest.approx(min(at_front, at_base), rel=1e-12)
    # dry FS with the thesis soil at 5 m (the thesis study: 0.81 / 0.68 / 0.58)
    for deg, ref in ((35, 0.81), (40, 0.68), (45, 0.58)):
        f = infinite_slope_fs(Field.full(float(deg), g), 5.0, 0.0, **kw).values[0, 0]
        assert f == pytest.approx(ref, abs=0.006)


def test_sinmap_probability_against_monte_carlo(rng):
    g = make_grid((1, 3))
    sl = Field.from_numpy(np.array([[30.0, 38.0, 45.0]]), like=g)
    a = 60.0
    si = sinmap_si(sl, a, (0.0, 0.25), (30.0, 40.0), (1e-4, 2e-3), r=0.5, nq=48).values[0]
    n = 400_000
    c = rng.uniform(0.0, 0.25, n)
    t = rng.uniform(math.tan(math.radians(30)), math.tan(math.radians(40)), n)
    x = rng.uniform(1e-4, 2e-3, n)
    for k, deg in enumerate((30.0, 38.0, 45.0)):
        th = math.radians(deg)
        w = np.minimum(x * a / math.sin(th), 1.0)
        fs = (c + math.cos(th) * (1 - w * 0.5)) * t / math.sin(th)
        fsmin = (
            (0.0 + math.cos(th) * (1 - min(2e-3 * a / math.sin(th), 1) * 0.5))
            * math.tan(math.radians(30))
            / math.sin(th)
        )
        if fsmin >= 1:
            assert si[k] == pytest.approx(min(fsmin, 10.0))
        else:
            assert si[k] == pytest.approx((fs > 1).mean(), abs=0.005)


def test_pof_monte_carlo_and_fosm_against_exact_normal(tmp_path):
    """PoF through maplang's Monte Carlo framework: ``--samples N`` with suction uncertain.

    Below an unreached front FS is linear in suction, so P(FS < 1) is exact for a (truncated)
    normal suction; the MC estimate (framework's unstable_prob / the model's pof) and FOSM must
    both match it.
    """
    g = make_grid((3, 3), cellsize=10.0)
    dem = Field.from_numpy(100.0 - 10.0 * np.arange(3)[:, None] * np.ones((1, 3)), like=g)
    report(dem, tmp_path / "dem.tif")
    (tmp_path / "zones.toml").write_text(
        "[zones.1]\ncohesion = 2000.0\nphi = 27.0\ngamma_s = 16000.0\nks = 1e-5\n"
        "theta_s = 0.45\ntheta_i = 0.25\n"
    )
    mean, sd = 15.0, 4.5
    case = tmp_path / "pof.toml"
    sets = [
        "method=greenampt",
        f"dem={tmp_path / 'dem.tif'}",
        "depth=3.0",
        f"zone_table={tmp_path / 'zones.toml'}",
        "rain=0.0",
        "dt=3600.0",
        "nz=30",
    ]
    case.write_text(
        "[run]\nsamples = 400\nseed = 3\nsteps = 1\n"
        "[uncertain]\n"
        f'suction0 = {{ dist = "truncnormal", mean = {mean}, sd = {sd}, min = 0.01, '
        "max = 100.0 }\n"
    )
    out = tmp_path / "out"
    assert run_model(MODEL, RunOptions(config=str(case), out=str(out), quiet=True, set=sets)) == 0
    pof = readmap(out / "pof.tif").values
    prob = readmap(out / "unstable_prob.tif").values
    fosm = readmap(out / "pof_fosm.tif").values
    np.testing.assert_array_equal(pof, prob)
    assert (out / "fs_p_gt_1.tif").exists() and (out / "samples.csv").exists()
    assert not (out / "1" / "fs_0001.tif").exists()  # no per-sample rasters by default
    b = math.radians(45.0)  # 10 m drop per 10 m
    t = math.tan(math.radians(27.0))
    den = 16e3 * 3.0 * math.sin(b) * math.cos(b)
    # FS(s) at the base = A + s B (s in kPa); the base is the minimum for these numbers
    a_ = t / math.tan(b) + 2e3 / den
    b_ = 1e3 * t / den
    s_crit = (1 - a_) / b_
    dist = stats.truncnorm((0.01 - mean) / sd, (100.0 - mean) / sd, loc=mean, scale=sd)
    exact = dist.cdf(s_crit)
    assert 0.05 < exact < 0.95
    assert pof[1, 1] == pytest.approx(exact, abs=1.5 / 400 + 0.005)
    # FOSM: FS linear in s, so Phi((1 - FS(mu))/sigma) = the normal answer with the design's sd
    assert fosm[1, 1] == pytest.approx(stats.norm.cdf((s_crit - mean) / sd), abs=0.01)
    assert fosm[1, 1] == pytest.approx(exact, abs=0.01)
    # the same model without --samples runs deterministically at the parameter values
    det = tmp_path / "det"
    run_model(MODEL, RunOptions(out=str(det), quiet=True, steps=1, set=sets + ["suction0=15"]))
    fs = readmap(det / "fs_0001.tif").values
    assert fs[1, 1] == pytest.approx(a_ + 15.0 * b_, rel=1e-9)


@pytest.mark.parametrize(
    "sets, match",
    [
        (["zone_table=models/cases/trigrs_missing_zone.toml"], "zones \\[2\\]"),
        (["depth=-1.0"], "depth"),
        (["rain_series=models/cases/trigrs_tutorial_gap.csv"], "gap"),
        (["slope_map=../shared/reference/trigrs-tutorial/tutorial/zones.asc"], None),
        (["depthwt=../shared/data/shalstab-medellin/dem.tif"], "grid|Grid"),
    ],
)
def test_bad_input(tmp_path, sets, match):
    shared_path("reference", "trigrs-tutorial")
    base = tmp_path / "case"
    base.mkdir()
    (base / "missing.toml").write_text(
        "[zones.1]\ncohesion = 1.0\nphi = 30.0\ngamma_s = 2e4\nks = 1e-6\nd0 = 1e-5\n"
    )
    (base / "gap.csv").write_text("start_h,end_h,intensity\n0,10,1.0\n12,20,1.0\n")
    sets = [
        s.replace("models/cases/trigrs_missing_zone.toml", str(base / "missing.toml")).replace(
            "models/cases/trigrs_tutorial_gap.csv", str(base / "gap.csv")
        )
        for s in sets
    ]
    if match is None:  # a "slope" raster holding 1..2 is fine; one in percent (> 90) is not
        steep = tmp_path / "steep.tif"
        sl = readmap(shared_path("reference", "trigrs-tutorial", "tutorial", "slope.asc"))
        report(Field.from_numpy(sl.values * 3.0 + 1.0, like=sl), steep)
        sets = [f"slope_map={steep}"]
        match = "90"
    with pytest.raises(Exception, match=match):
        _run(tmp_path, sets)
    assert not (tmp_path / "out" / "fs_0001.tif").exists()


def test_shalstab_and_sinmap_modes_run(tmp_path):
    shared_path("reference", "trigrs-tutorial")
    for method, name in (("shalstab", "shalstab_class.tif"), ("sinmap", "si.tif")):
        out = tmp_path / method
        run_model(
            MODEL,
            RunOptions(
                config=CASE, out=str(out), quiet=True, set=[f"method={method}", "depth=2.0"]
            ),
        )
        a = readmap(out / name)
        assert a.shape == (10, 10) and np.count_nonzero(~a.mask) == 100
    shutil.rmtree(tmp_path)


def test_gauges_time_series_match_the_rasters(tmp_path):
    """``gauges`` points give fs/psi CSVs (the framework's CSV convention) equal to the rasters."""
    g = make_grid((3, 3), cellsize=10.0)
    r, c = np.mgrid[0:3, 0:3]
    dem = Field.from_numpy(100.0 - 10.0 * r - 3.0 * c * (r + 1), like=g)  # no symmetry
    report(dem, tmp_path / "dem.tif")
    (tmp_path / "zones.toml").write_text(
        "[zones.1]\ncohesion = 2000.0\nphi = 27.0\ngamma_s = 16000.0\nks = 1e-5\n"
        "theta_s = 0.45\ntheta_i = 0.25\n"
    )
    # a different soil depth in every cell, so every cell has its own FS
    report(Field.from_numpy(2.0 + 0.25 * np.arange(9.0).reshape(3, 3), like=g), tmp_path / "d.tif")
    xs, ys = g.xcoords(), g.ycoords()  # cell centres, ys[0] the north row
    sets = [
        "method=greenampt",
        f"dem={tmp_path / 'dem.tif'}",
        f"depth={tmp_path / 'd.tif'}",
        "rain=20.0",
        f"zone_table={tmp_path / 'zones.toml'}",
        f"gauges=mid:{xs[1]}:{ys[1]};corner:{xs[0]}:{ys[2]}",
    ]
    out = tmp_path / "out"
    run_model(MODEL, RunOptions(out=str(out), quiet=True, steps=3, set=sets))
    import csv

    for name in ("fs", "psi"):
        with open(out / f"{name}_gauges.csv", newline="") as fh:
            rows = list(csv.reader(fh))
        assert rows[0] == ["timestep", "mid", "corner"]
        assert [r[0] for r in rows[1:]] == ["1", "2", "3"]
        for r in rows[1:]:
            a = readmap(out / f"{name}_{int(r[0]):04d}.tif").values
            assert float(r[1]) == a[1, 1] and float(r[2]) == a[2, 0]
            # fs: a flipped row or column would pick another value (psi is uniform here)
            if name == "fs":
                assert a[2, 0] not in (a[0, 0], a[2, 2], a[0, 2]) and a[1, 1] != a[2, 0]
    with pytest.raises(Exception, match="'gauges'.*outside the grid"):
        run_model(
            MODEL,
            RunOptions(
                out=str(tmp_path / "o2"), quiet=True, steps=1, set=sets[:-1] + ["gauges=far:0:0"]
            ),
        )
