"""The fv scheme against a hand-fused single-kernel oracle of the same sub-step.

The oracle is one ``@njit`` pass per sub-step written independently of the script's map
algebra (one formula for the HLL face flux: the law ``hll_flux`` compiled for numbers): HLL
fluxes, slope gravity, Voellmy resistance with its Coulomb threshold, entrainment with
``phi_bed = delta``, k = 1, closed walls, on a fully wet slope steep enough that no face
locks. The script's fv sub-step must follow it to round-off over many sub-steps.
"""

from __future__ import annotations

import math

import numpy as np
from conftest import load_script
from numba import njit

from maplang import Field, Grid
from maplang.ops.shallow_flow import hll_flux
from maplang.runout import RunoutSolver

runout = load_script("models/runout.py")
_hll = njit(cache=True, error_model="numpy")(hll_flux)

G = 9.81
MU = math.tan(math.radians(25.0))
XI = 500.0
HMIN = 1e-3


@njit(cache=True, error_model="numpy")
def _hll_fused(hl, ul, vl, al, hr, ur, vr, ar):
    """The library's HLL face flux (one formula for both), dry threshold 1e-12 m."""
    return _hll(hl, ul, vl, al, hr, ur, vr, ar, 1e-12)[:3]


@njit(cache=True, error_model="numpy")
def _state(hh, m1, m2, c2):
    """(h, u, v, a) of one cell from scalars (array arguments would not be inlined)."""
    if hh >= HMIN:
        u, v = m1 / hh, m2 / hh
    else:
        u = v = 0.0
    a = c2 * math.sqrt(G * hh) if hh > 0.0 else 0.0
    return hh, u, v, a


@njit(cache=True, error_model="numpy")
def fused_step(h, mx, my, z, e, c2, zx, zy, dt, dx, h1, mx1, my1, rowbuf):
    """One sub-step of the fv scheme in one pass; returns the next CFL speed."""
    ny, nx = h.shape
    r = dt / dx
    amax = 0.0
    # north faces of row 0 are walls
    for j in range(nx):
        hh, u, v, a = _state(h[0, j], mx[0, j], my[0, j], c2[0, j])
        f0, f1, f2 = _hll_fused(hh, -v, u, a, hh, v, u, a)
        rowbuf[j, 0], rowbuf[j, 1], rowbuf[j, 2] = 0.0, f1, f2
    for i in range(ny):
        hh, u, v, a = _state(h[i, 0], mx[i, 0], my[i, 0], c2[i, 0])
        w0, w1, w2 = _hll_fused(hh, -u, v, a, hh, u, v, a)
        w0 = 0.0
        for j in range(nx):
            hc, uc, vc, ac = _state(h[i, j], mx[i, j], my[i, j], c2[i, j])
            if j + 1 < nx:
                he, ue, ve, ae = _state(h[i, j + 1], mx[i, j + 1], my[i, j + 1], c2[i, j + 1])
                e0, e1, e2 = _hll_fused(hc, uc, vc, ac, he, ue, ve, ae)
            else:
                e0, e1, e2 = _hll_fused(hc, uc, vc, ac, hc, -uc, vc, ac)
                e0 = 0.0
            if i + 1 < ny:
                hs, us, vs, as_ = _state(h[i + 1, j], mx[i + 1, j], my[i + 1, j], c2[i + 1, j])
                s0, s1, s2 = _hll_fused(hc, vc, uc, ac, hs, vs, us, as_)
            else:
                s0, s1, s2 = _hll_fused(hc, vc, uc, ac, hc, -vc, uc, ac)
                s0 = 0.0
            n0, n1, n2 = rowbuf[j, 0], rowbuf[j, 1], rowbuf[j, 2]
            hn = hc - r * (e0 - w0 + s0 - n0)
            ax = mx[i, j] - r * (e1 - w1 + s2 - n2)
            ay = my[i, j] - r * (e2 - w2 + s1 - n1)
            if hc >= HMIN:
                gc = dt * G * c2[i, j] * hc
                ax -= gc * zx[i, j]
                ay -= gc * zy[i, j]
            hn = max(hn, 0.0)
            # Voellmy resistance (Coulomb threshold + implicit turbulent term), entrainment
            if hn >= HMIN:
                uu, vv = ax / hn, ay / hn
                sp = math.sqrt(uu * uu + vv * vv)
                proj = zx[i, j] * uu + zy[i, j] * vv
                vs2 = sp * sp + proj * proj
                cs = math.sqrt(c2[i, j])
                if e[i, j] > 0.0 and vs2 > 0.01:
                    vsp = math.sqrt(vs2)
                    dz = min(e[i, j], dt * 2000.0 * G * vs2 / XI / (vsp * cs) / 2000.0)
                    e[i, j] -= dz
                    z[i, j] -= dz
                    hn += dz
                    uu, vv = ax / hn, ay / hn  # the entrained mass joins at rest
                    sp = math.sqrt(uu * uu + vv * vv)
                    proj = zx[i, j] * uu + zy[i, j] * vv
                    vs2 = sp * sp + proj * proj
                if sp > 0.0:
                    rem = max(0.0, sp - dt * MU * G * c2[i, j])
                    cq = dt * G * vs2 / (sp * sp * XI * hn)
                    fac = 2.0 * rem / (1.0 + math.sqrt(1.0 + 4.0 * cq * rem)) / sp
                else:
                    fac = 0.0
                ax *= fac
                ay *= fac
                sq = math.sqrt(G * hn)
                s = 2.0 * sq + (abs(ax) + abs(ay)) / hn
                if s > amax:
                    amax = s
            else:
                ax = ay = 0.0
            h1[i, j], mx1[i, j], my1[i, j] = hn, ax, ay
            rowbuf[j, 0], rowbuf[j, 1], rowbuf[j, 2] = s0, s1, s2
            w0, w1, w2 = e0, e1, e2
    return amax


