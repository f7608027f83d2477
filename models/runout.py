"""Landslide runout with dynamic entrainment (thesis 4.4): the MassMov2D scheme in map algebra.

Run::

    python -m maplang models/runout.py --set dem=DEM.tif --set release=REL.tif --out DIR
    python -m maplang models/runout.py --set dem=dem.asc --set release=rel.shp \\
        --set release_thickness=1.0 --set erodible=1.2 --set scheme=fv --out DIR

Each framework time step is one master step of ``dt_report`` s, split into CFL sub-steps. The
sub-steps of both schemes are written below in map algebra (``shift0``, ``ifthenelse``,
``sqrt``, arithmetic, ``mapmaximum`` for the CFL step, ``maptotal`` for the balance): the
default ``massmov2d`` and ``fv`` (HLL finite volumes, the scheme meeting the tighter analytic
tolerances; its face flux is the law :func:`maplang.ops.shallow_flow.hll_flux`, whose module
documents the scheme). ``@fused`` compiles each into a few Numba kernels, and each has a batch
form that advances many Monte Carlo samples in one call. Bookkeeping (inputs, balance,
stopping, results) is :mod:`maplang.runout`; docs/runout.md documents the model as a whole.

State per unit horizontal area: vertical thickness ``h`` (m), horizontal momentum per unit
density ``mx = h u``, ``my = h v`` (m^2/s), bed ``z`` (m), erodible depth ``e`` (m), Rankine
coefficient ``k``. ``x`` runs east along columns, ``y`` south along rows; square cells ``dx``.
With the bed gradient ``(z_x, z_y)`` and ``c2 = cos^2(theta) = 1 / (1 + z_x^2 + z_y^2)`` the
slope-aligned equations projected onto the horizontal grid (exact for a planar bed) are::

    dh/dt + d(h u)/dx + d(h v)/dy = E                                          (4.4)
    du/dt + u du/dx + v du/dy = -g c2 z_x - k g c2 P_x - (tau/rho h) u/|u|     (4.5)
    dv/dt + u dv/dx + v dv/dy = -g c2 z_y - k g c2 P_y - (tau/rho h) v/|u|     (4.6)
    P = (I - c2 grad z grad z^T) grad h

Modelling choices (the thesis leaves them open; the cell laws, resistance, bed shear and
strength, bed gradient and Rankine relaxation, are the ones of :mod:`maplang.ops.shallow_flow`,
written once in map algebra and applied here to Fields; all but the pressure's projection are
the same for both schemes):

* frame: horizontal projection as above; curvature terms are neglected (at a slope break the
  slope-normal velocity is lost). The pressure term is the exact projection for a plane:
  ``P`` is ``c2 grad h`` along the steepest descent and ``grad h`` across it, so the
  cross-slope pressure is ``1/c2`` times the along-slope one (the ``fv`` scheme takes both
  with the along-slope factor, ``k g c2^2 grad h``; docs/runout.md, avaKot).
* resistance ``tau/rho`` (Table 2.1, ``V`` the along-slope speed
  ``sqrt(|u|^2 + (grad z . u)^2)``, ``hn = h cos`` the slope-normal thickness): Voellmy
  ``mu g c2 h + g V^2 / xi``; Coulomb ``(1 - r_u) mu g c2 h``; Bingham
  ``(1.5 tau_y + 3 eta V / hn) / rho``. It opposes the velocity (the thesis's ``+g s_f q_x``
  sign would accelerate it) and is applied semi-implicitly and sign-preserving:
  ``s_new (1 + dt beta) = max(0, s - dt T0)``, with the Voellmy ``beta`` proportional to
  ``s_new`` (a quadratic solved exactly, so the discrete steady speed is the analytic one).
* entrainment (eqs 4.2-4.3, Medina et al. 2008): ``tau_b`` is the flow's own resistance; the
  bed resists with ``tau_res = c_bed + rho g hn cos tan(phi_bed)``; where ``tau_b > tau_res``
  the eroded mass rate per bed area is ``(tau_b - tau_res) / V``. The bed lowers by
  ``rate / (rho_bed cos)``, the flow thickens by ``rate / (rho cos)``. V -> 0 guard: nothing
  below ``v_min``, never more than the erodible depth left. Entrained mass enters at rest: the
  momentum is kept, so the velocity drops by ``u E / h`` (the thesis's extra term).
* Rankine ``k``: ``k_a = (1 - sin phi_int) / (1 + sin phi_int)`` where the flow diverges
  (``div u > 0``), ``k_p = 1 / k_a`` where it converges, 1 where the velocity differences are
  within round-off (1e-9 of the speeds); each sub-step ``k`` moves ``k_relax`` of the way to
  that target in cells holding flow or next to it (so a front enters a cell already strained)
  and is 1 elsewhere; ``phi_int = 0`` gives ``k = 1``.
* rest: cells thinner than ``h_min`` carry no momentum; mass is never removed. A face
  between two cells at rest whose free-surface step static friction can hold is locked
  (``fv``), so a pile below its friction angle stays exactly still; in ``massmov2d`` a cell at
  rest whose driving force the Coulomb part of the resistance exceeds stays still because the
  sign-preserving resistance stops it within the stage.
* boundaries: nodata outside the domain and the raster edge are closed walls; the boundary
  faces of ``outlet`` cells are open for outflow, and the volume leaving is logged.
* positivity: outgoing mass fluxes of a cell that would go below zero are scaled down
  (conservative: both neighbours see the same flux); round-off negatives are set to zero and
  their volume is logged as ``correction`` so the mass balance stays exact.

The ``massmov2d`` sub-step (Beguería et al. 2009, reimplemented from its description): explicit
finite differences on the 4-neighbour stencil in velocity form, central pressure and slope
terms, upwind advection, central face mass fluxes; a predictor of ``alpha`` of the step and a
corrector over the whole step (both from the state entering the step, the corrector's
tendencies from the predicted state); then a Lax-type smoothing that exchanges ``h, h u, h v``
between flowing cells and their 8 neighbours (weight ``f`` * 3/20 direct, 2/20 diagonal;
pairwise, so it conserves mass). MassMov2D's global rescale of ``h`` is replaced by the
positivity limiter, the outlet volume is kept in the balance, entrainment is added. Two
accuracy choices (docs/runout.md has the runs): the smoothing is the scheme's only dissipation
and sets its error (without it the scheme does not converge; the default ``f = 0.2`` gives a
Ritter order of 0.5-0.6 and the Mangeney front within 10 %), and a cell still at the start of
a stage takes the momentum its inflow carries instead of starting at rest.

Active region: a sub-step changes cells at most 3 cells beyond the wet cells (1 by the
corrector's fluxes, 1 by the smoothing, 1 by the k update next to the flow) and reads one more,
so it runs on per-row column spans of the wet cells grown by :data:`MARGIN` = 4 cells in every
direction, plus the dry cells of their box with ``k != 1``
(:func:`maplang.runout.region.wet_spans`; the compiled sub-step's ``region=(r0, r1, jlo,
jhi)``, in place); the result equals a sweep of the whole grid bit for bit (tested). The
sub-step also returns the CFL speed of the state it leaves (every wet cell lies in its region),
so the next sub-step needs no call of its own for it. The ``fv`` sub-step moves mass one face
per sub-step and sweeps the wet cells' spans grown by :data:`FV_MARGIN` = 1 cell, without the
dry ``k != 1`` cells (it leaves ``k`` where the flow left it).

Outputs in ``--out``: ``h_max.tif`` (max thickness, m), ``v_max.tif`` (max along-slope speed,
m/s), ``h_final.tif``, ``deposit.tif`` (final thickness where at rest), ``erosion.tif`` (bed
lowering, m), ``dem_final.tif`` (eroded bed + final thickness), ``dod.tif`` (dem_final - dem),
``mass_balance.csv`` (every master step: initial + entrained - outflow + correction =
current, with the relative error); with ``stack_every > 0`` stacks ``h_NNNN.tif`` and
``v_NNNN.tif``; with ``points`` the time series ``points_h.csv`` (flow thickness h, m) and
``points_v.csv`` (along-slope speed, m/s) in the framework's CSV convention (docs/frameworks.md,
"Time series"): header ``timestep,<point name>,...``, row ``k`` the value in the point's cell at
the end of master step ``k``, i.e. at ``t = min(k * dt_report, t_end)`` s (the release state at
t = 0 is ``release``); ``nan`` off the flow domain.
"""

