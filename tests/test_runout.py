"""Analytic validation of the runout solver (Ritter and Mangeney dam breaks,
steady Voellmy flow, Coulomb block, entrainment rate) for both schemes.

Tolerances per scheme (measured values in the comments were on this machine's CI-sized grids):

==============================  ==========================  ==========================
check                           fv (HLL)                    massmov2d
==============================  ==========================  ==========================
Ritter rel. L1(h), dx=0.1 m     < 2 %   (1.07 %)             < 3 %  (2.0 %)
grid convergence (Ritter)       order > 0.5 (~0.67)          order > 0.5 (0.61, 0.52)
Mangeney L1(h), dx=0.1 m        < 3 %   (1.5 %)              < 6 %  (2.3 %)
Mangeney front (h > 1 % h0)     < 10 % of travel             not asserted (15 % behind)
Mangeney 0.1 m contour (issue)  < 10 %                       < 10 % (5.7 %)
steady Voellmy speed            < 1 %                        < 1 %
pile at rest                    exactly still                exactly still
Coulomb block: COM accel.       < 1 %                        not asserted (thin front lags)
energy line (slope -> flat)     < 5 %  (-1 %)                not asserted
mass balance (entrain+outflow)  < 1e-9                       < 1e-9
entrainment rate vs formula     1e-12                        1e-12 (shared operator)
symmetry (bowl, flips/T)        1e-12 relative               1e-12 relative
==============================  ==========================  ==========================

The frame is the horizontal projection documented in ``maplang.ops.shallow_flow``: on a planar
slope of angle theta the slope-normal thickness is ``h cos(theta)`` and the along-slope
coordinate is ``x / cos(theta)``, so the slope-frame analytic solutions are compared after
that change of variables.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import load_script

from maplang import Field, Grid
from maplang.errors import InputError
from maplang.ops.shallow_flow import FlowParams
from maplang.runout import RunoutInputError, RunoutSolver
from maplang.vector import rasterize_polygons

runout = load_script("models/runout.py")
simulate = runout.simulate


def Solver(*args, **kw):
    """A RunoutSolver with the script's massmov2d scheme available."""
    return RunoutSolver(*args, schemes=runout.SCHEMES, **kw)


G = 9.81
SCHEMES = ("fv", "massmov2d")


def _grid(shape, dx, crs="EPSG:32633"):
    return Grid.from_origin(0.0, 0.0, dx, shape, crs=crs)


def _solver(z, h0, dx, **kw):
    return RunoutSolver(
        Field.from_numpy(np.asarray(z, float), like=_grid(np.shape(z), dx)),
        h0,
        schemes=runout.SCHEMES,
        **kw,
    )


def _run_to(s, t):
    s.record()
    s.dt_report = t
    s.t_end = t
    s.master_step()
    return s


# --------------------------------------------------------------------------------------------
# Ritter dam break
# --------------------------------------------------------------------------------------------
_RITTER = {}


def ritter_error(scheme, dx, T=6.0, L=100.0, x0=50.0):
    key = (scheme, dx)
    if key not in _RITTER:
        nx = int(round(L / dx))
        x = (np.arange(nx) + 0.5) * dx
        h0 = np.tile(np.where(x < x0, 1.0, 0.0), (3, 1))
        s = _solver(
            np.zeros((3, nx)),
            h0,
            dx,
            scheme=scheme,
            rheology="coulomb",
            delta=0.0,
            phi_int=0.0,
            stop_speed=0.0,
            h_min=1e-6,
        )
        _run_to(s, T)
        c0 = math.sqrt(G)
        xi = (x - x0) / T
        he = np.where(xi < -c0, 1.0, np.where(xi > 2 * c0, 0.0, 4 / (9 * G) * (c0 - xi / 2) ** 2))
        region = (xi >= -c0) & (xi <= 2 * c0)  # the disturbed zone only (stricter than all)
        h = s.h.values[1]
        _RITTER[key] = (np.abs(h - he)[region].sum() / he[region].sum(), s)
    return _RITTER[key]


@pytest.mark.parametrize("scheme,tol", [("fv", 0.02), ("massmov2d", 0.03)])
def test_ritter_dam_break(scheme, tol):
    err, s = ritter_error(scheme, 0.1)
    assert err < tol
    assert s.records[-1]["rel_error"] < 1e-12
    assert (s.h.values >= 0).all()
    # rows of the 3-row channel stay identical to round-off (no spurious transverse flow)
    assert np.abs(s.h.values[0] - s.h.values[2]).max() < 1e-12


@pytest.mark.parametrize("scheme,min_order", [("fv", 0.5), ("massmov2d", 0.5)])
def test_grid_convergence_ritter(scheme, min_order):
    errs = [ritter_error(scheme, dx)[0] for dx in (0.4, 0.2, 0.1)]
    assert errs[0] > errs[1] > errs[2]
    orders = [math.log2(errs[i] / errs[i + 1]) for i in range(2)]
    print(f"{scheme} Ritter L1 {errs} observed orders {orders}")
    assert min(orders) > min_order


