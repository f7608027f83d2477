"""Shallow-landslide initiation: infinite-slope factor of safety with rainfall infiltration.

One public function per method; each wraps a cached Numba kernel that loops over cells (and over
depths inside a cell). Angles are in **degrees** on the public side, depths are **vertical** depths
below the ground surface (TRIGRS's Z) in metres, pressure heads in metres of water, stresses in Pa
(cohesion, unit weights in N/m3), rates in m/s. Missing values (NaN) in any input give MV out.

Methods
-------
``iverson_fs``
    TRIGRS's saturated-zone implementation of Iverson (2000) (Baum et al. 2002, 2008; Baum,
    Savage & Godt 2008, TRIGRS 2.0 OFR 2008-1159, eqs. for "infinite depth" and "finite depth,
    impermeable base"). Initial steady pressure head ``psi0 = (Z - d) beta``,
    ``beta = cos^2(delta) - I_ZLT/K_s``; transient part for piecewise-constant infiltration
    ``I_n`` on ``[t_n, t_{n+1})``::

        psi = psi0 + 2 sum_n (I_n/K_s) [ R(t - t_n) - R(t - t_{n+1}) ],  R(tau<=0) = 0
        infinite depth:  R(tau) = sqrt(D1 tau) ierfc( Z / (2 sqrt(D1 tau)) )
        finite depth (no-flow base at d_LZ = zmax):
            R(tau) = sqrt(D1 tau) sum_{m=1}^{M} { ierfc[((2m-1) d_LZ - (d_LZ - Z)) / (2 s)]
                                               + ierfc[((2m-1) d_LZ + (d_LZ - Z)) / (2 s)] },
            s = sqrt(D1 tau)
        D1 = D0 / cos^2(delta),  ierfc(x) = exp(-x^2)/sqrt(pi) - x erfc(x)

    and, as TRIGRS does, the pressure head is capped at ``beta Z`` (water table at the surface
    with slope-parallel flow). Checked cell by cell against TRIGRS 2.1's own tutorial output.
    Where we differ from TRIGRS: for ``t* = D1 tau / d_LZ^2 >= 0.02`` the finite-depth ``R`` is
    summed in its eigenfunction form (same solution; see ``_response_fourier``), which needs a
    handful of cheap terms where the image series needs ~3.3 sqrt(t*) (TRIGRS truncates it).
``infinite_slope_fs``
    The TRIGRS factor of safety ``FS = tan(phi)/tan(delta) + [c - psi gamma_w tan(phi)] /
    (gamma_s Z sin(delta) cos(delta))`` with an optional unsaturated-strength term for negative
    pressure head (suction ``s = -psi gamma_w``): ``"ignore"`` (TRIGRS: psi < 0 taken as 0),
    ``"phib"`` (Fredlund et al. 1978: extra strength ``s tan(phi_b)``) or ``"vanapalli"``
    (Vanapalli et al. 1996: ``s Se tan(phi)``, Se from the Fredlund–Xing SWCC). FS is capped at 10
    and a flat cell (delta = 0) or Z = 0 gives 10, as in TRIGRS.
``greenampt_front``
    Green–Ampt wetting front on a slope (Chen & Young 2006): cumulative infiltration F normal to
    the slope, capacity ``f_p = K_s (cos(delta) + S_f dtheta / F)``, rain normal component
    ``R cos(delta)``; exact ponding time and implicit post-ponding solution (Newton). Front depth
    normal to the slope ``F/dtheta``; vertical depth ``Z_w = F/(dtheta cos(delta))``.
``greenampt_fs``
    Factor of safety above/below a Green–Ampt front: psi = 0 in the wetted zone (suction lost),
    the initial pressure head below it; unsaturated strength as in ``infinite_slope_fs``.
``shalstab_qcrit`` / ``shalstab_class``
    Montgomery & Dietrich (1994) with cohesion (Montgomery et al. 1998): critical steady recharge.
``sinmap_si``
    SINMAP stability index (Pack, Tarboton & Goodwin 1998).
``fredlund_xing``
    Fredlund & Xing (1994) soil-water characteristic curve.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from ..field import Field, ValueScale
from ..grid import Grid
from .infiltration import routeexcess

__all__ = [
    "infinite_slope_fs",
    "iverson_fs",
    "greenampt_front",
    "greenampt_fs",
    "shalstab_qcrit",
    "shalstab_class",
    "sinmap_si",
    "fredlund_xing",
    "routeexcess",
    "GAMMA_W",
    "GRAVITY",
]

GAMMA_W = 9.81e3
"""Unit weight of water used by default, N/m3 (TRIGRS's tutorial uses 9.8e3: pass ``gamma_w``)."""
GRAVITY = 9.81
"""Gravitational acceleration, m/s2 (densities from unit weights: rho = gamma / GRAVITY)."""
FS_CAP = 10.0
"""Upper limit of reported factors of safety (TRIGRS's convention)."""

STRENGTH_MODES = {"ignore": 0, "phib": 1, "vanapalli": 2}
SERIES_FORMS = {"auto": 0, "images": 1, "fourier": 2}


# ----------------------------------------------------------------------------- helpers


def _grid_of(*args) -> Grid:
    grid = None
    for a in args:
        if isinstance(a, Field):
            if grid is None:
                grid = a.grid
            else:
                grid.check_same(a.grid)
    if grid is None:
        raise TypeError("stability operators need at least one Field argument to define the grid")
    return grid


def _arr(x, grid: Grid, name: str) -> np.ndarray:
    """float64 array on ``grid`` from a scalar Field (MV -> NaN) or a number."""
    if isinstance(x, Field):
        grid.check_same(x.grid, name)
        if x.scale not in (ValueScale.SCALAR, ValueScale.DIRECTIONAL):
            raise TypeError(f"{name}: expected a scalar Field, got {x.scale}")
        return np.ascontiguousarray(x.values, dtype=np.float64)
    try:
        v = float(x)
    except (TypeError, ValueError):
        raise TypeError(f"{name}: expected a Field or a number, got {type(x).__name__}") from None
    return np.full(grid.shape, v)


def _out(a: np.ndarray, grid: Grid) -> Field:
    return Field(a, grid, ValueScale.SCALAR)


def _mode(strength: str) -> int:
    try:
        return STRENGTH_MODES[strength]
    except KeyError:
        raise ValueError(
            f"strength: expected one of {sorted(STRENGTH_MODES)}, got {strength!r}"
        ) from None


@njit(cache=True)
def _ierfc(x):
    return math.exp(-x * x) / math.sqrt(math.pi) - x * math.erfc(x)


@njit(cache=True)
def _fx_theta(psi_kpa, theta_s, a, n, m, psi_r):
    """Fredlund–Xing water content at suction psi_kpa (kPa, >= 0)."""
    if psi_kpa <= 0.0:
        return theta_s
    c = 1.0 - math.log(1.0 + psi_kpa / psi_r) / math.log(1.0 + 1.0e6 / psi_r)
    return c * theta_s / math.log(math.e + (psi_kpa / a) ** n) ** m


@njit(cache=True, error_model="numpy")
def _fs_point(z, psi, sin_d, cos_d, tan_d, c, tan_phi, gs, gw, mode, tan_phib, se):
    """Infinite-slope FS at vertical depth z with pressure head psi (see module doc)."""
    if tan_d <= 0.0 or z <= 0.0:
        return FS_CAP
    if psi >= 0.0:
        strength = c - psi * gw * tan_phi
    else:
        s = -psi * gw
        if mode == 0:
            strength = c
        elif mode == 1:
            strength = c + s * tan_phib
        else:
            strength = c + s * se * tan_phi
    fs = tan_phi / tan_d + strength / (gs * z * sin_d * cos_d)
    if fs > FS_CAP:
        fs = FS_CAP
    return fs


# ----------------------------------------------------------------------------- infinite slope


@njit(parallel=True, cache=True, error_model="numpy")
def _fs_grid_kernel(z, psi, slope_deg, c, phi_deg, gs, gw, mode, phib_deg, se, out):
    ny, nx = z.shape
    for i in prange(ny):
        for j in range(nx):
            zz = z[i, j]
            p = psi[i, j]
            b = slope_deg[i, j]
            ph = phi_deg[i, j]
            if (
                math.isnan(zz)
                or math.isnan(p)
                or math.isnan(b)
                or math.isnan(ph)
                or math.isnan(c[i, j])
                or math.isnan(gs[i, j])
            ):
                out[i, j] = np.nan
                continue
            br = math.radians(b)
            out[i, j] = _fs_point(
                zz,
                p,
                math.sin(br),
                math.cos(br),
                math.tan(br),
                c[i, j],
                math.tan(math.radians(ph)),
                gs[i, j],
                gw,
                mode,
                math.tan(math.radians(phib_deg[i, j])),
                se[i, j],
            )


def infinite_slope_fs(
    slope,
    depth,
    psi,
    cohesion,
    phi,
    gamma_s,
    gamma_w=GAMMA_W,
    strength="ignore",
    phi_b=0.0,
    se=1.0,
) -> Field:
    """Infinite-slope factor of safety (TRIGRS form), see the module doc.

    ``FS = tan(phi)/tan(delta) + [c - psi gamma_w tan(phi)] / (gamma_s Z sin(delta) cos(delta))``
    plus the unsaturated-strength term of ``strength`` where psi < 0; capped at 10.

    Parameters
    ----------
    slope : Field or float
        Slope angle delta, degrees.
    depth : Field or float
        Depth Z below the surface, m (vertical).
    psi : Field or float
        Pressure head at Z, m of water.
    cohesion : Field or float
        Effective cohesion c', Pa.
    phi : Field or float
        Friction angle phi', degrees.
    gamma_s : Field or float
        Soil unit weight, N/m3.
    gamma_w : float
        Water unit weight, N/m3.
    strength : {"ignore", "phib", "vanapalli"}
        Strength of suction (psi < 0).
    phi_b : Field or float
        Fredlund et al. (1978) angle, degrees (``"phib"``).
    se : Field or float
        Effective saturation (``"vanapalli"``).

    Returns
    -------
    Field
        Scalar FS (at least one argument must be a Field; it gives the grid).

    Examples
    --------
    >>> import numpy as np
    >>> from maplang import Field, Grid
    >>> g = Grid.from_origin(0.0, 10.0, 10.0, (1, 2))
    >>> slope_deg = Field.from_numpy(np.array([[35.0, 20.0]]), like=g)
    >>> infinite_slope_fs(slope_deg, 2.0, 0.0, 3000.0, 30.0, 18000.0).values
    array([[1.0019046 , 1.84554413]])
    """
    grid = _grid_of(slope, depth, psi, cohesion, phi, gamma_s)
    out = np.empty(grid.shape)
    _fs_grid_kernel(
        _arr(depth, grid, "depth"),
        _arr(psi, grid, "psi"),
        _arr(slope, grid, "slope"),
        _arr(cohesion, grid, "cohesion"),
        _arr(phi, grid, "phi"),
        _arr(gamma_s, grid, "gamma_s"),
        float(gamma_w),
        _mode(strength),
        _arr(phi_b, grid, "phi_b"),
        _arr(se, grid, "se"),
        out,
    )
    return _out(out, grid)


# ----------------------------------------------------------------------------- Iverson / TRIGRS


T_STAR_SWITCH = 0.02
"""Dimensionless time ``t* = D1 tau / d_LZ^2`` above which the finite-depth response is summed in
its eigenfunction (Fourier) form instead of the erfc image series (see ``_response_finite``).
Both are exact; the Fourier terms cost a few multiplications against an exp and an erfc per image
term, so the switch sits low (measured on the Medellin case: 0.02 halves the time of 0.1)."""


@njit(cache=True, error_model="numpy")
def _response_images(z, dlz, s, nterms):
    """Finite-depth unit-flux response by the image series (TRIGRS's form); s = sqrt(D1 tau).

    ``R = 2 s sum_{m=1}^{M} {ierfc[((2m-1) d - (d - Z))/(2s)] + ierfc[((2m-1) d + (d - Z))/(2s)]}``;
    the terms fall like exp(-(m d / s)^2), so double precision needs about 3.3 sqrt(t*) + 2 terms
    (t* = (s/d)^2): few at small t*, hundreds at large t*. Stops once the arguments pass 6.5
    or a term no longer changes the sum.
    """
    acc = 0.0
    for mm in range(1, nterms + 1):
        a1 = ((2 * mm - 1) * dlz - (dlz - z)) / (2.0 * s)
        a2 = ((2 * mm - 1) * dlz + (dlz - z)) / (2.0 * s)
        term = _ierfc(a1) + _ierfc(a2)
        acc += term
        if a1 > 6.5 or term <= 1e-17 * acc:  # ierfc(6.5) ~ 3e-21
            break
    return 2.0 * s * acc


@njit(cache=True, error_model="numpy")
def _response_fourier(z, dlz, d1tau, nterms):
    """Finite-depth unit-flux response in eigenfunction form (the long-time form).

    The same initial-boundary problem (u_tau = D1 u_ZZ on 0 < Z < d, -u_Z = 1 at Z = 0,
    u_Z = 0 at Z = d, u = 0 at tau = 0) solved by separation of variables::

        R = D1 tau / d + (d - Z)^2 / (2 d) - d / 6
            - (2 d / pi^2) sum_{n>=1} cos(n pi Z / d) exp(-n^2 pi^2 t*) / n^2,  t* = D1 tau / d^2

    The terms fall like exp(-n^2 pi^2 t*): about 2/sqrt(t*) + 1 terms reach 1e-17 (15 at
    t* = 0.02, 7 at 0.1). One exp and one cos per call, the terms are arithmetic:
    exp(-n^2 a) by the recurrence g_n = g_{n-1} q^(2n-1), q = exp(-a), and
    cos(n x) by Chebyshev's cos(n x) = 2 cos(x) cos((n-1) x) - cos((n-2) x).
    """
    ts = d1tau / (dlz * dlz)
    q = math.exp(-math.pi * math.pi * ts)
    q2 = q * q
    h = q  # q^(2n-1)
    g = 1.0  # q^(n^2)
    c1 = math.cos(math.pi * z / dlz)
    c_prev = 1.0
    c = c1
    acc = 0.0
    for n in range(1, nterms + 1):
        g *= h
        h *= q2
        e = g / (n * n)
        acc += c * e
        if e < 1e-17:
            break
        c, c_prev = 2.0 * c1 * c - c_prev, c
    return d1tau / dlz + (dlz - z) ** 2 / (2.0 * dlz) - dlz / 6.0 - 2.0 * dlz / math.pi**2 * acc


@njit(cache=True, error_model="numpy")
def _response_finite(z, dlz, d1, tau, nterms, form):
    """Unit-flux response R(Z, tau) of the finite-depth (no-flow base) problem.

    form 0: automatic — image series for t* < T_STAR_SWITCH, eigenfunction series above (each
    converges fast exactly where the other converges slowly); 1: images only; 2: Fourier only.
    """
    if tau <= 0.0:
        return 0.0
    d1tau = d1 * tau
    if form == 1 or (form == 0 and d1tau < T_STAR_SWITCH * dlz * dlz):
        return _response_images(z, dlz, math.sqrt(d1tau), nterms)
    return _response_fourier(z, dlz, d1tau, nterms)


@njit(cache=True, error_model="numpy")
def _iverson_psi(z, d, beta, dlz, d1, ks, rates, tb, t, nterms, finite, form):
    """TRIGRS saturated pressure head at depth z, time t; rates[k] acts on [tb[k], tb[k+1])."""
    psi = (z - d) * beta
    nper = rates.shape[0]
    tr = 0.0
    for k in range(nper):
        ik = rates[k]
        if ik == 0.0:
            continue
        for side in range(2):
            tau = t - tb[k + side]
            if tau <= 0.0:
                continue
            if finite:
                resp = _response_finite(z, dlz, d1, tau, nterms, form)
            else:
                s = math.sqrt(d1 * tau)
                resp = 2.0 * s * _ierfc(z / (2.0 * s))
            r = (ik / ks) * resp
            if side == 0:
                tr += r
            else:
                tr -= r
    psi += tr
    cap = beta * z
    if psi > cap:
        psi = cap
    return psi


@njit(parallel=True, cache=True, error_model="numpy")
def _iverson_kernel(
    slope_deg,
    zmax,
    dwt,
    iz,
    ks,
    d0,
    c,
    phi_deg,
    gs,
    rates,
    tb,
    t,
    nz,
    gw,
    nterms,
    finite,
    form,
    fs_min,
    z_min,
    p_min,
    prof_psi,
    prof_fs,
    want_profile,
):
    ny, nx = slope_deg.shape
    for i in prange(ny):
        for j in range(nx):
            b = slope_deg[i, j]
            zm = zmax[i, j]
            bad = (
                math.isnan(b)
                or math.isnan(zm)
                or math.isnan(dwt[i, j])
                or math.isnan(iz[i, j])
                or math.isnan(ks[i, j])
                or math.isnan(d0[i, j])
                or math.isnan(c[i, j])
                or math.isnan(phi_deg[i, j])
                or math.isnan(gs[i, j])
            )
            for k in range(rates.shape[0]):
                if math.isnan(rates[k, i, j]):
                    bad = True
            if bad:
                fs_min[i, j] = np.nan
                z_min[i, j] = np.nan
                p_min[i, j] = np.nan
                if want_profile:
                    for k in range(nz + 1):
                        prof_psi[k, i, j] = np.nan
                        prof_fs[k, i, j] = np.nan
                continue
            br = math.radians(b)
            sd = math.sin(br)
            cd = math.cos(br)
            td = math.tan(br)
            cd2 = cd * cd
            beta = cd2 - iz[i, j] / ks[i, j]
            d1 = d0[i, j] / cd2
            tphi = math.tan(math.radians(phi_deg[i, j]))
            best = np.inf
            bz = 0.0
            bp = 0.0
            for k in range(nz + 1):
                zz = zm * k / nz
                p = _iverson_psi(
                    zz,
                    dwt[i, j],
                    beta,
                    zm,
                    d1,
                    ks[i, j],
                    rates[:, i, j],
                    tb,
                    t,
                    nterms,
                    finite,
                    form,
                )
                f = _fs_point(zz, p, sd, cd, td, c[i, j], tphi, gs[i, j], gw, 0, 0.0, 1.0)
                if want_profile:
                    prof_psi[k, i, j] = p
                    prof_fs[k, i, j] = f
                if f <= best:
                    best = f
                    bz = zz
                    bp = p
            fs_min[i, j] = best
            z_min[i, j] = bz
            p_min[i, j] = bp


def iverson_fs(
    slope,
    zmax,
    depthwt,
    ks,
    d0,
    cohesion,
    phi,
    gamma_s,
    rates,
    times,
    t,
    iz=0.0,
    nz=10,
    gamma_w=GAMMA_W,
    finite=True,
    nterms=100,
    profile=False,
    series="auto",
):
    """Minimum factor of safety over depth with TRIGRS's Iverson (2000) pressure head.

    FS is evaluated at Z = k zmax / nz, k = 0..nz (TRIGRS's nzs) and the minimum is returned
    with its depth and pressure head (ties: the deepest, as TRIGRS).

    Parameters
    ----------
    slope : Field
        Slope angle, degrees.
    zmax : Field or float
        Soil depth = depth of the impermeable base, m (vertical).
    depthwt : Field or float
        Initial water-table depth, m.
    ks : Field or float
        Saturated hydraulic conductivity, m/s.
    d0 : Field or float
        Saturated diffusivity, m2/s.
    cohesion, phi, gamma_s : Field or float
        c' (Pa), phi' (degrees), soil unit weight (N/m3).
    rates : sequence of Field or float
        Infiltration rates, m/s; ``rates[n]`` acts on ``[times[n], times[n+1])``.
    times : sequence of float
        Period boundaries, s (``len(rates) + 1`` of them).
    t : float
        Evaluation time, s.
    iz : Field or float
        Steady background infiltration I_ZLT, m/s.
    nz : int
        Depth increments.
    gamma_w : float
        Water unit weight, N/m3.
    finite : bool
        Impermeable base at ``zmax`` (else infinite depth).
    nterms : int
        Bound on the terms of the finite-depth series.
    profile : bool
        Also return the (nz+1, rows, cols) arrays of psi and FS.
    series : {"auto", "images", "fourier"}
        Form of the finite-depth response: TRIGRS's erfc image series below ``t* = D1 tau /
        zmax^2 = 0.02`` and the eigenfunction form above (``"auto"``), or one form forced
        (both are the same exact solution).

    Returns
    -------
    (Field, Field, Field)
        ``fs_min``, its depth (m) and the pressure head there (m); plus ``(psi, fs)`` arrays
        when ``profile=True``.

    Examples
    --------
    >>> import numpy as np
    >>> from maplang import Field, Grid
    >>> g = Grid.from_origin(0.0, 10.0, 10.0, (1, 2))
    >>> slope_deg = Field.from_numpy(np.array([[35.0, 20.0]]), like=g)
    >>> fs, z, psi = iverson_fs(slope_deg, 2.0, 2.0, 1e-5, 1e-4, 3000.0, 30.0, 18000.0,
    ...                         [1e-6], [0.0, 86400.0], 43200.0)
    >>> fs.values, z.values
    (array([[0.90527718, 1.74211817]]), array([[2., 2.]]))
    """
    grid = _grid_of(slope, zmax, depthwt, ks, d0, cohesion, phi, gamma_s, *list(rates))
    times = np.asarray(times, dtype=np.float64)
    if times.ndim != 1 or times.size != len(rates) + 1:
        raise ValueError(
            f"times: expected {len(rates) + 1} period boundaries for {len(rates)} rates, "
            f"got {times.size}"
        )
    if np.any(np.diff(times) < 0):
        raise ValueError("times: period boundaries must be non-decreasing")
    if int(nz) < 1:
        raise ValueError(f"nz: expected >= 1 depth increments, got {nz}")
    try:
        form = SERIES_FORMS[series]
    except KeyError:
        raise ValueError(
            f"series: expected one of {sorted(SERIES_FORMS)}, got {series!r}"
        ) from None
    rr = np.stack([_arr(r, grid, f"rates[{k}]") for k, r in enumerate(rates)])
    zm = _arr(zmax, grid, "zmax")
    if np.any(zm[~np.isnan(zm)] <= 0):
        raise ValueError("zmax: soil depth must be > 0 m")
    ksa = _arr(ks, grid, "ks")
    if np.any(ksa[~np.isnan(ksa)] <= 0):
        raise ValueError("ks: saturated hydraulic conductivity must be > 0 m/s")
    fs_min = np.empty(grid.shape)
    z_min = np.empty(grid.shape)
    p_min = np.empty(grid.shape)
    shp = (nz + 1,) + grid.shape if profile else (1, 1, 1)
    prof_psi = np.empty(shp)
    prof_fs = np.empty(shp)
    _iverson_kernel(
        _arr(slope, grid, "slope"),
        zm,
        _arr(depthwt, grid, "depthwt"),
        _arr(iz, grid, "iz"),
        ksa,
        _arr(d0, grid, "d0"),
        _arr(cohesion, grid, "cohesion"),
        _arr(phi, grid, "phi"),
        _arr(gamma_s, grid, "gamma_s"),
        rr,
        times,
        float(t),
        int(nz),
        float(gamma_w),
        int(nterms),
        bool(finite),
        form,
        fs_min,
        z_min,
        p_min,
        prof_psi,
        prof_fs,
        bool(profile),
    )
    res = (_out(fs_min, grid), _out(z_min, grid), _out(p_min, grid))
    if profile:
        return res + (prof_psi, prof_fs)
    return res


# ----------------------------------------------------------------------------- Green–Ampt


@njit(cache=True, error_model="numpy")
def _ga_ponded(f0, t_elapsed, ks, a, b):
    """F after ``t_elapsed`` of ponded infiltration from F = f0 (implicit GA on a slope, Newton).

    Solves ks t = (F - f0)/a - (b/a^2) ln((aF + b)/(a f0 + b)), a = cos(delta), b = S_f dtheta.
    """
    f = f0 + ks * a * t_elapsed + math.sqrt(2.0 * ks * b * t_elapsed / a)
    for _ in range(60):
        g = (f - f0) / a - (b / (a * a)) * math.log((a * f + b) / (a * f0 + b)) - ks * t_elapsed
        dg = 1.0 / a - (b / a) / (a * f + b)
        fn = f - g / dg
        if fn <= f0:
            fn = 0.5 * (f + f0)
        if abs(fn - f) <= 1e-12 * (1.0 + f):
            f = fn
            break
        f = fn
    return f


@njit(cache=True, error_model="numpy")
def _ga_advance(f0, dt, r, ks, cd, b):
    """Advance cumulative normal infiltration F over dt under vertical rain r; returns F."""
    if dt <= 0.0 or r <= 0.0:
        return f0
    rn = r * cd  # normal component of rain per unit slope area
    if b <= 0.0:
        # no suction: capacity ks cos(delta)
        return f0 + min(rn, ks * cd) * dt
    if r <= ks:
        return f0 + rn * dt
    fp = ks * b / (cd * (r - ks))  # F at ponding: rn = ks (cd + b / F)
    if f0 >= fp:
        return _ga_ponded(f0, dt, ks, cd, b)
    tp = (fp - f0) / rn
    if tp >= dt:
        return f0 + rn * dt
    return _ga_ponded(fp, dt - tp, ks, cd, b)


@njit(parallel=True, cache=True, error_model="numpy")
def _ga_front_kernel(slope_deg, f0, dt, rain, ks, dtheta, sf, out_f):
    ny, nx = slope_deg.shape
    for i in prange(ny):
        for j in range(nx):
            b = slope_deg[i, j]
            if (
                math.isnan(b)
                or math.isnan(f0[i, j])
                or math.isnan(rain[i, j])
                or math.isnan(ks[i, j])
                or math.isnan(dtheta[i, j])
                or math.isnan(sf[i, j])
            ):
                out_f[i, j] = np.nan
                continue
            cd = math.cos(math.radians(b))
            out_f[i, j] = _ga_advance(
                f0[i, j], dt, rain[i, j], ks[i, j], cd, sf[i, j] * dtheta[i, j]
            )


def greenampt_front(slope, cumulative, dt, rain, ks, dtheta, sf) -> Field:
    """Advance Green–Ampt cumulative infiltration F (m, normal to the slope) by ``dt`` seconds.

    Chen & Young (2006): no ponding while ``rain <= ks``; otherwise exact ponding time, then the
    implicit Green–Ampt equation. The wetting front's vertical depth is
    ``F / (dtheta cos(slope))``.

    Parameters
    ----------
    slope : Field
        Slope angle, degrees.
    cumulative : Field or float
        F at the start, m.
    dt : float
        Time step, s.
    rain : Field or float
        Vertical rain intensity, m/s (constant over dt).
    ks : Field or float
        Saturated hydraulic conductivity, m/s.
    dtheta : Field or float
        theta_s - theta_i (> 0).
    sf : Field or float
        Wetting-front suction head, m (>= 0).

    Returns
    -------
    Field
        F after ``dt``, m.

    Examples
    --------
    >>> import numpy as np
    >>> from maplang import Field, Grid
    >>> g = Grid.from_origin(0.0, 10.0, 10.0, (1, 2))
    >>> slope_deg = Field.from_numpy(np.array([[35.0, 20.0]]), like=g)
    >>> greenampt_front(slope_deg, 0.0, 3600.0, 1e-6, 1e-5, 0.2, 0.5).values
    array([[0.00294895, 0.00338289]])
    """
    grid = _grid_of(slope, cumulative, rain, ks, dtheta, sf)
    dth = _arr(dtheta, grid, "dtheta")
    if np.any(dth[~np.isnan(dth)] <= 0):
        raise ValueError("dtheta: theta_s - theta_i must be > 0")
    out = np.empty(grid.shape)
    _ga_front_kernel(
        _arr(slope, grid, "slope"),
        _arr(cumulative, grid, "cumulative"),
        float(dt),
        _arr(rain, grid, "rain"),
        _arr(ks, grid, "ks"),
        dth,
        _arr(sf, grid, "sf"),
        out,
    )
    return _out(out, grid)


@njit(parallel=True, cache=True, error_model="numpy")
def _ga_fs_kernel(
    slope_deg,
    zmax,
    zw,
    psi0,
    c,
    phi_deg,
    gs,
    gw,
    mode,
    phib_deg,
    se0,
    nz,
    fs_min,
    z_min,
    p_min,
):
    ny, nx = slope_deg.shape
    for i in prange(ny):
        for j in range(nx):
            b = slope_deg[i, j]
            zm = zmax[i, j]
            if (
                math.isnan(b)
                or math.isnan(zm)
                or math.isnan(zw[i, j])
                or math.isnan(psi0[i, j])
                or math.isnan(c[i, j])
                or math.isnan(phi_deg[i, j])
                or math.isnan(gs[i, j])
                or math.isnan(phib_deg[i, j])
                or math.isnan(se0[i, j])
            ):
                fs_min[i, j] = np.nan
                z_min[i, j] = np.nan
                p_min[i, j] = np.nan
                continue
            br = math.radians(b)
            sd = math.sin(br)
            cd = math.cos(br)
            td = math.tan(br)
            tphi = math.tan(math.radians(phi_deg[i, j]))
            tphib = math.tan(math.radians(phib_deg[i, j]))
            front = min(zw[i, j], zm)
            best = np.inf
            bz = 0.0
            bp = 0.0
            for k in range(nz + 2):
                if k <= nz:
                    zz = zm * k / nz
                else:
                    zz = front  # the front itself: the deepest point of the wetted zone
                if zz <= front and front > 0.0:
                    p = 0.0
                    se = 1.0
                else:
                    p = psi0[i, j]
                    se = se0[i, j]
                f = _fs_point(zz, p, sd, cd, td, c[i, j], tphi, gs[i, j], gw, mode, tphib, se)
                if f <= best:
                    best = f
                    bz = zz
                    bp = p
            fs_min[i, j] = best
            z_min[i, j] = bz
            p_min[i, j] = bp


def greenampt_fs(
    slope,
    zmax,
    front_depth,
    psi0,
    cohesion,
    phi,
    gamma_s,
    gamma_w=GAMMA_W,
    strength="phib",
    phi_b=None,
    se0=1.0,
    nz=50,
):
    """Minimum FS over depth with a Green–Ampt front at vertical depth ``front_depth`` (m).

    Above the front (wetted, saturated) psi = 0; below it the initial pressure head ``psi0``
    with unsaturated strength by ``strength``. FS is evaluated at Z = k zmax/nz and at the front.

    Parameters
    ----------
    slope : Field
        Slope angle, degrees.
    zmax : Field or float
        Soil depth, m (vertical).
    front_depth : Field or float
        Vertical depth of the wetting front, m.
    psi0 : Field or float
        Initial pressure head below the front, m (<= 0 for suction).
    cohesion, phi, gamma_s : Field or float
        c' (Pa), phi' (degrees), soil unit weight (N/m3).
    gamma_w : float
        Water unit weight, N/m3.
    strength : {"phib", "vanapalli", "ignore"}
        "phib": Fredlund et al. (1978) with ``phi_b`` (default phi_b = phi); "vanapalli":
        Vanapalli et al. (1996) with ``se0``.
    phi_b : Field or float, optional
        Degrees.
    se0 : Field or float
        Effective saturation of the unwetted soil.
    nz : int
        Depth increments.

    Returns
    -------
    (Field, Field, Field)
        ``fs_min``, its depth (m) and the pressure head there (m).

    Examples
    --------
    >>> import numpy as np
    >>> from maplang import Field, Grid
    >>> g = Grid.from_origin(0.0, 10.0, 10.0, (1, 2))
    >>> slope_deg = Field.from_numpy(np.array([[35.0, 20.0]]), like=g)
    >>> fs, z, psi = greenampt_fs(slope_deg, 2.0, 0.5, -3.0, 3000.0, 30.0, 18000.0)
    >>> fs.values, z.values  # the minimum is at the front, where the suction is lost
    (array([[1.53399348, 2.62340605]]), array([[0.5, 0.5]]))
    """
    grid = _grid_of(slope, zmax, front_depth, psi0, cohesion, phi, gamma_s)
    if phi_b is None:
        phi_b = phi
    fs_min = np.empty(grid.shape)
    z_min = np.empty(grid.shape)
    p_min = np.empty(grid.shape)
    _ga_fs_kernel(
        _arr(slope, grid, "slope"),
        _arr(zmax, grid, "zmax"),
        _arr(front_depth, grid, "front"),
        _arr(psi0, grid, "psi0"),
        _arr(cohesion, grid, "cohesion"),
        _arr(phi, grid, "phi"),
        _arr(gamma_s, grid, "gamma_s"),
        float(gamma_w),
        _mode(strength),
        _arr(phi_b, grid, "phi_b"),
        _arr(se0, grid, "se0"),
        int(nz),
        fs_min,
        z_min,
        p_min,
    )
    return _out(fs_min, grid), _out(z_min, grid), _out(p_min, grid)


@njit(parallel=True, cache=True)
def _fx_kernel(psi_kpa, theta_s, a, n, m, psi_r, out):
    ny, nx = psi_kpa.shape
    for i in prange(ny):
        for j in range(nx):
            p = psi_kpa[i, j]
            if math.isnan(p) or math.isnan(theta_s[i, j]):
                out[i, j] = np.nan
            else:
                out[i, j] = _fx_theta(p, theta_s[i, j], a[i, j], n[i, j], m[i, j], psi_r[i, j])


def fredlund_xing(suction_kpa, theta_s, a, n, m, psi_r=1500.0) -> Field:
    """Fredlund & Xing (1994) water content at a matric suction.

    ``theta = C(psi) theta_s / ln(e + (psi/a)^n)^m``, ``C = 1 - ln(1 + psi/psi_r) /
    ln(1 + 1e6/psi_r)``.

    Parameters
    ----------
    suction_kpa : Field or float
        Matric suction, kPa (>= 0; 0 gives theta_s).
    theta_s : Field or float
        Saturated water content.
    a, n, m : Field or float
        Fitting parameters (a in kPa).
    psi_r : Field or float
        Residual suction, kPa.

    Returns
    -------
    Field
        Volumetric water content.

    Examples
    --------
    >>> import numpy as np
    >>> from maplang import Field, Grid
    >>> g = Grid.from_origin(0.0, 10.0, 10.0, (1, 2))
    >>> slope_deg = Field.from_numpy(np.array([[35.0, 20.0]]), like=g)
    >>> s = Field.from_numpy(np.array([[0.0, 30.0]]), like=g)
    >>> fredlund_xing(s, 0.45, 30.0, 1.5, 1.0).values
    array([[0.45      , 0.34161497]])
    """
    grid = _grid_of(suction_kpa, theta_s, a, n, m, psi_r)
    out = np.empty(grid.shape)
    _fx_kernel(
        _arr(suction_kpa, grid, "suction"),
        _arr(theta_s, grid, "theta_s"),
        _arr(a, grid, "a"),
        _arr(n, grid, "n"),
        _arr(m, grid, "m"),
        _arr(psi_r, grid, "psi_r"),
        out,
    )
    return _out(out, grid)


# ----------------------------------------------------------------------------- SHALSTAB / SINMAP


@njit(parallel=True, cache=True, error_model="numpy")
def _shalstab_kernel(slope_deg, area, b, z, c, phi_deg, rho_s, rho_w, t, out_q, out_cls):
    ny, nx = slope_deg.shape
    for i in prange(ny):
        for j in range(nx):
            th = slope_deg[i, j]
            a = area[i, j]
            if (
                math.isnan(th)
                or math.isnan(a)
                or math.isnan(z[i, j])
                or math.isnan(c[i, j])
                or math.isnan(phi_deg[i, j])
                or math.isnan(rho_s[i, j])
                or math.isnan(t[i, j])
            ):
                out_q[i, j] = np.nan
                out_cls[i, j] = -(2**31)
                continue
            tr = math.radians(th)
            tt = math.tan(tr)
            tp = math.tan(math.radians(phi_deg[i, j]))
            ct = math.cos(tr)
            rs = rho_s[i, j]
            zz = z[i, j]
            cd = c[i, j] / (rho_w * 9.81 * zz * ct * ct * tp)  # dimensionless cohesion
            # q/T = (b sin / a) [ cd + (rs/rw) (1 - tan/tanphi) ]
            qt = (b[i, j] * math.sin(tr) / a) * (cd + (rs / rho_w) * (1.0 - tt / tp))
            sat_stable = tt <= tp * (1.0 - rho_w / rs) + c[i, j] / (rs * 9.81 * zz * ct * ct)
            dry_unstable = tt > tp + c[i, j] / (rs * 9.81 * zz * ct * ct)
            out_q[i, j] = qt * t[i, j]
            if dry_unstable:
                out_cls[i, j] = 1  # unconditionally unstable
            elif sat_stable:
                out_cls[i, j] = 9  # unconditionally stable
            else:
                q = qt * t[i, j]
                out_cls[i, j] = 0 if q <= 0.0 else -1  # classified by the wrapper


def shalstab_qcrit(
    slope, area, cellwidth, depth, cohesion, phi, rho_s, transmissivity, rho_w=1000.0
):
    """SHALSTAB critical steady recharge (m/s) and unconditional classes.

    Montgomery & Dietrich (1994) with root/soil cohesion (Montgomery et al. 1998; Dietrich et
    al. 2001): ``q_c = T (b/a) sin(theta) [ c' / (rho_w g z cos^2(theta) tan(phi))
    + (rho_s/rho_w)(1 - tan(theta)/tan(phi)) ]``; ``a`` contributing area (m2), ``b`` the cell
    width (m), ``z`` soil depth (m, vertical), ``c'`` (Pa), densities (kg/m3), T (m2/s).
    Unconditionally unstable: ``tan(theta) > tan(phi) + c'/(rho_s g z cos^2)``; unconditionally
    stable: ``tan(theta) <= tan(phi)(1 - rho_w/rho_s) + c'/(rho_s g z cos^2)``.
    Returns ``(q_crit Field, class Field)`` with classes 1 unconditionally unstable,
    9 unconditionally stable, 0/-1 (to be graded by ``shalstab_class``).

    Parameters
    ----------
    slope : Field
        Slope angle theta, degrees.
    area : Field
        Contributing area a, m2.
    cellwidth : float
        Contour width b, m.
    depth : Field or float
        Soil depth z, m (vertical).
    cohesion, phi : Field or float
        c' (Pa), phi (degrees).
    rho_s : Field or float
        Soil density, kg/m3.
    transmissivity : Field or float
        T, m2/s.
    rho_w : float
        Water density, kg/m3.

    Returns
    -------
    (Field, Field)
        q_crit (m/s) and the unconditional class (nominal).

    Examples
    --------
    The kernel is compiled with Numba on first use (seconds), too slow for a doctest:

    >>> import numpy as np
    >>> from maplang.grid import Grid
    >>> g = Grid.from_origin(0.0, 10.0, 10.0, (1, 2))
    >>> slope = Field.from_numpy(np.array([[20.0, 45.0]]), like=g)
    >>> area = Field.from_numpy(np.array([[500.0, 500.0]]), like=g)
    >>> q, uncond = shalstab_qcrit(slope, area, 10.0, 1.0, 2000.0, 35.0, 1800.0, 1e-4)
    ... # doctest: +SKIP
    """
    grid = _grid_of(slope, area, depth, cohesion, phi, rho_s, transmissivity)
    q = np.empty(grid.shape)
    cls = np.empty(grid.shape, dtype=np.int32)
    _shalstab_kernel(
        _arr(slope, grid, "slope"),
        _arr(area, grid, "area"),
        _arr(cellwidth, grid, "cellwidth"),
        _arr(depth, grid, "depth"),
        _arr(cohesion, grid, "cohesion"),
        _arr(phi, grid, "phi"),
        _arr(rho_s, grid, "rho_s"),
        float(rho_w),
        _arr(transmissivity, grid, "transmissivity"),
        q,
        cls,
    )
    return _out(q, grid), Field(cls, grid, ValueScale.NOMINAL)


def shalstab_class(qcrit: Field, uncond: Field, bounds_mm_day=(50, 100, 200, 400)) -> Field:
    """Grade SHALSTAB cells by critical recharge (mm/day): classes 2..(len(bounds)+2).

    Class 1 unconditionally unstable, 2 q_c < bounds[0], 3 bounds[0] <= q_c < bounds[1], ...,
    len(bounds)+2 q_c >= bounds[-1], 9 unconditionally stable.

    Parameters
    ----------
    qcrit : Field
        Critical recharge, m/s (from :func:`shalstab_qcrit`).
    uncond : Field
        Its class Field.
    bounds_mm_day : sequence of float
        Class bounds, mm/day.

    Returns
    -------
    Field
        Nominal classes.

    Examples
    --------
    >>> import numpy as np
    >>> from maplang.grid import Grid
    >>> g = Grid.from_origin(0.0, 10.0, 10.0, (1, 4))
    >>> q = Field.from_numpy(np.array([[1e-7, 1e-6, 5e-6, 0.0]]), like=g)  # 8.64 ... 432 mm/day
    >>> u = Field(np.array([[0, 0, -1, 9]], dtype=np.int32), g, ValueScale.NOMINAL)
    >>> shalstab_class(q, u).values
    array([[2, 3, 6, 9]], dtype=int32)
    """
    q = qcrit.values * 86400.0 * 1000.0
    u = uncond.values
    cls = np.full(q.shape, np.int32(-(2**31)), dtype=np.int32)
    graded = (u == 0) | (u == -1)
    cls[graded] = 2 + np.searchsorted(np.asarray(bounds_mm_day, float), q[graded], "right")
    cls[u == 1] = 1
    cls[u == 9] = 9
    return Field(cls.astype(np.int32), qcrit.grid, ValueScale.NOMINAL)


@njit(parallel=True, cache=True, error_model="numpy")
def _sinmap_kernel(slope_deg, area_per_width, c1, c2, p1, p2, x1, x2, r, nq, out):
    ny, nx = slope_deg.shape
    for i in prange(ny):
        for j in range(nx):
            th = slope_deg[i, j]
            a = area_per_width[i, j]
            if math.isnan(th) or math.isnan(a) or math.isnan(c1[i, j]) or math.isnan(p1[i, j]):
                out[i, j] = np.nan
                continue
            tr = math.radians(th)
            s = math.sin(tr)
            cth = math.cos(tr)
            if s <= 0.0:
                out[i, j] = FS_CAP
                continue
            t1 = math.tan(math.radians(p1[i, j]))
            t2 = math.tan(math.radians(p2[i, j]))
            # worst case: lowest cohesion and friction, wettest (largest R/T)
            w_max = min(x2[i, j] * a / s, 1.0)
            fs_min = (c1[i, j] + cth * (1.0 - w_max * r)) * t1 / s
            if fs_min >= 1.0:
                out[i, j] = min(fs_min, FS_CAP)
                continue
            w_min = min(x1[i, j] * a / s, 1.0)
            fs_max = (c2[i, j] + cth * (1.0 - w_min * r)) * t2 / s
            if fs_max < 1.0:
                out[i, j] = 0.0
                continue
            # P(FS > 1) with C, tan(phi), x = R/T independent uniform: exact in C,
            # midpoint quadrature (nq x nq) in tan(phi) and x
            dc = c2[i, j] - c1[i, j]
            acc = 0.0
            for ia in range(nq):
                tp = t1 + (t2 - t1) * (ia + 0.5) / nq
                for ib in range(nq):
                    xx = x1[i, j] + (x2[i, j] - x1[i, j]) * (ib + 0.5) / nq
                    w = min(xx * a / s, 1.0)
                    cneed = s / tp - cth * (1.0 - w * r)  # FS > 1  <=>  C > cneed
                    if dc > 0.0:
                        pc = (c2[i, j] - cneed) / dc
                        pc = min(max(pc, 0.0), 1.0)
                    else:
                        pc = 1.0 if c1[i, j] > cneed else 0.0
                    acc += pc
            out[i, j] = acc / (nq * nq)


def sinmap_si(slope, area_per_width, c_range, phi_range, rt_range, r=0.5, nq=24) -> Field:
    """SINMAP stability index (Pack, Tarboton & Goodwin 1998).

    ``FS = [C + cos(theta)(1 - min(x a / sin(theta), 1) r)] tan(phi) / sin(theta)``, with
    ``a`` specific catchment area (m2/m = area / contour width), dimensionless cohesion
    ``C = (C_r + C_s)/(h rho_s g)`` uniform in ``c_range``, ``tan(phi)`` uniform between the
    tangents of ``phi_range`` (deg), ``x = R/T`` (1/m) uniform in ``rt_range``, ``r = rho_w/
    rho_s``. SI = FS_min (worst-case parameters) where FS_min >= 1 (capped at 10), else
    P(FS > 1) over the uniform distributions (0 where even FS_max < 1). SINMAP's own classes:
    SI >= 1.5 stable, 1.25–1.5 moderately stable, 1–1.25 quasi-stable, 0.5–1 lower threshold,
    0–0.5 upper threshold, 0 defended. We evaluate the probability by exact integration over
    C and an ``nq x nq`` midpoint rule over tan(phi) and x, instead of Pack et al.'s piecewise
    closed forms (same quantity; quadrature error < 1/nq^2 relative).

    Parameters
    ----------
    slope : Field
        Slope angle, degrees.
    area_per_width : Field
        Specific catchment area, m2/m.
    c_range, phi_range, rt_range : (Field or float, Field or float)
        Lower and upper bounds of C (dimensionless), phi (degrees) and x = R/T (1/m).
    r : float
        rho_w / rho_s.
    nq : int
        Quadrature points per dimension.

    Returns
    -------
    Field
        Scalar stability index.

    Examples
    --------
    The kernel is compiled with Numba on first use (seconds), too slow for a doctest:

    >>> import numpy as np
    >>> from maplang.grid import Grid
    >>> g = Grid.from_origin(0.0, 10.0, 10.0, (1, 2))
    >>> slope = Field.from_numpy(np.array([[10.0, 40.0]]), like=g)
    >>> a = Field.from_numpy(np.array([[50.0, 50.0]]), like=g)
    >>> si = sinmap_si(slope, a, (0.0, 0.25), (30.0, 45.0), (1e-4, 5e-4))  # doctest: +SKIP
    """
    grid = _grid_of(slope, area_per_width)
    out = np.empty(grid.shape)
    cs = [_arr(v, grid, "c_range") for v in c_range]
    ps = [_arr(v, grid, "phi_range") for v in phi_range]
    xs = [_arr(v, grid, "rt_range") for v in rt_range]
    _sinmap_kernel(
        _arr(slope, grid, "slope"),
        _arr(area_per_width, grid, "area_per_width"),
        cs[0],
        cs[1],
        ps[0],
        ps[1],
        xs[0],
        xs[1],
        float(r),
        int(nq),
        out,
    )
    return _out(out, grid)