from __future__ import annotations

import math
from types import SimpleNamespace

from maplang import (
    DynamicModel,
    Parameter,
    TimeoutputTimeseries,
    abs,
    fused,
    ifthenelse,
    mapmaximum,
    maptotal,
    max,
    min,
    scalar,
    shift0,
    sqrt,
)
from maplang import report as write_map
from maplang.atomic import atomic_write_csv
from maplang.compile.finite import check_box
from maplang.ops import shallow_flow as laws
from maplang.runout import (
    RunoutParameters,
    RunoutSolver,
    read_release,
    solver_params,
)
from maplang.runout import simulate as _simulate
from maplang.runout.batch_solver import STATE
from maplang.runout.batch_solver import simulate_batch as _simulate_batch
from maplang.runout.inputs import edge_outlet

__all__ = [
    "ADVANCE",
    "BATCH_SCHEMES",
    "MARGIN",
    "Runout",
    "massmov2d_batch_substep",
    "massmov2d_substep",
    "simulate",
    "simulate_batch",
]

G = 9.81
MARGIN = 4  # cells a massmov2d sub-step can reach beyond the wet cells (module doc)
EAST, WEST, SOUTH, NORTH = (0, 1), (0, -1), (1, 0), (-1, 0)  # shift0 offsets of the neighbours


def nb(a, d):
    """The neighbour of every cell in direction d (0 off the map)."""
    return shift0(a, *d)


def side(a, d, inside):
    """Neighbour value where the neighbour is in the flow domain, else the cell's own (walls
    mirror the cell: one-sided differences, no flux)."""
    return ifthenelse(inside[d], nb(a, d), a)


# ------------------------------------------------------------------------------------------
# the sub-step in map algebra
# ------------------------------------------------------------------------------------------
class Ctx:
    """What every operator below needs: the domain, its neighbour-in-domain flags, the outlet,
    the cell size and the parameters (runtime numbers ``P.*``; ``P.rheology`` a name)."""

    def __init__(self, dom, outl, dx, P):
        self.dom, self.outl, self.dx, self.P = dom, outl, dx, P
        self.inside = {d: dom & nb(dom, d) for d in (EAST, WEST, SOUTH, NORTH)}


def bed_slope(z, c):
    """z_x, z_y by central differences (one-sided at walls), c2 = cos^2 = 1/(1 + |grad z|^2)."""

    def grad(d_plus, d_minus):
        zp, zm = nb(z, d_plus), nb(z, d_minus)
        g = laws.bed_gradient(z, zp, zm, c.inside[d_plus], c.inside[d_minus], c.dx)
        return ifthenelse(c.dom, g, 0.0)

    zx, zy = grad(EAST, WEST), grad(SOUTH, NORTH)
    return zx, zy, 1.0 / (1.0 + zx * zx + zy * zy)


def velocity(h, m, hmin):
    """m / h in cells at least h_min thick, else 0 (thin cells carry no momentum)."""
    return ifthenelse(h >= hmin, m / h, 0.0)


def tendencies(h, u, v, z, slope, k, c):
    """du/dt, dv/dt of eqs 4.5-4.6 without resistance (gravity, pressure, upwind advection),
    and the central mass fluxes of eq 4.4 through the east and south faces (fe, fs) and the
    domain's west and north boundary faces (fwb, fnb)."""
    zx, zy, c2 = slope
    dom, inside, outl, dx = c.dom, c.inside, c.outl, c.dx
    surface = z + h

    def thick(d):  # a dry neighbour above the flow surface acts as a wall for the pressure
        hd = side(h, d, inside)
        return ifthenelse(inside[d] & (hd <= 0.0) & (side(z, d, inside) > surface), h, hd)

    dhx = (thick(EAST) - thick(WEST)) / (2.0 * dx)
    dhy = (thick(SOUTH) - thick(NORTH)) / (2.0 * dx)
    # pressure k g c2 (I - c2 grad z grad z^T) grad h: c2^2 along the slope, c2 across it
    kk = k * G * c2
    along = c2 * (zx * dhx + zy * dhy)
    dhx, dhy = dhx - along * zx, dhy - along * zy
    ue, uw, us, un = (side(u, d, inside) for d in (EAST, WEST, SOUTH, NORTH))
    ve, vw, vs, vn = (side(v, d, inside) for d in (EAST, WEST, SOUTH, NORTH))
    east, south = u > 0.0, v > 0.0  # upwind: west/north neighbour when flowing east/south
    ux = ifthenelse(east, (u - uw) / dx, (ue - u) / dx)
    vx = ifthenelse(east, (v - vw) / dx, (ve - v) / dx)
    uy = ifthenelse(south, (u - un) / dx, (us - u) / dx)
    vy = ifthenelse(south, (v - vn) / dx, (vs - v) / dx)
    act = dom & (h >= c.P.h_min)
    du = ifthenelse(act, -G * c2 * zx - kk * dhx - (u * ux + v * uy), 0.0)  # (4.5)
    dv = ifthenelse(act, -G * c2 * zy - kk * dhy - (u * vx + v * vy), 0.0)  # (4.6)
    qx, qy = h * u, h * v
    out_e = ifthenelse(outl & (u > 0.0), qx, 0.0)  # open boundary faces: outflow only
    out_s = ifthenelse(outl & (v > 0.0), qy, 0.0)
    fe = ifthenelse(
        dom, ifthenelse(inside[EAST], face_flux(qx, nb(qx, EAST), act, nb(act, EAST)), out_e), 0.0
    )
    fs = ifthenelse(
        dom,
        ifthenelse(inside[SOUTH], face_flux(qy, nb(qy, SOUTH), act, nb(act, SOUTH)), out_s),
        0.0,
    )
    fwb = ifthenelse(dom & ~inside[WEST] & outl & (u < 0.0), qx, 0.0)
    fnb = ifthenelse(dom & ~inside[NORTH] & outl & (v < 0.0), qy, 0.0)
    return du, dv, [fe, fs, fwb, fnb]