# --------------------------------------------------------------------------------------------
# Mangeney et al. 2000: Coulomb dam break on an incline
# --------------------------------------------------------------------------------------------
@pytest.mark.parametrize("scheme,tol", [("fv", 0.03), ("massmov2d", 0.06)])
def test_mangeney_dam_break(scheme, tol):
    th, de, T, dxh = math.radians(22), math.radians(21), 5.0, 0.1
    ct = math.cos(th)
    nx = int(85.0 * ct / dxh)
    xh = -45.0 * ct + (np.arange(nx) + 0.5) * dxh
    xi = xh / ct
    z = np.tile(-xh * math.tan(th), (3, 1))
    h0 = np.tile(np.where(xi < 0, 1.0 / ct, 0.0), (3, 1))
    s = _solver(
        z,
        h0,
        dxh,
        scheme=scheme,
        rheology="coulomb",
        delta=21.0,
        phi_int=0.0,
        stop_speed=0.0,
        h_min=1e-6,
    )
    _run_to(s, T)
    hn = s.h.values[1] * ct
    c0 = math.sqrt(G * ct)
    m = G * math.sin(th) - G * ct * math.tan(de)
    xa, xb = m * T * T / 2 - c0 * T, m * T * T / 2 + 2 * c0 * T
    he = np.where(
        xi <= xa, 1.0, np.where(xi >= xb, 0.0, (2 * c0 - xi / T + m * T / 2) ** 2 / (9 * G * ct))
    )
    region = (xi >= xa) & (xi <= xb)
    l1 = np.abs(hn - he)[region].sum() / he[region].sum()
    assert l1 < tol
    assert abs(s.records[-1]["rel_error"]) < 1e-12
    if scheme == "fv":  # the 1 % contour; massmov2d's thin tip lags 15 % (0.1 m: next test)
        front = xi[np.nonzero(hn > 0.01)[0].max()]
        front_exact = xi[np.nonzero(he > 0.01)[0].max()]
        assert abs(front - front_exact) < 0.10 * front_exact


@pytest.mark.parametrize("scheme", SCHEMES)
def test_mangeney_front_within_ten_percent(scheme):
    """The issue's case: 25 deg incline, delta 20 deg, h0 2 m, t 4 s, dx 0.5 m; the 0.1 m
    contour within 10 % of the analytic one (massmov2d measured 5.7 %, 18.9 % with the old
    smoothing 0.1 and h_min 1e-3; docs/runout.md)."""
    th, de, T, dxh, h = math.radians(25), math.radians(20), 4.0, 0.5, 2.0
    ct = math.cos(th)
    nx = int(120.0 * ct / dxh)
    xh = -45.0 * ct + (np.arange(nx) + 0.5) * dxh
    xi = xh / ct
    z = np.tile(-xh * math.tan(th), (3, 1))
    s = _solver(
        z,
        np.tile(np.where(xi < 0, h / ct, 0.0), (3, 1)),
        dxh,
        scheme=scheme,
        rheology="coulomb",
        delta=20.0,
        phi_int=0.0,
        stop_speed=0.0,
        h_min=1e-6,
    )
    _run_to(s, T)
    hn = s.h.values[1] * ct
    c0 = math.sqrt(G * h * ct)
    m = G * math.sin(th) - G * ct * math.tan(de)
    he = np.where(
        xi <= m * T * T / 2 - c0 * T, h, (2 * c0 - xi / T + m * T / 2) ** 2 / (9 * G * ct)
    )
    he = np.where(xi >= m * T * T / 2 + 2 * c0 * T, 0.0, he)
    front, exact = xi[np.nonzero(hn > 0.1)[0].max()], xi[np.nonzero(he > 0.1)[0].max()]
    assert abs(front - exact) < 0.10 * exact


# --------------------------------------------------------------------------------------------
# steady uniform Voellmy flow
# --------------------------------------------------------------------------------------------
@pytest.mark.parametrize("scheme", SCHEMES)
def test_steady_voellmy_speed(scheme):
    th, mu, xi_c, hn = math.radians(30), 0.3, 500.0, 1.0
    ct = math.cos(th)
    dx, L, T = 2.0, 520.0, 30.0
    nx = int(L / dx)
    xh = (np.arange(nx) + 0.5) * dx
    z = np.tile(-xh * math.tan(th), (3, 1))
    outlet = np.zeros((3, nx))
    outlet[:, -1] = 1
    s = _solver(
        z,
        np.full((3, nx), hn / ct),
        dx,
        scheme=scheme,
        rheology="voellmy",
        delta=math.degrees(math.atan(mu)),
        xi=xi_c,
        phi_int=0.0,
        stop_speed=0.0,
        outlet=outlet,
    )
    _run_to(s, T)
    p = int(470 / dx)  # downstream of the upstream rarefaction at t = 30 s
    us = s.mx.values[1, p] / s.h.values[1, p] / ct
    u_inf = math.sqrt(xi_c * hn * (math.sin(th) - mu * ct))
    u_exact = u_inf * math.tanh(T / (xi_c * hn / (G * u_inf)))
    assert abs(us / u_exact - 1) < 0.01
    assert abs(s.h.values[1, p] * ct - hn) < 1e-6
    assert s.outflow > 0 and abs(s.records[-1]["rel_error"]) < 1e-9


# --------------------------------------------------------------------------------------------
# rest, blocks
# --------------------------------------------------------------------------------------------
@pytest.mark.parametrize("scheme", SCHEMES)
@pytest.mark.parametrize("rheology", ["voellmy", "coulomb"])
def test_pile_at_rest(scheme, rheology):
    n, dx = 31, 1.0
    c = (n - 1) / 2
    yy, xx = np.mgrid[0:n, 0:n]
    h0 = np.maximum(0.0, 2.4 - 0.3 * np.hypot(xx - c, yy - c) * dx)  # surface slope 0.3
    s = _solver(
        np.zeros((n, n)),
        h0,
        dx,
        scheme=scheme,
        rheology=rheology,
        delta=30.0,
        phi_int=30.0,
        stop_speed=0.0,
    )
    _run_to(s, 5.0)
    assert np.array_equal(s.h.values, h0)
    assert not s.mx.values.any() and not s.my.values.any()