def slope_arrays(z, dx):
    zx = np.gradient(z, dx, axis=1)
    zy = np.gradient(z, dx, axis=0)
    return zx, zy, 1.0 / (1.0 + zx * zx + zy * zy)


def test_fv_substeps_follow_the_hand_fused_oracle():
    n, dx, steps = 24, 5.0, 40
    yy, xx = np.mgrid[0:n, 0:n] * dx
    z = 0.6 * (n * dx - xx) + 3.0 * np.sin(yy / 40.0) * np.cos(xx / 55.0)
    h0 = np.full((n, n), 2.0)
    dem = Field.from_numpy(z, like=Grid.from_origin(0.0, 0.0, dx, (n, n), crs="EPSG:32633"))
    s = RunoutSolver(
        dem,
        h0,
        erodible=1.0,
        scheme="fv",
        delta=25.0,
        xi=XI,
        phi_int=0.0,
        stop_speed=0.0,
        t_end=1e9,
        schemes=runout.SCHEMES,
    )
    # oracle state; slope by central differences, one-sided at the edges (as the library)
    zo, e = z.copy(), np.full(z.shape, 1.0)
    h, mx, my = h0.copy(), np.zeros_like(h0), np.zeros_like(h0)
    h1, mx1, my1 = np.empty_like(h), np.empty_like(h), np.empty_like(h)
    rowbuf = np.zeros((n, 3))
    for _ in range(steps):
        dt = s.substep(1e9)  # the library's CFL step; the oracle takes the same
        zx, zy = np.gradient(zo, dx, axis=1), np.gradient(zo, dx, axis=0)  # the eroded bed
        c2 = 1.0 / (1.0 + zx * zx + zy * zy)
        fused_step(h, mx, my, zo, e, c2, zx, zy, dt, dx, h1, mx1, my1, rowbuf)
        h, h1, mx, mx1, my, my1 = h1, h, mx1, mx, my1, my
    assert np.abs(s.mx.values).max() > 1.0  # it flows
    assert s.entrained > 0
    np.testing.assert_allclose(s.h.values, h, rtol=0, atol=1e-12)
    np.testing.assert_allclose(s.mx.values, mx, rtol=0, atol=1e-11)
    np.testing.assert_allclose(s.my.values, my, rtol=0, atol=1e-11)
    np.testing.assert_allclose(s.z.values, zo, rtol=0, atol=1e-12)