def face_flux(q_l, q_r, moving_l, moving_r):
    """Mass flux through a face: central ``(q_l + q_r) / 2`` between two moving cells (MassMov2D);
    at a front (one side still, thinner than h_min) the donor flux of the moving side, so the
    front carries its full discharge instead of half of it."""
    return ifthenelse(moving_l & moving_r, 0.5 * (q_l + q_r), max(q_l, 0.0) + min(q_r, 0.0))


def west_north(flux, c):
    """Fluxes through each cell's west and north faces (the neighbour's east/south face)."""
    fe, fs, fwb, fnb = flux
    return (
        ifthenelse(c.inside[WEST], nb(fe, WEST), fwb),
        ifthenelse(c.inside[NORTH], nb(fs, NORTH), fnb),
    )


def limit(h, flux, r, c):
    """Positivity limiter: a cell whose outgoing mass over the stage (r = dt/dx) exceeds h has
    its outgoing fluxes scaled by h / outgoing; each face by its upwind cell (conservative).
    Returns the limited fluxes and the number of cells limited."""
    fe, fs, fwb, fnb = flux
    fw, fn = west_north(flux, c)
    out = (max(fe, 0.0) + max(-fw, 0.0) + max(fs, 0.0) + max(-fn, 0.0)) * r
    lim = c.dom & (out > h)
    lam = ifthenelse(lim, ifthenelse(out > 0.0, h / out, 0.0), 1.0)
    up_e = ifthenelse(c.inside[EAST], nb(lam, EAST), 1.0)
    up_s = ifthenelse(c.inside[SOUTH], nb(lam, SOUTH), 1.0)
    fe = ifthenelse(fe > 0.0, fe * lam, ifthenelse(fe < 0.0, fe * up_e, fe))
    fs = ifthenelse(fs > 0.0, fs * lam, ifthenelse(fs < 0.0, fs * up_s, fs))
    return [fe, fs, fwb * lam, fnb * lam], maptotal(scalar(lim))


def inflow_momentum(flux, u, v, r, c):
    """Momentum (per unit density and area, m^2/s) the mass fluxes carry into each cell over
    the stage (r = dt/dx), each face with its donor cell's velocity."""
    fe, fs, fwb, fnb = flux
    mxe = fe * ifthenelse(fe > 0.0, u, nb(u, EAST))
    mye = fe * ifthenelse(fe > 0.0, v, nb(v, EAST))
    mxs = fs * ifthenelse(fs > 0.0, u, nb(u, SOUTH))
    mys = fs * ifthenelse(fs > 0.0, v, nb(v, SOUTH))
    mxw = ifthenelse(c.inside[WEST], nb(mxe, WEST), fwb * u)
    myw = ifthenelse(c.inside[WEST], nb(mye, WEST), fwb * v)
    mxn = ifthenelse(c.inside[NORTH], nb(mxs, NORTH), fnb * u)
    myn = ifthenelse(c.inside[NORTH], nb(mys, NORTH), fnb * v)
    return -r * (mxe - mxw + mxs - mxn), -r * (mye - myw + mys - myn)


def resistance_factor(h, u, v, slope, dt, P):
    """Factor in [0, 1] scaling the velocity for the semi-implicit basal resistance (Table
    2.1): s_new (1 + dt beta) = max(0, s - dt T0)."""
    zx, zy, c2 = slope
    sp = sqrt(u * u + v * v)
    proj = zx * u + zy * v
    return speed_factor(h, sp, sp * sp + proj * proj, c2, dt, P)


def speed_factor(h, sp, vs2, c2, dt, P):
    """s_new / sp of the semi-implicit resistance (Table 2.1) from the horizontal speed ``sp``
    and the along-slope speed squared ``vs2``; 0 where sp = 0."""
    if P.rheology == "voellmy":  # beta = g V^2 / (xi h s_new): a quadratic in s_new
        snew = laws.voellmy_speed(sp, vs2, c2, h, dt, P.mu, P.xi, G)
    elif P.rheology == "coulomb":
        snew = laws.coulomb_speed(sp, c2, dt, P.mu, P.r_u, G)
    else:
        snew = laws.bingham_speed(sp, vs2, c2, h, dt, P.tau_y, P.eta, P.rho)
    return ifthenelse(sp > 0.0, snew / sp, 0.0)


def stage(h0, u0, v0, du, dv, flux, dt, slope, c):
    """h1 = h0 - dt div(F) (4.4), u1 = u0 + dt du (4.5-4.6) with the resistance; returns
    (h1, u1, v1, correction_m3)."""
    fw, fn = west_north(flux, c)
    h1 = h0 - dt / c.dx * (flux[0] - fw + flux[1] - fn)
    neg = c.dom & (h1 < 0.0)
    corr = maptotal(ifthenelse(neg, -h1, 0.0)) * c.dx * c.dx
    h1 = ifthenelse(c.dom, ifthenelse(neg, 0.0, h1), h0)
    # a cell still at the start (thinner than h_min) takes the momentum its inflow carries
    mx_in, my_in = inflow_momentum(flux, u0, v0, dt / c.dx, c)
    still = h0 < c.P.h_min
    uu = ifthenelse(still, mx_in / h1, u0 + dt * du)
    vv = ifthenelse(still, my_in / h1, v0 + dt * dv)
    fac = resistance_factor(h1, uu, vv, slope, dt, c.P)
    moving = c.dom & (h1 >= c.P.h_min)
    return h1, ifthenelse(moving, uu * fac, 0.0), ifthenelse(moving, vv * fac, 0.0), corr