@pytest.mark.parametrize("scheme", SCHEMES)
def test_steep_pile_collapses(scheme):
    """Control for the rest test: the same pile with delta below its slope does move."""
    n, dx = 31, 1.0
    c = (n - 1) / 2
    yy, xx = np.mgrid[0:n, 0:n]
    h0 = np.maximum(0.0, 2.4 - 0.3 * np.hypot(xx - c, yy - c) * dx)
    s = _solver(
        np.zeros((n, n)),
        h0,
        dx,
        scheme=scheme,
        rheology="coulomb",
        delta=10.0,
        phi_int=0.0,
        stop_speed=0.0,
    )
    _run_to(s, 2.0)
    assert np.abs(s.h.values - h0).max() > 1e-3


def _block_on_profile(dx, th_deg, delta, xk, x_start, length, hb, T=None, stop=1e-4):
    th = math.radians(th_deg)
    nx = int((xk + 200.0) / dx)
    xh = (np.arange(nx) + 0.5) * dx
    z = np.tile(np.where(xh < xk, (xk - xh) * math.tan(th), 0.0), (3, 1))
    h0 = np.tile(np.where((xh >= x_start) & (xh < x_start + length), hb, 0.0), (3, 1))
    s = _solver(
        z,
        h0,
        dx,
        scheme="fv",
        rheology="coulomb",
        delta=delta,
        phi_int=0.0,
        stop_speed=stop,
        t_end=T or 300.0,
        dt_report=0.5,
        h_min=1e-4,
    )
    return s, xh


def test_coulomb_block_centre_of_mass_acceleration():
    """On a uniform incline the pressure forces cancel in the total momentum, so the centre of
    mass of a Coulomb mass moves exactly as a point: x_c = x_c0 + g c2 (tan th - mu) t^2 / 2."""
    th, delta, T = 30.0, 20.0, 6.0
    s, xh = _block_on_profile(0.5, th, delta, 400.0, 40.0, 10.0, 0.5, T=T, stop=0.0)
    h = s.h.values[1]
    xc0 = (h * xh).sum() / h.sum()
    s.record()
    s.dt_report = T
    s.master_step()
    h = s.h.values[1]
    xc = (h * xh).sum() / h.sum()
    t = math.radians(th)
    a = G * math.cos(t) ** 2 * (math.tan(t) - math.tan(math.radians(delta)))
    assert abs((xc - xc0) / (0.5 * a * T * T) - 1) < 0.01


def test_coulomb_block_energy_line():
    """Slope -> flat: centre-of-mass runout against the energy line with the inelastic slope
    break of the horizontal frame (the slope-normal velocity is lost at the break, so the speed
    head reaching the flat is cos^2(theta) of the plain energy line's). The depth-averaged mass
    spreads and forms a shock at the break, so 5 % (measured -1 %) is asserted."""
    th, delta, xk = 30.0, 20.0, 150.0
    s, xh = _block_on_profile(0.5, th, delta, xk, 40.0, 10.0, 0.2)
    s.record()
    while not s.stopped:
        s.master_step()
    h = s.h.values[1]
    xc = (h * xh).sum() / h.sum()
    t, mu = math.radians(th), math.tan(math.radians(delta))
    pred = math.cos(t) ** 2 * (math.tan(t) - mu) * (xk - 45.0) / mu
    print(f"energy line: com runout {xc - xk:.2f} m, prediction {pred:.2f} m")
    assert xc > xk
    assert abs((xc - xk) / pred - 1) < 0.05


# --------------------------------------------------------------------------------------------
# entrainment and mass balance
# --------------------------------------------------------------------------------------------
def _uniform_flow(n, dx, z, h, u, e, **params):
    """An fv solver holding a uniform flow (thickness h, east velocity u) everywhere."""
    s = _solver(z, np.full((n, n), h), dx, erodible=e, scheme="fv", phi_int=0.0, **params)
    s.mx._data[:] = h * u
    return s


