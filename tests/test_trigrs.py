"""TRIGRS tutorial (TRIGRS 2.1, ../shared/reference/trigrs-tutorial) reproduced cell by cell.

The tutorial: 10 x 10 cells, two zones, saturated finite-depth (impermeable base at zmax)
Iverson solution, two rain periods (3e-7 m/s for 48 h, 9e-5 m/s for 12 h), rain in excess of
K_s routed to downslope cells (TopoIndex). Outputs at t = 172800 s and 216000 s.

Tolerances: TRIGRS prints grids with 4 significant digits and profiles with 5; we assert
agreement to that rounding (grids: 5e-4 relative; profiles: 1e-4 m in pressure head and 1e-4
relative in FS). With TRIGRS's own infiltration grids the agreement is to rounding everywhere;
with our D8 routing (ldd) instead of TopoIndex's weighted multi-neighbour routing, the
infiltration differs where TopoIndex splits run-on; we assert the cells that differ are few
and the stable/unstable class agrees everywhere.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import integrate, special

from maplang import Field, readmap
from maplang.ops.infiltration import routeexcess
from maplang.ops.stability import iverson_fs
from tests.conftest import make_grid, shared_path

TIMES = [0.0, 172800.0, 216000.0]
ZONES = {
    1: dict(c=3.5e3, phi=35.0, uws=2.2e4, d0=6.0e-6, ks=1.0e-7),
    2: dict(c=8.0e3, phi=31.0, uws=2.2e4, d0=8.0e-4, ks=1.0e-4),
}
RAIN = (3.0e-7, 9.0e-5)
# TopoIndex direction numbering (row axis pointing south) -> PCRaster ldd codes
TOPOINDEX_TO_LDD = {8: 2, 9: 3, 7: 1, 4: 4, 6: 6, 1: 7, 2: 8, 3: 9, 5: 5}


def _asc(name):
    return np.loadtxt(shared_path("reference", "trigrs-tutorial", "tutorial", name), skiprows=6)


@pytest.fixture(scope="module")
def tut():
    d = shared_path("reference", "trigrs-tutorial", "tutorial")
    sl = readmap(d / "slope.asc")
    zone = readmap(d / "zones.asc").values

    def zmap(key):
        return Field.from_numpy(np.where(zone == 1, ZONES[1][key], ZONES[2][key]), like=sl)

    dirs = _asc("directions.asc").astype(int)
    ldd = Field.from_numpy(
        np.vectorize(TOPOINDEX_TO_LDD.get)(dirs).astype(np.uint8), like=sl, scale="ldd"
    )
    return dict(
        slope=sl,
        zmax=readmap(d / "zmax.asc"),
        dwt=readmap(d / "depthwt.asc"),
        rizero=readmap(d / "rizero.asc"),
        ks=zmap("ks"),
        d0=zmap("d0"),
        c=zmap("c"),
        phi=zmap("phi"),
        uws=zmap("uws"),
        ldd=ldd,
        infil=[readmap(d / f"TRinfilratPer{k}tutorial.asc") for k in (1, 2)],
    )


def _run(tut, infil, t, profile=False):
    return iverson_fs(
        tut["slope"],
        tut["zmax"],
        tut["dwt"],
        tut["ks"],
        tut["d0"],
        tut["c"],
        tut["phi"],
        tut["uws"],
        infil,
        TIMES,
        t,
        iz=tut["rizero"],
        nz=10,
        gamma_w=9.8e3,
        profile=profile,
    )


def _parse_list():
    lines = (
        shared_path("reference", "trigrs-tutorial", "tutorial", "TRlist_z_p_fs_tutorial.txt")
        .read_text()
        .splitlines()
    )
    assert "Finite-depth no-flow boundary" in lines[1]
    rows = []
    i = 4
    while i < len(lines):
        head = lines[i].split()
        cell, step = int(head[1]), int(head[3])
        for k in range(11):
            z, p, pzero, ptran, pbeta, fs = map(float, lines[i + 1 + k].split())
            rows.append((step, (cell - 1) // 10, (cell - 1) % 10, k, z, p, fs))
        i += 12
    return rows


@pytest.mark.parametrize("step", [1, 2])
def test_min_fs_grids_match_trigrs_given_its_infiltration(tut, step):
    fs, zmin, pmin = _run(tut, tut["infil"], TIMES[step])
    ref_fs = _asc(f"TRfs_min_tutorial_{step}.asc")
    ref_z = _asc(f"TRz_at_fs_min_tutorial_{step}.asc")
    ref_p = _asc(f"TRp_at_fs_min_tutorial_{step}.asc")
    np.testing.assert_array_less(np.abs(fs.values - ref_fs), 5e-4 * np.maximum(1, ref_fs))
    np.testing.assert_allclose(zmin.values, ref_z, atol=1e-9)
    np.testing.assert_array_less(np.abs(pmin.values - ref_p), 5e-4 * np.maximum(1, ref_p))


def test_depth_profiles_match_trigrs_list(tut):
    rows = _parse_list()
    assert len(rows) == 100 * 2 * 11
    prof = {s: _run(tut, tut["infil"], TIMES[s], profile=True)[3:] for s in (1, 2)}
    dp = []
    dfs = []
    for step, r, c, k, z, p, fs in rows:
        psi, f = prof[step]
        assert math.isclose(z, tut["zmax"].values[r, c] * k / 10, abs_tol=1e-4)
        dp.append(abs(psi[k, r, c] - p))
        dfs.append(abs(f[k, r, c] - fs) / fs)
    assert max(dp) < 1e-4
    assert max(dfs) < 1e-4


def test_routing_with_d8_ldd_against_trigrs(tut):
    d = tut["dwt"].values
    iz = tut["rizero"].values
    ks = tut["ks"].values
    capacity = Field.from_numpy(np.where(d > 0, ks, 0.0), like=tut["slope"])
    exfil = np.where((d <= 0) & (iz < 0), -iz, 0.0)  # seepage cell: steady exfiltration
    infil = []
    for per, rain in enumerate(RAIN, start=1):
        supply = Field.from_numpy(rain + exfil, like=tut["slope"])
        f, runoff, runon, out = routeexcess(tut["ldd"], supply, capacity)
        infil.append(f)
        # volume balance: everything supplied infiltrates or leaves the map
        assert math.isclose(np.nansum(supply.values), np.nansum(f.values) + out, rel_tol=1e-12)
        ref = _asc(f"TRinfilratPer{per}tutorial.asc")
        agree = np.isclose(f.values, ref, rtol=1e-3, atol=1e-12)
        # cells without run-on in either tool are identical; D8 vs TopoIndex differ elsewhere
        assert agree.mean() >= (0.9 if per == 1 else 0.75)
        # infiltration never exceeds the capacity and is positive only where TRIGRS's is
        assert np.all(f.values <= capacity.values * (1 + 1e-12))
        assert np.all((f.values > 0) == (ref > 0))
    for step in (1, 2):
        fs = _run(tut, infil, TIMES[step])[0].values
        ref = _asc(f"TRfs_min_tutorial_{step}.asc")
        rel = np.abs(fs - ref) / ref
        assert np.all((fs < 1) == (ref < 1))
        assert np.count_nonzero(rel > 5e-4) <= 10
        assert rel.max() < 0.1


def _ierfc(x):
    return np.exp(-x * x) / np.sqrt(np.pi) - x * special.erfc(x)


def test_infinite_depth_against_scipy_formula():
    g = make_grid((3, 4), cellsize=10.0)
    slope_deg, d, ks, d0, iz, rate = 30.0, 1.2, 1e-5, 1e-4, 1e-6, 4e-6
    t = 3600.0 * 5
    fs, zmin, pmin, psi, _ = iverson_fs(
        Field.full(slope_deg, g),
        3.0,
        d,
        ks,
        d0,
        5e3,
        33.0,
        2e4,
        [rate],
        [0.0, 7200.0],
        t,
        iz=iz,
        nz=6,
        finite=False,
        profile=True,
    )
    b = math.radians(slope_deg)
    beta = math.cos(b) ** 2 - iz / ks
    d1 = d0 / math.cos(b) ** 2
    z = 3.0 * np.arange(7) / 6
    ref = (z - d) * beta
    for tau, sign in ((t, 1), (t - 7200.0, -1)):
        s = np.sqrt(d1 * tau)
        ref = ref + sign * 2 * rate / ks * s * _ierfc(z / (2 * s))
    ref = np.minimum(ref, beta * z)
    np.testing.assert_allclose(psi[:, 1, 2], ref, rtol=1e-12, atol=1e-12)


def test_finite_tends_to_infinite_for_deep_base():
    g = make_grid((2, 2))
    args = (Field.full(25.0, g), 2.0, 1.0, 1e-5, 1e-5, 4e3, 30.0, 2e4, [5e-6], [0, 1e4], 2e4)
    a = iverson_fs(*args, finite=True, profile=True)[3]
    b = iverson_fs(*args, finite=False, profile=True)[3]
    # base effects reach the shallow profile only as ierfc((2 d_LZ - Z)/(2 sqrt(D1 t)))
    np.testing.assert_allclose(a[:3], b[:3], atol=0.02)
    assert np.all(a[-1] >= b[-1])  # the no-flow base raises the pressure head above it


def test_bad_inputs(tut):
    with pytest.raises(ValueError, match="times"):
        iverson_fs(tut["slope"], 2.0, 1.0, 1e-5, 1e-5, 1e3, 30.0, 2e4, [1e-6], [0.0], 10.0)
    with pytest.raises(ValueError, match="zmax"):
        iverson_fs(tut["slope"], -1.0, 1.0, 1e-5, 1e-5, 1e3, 30.0, 2e4, [1e-6], [0, 1], 1.0)
    other = Field.full(1.0, make_grid((10, 10)))
    with pytest.raises(Exception, match="grid|Grid"):
        iverson_fs(tut["slope"], other, 1.0, 1e-5, 1e-5, 1e3, 30.0, 2e4, [1e-6], [0, 1], 1.0)


def _tstar_case(series, nterms=100, nz=40):
    """One row of cells with t* = D1 tau / d^2 from 0.003 to 3000 (d0 varies along the row)."""
    g = make_grid((1, 8))
    b = math.radians(30.0)
    tstar = np.array([0.003, 0.03, 0.09, 0.11, 0.5, 3.0, 300.0, 3000.0])
    d, tau = 1.5, 7200.0
    d0 = Field.from_numpy((tstar * d * d / tau * math.cos(b) ** 2)[None, :], like=g)
    # water table at the base, I/K = 1e-4: the cap beta Z is never reached
    psi = iverson_fs(
        Field.full(30.0, g),
        d,
        d,
        1e-5,
        d0,
        4e3,
        30.0,
        2e4,
        [1e-9],
        [0.0, 1e9],
        tau,
        nz=nz,
        profile=True,
        series=series,
        nterms=nterms,
    )[3][:, 0, :]
    return psi, tstar, d, tau


def test_finite_depth_image_and_fourier_forms_agree():
    images, tstar, d, _ = _tstar_case("images", nterms=5000)
    fourier = _tstar_case("fourier", nterms=5000)[0]
    auto = _tstar_case("auto")[0]
    psi0 = (d * np.arange(41) / 40 - d)[:, None] * math.cos(math.radians(30.0)) ** 2
    # where both converge (every t* here, given 5000 terms) they are the same solution
    assert np.all(images[0] - psi0[0] > 0) and np.all(images - psi0 >= 0)
    np.testing.assert_allclose(images - psi0, fourier - psi0, rtol=1e-8, atol=1e-14)
    np.testing.assert_allclose(auto, images, rtol=1e-12, atol=1e-14)


def test_finite_depth_response_conserves_the_infiltrated_volume():
    """d/dtau of the stored head equals the flux: int_0^d (psi - psi0) dZ = (I/K_s) D1 tau."""
    nz = 400
    psi, tstar, d, tau = _tstar_case("auto", nz=nz)
    b = math.radians(30.0)
    z = d * np.arange(nz + 1) / nz
    psi0 = (z - d)[:, None] * math.cos(b) ** 2
    stored = integrate.simpson(psi - psi0, x=z, axis=0)
    d1 = tstar * d * d / tau
    np.testing.assert_allclose(stored, 1e-9 / 1e-5 * d1 * tau, rtol=1e-6)