def smooth(h, u, v, c):
    """Lax-type smoothing: each flowing cell and its 8 neighbours exchange w (x_j - x_i) of
    h, h u, h v (w = 3 f/20 direct, 2 f/20 diagonal); returns h, u, v."""
    qx, qy = h * u, h * v
    flowing = (u != 0.0) | (v != 0.0)
    hs, qxs, qys = h, qx, qy
    for d in ((0, 1), (0, -1), (1, 0), (-1, 0), (1, 1), (1, -1), (-1, 1), (-1, -1)):
        w = (3.0 if 0 in d else 2.0) * c.P.smoothing / 20.0
        pair = c.dom & nb(c.dom, d) & (flowing | nb(flowing, d))
        hs = hs + ifthenelse(pair, w * (nb(h, d) - h), 0.0)
        qxs = qxs + ifthenelse(pair, w * (nb(qx, d) - qx), 0.0)
        qys = qys + ifthenelse(pair, w * (nb(qy, d) - qy), 0.0)
    hs = max(hs, 0.0)
    return hs, velocity(hs, qxs, c.P.h_min), velocity(hs, qys, c.P.h_min)


def rankine_k(h, u, v, k, c):
    """k towards k_a where div u > 0, k_p where it converges, 1 where still (module doc)."""
    P = c.P
    ue, uw = side(u, EAST, c.inside), side(u, WEST, c.inside)
    vs, vn = side(v, SOUTH, c.inside), side(v, NORTH, c.inside)
    relaxed = laws.rankine_relax(ue, uw, vs, vn, k, P.k_a, P.k_p, P.k_relax)
    wet = h > 0.0
    near = c.dom & (wet | nb(wet, EAST) | nb(wet, WEST) | nb(wet, SOUTH) | nb(wet, NORTH))
    return ifthenelse(near, relaxed, 1.0)


def entrain(h, mx, my, z, e, slope, dt, c):
    """Eqs 4.2-4.3 over dt: returns (h, z, e, dz, V) with dz the bed lowering (m) and V the
    along-slope speed after the entrained mass joined at rest (momentum kept)."""
    P = c.P
    zx, zy, c2 = slope
    moving = c.dom & (h >= P.h_min)
    u, v = velocity(h, mx, P.h_min), velocity(h, my, P.h_min)
    proj = zx * u + zy * v
    vs = sqrt(u * u + v * v + proj * proj)
    cs = sqrt(c2)
    if P.rheology == "voellmy":
        tau_b = laws.voellmy_shear(h, vs, c2, P.mu, P.xi, P.rho, G)
    elif P.rheology == "coulomb":
        tau_b = laws.coulomb_shear(h, c2, P.mu, P.r_u, P.rho, G)
    else:  # (MV where h = 0: only moving cells are used)
        tau_b = ifthenelse(moving, laws.bingham_shear(h, vs, cs, P.tau_y, P.eta), 0.0)
    tau_res = laws.bed_strength(h, c2, P.c_bed, P.mu_bed, P.rho, G)
    yields = moving & (e > 0.0) & (vs > P.v_min) & (tau_b > tau_res)  # V -> 0 guard
    rate = ifthenelse(yields, (tau_b - tau_res) / (vs * cs), 0.0)  # kg/(m2 s) horizontal (4.2)
    dz = ifthenelse(yields, min(dt * rate / P.rho_bed, e), 0.0)
    h_new = h + dz * (P.rho_bed / P.rho)  # (4.3)
    vs = ifthenelse(yields, vs * (h / h_new), ifthenelse(moving, vs, 0.0))
    return h_new, z - dz, e - dz, dz, vs


#: the runtime numbers of a sub-step, in the order the fused functions take them
NUMBERS = (
    "alpha",
    "h_min",
    "mu",
    "xi",
    "r_u",
    "tau_y",
    "eta",
    "rho",
    "rho_bed",
    "mu_bed",
    "c_bed",
    "v_min",
    "k_a",
    "k_p",
    "k_relax",
    "smoothing",
)


def wave_speed(h, mx, my, k, dom, h_min):
    """max over the flow of |u| + |v| + 2 sqrt(k g h): the CFL step is cfl dx / it."""
    wave = 2.0 * sqrt(k * G * h) + ifthenelse(h >= h_min, (abs(mx) + abs(my)) / h, 0.0)
    return mapmaximum(ifthenelse(dom & (h > 0.0), wave, 0.0))


#: the CFL speed of a state as a call of its own (the first sub-step; the batch): a sub-step
#: returns the one of the state it leaves
courant_speed = fused(wave_speed, finite=True, check=False)


def sub_step(body, name: str, **choices):
    """A sub-step with the explicit arguments ``@fused`` traces (the state, the masks, ``dt``
    and ``dx`` (s, m), then :data:`NUMBERS`): ``body(h, mx, my, z, e, k, erosion, hmax, vmax,
    dom, outl, dt, dx, P)`` with ``P`` the numbers by name plus the trace-time ``choices``
    (``rheology``, ...)."""

    def advance(
        h,
        mx,
        my,
        z,
        e,
        k,
        erosion,
        hmax,
        vmax,
        dom,
        outl,
        dt,
        dx,
        alpha,
        h_min,
        mu,
        xi,
        r_u,
        tau_y,
        eta,
        rho,
        rho_bed,
        mu_bed,
        c_bed,
        v_min,
        k_a,
        k_p,
        k_relax,
        smoothing,
    ):
        given = locals()
        P = SimpleNamespace(**{n: given[n] for n in NUMBERS}, **choices)
        return body(h, mx, my, z, e, k, erosion, hmax, vmax, dom, outl, dt, dx, P)

    advance.__name__ = advance.__qualname__ = name
    return advance


def make_advance(rheology: str):
    """The sub-step of one rheology (the law is a trace-time choice, every number a runtime
    argument: a new xi or delta reuses the compiled kernels)."""
    return sub_step(massmov2d_step, f"massmov2d_{rheology}", rheology=rheology)