@pytest.mark.parametrize("phi_bed", [None, 15.0])
def test_entrainment_rate_matches_formula(phi_bed):
    """Uniform flow over an erodible bed: one fv sub-step at the centre against eqs 4.2-4.3
    (the transport leaves a uniform interior unchanged but for the slope's gravity)."""
    th, dx, dt = math.radians(25.0), 5.0, 0.01
    n = 7
    xh = (np.arange(n) + 0.5) * dx
    z = np.tile(-xh * math.tan(th), (n, 1))
    h, u = 2.0, 8.0  # vertical thickness, horizontal velocity (along x)
    par = dict(rheology="voellmy", xi=300.0, delta=20.0, rho=1900.0, rho_bed=2100.0)
    s = _uniform_flow(n, dx, z, h, u, 1.0, phi_bed=phi_bed, **par)
    assert s.substep(dt) == dt
    c = math.cos(th)
    u1 = u + dt * G * c * c * math.tan(th)  # the slope's gravity of the transport stage
    V = u1 / c  # along-slope speed
    hn = h * c
    tau_b = par["rho"] * (math.tan(math.radians(20.0)) * G * c * hn + G * V * V / par["xi"])
    tau_res = par["rho"] * G * c * hn * math.tan(math.radians(phi_bed if phi_bed else 20.0))
    dz = dt * (tau_b - tau_res) / (V * c) / par["rho_bed"]
    centre = (n // 2, n // 2)
    assert s.erosion.values[centre] == pytest.approx(dz, rel=1e-12)
    assert s.h.values[centre] == pytest.approx(h + dz * par["rho_bed"] / par["rho"], rel=1e-12)
    assert s.z.values[centre] == pytest.approx(z[centre] - dz, rel=1e-12)
    assert s.entrained == pytest.approx(s.erosion.values.sum() * dx * dx, rel=1e-12)
    # entrained mass enters at rest: momentum before friction is kept, so the velocity drops
    assert s.mx.values[centre] < h * u1


def test_entrainment_bounded_by_erodible_depth_and_speed_guard():
    n, dx = 5, 5.0
    s = _uniform_flow(n, dx, np.zeros((n, n)), 1.0, 20.0, 0.001, xi=100.0, delta=10.0, v_min=2.0)
    s.mx._data[0, :] = 0.2  # row below the speed guard (after the sub-step's transport too)
    assert s.substep(1.0) > 0.0
    assert np.allclose(s.erosion.values[1:], 0.001) and (s.e.values[1:] == 0).all()
    assert (s.erosion.values[0] == 0).all()


@pytest.mark.parametrize("scheme", SCHEMES)
def test_mass_balance_with_entrainment_and_outflow(scheme):
    n, dx = 24, 5.0
    yy, xx = np.mgrid[0:n, 0:n]
    z = (n - xx) * dx * 0.5 + 0.02 * ((yy - n / 2) * dx) ** 2
    h0 = np.where((xx >= 2) & (xx < 6) & (abs(yy - n / 2) < 3), 3.0, 0.0)
    outlet = np.zeros((n, n))
    outlet[:, -1] = 1
    res = simulate(
        Field.from_numpy(z, like=_grid((n, n), dx)),
        h0,
        erodible=0.8,
        params=dict(
            scheme=scheme,
            t_end=40.0,
            stop_speed=0.0,
            xi=300.0,
            delta=15.0,
            rho=1800.0,
            rho_bed=2000.0,
            dt_report=2.0,
        ),
        outlet=outlet,
    )
    last = res.mass_balance[-1]
    assert last["entrained_bed"] > 0 and last["outflow"] > 0
    assert res.max_rel_mass_error < 1e-9
    vol = np.nansum(res.h_final) * dx * dx
    assert vol == pytest.approx(
        last["volume_initial"] + last["entrained_flow"] - last["outflow"] + last["correction"],
        rel=1e-9,
    )
    assert last["correction"] < 1e-9 * last["volume_initial"]
    assert np.nansum(res.erosion) * dx * dx == pytest.approx(last["entrained_bed"], rel=1e-9)
    assert (res.h_final[~np.isnan(res.h_final)] >= 0).all()
    assert np.nanmax(res.erosion) <= 0.8 + 1e-12


@pytest.mark.parametrize("scheme", SCHEMES)
def test_closed_boundaries_keep_all_mass(scheme):
    n, dx = 16, 2.0
    xx = np.mgrid[0:n, 0:n][1]
    z = (n - xx) * dx * 0.6
    h0 = np.where((xx > 3) & (xx < 8), 2.0, 0.0)
    res = simulate(
        Field.from_numpy(z, like=_grid((n, n), dx)),
        h0,
        params=dict(scheme=scheme, t_end=20.0, stop_speed=0.0, delta=10.0),
    )
    assert res.mass_balance[-1]["outflow"] == 0.0
    assert np.nansum(res.h_final) * dx * dx == pytest.approx(h0.sum() * dx * dx, rel=1e-12)


@pytest.mark.parametrize("scheme", SCHEMES)
def test_symmetry_on_a_bowl(scheme):
    n, dx = 33, 2.0
    c = (n - 1) / 2
    yy, xx = np.mgrid[0:n, 0:n]
    r2 = ((xx - c) ** 2 + (yy - c) ** 2) * dx * dx
    z = 0.01 * r2 + 2.0 * np.exp(-r2 / 50.0)  # bowl with a central cone
    h0 = np.where(r2 <= 36.0, 2.0, 0.0)
    res = simulate(
        Field.from_numpy(z, like=_grid((n, n), dx)),
        h0,
        erodible=0.5,
        params=dict(scheme=scheme, t_end=6.0, stop_speed=0.0, delta=12.0, phi_int=30.0),
    )
    for a in (res.h_max, res.h_final, res.erosion, res.v_max):
        scale = np.abs(a).max()
        for b in (a[::-1, :], a[:, ::-1], a.T, a[::-1, ::-1].T):
            assert np.abs(a - b).max() <= 1e-12 * scale
    assert np.nanmax(res.erosion) > 0


def test_stopping_rule_ends_run_early():
    """A steep pile collapsing on flat ground comes to rest: the run ends before t_end."""
    n, dx = 25, 1.0
    c = (n - 1) / 2
    yy, xx = np.mgrid[0:n, 0:n]
    h0 = np.where(np.hypot(xx - c, yy - c) <= 3.0, 3.0, 0.0)
    res = simulate(
        Field.from_numpy(np.zeros((n, n)), like=_grid((n, n), dx)),
        h0,
        params=dict(scheme="fv", t_end=500.0, stop_speed=0.01, delta=25.0, phi_int=0.0, h_min=1e-4),
    )
    assert res.t < 60.0
    assert res.mass_balance[-1]["max_speed"] < 0.01
    assert np.nansum(res.deposit) == pytest.approx(h0.sum(), rel=1e-9)
    assert np.nanmax(res.h_final) < 3.0


def test_bingham_and_earth_pressure_run():
    n, dx = 20, 2.0
    xx = np.mgrid[0:n, 0:n][1]
    z = (n - xx) * dx * 0.4
    h0 = np.where((xx >= 1) & (xx < 4), 2.0, 0.0)
    for rheo in ("bingham", "coulomb"):
        res = simulate(
            Field.from_numpy(z, like=_grid((n, n), dx)),
            h0,
            erodible=0.3,
            params=dict(
                scheme="fv",
                t_end=10.0,
                stop_speed=0.0,
                rheology=rheo,
                tau_y=500.0,
                eta=50.0,
                r_u=0.3,
                delta=20.0,
                phi_int=35.0,
            ),
        )
        assert res.max_rel_mass_error < 1e-9
        assert np.nanmax(res.v_max) > 0.1


# --------------------------------------------------------------------------------------------
# bad input (issue item 7)
# --------------------------------------------------------------------------------------------
def _dem(n=10, dx=5.0, crs="EPSG:32633"):
    xx = np.mgrid[0:n, 0:n][1]
    return Field.from_numpy((n - xx) * dx * 0.5, like=_grid((n, n), dx, crs=crs))


def test_bad_inputs_raise_clear_errors(tmp_path):
    dem = _dem()
    rel = np.zeros((10, 10))
    rel[2:4, 2:4] = 1.0
    holed = dem.to_numpy()
    holed[5, 5] = np.nan
    with pytest.raises(RunoutInputError, match="hole"):
        Solver(Field.from_numpy(holed, like=dem), rel)
    edge = dem.to_numpy()
    edge[0, :] = np.nan  # nodata on the edge is outside the domain: allowed
    Solver(Field.from_numpy(edge, like=dem), rel)
    on_nodata = rel.copy()
    on_nodata[0, 3] = 1.0
    with pytest.raises(RunoutInputError, match="nodata"):
        Solver(Field.from_numpy(edge, like=dem), on_nodata)
    with pytest.raises(RunoutInputError, match="negative"):
        Solver(dem, -rel)
    with pytest.raises(RunoutInputError, match="no cell"):
        Solver(dem, np.zeros((10, 10)))
    with pytest.raises(RunoutInputError, match="geographic"):
        Solver(_dem(crs="EPSG:4326"), rel)
    g = Grid((10, 10), (5.0, 0.0, 0.0, 0.0, -4.0, 0.0), "EPSG:32633")
    with pytest.raises(RunoutInputError, match="non-square"):
        Solver(Field.from_numpy(dem.to_numpy(), like=g), rel)
    with pytest.raises(RunoutInputError, match="xi"):
        Solver(dem, rel, xi=0.0)
    with pytest.raises(RunoutInputError, match="delta"):
        Solver(dem, rel, delta=90.0)
    with pytest.raises(RunoutInputError, match="delta"):
        Solver(dem, rel, delta=-1.0)
    with pytest.raises(RunoutInputError, match="scheme"):
        Solver(dem, rel, scheme="upwind")
    with pytest.raises(RunoutInputError, match="erodible"):
        Solver(dem, rel, erodible=-1.0)
    bad = tmp_path / "release.gpkg"
    bad.write_text("not a geopackage")
    with pytest.raises(InputError, match="cannot read"):
        rasterize_polygons(bad, dem, 1.0)


def test_polygon_release_rasterized(tmp_path):
    pytest.importorskip("pyogrio")
    import json

    dem = _dem()
    west, south, east, north = dem.grid.bounds
    poly = {
        "type": "FeatureCollection",
        "crs": {"type": "name", "properties": {"name": "urn:ogc:def:crs:EPSG::32633"}},
        "features": [
            {
                "type": "Feature",
                "properties": {},
                "geometry": {
                    "type": "Polygon",
                    "coordinates": [
                        [
                            [west + 10, north - 10],
                            [west + 20, north - 10],
                            [west + 20, north - 20],
                            [west + 10, north - 20],
                            [west + 10, north - 10],
                        ]
                    ],
                },
            }
        ],
    }
    path = tmp_path / "rel.geojson"
    path.write_text(json.dumps(poly))
    rel = rasterize_polygons(path, dem, 1.5)
    expected = np.zeros((10, 10))
    expected[2:4, 2:4] = 1.5
    assert np.array_equal(rel.values, expected)
    far = json.loads(json.dumps(poly))
    far["features"][0]["geometry"]["coordinates"] = [
        [
            [west - 100, north + 100],
            [west - 90, north + 100],
            [west - 90, north + 90],
            [west - 100, north + 100],
        ]
    ]
    path.write_text(json.dumps(far))
    with pytest.raises(InputError, match="overlap"):
        rasterize_polygons(path, dem, 1.0)
    # a layer in another CRS is reprojected onto the DEM's (here WGS 84 -> UTM 33N)
    from pyproj import Transformer

    to_ll = Transformer.from_crs("EPSG:32633", "EPSG:4326", always_xy=True)
    ring = [
        list(to_ll.transform(x, y)) for x, y in poly["features"][0]["geometry"]["coordinates"][0]
    ]
    ll = json.loads(json.dumps(poly))
    ll["crs"]["properties"]["name"] = "urn:ogc:def:crs:OGC:1.3:CRS84"
    ll["features"][0]["geometry"]["coordinates"] = [ring]
    path.write_text(json.dumps(ll))
    assert np.array_equal(rasterize_polygons(path, dem, 1.5).values, expected)
    line = {
        "type": "FeatureCollection",
        "features": [
            {
                "type": "Feature",
                "properties": {},
                "geometry": {"type": "LineString", "coordinates": [[west, north], [east, south]]},
            }
        ],
    }
    path.write_text(json.dumps(line))
    with pytest.raises(InputError, match="LineString; expected polygons"):
        rasterize_polygons(path, dem, 1.0)


# --------------------------------------------------------------------------------------------
# stopping rule, kinetic energy, active region, threads
# --------------------------------------------------------------------------------------------
def _incline_to_flat(ny=5, nx=60, dx=2.0, th=30.0):
    xh = (np.arange(nx) + 0.5) * dx
    xk = 0.5 * nx * dx
    z = np.tile(np.where(xh < xk, (xk - xh) * math.tan(math.radians(th)), 0.0), (ny, 1))
    h0 = np.zeros((ny, nx))
    h0[1:-1, :8] = 2.0  # against the closed upslope wall
    return z, h0, dx


@pytest.mark.parametrize("scheme", SCHEMES)
def test_film_below_friction_stays_still(scheme):
    """A thin film (5 cm, 30x the thickness threshold) on a 15 deg incline with delta = 20 deg
    is held exactly still, like the pile; the speed rule then ends the run at once."""
    n, dx = 24, 1.0
    z = np.tile((n - np.arange(n)) * math.tan(math.radians(15.0)), (n, 1))
    h0 = np.zeros((n, n))
    h0[6:18, 6:18] = 0.05
    res = simulate(
        Field.from_numpy(z, like=_grid((n, n), dx)),
        h0,
        params=dict(scheme=scheme, delta=20.0, phi_int=0.0, t_end=50.0),
    )
    assert np.array_equal(np.nan_to_num(res.h_final), h0)
    assert res.stop_reason == "speed" and res.t <= 1.0


def test_kinetic_energy_matches_numpy():
    from maplang.ops.shallow_flow import kinetic_energy

    rng = np.random.default_rng(3)
    n, dx = 12, 2.0
    z = rng.random((n, n)) * 3.0
    h = rng.random((n, n)) * 2.0
    h[0, 0] = 1e-5  # below h_min: carries no energy
    mx, my = rng.normal(size=(n, n)) * h, rng.normal(size=(n, n)) * h
    par = FlowParams(rho=1800.0, h_min=1e-3)
    f = lambda a: Field.from_numpy(a, like=_grid((n, n), dx))  # noqa: E731
    ke = kinetic_energy(f(h), f(mx), f(my), f(z), par)
    zx, zy = np.gradient(z, dx, axis=1), np.gradient(z, dx, axis=0)  # one-sided at edges
    u, v = mx / h, my / h
    v2 = u * u + v * v + (zx * u + zy * v) ** 2
    ref = 1800.0 * dx * dx * np.where(h >= 1e-3, 0.5 * h * v2, 0.0).sum()
    assert ke == pytest.approx(ref, rel=1e-12)


def test_energy_rule_stops_incline_to_flat():
    """Voellmy mass released against the upslope wall of an incline running onto a flat: the
    tail draining the 30 deg slope keeps moving (no static state above delta = 20 deg), so the
    speed rule alone runs to t_end; the energy rule stops the run at the first master step with
    less than 1 % of the peak kinetic energy."""
    z, h0, dx = _incline_to_flat()
    dem = Field.from_numpy(z, like=_grid(z.shape, dx))
    kw = dict(
        scheme="fv",
        rheology="voellmy",
        delta=20.0,
        xi=500.0,
        phi_int=0.0,
        stop_speed=0.01,
        dt_report=1.0,
        t_end=200.0,
    )
    res = simulate(dem, h0, params=dict(kw, stop_energy=0.01))
    assert res.stop_reason == "energy" and res.t < 200.0
    mb = res.mass_balance
    ke = np.array([r["kinetic_energy"] for r in mb])
    assert ke[-1] < 0.01 * ke.max() and (ke[:-1][1:] >= 0.01 * ke.max()).all()
    assert res.max_rel_mass_error < 1e-9
    assert np.nanmax(res.h_max[:, z.shape[1] // 2 :]) > 0.1  # the mass reached the flat
    res0 = simulate(dem, h0, params=dict(kw, stop_energy=0.0, t_end=res.t + 20.0))
    assert res0.stop_reason == "t_end" and res0.mass_balance[-1]["max_speed"] > 0.01


@pytest.mark.parametrize("scheme", SCHEMES)
def test_active_region_matches_full_grid_sweep(scheme):
    """A sub-step on the active region (fv: per-row spans; massmov2d: the wet cells' box plus
    its margin) gives bit-identical results to a sweep of the whole grid."""
    n, dx = 40, 2.0
    yy, xx = np.mgrid[0:n, 0:n] * dx
    z = 0.4 * (n * dx - xx) + np.sin(yy / 9.0)
    h0 = np.where(np.hypot(xx - 20, yy - 40) < 8, 2.0, 0.0)
    out = []
    for track in (True, False):
        s = _solver(
            z,
            h0,
            dx,
            scheme=scheme,
            erodible=0.5,
            delta=20.0,
            xi=500.0,
            phi_int=30.0,
            stop_speed=0.0,
            t_end=8.0,
        )
        s.track = track
        cells = []
        while s.t < 8.0:
            s.substep(8.0 - s.t)
            cells.append(s.active_cells)
        out.append((s, cells))
    (a, ca), (b, _) = out
    assert a.n_sub == b.n_sub
    for name in ("h", "mx", "my", "z", "k", "erosion", "hmax", "vmax"):
        assert np.array_equal(getattr(a, name).values, getattr(b, name).values), name
    assert min(ca) < 0.6 * n * n  # the region followed the flow, not the whole grid
    assert min(out[1][1]) == n * n


@pytest.mark.parametrize("scheme", SCHEMES)
def test_threads_give_bit_identical_results(scheme):
    numba = pytest.importorskip("numba")
    if numba.config.NUMBA_NUM_THREADS < 2:
        pytest.skip("needs NUMBA_NUM_THREADS >= 2")
    n, dx = 48, 2.0
    yy, xx = np.mgrid[0:n, 0:n] * dx
    z = 0.5 * (n * dx - xx) + np.sin(yy / 7.0)
    rel = np.where(np.hypot(xx - 24, yy - 48) < 10, 3.0, 0.0)
    dem = Field.from_numpy(z, like=_grid((n, n), dx))
    before = numba.get_num_threads()
    res = []
    try:
        for t in (1, 2):
            numba.set_num_threads(t)
            res.append(
                simulate(
                    dem,
                    rel,
                    erodible=0.5,
                    params=dict(scheme=scheme, delta=20.0, xi=500.0, phi_int=30.0, t_end=6.0),
                )
            )
    finally:
        numba.set_num_threads(before)
    for name in ("h_final", "h_max", "v_max", "erosion", "dod"):
        assert np.array_equal(getattr(res[0], name), getattr(res[1], name), equal_nan=True)
    assert res[0].mass_balance == res[1].mass_balance


# --------------------------------------------------------------------------------------------
# numerics the analytic cases cannot see: CFL number, Rankine k, the balance's correction
# --------------------------------------------------------------------------------------------
@pytest.mark.parametrize("scheme", SCHEMES)
def test_substeps_scale_with_one_over_cfl(scheme):
    z = np.zeros((3, 200))
    h0 = np.zeros((3, 200))
    h0[:, :100] = 1.0
    n = []
    for cfl in (0.4, 0.2, 0.1):
        s = _solver(
            z,
            h0,
            0.5,
            scheme=scheme,
            rheology="coulomb",
            delta=0.0,
            phi_int=0.0,
            stop_speed=0.0,
            cfl=cfl,
        )
        _run_to(s, 2.0)
        n.append(s.n_sub)
    assert n[1] / n[0] == pytest.approx(2.0, rel=0.05)
    assert n[2] / n[0] == pytest.approx(4.0, rel=0.05)


def _k_after_one_substep(scheme, sign):
    """k of the centre cell of a uniform 1 m layer whose velocity diverges (sign > 0,
    u = +0.5 m/s per cell from the centre) or converges (sign < 0)."""
    n = 9
    xx = np.mgrid[0:n, 0:n][1] - n // 2
    s = _solver(
        np.zeros((n, n)),
        np.ones((n, n)),
        1.0,
        scheme=scheme,
        rheology="coulomb",
        delta=0.0,
        phi_int=30.0,
        stop_speed=0.0,
    )
    s.mx._data[:] = sign * 0.5 * xx
    s.substep(1e-3)
    return s.k.values[n // 2, n // 2], s.p


@pytest.mark.parametrize("scheme", SCHEMES)
def test_rankine_k_active_where_diverging_passive_where_converging(scheme):
    k_div, p = _k_after_one_substep(scheme, +1.0)
    k_con, _ = _k_after_one_substep(scheme, -1.0)
    ka, kp = p.k_active, p.k_passive
    assert ka == pytest.approx(1.0 / 3.0) and kp == pytest.approx(3.0)  # phi_int = 30 deg
    assert k_div == pytest.approx(1.0 + p.k_relax * (ka - 1.0), rel=1e-12)
    assert k_con == pytest.approx(1.0 + p.k_relax * (kp - 1.0), rel=1e-12)


@pytest.mark.parametrize("scheme", SCHEMES)
def test_dam_break_spreads_with_the_active_earth_pressure(scheme):
    """A dam break diverges everywhere, so k -> k_a: the wave runs as Ritter's with g k_a, the
    front at 2 sqrt(k_a g h0) t (0.58 of the hydrostatic front; k_p would make it 1.7 times
    faster) and the rarefaction back into the reservoir: its h = 0.9 h0 level at
    -0.85 sqrt(k g h0) t. That level is asserted (the front's tip converges onto dry ground, so
    k is not k_a there)."""
    dx, T, x0 = 0.2, 4.0, 50.0
    nx = int(100 / dx)
    x = (np.arange(nx) + 0.5) * dx
    h0 = np.tile(np.where(x < x0, 1.0, 0.0), (3, 1))
    fronts = {}
    for phi in (0.0, 30.0):
        s = _solver(
            np.zeros((3, nx)),
            h0,
            dx,
            scheme=scheme,
            rheology="coulomb",
            delta=0.0,
            phi_int=phi,
            stop_speed=0.0,
            h_min=1e-6,
        )
        _run_to(s, T)
        h = s.h.values[1]
        fronts[phi] = (x[np.nonzero(h > 1e-3)[0].max()] - x0, x0 - x[np.nonzero(h < 0.9)[0].min()])
    ka = s.p.k_active
    assert fronts[30.0][1] / fronts[0.0][1] == pytest.approx(math.sqrt(ka), rel=0.1)
    assert fronts[30.0][0] < 0.9 * fronts[0.0][0]  # the tip converges (k_p): not a clean c


@pytest.mark.parametrize("scheme", SCHEMES)
def test_a_jump_in_k_exerts_no_force_on_a_uniform_layer(scheme):
    """The pressure term is k g h dh/dx: a uniform layer moving uniformly over a flat bed has no
    pressure gradient, whatever k is cell to cell. (fv's face fluxes carry each cell's own
    k g h^2 / 2; without cancelling the k gradient a jump in k pushed the flow from high to
    low k, the instability that made k flip between k_a and k_p in a dam break.)"""
    ny, nx = 5, 30
    s = _solver(
        np.zeros((ny, nx)),
        np.ones((ny, nx)),
        1.0,
        scheme=scheme,
        rheology="coulomb",
        delta=0.0,
        phi_int=30.0,
        stop_speed=0.0,
        smoothing=0.0,
    )
    s.mx._data[:] = 0.5
    s.k._data[:, nx // 2 :] = s.p.k_passive  # k_p east of the middle, 1 west of it
    s.k._data[:, : nx // 2] = s.p.k_active
    s.substep(0.05)
    inner = slice(5, nx - 5)  # away from the walls' reflections
    assert np.abs(s.mx.values[:, inner] - 0.5).max() < 1e-12
    assert np.abs(s.h.values[:, inner] - 1.0).max() < 1e-12


@pytest.mark.parametrize("across", [True, False])
def test_massmov2d_pressure_is_the_plane_projection(across):
    """On a plane of slope theta descending east, a layer whose thickness grows by gamma per
    metre across the slope (south) is pushed back by k g c2 gamma, one along the slope (east)
    by k g c2^2 gamma (the projection k g c2 (I - c2 grad z grad z^T) grad h; the isotropic
    c2^2 form makes the cross-slope push c2 times too weak). Frictionless, no smoothing: the
    first sub-step's velocities are dt times the accelerations of eqs 4.5-4.6."""
    n, dx, th, gamma = 11, 1.0, math.radians(40.0), 0.01
    yy, xx = np.mgrid[0:n, 0:n] * dx
    z = -xx * math.tan(th)
    h0 = 1.0 + gamma * (yy if across else xx)
    s = _solver(
        z,
        h0,
        dx,
        scheme="massmov2d",
        rheology="coulomb",
        delta=0.0,
        phi_int=0.0,
        stop_speed=0.0,
        smoothing=0.0,
    )
    dt = s.substep(0.01)
    c2 = math.cos(th) ** 2
    i = n // 2  # away from the walls' reflections
    u = s.mx.values[i, i] / s.h.values[i, i]
    v = s.my.values[i, i] / s.h.values[i, i]
    if across:
        assert v / dt == pytest.approx(-G * c2 * gamma, rel=1e-6)
        assert u / dt == pytest.approx(G * c2 * math.tan(th), rel=1e-6)
    else:
        assert u / dt == pytest.approx(G * c2 * math.tan(th) - G * c2 * c2 * gamma, rel=1e-6)
        assert abs(v) < 1e-12


def test_forced_negatives_enter_the_correction_and_the_balance_stays_exact(monkeypatch):
    """Over-drawn fluxes (the limiter made 0.1 % too weak) drive cells below zero: they are
    set to 0, their volume is logged as ``correction`` and the balance still closes."""
    real = runout.limit

    def weak_limit(h, flux, r, st):
        out, n = real(h, flux, r, st)
        return [f * 1.001 for f in out], n

    monkeypatch.setattr(runout, "limit", weak_limit)
    # the compiled sub-step was traced with the real limiter: run the patched one eagerly
    # (on the whole grid, written into the state as the compiled one does)
    eager = runout.make_advance("coulomb")

    def eager_in_place(*args, out, region):
        res = eager(*args)
        for o, r in zip(out, res, strict=True):
            if o is not None:
                o._data[...] = r._data
        return res

    monkeypatch.setitem(runout.ADVANCE, "coulomb", eager_in_place)
    nx = 40
    h0 = np.ones((3, nx))
    h0[:, 0] = 1e-3  # a thin cell pushed empty by its fast neighbour
    s = _solver(
        np.zeros((3, nx)),
        h0,
        1.0,
        scheme="massmov2d",
        rheology="coulomb",
        delta=0.0,
        phi_int=0.0,
        stop_speed=0.0,
    )
    s.mx._data[:] = 10.0 * h0
    s.record()
    s.dt_report = s.t_end = 0.5
    rec = s.master_step()
    assert rec["correction"] > 1e-9 * rec["volume_initial"]
    assert (s.h.values >= 0).all()
    assert abs(rec["rel_error"]) < 1e-13
    assert rec["volume_current"] == pytest.approx(
        rec["volume_initial"] - rec["outflow"] + rec["correction"], rel=1e-14
    )


def test_release_normal_turns_slope_normal_thickness_into_vertical():
    """AvaFrame's release thickness is slope-normal: on a 30 deg plane 1 m normal is
    1 / cos(30 deg) m vertical, and the volume is that of a 1 m layer over the inclined area."""
    n, dx, th = 12, 5.0, math.radians(30.0)
    z = np.tile(-np.arange(n) * dx * math.tan(th), (n, 1))
    rel = np.zeros((n, n))
    rel[4:8, 4:8] = 1.0
    s = _solver(z, rel, dx, scheme="fv", release_normal=True)
    assert s.h.values[4:8, 4:8] == pytest.approx(1.0 / math.cos(th), rel=1e-12)
    assert s.v_initial == pytest.approx(16 * dx * dx / math.cos(th), rel=1e-12)
    assert _solver(z, rel, dx, scheme="fv").v_initial == pytest.approx(16 * dx * dx)