def massmov2d_step(h, mx, my, z, e, k, erosion, hmax, vmax, dom, outl, dt, dx, P):
    """One massmov2d sub-step of ``dt`` s (module doc): the new state, the next CFL speed,
    and the outflow, correction and entrained volumes (m^3) and limited cells."""
    h_min, alpha = P.h_min, P.alpha
    c = Ctx(dom, outl, dx, P)
    slope = bed_slope(z, c)
    u0, v0 = velocity(h, mx, h_min), velocity(h, my, h_min)
    # predictor over alpha dt, corrector over dt from the predicted tendencies (4.4-4.6)
    du, dv, flux = tendencies(h, u0, v0, z, slope, k, c)
    flux, _ = limit(h, flux, alpha * dt / dx, c)
    hp, up, vp, _ = stage(h, u0, v0, du, dv, flux, alpha * dt, slope, c)
    du, dv, flux = tendencies(hp, up, vp, z, slope, k, c)
    flux, n_limited = limit(h, flux, dt / dx, c)
    fe, fs, fwb, fnb = flux
    outflow = (
        (
            maptotal(ifthenelse(~c.inside[EAST], fe, 0.0))
            - maptotal(fwb)
            + maptotal(ifthenelse(~c.inside[SOUTH], fs, 0.0))
            - maptotal(fnb)
        )
        * dt
        * dx
    )
    h1, u1, v1, corr = stage(h, u0, v0, du, dv, flux, dt, slope, c)
    h, u, v = smooth(h1, u1, v1, c)
    k = rankine_k(h, u, v, k, c)
    mx, my = u * h, v * h
    h, z, e, dz, vs = entrain(h, mx, my, z, e, slope, dt, c)
    return (
        h,
        mx,
        my,
        z,
        e,
        k,
        erosion + dz,
        max(hmax, ifthenelse(dom, h, 0.0)),
        max(vmax, vs),
        wave_speed(h, mx, my, k, dom, h_min),  # the next sub-step's CFL speed
        outflow,
        corr,
        maptotal(dz) * dx * dx,
        n_limited,
    )


#: the compiled sub-step of each rheology: @fused traces the map algebra above once per
#: rheology into a few Numba kernels (its numbers stay runtime arguments). Finite mode
#: (docs/fused.md): the state holds no MV (the domain mask decides where values matter;
#: maplang.runout.prepare_inputs gives z = 0 and h = e = 0 off the domain, and every later
#: state is the sub-step's own output), so the kernels test nothing for MV; the per-call
#: input check would cost 5-9 % of a sub-step, so it runs once per solver instead
#: (:func:`keep_finite_promise` at the first sub-step)
ADVANCE = {
    name: fused(make_advance(name), finite=True, check=False)
    for name in ("voellmy", "coulomb", "bingham")
}


def substep_numbers(p) -> dict:
    """The runtime numbers of a sub-step (:data:`NUMBERS`) from a sample's FlowParams ``p``
    (angles to tangents, Rankine coefficients from ``phi_int``)."""
    return dict(
        alpha=p.alpha,
        h_min=p.h_min,
        mu=math.tan(math.radians(p.delta)),
        xi=p.xi,
        r_u=p.r_u,
        tau_y=p.tau_y,
        eta=p.eta,
        rho=p.rho,
        rho_bed=p.rho_bed,
        mu_bed=math.tan(math.radians(p.phi_bed)),
        c_bed=p.c_bed,
        v_min=p.v_min,
        k_a=p.k_active,
        k_p=p.k_passive,
        k_relax=p.k_relax,
        smoothing=p.smoothing,
    )


def keep_finite_promise(name: str, fields) -> None:
    """The finite mode's promise (:data:`ADVANCE`): no MV or infinity in the arrays a
    sub-step reads. Checked once per solver over the whole grid (every later state is the
    sub-step's own output); raises :class:`maplang.compile.finite.MissingValueError` naming
    the first offending argument and cell."""
    for arg, f in fields.items():
        a = f._data
        check_box(name, arg, a, (0, a.shape[-2], 0, a.shape[-1]))


def run_substep(s, dt_limit: float, kernel, speed, margin: int, dry_k: bool = True):
    """One CFL sub-step of solver ``s`` (in place) with the compiled sub-step ``kernel`` and
    CFL speed ``speed``, on the active region (per-row spans of the wet cells grown by
    ``margin``; ``dry_k``: and the cells whose k still differs from 1). Returns ``(dt,
    outflow_m3, correction_m3, entrained_bed_m3)``."""
    p = s.p
    dom, outlet = s.masks()
    if not hasattr(s, "numbers"):
        s.numbers = substep_numbers(p)
        keep_finite_promise(kernel.__name__, {**{n: getattr(s, n) for n in STATE}, "dom": dom})
    region = s.active_region(margin, dry_k=dry_k)
    if region is None:
        return 0.0, 0.0, 0.0, 0.0
    s.active_cells = int((region[3] - region[2]).sum())
    state = tuple(getattr(s, n) for n in STATE)
    # the CFL speed the last sub-step returned, if the state is the one it left (every wet
    # cell lay in its region, so its maximum is the whole state's); else computed here
    last = getattr(s, "_next_speed", None)
    if last is not None and last[0] == s.n_sub:
        amax = last[1]
    else:
        amax = speed(s.h, s.mx, s.my, s.k, dom, p.h_min, region=region)
    if not amax > 0.0:
        return 0.0, 0.0, 0.0, 0.0
    dt = min(p.cfl * s.dx / amax, dt_limit)
    # in place on the spans: cells outside them are dry and stay as they are
    *_, amax_next, outflow, corr, ent, n_limited = kernel(
        *state,
        dom,
        outlet,
        dt,
        s.dx,
        *(s.numbers[n] for n in NUMBERS),
        out=(*state, None, None, None, None, None),
        region=region,
    )
    s._next_speed = (s.n_sub + 1, amax_next)  # n_sub + 1 once the step is booked
    s.n_limited = getattr(s, "n_limited", 0) + int(n_limited)
    return dt, outflow, corr, ent


def run_batch_substep(b, dt_limit, active, kernel, speed, margin: int, dry_k: bool = True):
    """:func:`run_substep` of every ``active`` sample of the batch ``b``
    (:class:`maplang.runout.batch_solver.BatchRunoutSolver`) in one call of ``kernel``: each
    sample with its own numbers, its own CFL step ``min(cfl dx / speed, dt_limit)``
    (per-sample ``mapmaximum``) and its own region (``BatchRunoutSolver.active_region``:
    the cells its one-sample run sweeps, so it gets that run's results bit for bit).
    Returns ``(dt, outflow_m3, correction_m3, entrained_bed_m3)`` as (S,) arrays (``dt =
    0``: the sample did not move)."""
    numbers = b.per_sample(substep_numbers, NUMBERS)
    dom, outlet = b.masks()
    if not getattr(b, "finite_checked", False):
        keep_finite_promise(
            kernel.__name__, {**dict(zip(STATE, b.state(), strict=True)), "dom": dom}
        )
        b.finite_checked = True
    region, act = b.active_region(active, margin, dry_k=dry_k)
    if region is None:
        return (0.0 * b.values("cfl"),) * 4  # (S,) zeros: nothing flows
    state = b.state()
    amax = speed(b.h, b.mx, b.my, b.k, dom, numbers["h_min"], region=region, active=act)
    dt, go = b.cfl_steps(amax, dt_limit, act)
    if not go.any():
        return (dt,) * 4
    *_, outflow, corr, ent, n_limited = kernel(
        *state,
        dom,
        outlet,
        dt,
        b.dx,
        *(numbers[n] for n in NUMBERS),
        out=(*state, None, None, None, None, None),
        region=region,
        active=go,
    )
    b.count_substep(go, region, n_limited)
    return dt, outflow, corr, ent


def massmov2d_substep(s, dt_limit: float):
    """One CFL sub-step of the MassMov2D scheme on solver ``s`` (:func:`run_substep`, the
    wet cells grown by MARGIN)."""
    return run_substep(s, dt_limit, ADVANCE[s.p.rheology], courant_speed, MARGIN)


def massmov2d_batch_substep(b, dt_limit, active):
    """:func:`massmov2d_substep` of every ``active`` sample of the batch ``b`` in one call
    (:func:`run_batch_substep`)."""
    return run_batch_substep(b, dt_limit, active, ADVANCE[b.rheology], courant_speed, MARGIN)


# ------------------------------------------------------------------------------------------
# the fv sub-step in map algebra (HLL finite volumes; maplang.ops.shallow_flow documents it)
# ------------------------------------------------------------------------------------------
FV_MARGIN = 1  # fv moves mass one face per sub-step: it sweeps the wet cells grown by 1
HEPS = 1e-12  # thickness below which an HLL side counts as dry (m)


def fv_wave(h, mx, my, k, dom, h_min):
    """Per wet cell 2 sqrt(k g h) + |u| + |v| (u, v only where h >= h_min), else 0: the CFL
    step is cfl dx / its maximum."""
    sq = sqrt(k * G * h)
    inv = 1.0 / h
    uv = ifthenelse(h >= h_min, abs(mx * inv) + abs(my * inv), 0.0)
    return ifthenelse(dom & (h > 0.0), 2.0 * sq + uv, 0.0)


#: the fv CFL speed of a state as a call of its own (the first sub-step; the batch)
fv_courant_speed = fused(
    lambda h, mx, my, k, dom, h_min: mapmaximum(fv_wave(h, mx, my, k, dom, h_min)),
    finite=True,
    check=False,
)


def static_slope(h, c2f, P):
    """The free-surface slope static friction holds at a face (``mu_static``): (1 - r_u)
    tan(delta), Bingham 1.5 tau_y / (rho g c2 h)."""
    if P.rheology == "bingham":
        return ifthenelse(h <= 0.0, 1e300, 1.5 * P.tau_y / (P.rho * G * c2f * h))
    return (1.0 - P.r_u) * P.mu


def face_lock(left, right, dx, P):
    """A face between two cells at rest (no momentum, not both dry) is locked when both are
    thinner than h_min or static friction holds its free-surface step ``|c2 dh + dz| / dx``:
    a pile below its friction angle stays exactly still (HLL would make it creep)."""
    hl, mxl, myl, zl, c2l = left
    hr, mxr, myr, zr, c2r = right
    still = (mxl == 0.0) & (myl == 0.0) & (mxr == 0.0) & (myr == 0.0) & ((hl > 0.0) | (hr > 0.0))
    c2f = 0.5 * (c2l + c2r)
    step = abs(c2f * (hr - hl) + zr - zl) / dx
    thin = (hl < P.h_min) & (hr < P.h_min)
    return still & (thin | (step <= static_slope(max(hl, hr), c2f, P)))


def fv_face(d, cell, c, kvar):
    """HLL fluxes through each cell's face towards d (EAST or SOUTH): (mass, normal momentum,
    tangential momentum, the pressure parts the two cells take off, no-transport flag). At the
    domain's edge the face is a wall (the cell against its mirror: no mass, pressure only) or,
    at an outlet with outflow, transmissive (the cell against itself)."""
    h, u, v, a, k, mx, my, z, c2 = cell
    un, ut = (u, v) if d == EAST else (v, u)
    inner = c.inside[d]
    out = c.outl & (un > 0.0)
    hn, unn, utn, an = nb(h, d), nb(un, d), nb(ut, d), nb(a, d)
    f0, f1, f2, wl, wr = laws.hll_flux(
        h,
        un,
        ut,
        a,
        ifthenelse(inner, hn, h),
        ifthenelse(inner, unn, ifthenelse(out, un, -un)),
        ifthenelse(inner, utn, ut),
        ifthenelse(inner, an, a),
        HEPS,
    )
    neighbour = (hn, nb(mx, d), nb(my, d), nb(z, d), nb(c2, d))
    lock = inner & face_lock((h, mx, my, z, c2), neighbour, c.dx, c.P)
    mass = ifthenelse(lock | (~inner & ~out), 0.0, f0)
    normal = ifthenelse(lock, 0.25 * (a * a * h + an * an * hn), f1)
    tangential = ifthenelse(lock, 0.0, f2)
    parts = (0.0, 0.0)
    if kvar:
        half = ifthenelse(lock, 0.5, wl), ifthenelse(lock, 0.5, wr)
        dl, dr = laws.pressure_parts(*half, h, a, k, hn, an, nb(k, d))
        parts = (ifthenelse(inner, dl, 0.0), ifthenelse(inner, dr, 0.0))
    return [mass, normal, tangential, *parts, ifthenelse(inner, lock, ~out)]


def fv_boundary_face(d, cell, c):
    """Each cell's own face against d (WEST or NORTH), where that neighbour is outside the
    domain: a wall, or transmissive at an outlet with outflow (mass, normal, tangential,
    flag)."""
    h, u, v, a = cell[:4]
    un, ut = (u, v) if d == WEST else (v, u)
    out = c.outl & (un < 0.0)
    f0, f1, f2, _, _ = laws.hll_flux(h, ifthenelse(out, un, -un), ut, a, h, un, ut, a, HEPS)
    return [ifthenelse(out, f0, 0.0), f1, f2, 0.0, 0.0, ~out]


def back_faces(face, boundary, d, c):
    """The faces on each cell's west (d = WEST) or north side: the neighbour's east / south
    face inside the domain, the cell's own boundary face at its edge."""
    return [
        f if isinstance(f, float) else ifthenelse(c.inside[d], nb(f, d), b)  # (no k parts)
        for f, b in zip(face, boundary, strict=True)
    ]


def fv_limit(h, fe, fw, fs, fn, r, c):
    """Positivity limiter of the mass fluxes (as :func:`limit`): a cell whose outgoing mass
    over the step (r = dt/dx) exceeds h scales its outgoing fluxes by h / outgoing, each face
    by its upwind cell. Returns the east, west, south, north mass fluxes and the number of
    cells limited."""
    out = (max(fe, 0.0) + max(-fw, 0.0) + max(fs, 0.0) + max(-fn, 0.0)) * r
    lim = c.dom & (out > h)
    lam = ifthenelse(lim, ifthenelse(out > 0.0, h / out, 0.0), 1.0)

    def forward(f, d):  # an east / south face, the cell upwind or its neighbour
        return ifthenelse(f > 0.0, f * lam, ifthenelse((f < 0.0) & c.inside[d], f * nb(lam, d), f))

    def own(f):  # a west / north boundary face: only outflow is scaled
        return ifthenelse(f < 0.0, f * lam, f)

    fe, fs = forward(fe, EAST), forward(fs, SOUTH)
    return fe, fs, own(fw), own(fn), maptotal(scalar(lim))


def fv_resist(h, mx, my, z, e, erosion, hmax, vmax, slope, dt, c):
    """Entrainment (eqs 4.2-4.3, from the stresses of the transported state) then the
    semi-implicit basal resistance, and the running maxima; cells thinner than h_min lose
    their momentum. Returns (h, mx, my, z, e, erosion, hmax, vmax, dz)."""
    P = c.P
    zx, zy, c2 = slope
    cs = sqrt(c2)
    flowing = c.dom & (h >= P.h_min)
    inv = 1.0 / h
    uu, vv = mx * inv, my * inv
    proj = zx * uu + zy * vv
    sp2 = uu * uu + vv * vv
    vs2 = sp2 + proj * proj
    vs = sqrt(vs2)
    if P.rheology == "voellmy":
        tau_b = laws.voellmy_shear(h, vs, c2, P.mu, P.xi, P.rho, G)
    elif P.rheology == "coulomb":
        tau_b = laws.coulomb_shear(h, c2, P.mu, P.r_u, P.rho, G)
    else:
        tau_b = laws.bingham_shear(h, vs, cs, P.tau_y, P.eta)
    tau_res = laws.bed_strength(h, c2, P.c_bed, P.mu_bed, P.rho, G)
    ok = flowing & (e > 0.0) & (vs > P.v_min) & (tau_b > tau_res)  # V -> 0 guard
    rate = (tau_b - tau_res) / (vs * cs)  # kg/(m2 s) per horizontal area (4.2)
    dz = ifthenelse(ok, min(dt * rate * (1.0 / P.rho_bed), e), 0.0)
    h_new = h + dz * (P.rho_bed / P.rho)  # (4.3)
    f = h / h_new  # entrained mass enters at rest: the velocity scales by h / h_new
    hh = ifthenelse(ok, h_new, h)
    uu, vv = ifthenelse(ok, uu * f, uu), ifthenelse(ok, vv * f, vv)
    sp2 = ifthenelse(ok, sp2 * (f * f), sp2)
    vs2 = ifthenelse(ok, vs2 * (f * f), vs2)
    vs = ifthenelse(ok, vs * f, vs)
    fac = speed_factor(hh, sqrt(sp2), vs2, c2, dt, P)
    return (
        hh,
        ifthenelse(flowing, uu * fac * hh, ifthenelse(c.dom, 0.0, mx)),
        ifthenelse(flowing, vv * fac * hh, ifthenelse(c.dom, 0.0, my)),
        ifthenelse(ok, z - dz, z),
        ifthenelse(ok, e - dz, e),
        ifthenelse(ok, erosion + dz, erosion),
        ifthenelse(c.dom, max(hmax, hh), hmax),
        ifthenelse(flowing, max(vmax, vs * fac), vmax),
        dz,
    )


def make_fv_advance(rheology: str, kvar: bool):
    """The fv sub-step of one rheology; ``kvar``: the Rankine k varies (phi_int > 0)."""
    name = f"fv_{rheology}{'_k' if kvar else ''}"
    return sub_step(fv_step, name, rheology=rheology, kvar=kvar)


def fv_step(h, mx, my, z, e, k, erosion, hmax, vmax, dom, outl, dt, dx, P):
    """One fv sub-step of ``dt`` s (:mod:`maplang.ops.shallow_flow` documents the scheme):
    the new state, the next CFL speed, and the outflow, correction and entrained volumes
    (m^3) and limited cells."""
    kvar = P.kvar
    c = Ctx(dom, outl, dx, P)
    slope = bed_slope(z, c)
    zx, zy, c2 = slope
    wet = dom & (h > 0.0)
    moving = wet & (h >= P.h_min)
    inv = 1.0 / h
    u, v = ifthenelse(moving, mx * inv, 0.0), ifthenelse(moving, my * inv, 0.0)
    a = ifthenelse(wet, c2 * sqrt(k * G * h), 0.0)
    cell = (h, u, v, a, k, mx, my, z, c2)
    fe, fs = fv_face(EAST, cell, c, kvar), fv_face(SOUTH, cell, c, kvar)
    fw = back_faces(fe, fv_boundary_face(WEST, cell, c), WEST, c)
    fn = back_faces(fs, fv_boundary_face(NORTH, cell, c), NORTH, c)
    r = dt / dx
    me, ms, mw, mn, n_limited = fv_limit(h, fe[0], fw[0], fs[0], fn[0], r, c)
    # open faces: the domain's east / south edge counts outward, its west / north inward
    outflow = (
        (
            maptotal(ifthenelse(dom & ~c.inside[EAST], me, 0.0))
            + maptotal(ifthenelse(dom & ~c.inside[SOUTH], ms, 0.0))
            - maptotal(ifthenelse(dom & ~c.inside[WEST], mw, 0.0))
            - maptotal(ifthenelse(dom & ~c.inside[NORTH], mn, 0.0))
        )
        * dt
        * dx
    )
    # (4.4)-(4.6): conservative update plus the slope's gravity; a cell at rest with every
    # face locked or walled is in static equilibrium and keeps its state
    rest = (mx == 0.0) & (my == 0.0) & fe[5] & fw[5] & fs[5] & fn[5]
    upd = dom & ~rest
    h1 = h - r * (me - mw + ms - mn)
    ax = mx - r * (fe[1] - fw[1] + fs[2] - fn[2])
    ay = my - r * (fe[2] - fw[2] + fs[1] - fn[1])
    gc = dt * G * c2 * h
    ax = ifthenelse(h >= P.h_min, ax - gc * zx, ax)
    ay = ifthenelse(h >= P.h_min, ay - gc * zy, ay)
    k1 = k
    if kvar:  # the fluxes carry the pressure that cancels the k gradient: add it back
        ax = ax + r * (fe[3] - fw[4])
        ay = ay + r * (fs[3] - fn[4])
        ue, uw = side(u, EAST, c.inside), side(u, WEST, c.inside)
        vs, vn = side(v, SOUTH, c.inside), side(v, NORTH, c.inside)
        relaxed = laws.rankine_relax(ue, uw, vs, vn, k, P.k_a, P.k_p, P.k_relax)
        k1 = ifthenelse(upd, relaxed, k)
    neg = upd & (h1 < 0.0)
    corr = maptotal(ifthenelse(neg, -h1, 0.0)) * dx * dx
    h1 = ifthenelse(upd, ifthenelse(neg, 0.0, h1), h)
    mx1, my1 = ifthenelse(upd, ax, mx), ifthenelse(upd, ay, my)
    h2, mx2, my2, z2, e2, ero2, hmax2, vmax2, dz = fv_resist(
        h1, mx1, my1, z, e, erosion, hmax, vmax, slope, dt, c
    )
    return (
        h2,
        mx2,
        my2,
        z2,
        e2,
        k1,
        ero2,
        hmax2,
        vmax2,
        mapmaximum(fv_wave(h2, mx2, my2, k1, dom, P.h_min)),  # the next sub-step's
        outflow,
        corr,
        maptotal(dz) * dx * dx,
        n_limited,
    )


#: the compiled fv sub-step per (rheology, k varies): finite mode as :data:`ADVANCE`
FV_ADVANCE = {
    (name, kvar): fused(make_fv_advance(name, kvar), finite=True, check=False)
    for name in ("voellmy", "coulomb", "bingham")
    for kvar in (False, True)
}


def fv_substep(s, dt_limit: float):
    """One CFL sub-step of the fv scheme on solver ``s`` (:func:`run_substep`, the wet
    cells' row spans grown by FV_MARGIN)."""
    kernel = FV_ADVANCE[(s.p.rheology, s.p.k_active != 1.0)]
    return run_substep(s, dt_limit, kernel, fv_courant_speed, FV_MARGIN, dry_k=False)


def fv_batch_substep(b, dt_limit, active):
    """:func:`fv_substep` of every ``active`` sample of the batch ``b`` in one call
    (:func:`run_batch_substep`). The k-varying kernel runs when any sample has ``phi_int >
    0`` (a ``phi_int = 0`` sample in it: its one-sample results up to the sign of zero
    momenta)."""
    kernel = FV_ADVANCE[(b.rheology, bool((b.values("k_active") != 1.0).any()))]
    return run_batch_substep(b, dt_limit, active, kernel, fv_courant_speed, FV_MARGIN, False)


SCHEMES = {"massmov2d": massmov2d_substep, "fv": fv_substep}
#: the schemes' batch forms (maplang.runout.batch_solver)
BATCH_SCHEMES = {"massmov2d": massmov2d_batch_substep, "fv": fv_batch_substep}


def simulate(dem, release, erodible=0.0, params=None, outlet=None, points=None, callback=None):
    """:func:`maplang.runout.simulate` with this script's ``massmov2d`` scheme (the Monte
    Carlo and test entry point; ``params['scheme']`` picks ``massmov2d`` or ``fv``)."""
    return _simulate(dem, release, erodible, params, outlet, points, callback, schemes=SCHEMES)


def simulate_batch(
    dem, release, erodible=0.0, params=None, outlet=None, points=None, callback=None
):
    """:func:`maplang.runout.batch_solver.simulate_batch` with this script's schemes:
    ``params`` is a list of one :func:`simulate` parameter dict per sample (scheme
    ``massmov2d``, one rheology for the batch); returns one RunoutResult per sample, equal to
    :func:`simulate` of that sample bit for bit."""
    return _simulate_batch(
        dem,
        release,
        erodible,
        params,
        outlet,
        points,
        callback,
        schemes=SCHEMES,
        batch_schemes=BATCH_SCHEMES,
    )


# ------------------------------------------------------------------------------------------
# the framework model
# ------------------------------------------------------------------------------------------
class Runout(RunoutParameters, DynamicModel):
    """Depth-averaged landslide runout with dynamic entrainment (thesis eqs 4.2-4.6)."""

    default_steps = 1_000_000  # the stopping rule or t_end ends the run

    stack_every = Parameter(
        0.0, unit="s", range=(0.0, None), help="write h/v stacks every this many seconds (0 = none)"
    )

    def initial(self):
        dem = self.readmap(self.dem)
        erodible = self.readparameter("erodible", dem)
        release = read_release(self.release, dem, self.release_thickness, self.readmap)
        outlet = None
        if self.outlet == "edges":
            outlet = edge_outlet(dem.shape)
        elif self.outlet:
            outlet = self.readmap(self.outlet)
        self.dem_map = dem
        self.solver = RunoutSolver(
            dem, release, erodible, outlet, schemes=SCHEMES, **solver_params(self)
        )
        points = self.readparameter("points", dem)
        self.series = None
        if points:
            self.series = (
                TimeoutputTimeseries("points_h", self, points),
                TimeoutputTimeseries("points_v", self, points),
            )
        self.next_stack = self.stack_every if self.stack_every > 0 else math.inf
        self.out_dir.mkdir(parents=True, exist_ok=True)
        self.balance_path = self.out_dir / "mass_balance.csv"
        self._write_balance(self.solver.record(), header=True)

    def dynamic(self):
        # one master step: CFL sub-steps of eqs 4.2-4.6 until t + dt_report
        rec = self.solver.master_step()
        self._write_balance(rec)
        if self.series:
            self.series[0].sample(self.solver.h)
            self.series[1].sample(self.solver.speed())
        if self.solver.t >= self.next_stack - 1e-9:
            self.report(self.solver.h, "h")
            self.report(self.solver.speed(), "v")
            self.next_stack += self.stack_every
        if self.solver.stopped or self.currentTimeStep() == self.nrTimeSteps():
            self._write_final()
            self.stop()

    def _write_balance(self, rec: dict, header=False):
        # the whole log is rewritten through the atomic writer each master step (a few hundred
        # rows): a killed run leaves the balance up to its last complete step, never half a row
        if header:
            self.balance_rows = []
        self.balance_rows.append(rec)
        atomic_write_csv(self.balance_path, self.balance_rows, header=list(rec))

    def _write_final(self):
        res = self.solver.result()
        for name in ("h_max", "v_max", "h_final", "deposit", "erosion", "dem_final", "dod"):
            write_map(
                res.map(name),
                self.out_dir / f"{name}.tif",
                tags={"model": "Runout", "t": f"{res.t:.3f}", "substeps": res.n_substeps},
            )


MODEL = Runout
