"""The cell laws of the runout model (eqs 4.2-4.6) and the runout state's slope, speed and volume.

``models/runout.py`` writes both of its schemes, ``massmov2d`` and ``fv`` (HLL finite volumes,
the one meeting the tighter analytic tolerances), in map algebra over Fields; the laws they
share are written once here, in map algebra too: the bed gradient (:func:`bed_gradient`), the
HLL face flux and its pressure parts (:func:`hll_flux`, :func:`pressure_parts`), the
resistance (:func:`voellmy_speed`, :func:`coulomb_speed`, :func:`bingham_speed`), the bed shear
and strength of the entrainment law (:func:`voellmy_shear`, :func:`coulomb_shear`,
:func:`bingham_shear`, :func:`bed_strength`) and the Rankine relaxation
(:func:`rankine_relax`). Each takes Fields or numbers (the overloads below give maplang's
``sqrt``, ``max``, ``min``, ``abs`` and ``ifthenelse`` their scalar meaning in Numba), so a
test oracle can call its compiled twin. The rest of the module is the solver's bookkeeping:
:func:`bed_slope`, :func:`flow_speed`, :func:`kinetic_energy`, :func:`flow_volume` and the
run's constants :class:`FlowParams`. What follows documents the physics and the ``fv`` scheme
these laws make up (the ``massmov2d`` scheme: the script's docstring). All work on the
horizontal raster, in index space: ``x`` runs along columns (east), ``y`` along rows (row 0
is north, so ``y`` points south); cells are square, side ``dx``.

State (all per unit *horizontal* area, float64):

* ``h``  flow thickness measured vertically (m) -- what a DEM of difference measures (a
  release given slope-normal, AvaFrame's convention, is ``h_n / cos(theta)``: the runout
  parameter ``release_normal``);
* ``mx, my`` horizontal momentum per unit density and area, ``h*u``, ``h*v`` (m^2/s);
* ``z``  bed elevation (m), lowered by erosion; ``e`` erodible depth left (m).

Frame (a modelling choice the thesis leaves open): the equations are the slope-aligned
Savage-Hutter equations projected exactly onto the horizontal grid for a planar bed. With the
local bed gradient ``(z_x, z_y)`` and ``c2 = cos^2(theta) = 1/(1 + z_x^2 + z_y^2)``::

    dh/dt + d(mx)/dx + d(my)/dy = E                                   (4.4)
    d(mx)/dt + d(mx u + P)/dx + d(mx v)/dy = -g c2 h z_x - (tau/rho) u/|u|   (4.5)
    d(my)/dt + d(my u)/dx + d(my v + P)/dy = -g c2 h z_y - (tau/rho) v/|u|   (4.6)
    P = k g c2^2 h^2 / 2       (hydrostatic earth pressure, k the earth-pressure coefficient)

``s_x = tan(alpha_x) = z_x`` as in the thesis; ``g c2 z_x`` is the horizontal projection of the
along-slope gravity ``g sin(theta)``. For a planar slope this system is *exactly* the
slope-frame one (slope-normal thickness ``h cos(theta)``, along-slope speed ``|u|/cos(theta)``),
so the analytic slope-frame solutions (Ritter and Mangeney dam breaks, Coulomb block)
apply after that change of variables. The pressure
is taken isotropic with the steepest-descent metric (cross-slope spreading is under-estimated
by a factor cos(theta)); curvature (centripetal) terms are neglected, so at a slope break the
slope-normal part of the velocity is lost, as in a perfectly inelastic impact.

Basal resistance ``tau/rho`` (thesis Table 2.1, per unit bed area / density; ``hn = h cos`` the
slope-normal thickness, ``V`` the along-slope speed ``sqrt(|u|^2 + (grad z . u)^2)``):

* Voellmy  ``tau/rho = mu g c2 h + g V^2 / xi``           (``mu = tan(delta)``)
* Coulomb  ``tau/rho = (1 - r_u) mu g c2 h``
* Bingham  ``tau/rho = (1.5 tau_y + 3 eta V / hn) / rho``

The thesis writes ``q_x = -u/|u|`` and ``+g s_f q_x``, which would accelerate the flow; the
resistance here opposes the velocity. It is applied semi-implicitly and sign-preserving: the
speed-independent part (Coulomb friction, Bingham yield) can stop a cell but never reverse it,
the speed-dependent part is implicit: ``s_new (1 + dt beta) = max(0, s - dt T0)`` with the
Voellmy ``beta`` proportional to ``s_new`` (a quadratic, solved exactly, so the discrete steady
state equals the analytic one) and the Bingham ``beta`` independent of speed.

Entrainment (eqs 4.2-4.3; Medina, Hurlimann & Bateman 2008): the bed shear ``tau_b`` is the
flow's own basal resistance above; the bed's resistance is
``tau_res = c_bed + rho g hn cos(theta) tan(phi_bed)``. Where ``tau_b > tau_res`` the bed yields
and the eroded *mass* rate per unit bed area is ``(tau_b - tau_res) / V``; the bed lowers
vertically by ``rate / (rho_bed cos(theta))`` and the flow thickens by ``rate / (rho cos)``
(mass conserved when the densities differ). With Voellmy and ``phi_bed = delta`` this is
``E = rho g V / (xi rho_bed cos)``. Guard for ``V -> 0``: no entrainment below ``v_min`` (m/s),
and never more than the erodible depth left. Entrained mass enters at rest: the momentum is
unchanged, so the velocity drops by ``u E / h`` exactly as the thesis's extra term.

Earth pressure ``k`` (Rankine, as MassMov2D): ``k_a = (1 - sin phi)/(1 + sin phi)`` where the
flow diverges (``div u > 0``), ``k_p = 1/k_a`` where it converges, 1 where the velocity field is
still; each sub-step ``k`` moves a fraction ``k_relax`` of the way to that target. ``phi_int = 0``
gives ``k = 1`` (hydrostatic, as in the analytic tests). The pressure force is
``k g c2^2 h dh/dx`` (``k`` a coefficient of the cell, as in MassMov2D), not
``d(k g c2^2 h^2 / 2)/dx``: the HLL face flux carries each cell's own ``k g c2^2 h^2 / 2``, so
each cell takes off its faces' momentum fluxes the part that differs from its own ``k`` times
the pressures of ``k = 1`` (:func:`_k_parts`); otherwise a jump of ``k`` between cells
drives flow from high to low ``k``, which flips the cells' divergence and so their ``k``
(``k_a`` and ``k_p`` alternating from cell to cell, an unstable feedback).

Rest and thin cells: cells thinner than ``h_min`` carry no momentum (no driving force, as in
MassMov2D); mass is never removed. A face between two cells *at rest* whose free-surface step
the static friction can hold (``|c2 dh + dz| / dx <= mu_static``) is locked (no flux), so a pile
below its friction angle stays exactly at rest (HLL's numerical diffusion would otherwise make
it creep). In ``fv`` a face between two cells both thinner than ``h_min`` is locked too: such a
film has no momentum and would otherwise still spread by HLL's diffusion at the wave speed
``sqrt(g h)``, a numerical creep that wets ever more cells (and grows the active region)
after the flow has stopped. ``mu_static`` is ``(1-r_u) tan(delta)`` for Voellmy/Coulomb and
``1.5 tau_y/(rho g c2 h)`` for Bingham.

Draining tails (fv and massmov2d): a film on a slope steeper than ``delta`` has no static
equilibrium, and under Voellmy its speed tends to the terminal speed of its thickness, so a
draining tail keeps moving however thin it gets (a physical tail, not a numerical trickle).
The solver therefore also stops on kinetic energy relative to its peak
(:mod:`maplang.runout.stopping`).

Boundaries: cells with ``dom == 0`` (off-DEM / nodata outside the flow domain) and the raster
edge are closed walls (reflective). A boundary face of a cell with ``outlet == 1`` is open:
outflow only (transmissive), and the volume leaving is returned so the mass balance holds.

The scheme: conservative finite volumes, HLL fluxes (Einfeldt/Davis wave speeds, dry-bed
speeds ``u +- 2a``), bed-slope gravity as a cell-centred source with ``z_x`` by central
differences (the thesis's ``s_x``). Hydrostatic reconstruction is *not* used: a lake at rest is
not a state of a frictional flow and the rest state is handled by the face lock above.

Cost (fv): each sub-step sweeps only the *active region* -- per row, the columns of the wet
cells (h > 0) of the 3 nearest rows grown by 1 cell (:func:`maplang.runout.region.wet_spans`)
-- so the cost scales with the flow, not the grid; the compiled kernels ``prange`` over rows,
and every sum is added per row in row order, so results are bit-identical for any thread
count.

Time step: ``dt = cfl * dx / max(|u| + |v| + 2 a)``, ``a = sqrt(k g h cos(theta))`` (an upper
bound of the horizontal wave speed ``c2 sqrt(k g h)``), which keeps HLL positive for
``cfl <= 0.5``. The scheme also limits outgoing mass fluxes so no cell empties below zero (a
conservative fix: both neighbours see the same flux); round-off negatives are set to zero and
their (tiny) volume is returned as ``correction`` so the balance stays exact.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange, types
from numba.extending import overload

from ..field import Field, ValueScale
from . import local as ml

__all__ = [
    "RHEOLOGIES",
    "FlowParams",
    "bed_slope",
    "flow_speed",
    "flow_volume",
    "kinetic_energy",
    "speed_and_energy",
    "bed_gradient",
    "hll_flux",
    "pressure_parts",
    "voellmy_speed",
    "coulomb_speed",
    "bingham_speed",
    "voellmy_shear",
    "coulomb_shear",
    "bingham_shear",
    "bed_strength",
    "rankine_relax",
]

G = 9.81
RHEOLOGIES = ("voellmy", "coulomb", "bingham")


class FlowParams:
    """Physical and numerical constants of a run, validated (errors name the parameter).

    Angles in degrees; ``xi`` m/s^2; densities kg/m^3; ``tau_y``, ``c_bed`` Pa; ``eta`` Pa s.

    Parameters
    ----------
    rheology : {"voellmy", "coulomb", "bingham"}, optional
        Basal resistance law (module docstring; default ``"voellmy"``).
    xi : float, optional
        Voellmy turbulence coefficient (m/s^2, > 0; default 250).
    delta : float, optional
        Basal friction angle (degrees, [0, 90); default 34).
    phi_int : float, optional
        Internal friction angle (degrees, [0, 90); default 35): earth-pressure coefficients.
    rho, rho_bed : float, optional
        Density of the flow and of the erodible bed (kg/m^3, > 0; default 2000).
    tau_y : float, optional
        Bingham yield stress (Pa, >= 0; default 1000).
    eta : float, optional
        Bingham viscosity (Pa s, > 0; default 100).
    r_u : float, optional
        Pore-pressure ratio, [0, 1) (default 0).
    phi_bed : float, optional
        Friction angle of the bed in the entrainment law (degrees; default ``delta``).
    c_bed : float, optional
        Cohesion of the bed (Pa, >= 0; default 0).
    v_min : float, optional
        No entrainment below this along-slope speed (m/s, > 0; default 0.1).
    h_min : float, optional
        Thinner cells are dry (m, > 0; default 1e-3).
    k_relax : float, optional
        Fraction of the way to the target earth-pressure coefficient per sub-step, (0, 1].
    cfl : float, optional
        Courant number of the time step, (0, 0.5] (default 0.45).
    smoothing : float, optional
        massmov2d: weight of the Lax-type smoothing per sub-step, [0, 1] (default 0.2).
    alpha : float, optional
        massmov2d: predictor fraction of the time step, (0, 1] (default 0.5).
    g : float, optional
        Gravitational acceleration (m/s^2, > 0).

    Returns
    -------
    FlowParams
        Validated constants, all as floats (``k_active``, ``k_passive`` derived from
        ``phi_int``).

    Raises
    ------
    ValueError
        A value out of its range, naming the parameter.

    Examples
    --------
    >>> p = FlowParams(xi=500.0)
    >>> p.rheology, p.xi, p.phi_bed  # phi_bed defaults to delta
    ('voellmy', 500.0, 34.0)
    >>> FlowParams(cfl=0.9)
    Traceback (most recent call last):
    ...
    ValueError: parameter cfl must be in (0, 0.5], got 0.9
    """

    def __init__(
        self,
        rheology="voellmy",
        xi=250.0,
        delta=34.0,
        phi_int=35.0,
        rho=2000.0,
        rho_bed=2000.0,
        tau_y=1000.0,
        eta=100.0,
        r_u=0.0,
        phi_bed=None,
        c_bed=0.0,
        v_min=0.1,
        h_min=1e-3,
        k_relax=0.5,
        cfl=0.45,
        smoothing=0.2,
        alpha=0.5,
        g=G,
    ):
        if rheology not in RHEOLOGIES:
            raise ValueError(f"rheology must be one of {RHEOLOGIES}, got {rheology!r}")
        checks = [
            ("xi", xi, xi > 0, "> 0"),
            ("delta", delta, 0 <= delta < 90, "in [0, 90) degrees"),
            ("phi_int", phi_int, 0 <= phi_int < 90, "in [0, 90) degrees"),
            ("rho", rho, rho > 0, "> 0"),
            ("rho_bed", rho_bed, rho_bed > 0, "> 0"),
            ("tau_y", tau_y, tau_y >= 0, ">= 0"),
            ("eta", eta, eta > 0, "> 0"),
            ("r_u", r_u, 0 <= r_u < 1, "in [0, 1)"),
            ("c_bed", c_bed, c_bed >= 0, ">= 0"),
            ("v_min", v_min, v_min > 0, "> 0"),
            ("h_min", h_min, h_min > 0, "> 0"),
            ("k_relax", k_relax, 0 < k_relax <= 1, "in (0, 1]"),
            ("cfl", cfl, 0 < cfl <= 0.5, "in (0, 0.5]"),
            ("smoothing", smoothing, 0 <= smoothing <= 1, "in [0, 1]"),
            ("alpha", alpha, 0 < alpha <= 1, "in (0, 1]"),
            ("g", g, g > 0, "> 0"),
        ]
        if phi_bed is not None:
            checks.append(("phi_bed", phi_bed, 0 <= phi_bed < 90, "in [0, 90) degrees"))
        for name, value, ok, what in checks:
            if not (isinstance(value, int | float) and math.isfinite(value) and ok):
                raise ValueError(f"parameter {name} must be {what}, got {value!r}")
        self.rheology = rheology
        self.xi, self.delta, self.phi_int = float(xi), float(delta), float(phi_int)
        self.rho, self.rho_bed = float(rho), float(rho_bed)
        self.tau_y, self.eta, self.r_u = float(tau_y), float(eta), float(r_u)
        self.phi_bed = float(delta if phi_bed is None else phi_bed)
        self.c_bed, self.v_min, self.h_min = float(c_bed), float(v_min), float(h_min)
        self.k_relax, self.cfl, self.smoothing = float(k_relax), float(cfl), float(smoothing)
        self.alpha, self.g = float(alpha), float(g)

    @property
    def k_active(self) -> float:
        """Rankine active earth-pressure coefficient ``(1 - sin phi_int) / (1 + sin phi_int)``.

        Returns
        -------
        float
            The coefficient where the flow diverges (1 for ``phi_int = 0``).

        Examples
        --------
        >>> round(FlowParams(phi_int=30.0).k_active, 6)
        0.333333
        """
        s = math.sin(math.radians(self.phi_int))
        return (1.0 - s) / (1.0 + s)

    @property
    def k_passive(self) -> float:
        """Rankine passive earth-pressure coefficient, ``1 / k_active``.

        Returns
        -------
        float
            The coefficient where the flow converges.

        Examples
        --------
        >>> round(FlowParams(phi_int=30.0).k_passive, 6)
        3.0
        """
        return 1.0 / self.k_active


# ---------------------------------------------------------------------------------------------
# the cell laws of both schemes, written once in map algebra
#
# Each law below uses only arithmetic and maplang's ``sqrt``, ``max``, ``abs`` and
# ``ifthenelse`` (:mod:`maplang.ops.local`, here ``ml``): ``models/runout.py`` (massmov2d)
# applies it to Fields inside ``@fused``, and the fv kernels call its ``njit`` twin (``_nb``)
# on numbers, for which the overloads below give those operators their scalar meaning. One
# law, so both schemes resist, entrain and switch k alike.
# ---------------------------------------------------------------------------------------------
@overload(ml.sqrt)
def _ov_sqrt(a):
    if isinstance(a, types.Number):
        return lambda a: math.sqrt(a)


@overload(ml.abs)
def _ov_abs(a):
    if isinstance(a, types.Number):
        return lambda a: a if a >= 0 else -a


@overload(ml.max)
def _ov_max(a, b):
    if isinstance(a, types.Number) and isinstance(b, types.Number):
        return lambda a, b: a if a > b else b


@overload(ml.min)
def _ov_min(a, b):
    if isinstance(a, types.Number) and isinstance(b, types.Number):
        return lambda a, b: a if a < b else b


@overload(ml.ifthenelse)
def _ov_ifthenelse(c, a, b):
    if isinstance(c, types.Boolean):
        return lambda c, a, b: a if c else b


def bed_gradient(z, z_plus, z_minus, in_plus, in_minus, dx):
    """Bed gradient along one axis (m/m) by central differences, one-sided at walls.

    ``(z_plus - z_minus) / (2 dx)`` where both neighbours are in the flow domain,
    ``(z_plus - z) / dx`` or ``(z - z_minus) / dx`` where only one is, 0 where neither is
    (walls mirror the cell).

    Parameters
    ----------
    z : Field
        Bed elevation of the cell (m).
    z_plus, z_minus : Field
        Bed elevation of the neighbour in the + and - direction of the axis (m).
    in_plus, in_minus : Field
        Whether that neighbour is in the flow domain (boolean).
    dx : float
        Cell size (m).

    Returns
    -------
    Field
        ``dz/dx`` along the axis (m/m).

    Examples
    --------
    >>> import numpy as np
    >>> from maplang import Field, Grid
    >>> g = Grid.from_origin(0.0, 10.0, 10.0, (1, 3))
    >>> f = lambda *v: Field.from_numpy(np.array([v]), like=g)  # one row of 3 cells
    >>> z, zp, zm = f(1.0, 2.0, 4.0), f(2.0, 4.0, 4.0), f(0.0, 1.0, 2.0)
    >>> inp, inm = f(True, True, False), f(True, False, False)
    >>> bed_gradient(z, zp, zm, inp, inm, 10.0).values.tolist()  # central, one-sided, wall
    [[0.1, 0.2, 0.0]]
    """
    both = in_plus & in_minus
    one = ml.ifthenelse(
        in_plus, (z_plus - z) / dx, ml.ifthenelse(in_minus, (z - z_minus) / dx, 0.0)
    )
    return ml.ifthenelse(both, (z_plus - z_minus) * 0.5 / dx, one)


def hll_flux(hl, ul, vl, al, hr, ur, vr, ar, heps):
    """HLL flux through a face, normal to it, with the weights of the two cells' pressures.

    Left state ``(hl, ul, vl, al)``, right state ``(hr, ur, vr, ar)``: thickness (m), the
    velocity normal to the face (m/s, positive from left to right), the tangential velocity
    (m/s) and the wave speed ``a`` (m/s; the pressure is ``a^2 h / 2``). Wave speeds (Davis /
    Einfeldt) ``s_l = min(u_l - a_l, u_r - a_r)``, ``s_r = max(u_l + a_l, u_r + a_r)``, dry-bed
    speeds ``u -+ 2 a`` against a dry side (``h <= heps``)::

        F = F_l                         if s_l >= 0
        F = F_r                         if s_r <= 0
        F = (s_r F_l - s_l F_r + s_l s_r (U_r - U_l)) / (s_r - s_l)   otherwise

    with ``U = (h, h u, h v)`` and ``F(U) = (h u, h u^2 + a^2 h / 2, h u v)``.

    Parameters
    ----------
    hl, ul, vl, al, hr, ur, vr, ar : Field
        The two states (m, m/s).
    heps : float
        Thickness below which a side counts as dry (m).

    Returns
    -------
    tuple of Field
        ``(mass, normal momentum, tangential momentum)`` fluxes (m^2/s, m^3/s^2, m^3/s^2) and
        ``(wl, wr)``, the weights of ``P_l`` and ``P_r`` in the normal momentum flux; all 0
        when both sides are dry.

    Examples
    --------
    >>> import numpy as np
    >>> from maplang import Field, Grid
    >>> g = Grid.from_origin(0.0, 10.0, 10.0, (1, 2))
    >>> f = lambda *v: Field.from_numpy(np.array([v]), like=g)
    >>> one, zero = f(1.0, 1.0), f(0.0, 0.0)
    >>> m, p, t, wl, wr = hll_flux(one, f(0.0, 5.0), zero, f(2.0, 2.0), one, f(0.0, 5.0),
    ...                            zero, f(2.0, 2.0), 1e-12)
    >>> m.values.tolist(), p.values.tolist(), wl.values.tolist()  # still; supersonic
    ([[0.0, 5.0]], [[2.0, 27.0]], [[0.5, 1.0]])
    """
    dry_l, dry_r = hl <= heps, hr <= heps
    sl = ml.ifthenelse(
        dry_l, ur - 2.0 * ar, ml.ifthenelse(dry_r, ul - al, ml.min(ul - al, ur - ar))
    )
    sr = ml.ifthenelse(
        dry_l, ur + ar, ml.ifthenelse(dry_r, ul + 2.0 * al, ml.max(ul + al, ur + ar))
    )
    ql, qr = hl * ul, hr * ur
    pl = ql * ul + 0.5 * al * al * hl
    pr = qr * ur + 0.5 * ar * ar * hr
    inv = 1.0 / (sr - sl)
    dry, up_l, up_r = dry_l & dry_r, sl >= 0.0, sr <= 0.0

    def pick(left, right, star):
        return ml.ifthenelse(dry, 0.0, ml.ifthenelse(up_l, left, ml.ifthenelse(up_r, right, star)))

    return (
        pick(ql, qr, (sr * ql - sl * qr + sl * sr * (hr - hl)) * inv),
        pick(pl, pr, (sr * pl - sl * pr + sl * sr * (qr - ql)) * inv),
        pick(ql * vl, qr * vr, (sr * ql * vl - sl * qr * vr + sl * sr * (hr * vr - hl * vl)) * inv),
        pick(1.0, 0.0, sr * inv),
        pick(0.0, 1.0, -sl * inv),
    )


def pressure_parts(wl, wr, hl, al, kl, hr, ar, kr):
    """What each side of a face takes off the face's normal momentum flux so that it sees its
    own earth-pressure coefficient times the pressures of ``k = 1`` (module doc).

    The flux carries ``wl P_l + wr P_r`` with ``P = a^2 h / 2`` of each cell's own ``k``; the
    left cell takes off ``wr (P_r - k_l P_r / k_r)``, the right one ``wl (P_l - k_r P_l /
    k_l)`` (0 where that pressure is 0).

    Parameters
    ----------
    wl, wr : Field
        The pressure weights of :func:`hll_flux`.
    hl, al, kl, hr, ar, kr : Field
        Thickness (m), wave speed (m/s) and earth-pressure coefficient of the two cells.

    Returns
    -------
    tuple of Field
        ``(d_left, d_right)`` (m^3/s^2).

    Examples
    --------
    >>> import numpy as np
    >>> from maplang import Field, Grid
    >>> f = lambda v: Field.from_numpy(np.array([[v]]), like=Grid.from_origin(0, 1, 1, (1, 1)))
    >>> dl, dr = pressure_parts(f(0.5), f(0.5), f(1.0), f(2.0), f(0.5), f(1.0), f(2.0), f(2.0))
    >>> dl.values.tolist(), dr.values.tolist()  # 0.5 (2 - 0.5 * 2 / 2), 0.5 (2 - 2 * 2 / 0.5)
    ([[0.75]], [[-3.0]])
    """
    pl, pr = 0.5 * al * al * hl, 0.5 * ar * ar * hr
    return (
        ml.ifthenelse(pr > 0.0, wr * (pr - kl * (pr / kr)), 0.0),
        ml.ifthenelse(pl > 0.0, wl * (pl - kr * (pl / kl)), 0.0),
    )


def voellmy_speed(sp, vs2, c2, h, dt, mu, xi, g):
    """Horizontal speed after the Voellmy resistance over ``dt`` (Table 2.1), semi-implicit.

    The friction ``mu g c2`` takes off at most the speed there is; the turbulent drag
    ``g V^2 / (xi h)`` is implicit:
    ``s (1 + dt c s) = max(sp - dt mu g c2, 0)`` with ``c = g vs2 / (sp^2 xi h)``, a quadratic
    solved exactly so the discrete steady speed is the analytic one.

    Parameters
    ----------
    sp : Field
        Horizontal speed before the step (m/s, > 0).
    vs2 : Field
        Along-slope speed squared ``V^2`` (m^2/s^2).
    c2 : Field
        ``cos^2`` of the bed slope.
    h : Field
        Flow thickness, vertical (m, > 0).
    dt : float
        Time step (s).
    mu : float
        Friction coefficient ``tan(delta)``.
    xi : float
        Turbulence coefficient (m/s^2).
    g : float
        Gravitational acceleration (m/s^2).

    Returns
    -------
    Field
        Horizontal speed after the step (m/s, >= 0).

    Examples
    --------
    >>> import numpy as np
    >>> from maplang import Field, Grid
    >>> g = Grid.from_origin(0.0, 10.0, 10.0, (1, 3))
    >>> f = lambda *v: Field.from_numpy(np.array([v]), like=g)  # one row of 3 cells
    >>> sp = f(2.0, 1.0, 0.1)
    >>> s = voellmy_speed(sp, sp * sp, 1.0, 1.0, 1.0, 0.05, 500.0, 9.81)  # flat bed, h = 1 m
    >>> s.values.round(6).tolist()
    [[1.467261, 0.504506, 0.0]]
    >>> # s (1 + dt g s / (xi h)) equals the speed the friction leaves
    >>> (s * (1.0 + 9.81 * s / 500.0)).values.round(6).tolist()
    [[1.5095, 0.5095, 0.0]]
    """
    rem = ml.max(sp - dt * mu * g * c2, 0.0)
    cq = dt * g * vs2 / (sp * sp * xi * h)
    return 2.0 * rem / (1.0 + ml.sqrt(1.0 + 4.0 * cq * rem))


def coulomb_speed(sp, c2, dt, mu, r_u, g):
    """Horizontal speed after the Coulomb friction ``(1 - r_u) mu g c2`` over ``dt``.

    ``max(sp - dt (1 - r_u) mu g c2, 0)``: the friction can stop the cell but never reverse it.

    Parameters
    ----------
    sp : Field
        Horizontal speed before the step (m/s).
    c2 : Field
        ``cos^2`` of the bed slope.
    dt : float
        Time step (s).
    mu : float
        Friction coefficient ``tan(delta)``.
    r_u : float
        Pore-pressure ratio, [0, 1).
    g : float
        Gravitational acceleration (m/s^2).

    Returns
    -------
    Field
        Horizontal speed after the step (m/s, >= 0).

    Examples
    --------
    >>> import numpy as np
    >>> from maplang import Field, Grid
    >>> g = Grid.from_origin(0.0, 10.0, 10.0, (1, 3))
    >>> f = lambda *v: Field.from_numpy(np.array([v]), like=g)  # one row of 3 cells
    >>> coulomb_speed(f(2.0, 1.0, 0.2), 1.0, 0.1, 0.5, 0.0, 9.81).values.round(4).tolist()
    [[1.5095, 0.5095, 0.0]]
    """
    return ml.max(sp - dt * (1.0 - r_u) * mu * g * c2, 0.0)


def bingham_speed(sp, vs2, c2, h, dt, tau_y, eta, rho):
    """Horizontal speed after the Bingham resistance over ``dt``, semi-implicit.

    The yield stress takes off ``dt 1.5 tau_y / (rho h)`` (never reversing the cell), the
    viscous part ``3 eta V / (rho h^2 cos)`` is implicit:
    ``s = max(sp - dt 1.5 tau_y / (rho h), 0) / (1 + dt beta)``,
    ``beta = 3 eta V / (rho h^2 cos(theta) sp)``.

    Parameters
    ----------
    sp : Field
        Horizontal speed before the step (m/s, > 0).
    vs2 : Field
        Along-slope speed squared ``V^2`` (m^2/s^2).
    c2 : Field
        ``cos^2`` of the bed slope.
    h : Field
        Flow thickness, vertical (m, > 0).
    dt : float
        Time step (s).
    tau_y : float
        Yield stress (Pa).
    eta : float
        Viscosity (Pa s).
    rho : float
        Flow density (kg/m^3).

    Returns
    -------
    Field
        Horizontal speed after the step (m/s, >= 0).

    Examples
    --------
    >>> import numpy as np
    >>> from maplang import Field, Grid
    >>> g = Grid.from_origin(0.0, 10.0, 10.0, (1, 3))
    >>> f = lambda *v: Field.from_numpy(np.array([v]), like=g)  # one row of 3 cells
    >>> sp = f(2.0, 1.0, 0.01)
    >>> s = bingham_speed(sp, sp * sp, f(1.0, 1.0, 1.0), 1.0, 0.1, 1000.0, 100.0, 2000.0)
    >>> s.values.round(6).tolist()  # (sp - 0.075) / 1.015 m/s, or 0 once the yield stops it
    [[1.896552, 0.91133, 0.0]]
    """
    beta = 3.0 * eta * ml.sqrt(vs2) / (rho * h * h * ml.sqrt(c2) * sp)
    return ml.max(sp - dt * 1.5 * tau_y / (rho * h), 0.0) / (1.0 + dt * beta)


def voellmy_shear(h, vs, c2, mu, xi, rho, g):
    """Bed shear stress of a Voellmy flow (Pa): ``rho (mu g c2 h + g V^2 / xi)``.

    Parameters
    ----------
    h : Field
        Flow thickness, vertical (m).
    vs : Field
        Along-slope speed ``V`` (m/s).
    c2 : Field
        ``cos^2`` of the bed slope.
    mu : float
        Friction coefficient ``tan(delta)``.
    xi : float
        Turbulence coefficient (m/s^2).
    rho : float
        Flow density (kg/m^3).
    g : float
        Gravitational acceleration (m/s^2).

    Returns
    -------
    Field
        Shear stress on the bed (Pa).

    Examples
    --------
    >>> import numpy as np
    >>> from maplang import Field, Grid
    >>> g = Grid.from_origin(0.0, 10.0, 10.0, (1, 3))
    >>> f = lambda *v: Field.from_numpy(np.array([v]), like=g)  # one row of 3 cells
    >>> voellmy_shear(f(1.0, 1.0, 2.0), f(0.0, 10.0, 0.0), 1.0, 0.5, 500.0, 2000.0, 9.81
    ...               ).values.round(1).tolist()
    [[9810.0, 13734.0, 19620.0]]
    """
    return rho * (mu * g * c2 * h + g / xi * vs * vs)


def coulomb_shear(h, c2, mu, r_u, rho, g):
    """Bed shear stress of a Coulomb flow (Pa): ``rho (1 - r_u) mu g c2 h``.

    Parameters
    ----------
    h : Field
        Flow thickness, vertical (m).
    c2 : Field
        ``cos^2`` of the bed slope.
    mu : float
        Friction coefficient ``tan(delta)``.
    r_u : float
        Pore-pressure ratio, [0, 1).
    rho : float
        Flow density (kg/m^3).
    g : float
        Gravitational acceleration (m/s^2).

    Returns
    -------
    Field
        Shear stress on the bed (Pa).

    Examples
    --------
    >>> import numpy as np
    >>> from maplang import Field, Grid
    >>> g = Grid.from_origin(0.0, 10.0, 10.0, (1, 3))
    >>> f = lambda *v: Field.from_numpy(np.array([v]), like=g)  # one row of 3 cells
    >>> coulomb_shear(f(1.0, 2.0, 0.0), 1.0, 0.5, 0.5, 2000.0, 9.81).values.round(1).tolist()
    [[4905.0, 9810.0, 0.0]]
    """
    return rho * (1.0 - r_u) * mu * g * c2 * h


def bingham_shear(h, vs, cs, tau_y, eta):
    """Bed shear stress of a Bingham flow (Pa): ``1.5 tau_y + 3 eta V / (h cos)``.

    Parameters
    ----------
    h : Field
        Flow thickness, vertical (m, > 0).
    vs : Field
        Along-slope speed ``V`` (m/s).
    cs : Field
        ``cos`` of the bed slope.
    tau_y : float
        Yield stress (Pa).
    eta : float
        Viscosity (Pa s).

    Returns
    -------
    Field
        Shear stress on the bed (Pa).

    Examples
    --------
    >>> import numpy as np
    >>> from maplang import Field, Grid
    >>> g = Grid.from_origin(0.0, 10.0, 10.0, (1, 3))
    >>> f = lambda *v: Field.from_numpy(np.array([v]), like=g)  # one row of 3 cells
    >>> bingham_shear(f(1.0, 1.0, 2.0), f(0.0, 1.0, 1.0), 1.0, 1000.0, 100.0).values.tolist()
    [[1500.0, 1800.0, 1650.0]]
    """
    return 1.5 * tau_y + 3.0 * eta * vs / (h * cs)


def bed_strength(h, c2, c_bed, mu_bed, rho, g):
    """Shear strength of the erodible bed under the flow (Pa, eq 4.2).

    ``tau_res = c_bed + rho g c2 h tan(phi_bed)``: cohesion plus the friction of the flow's
    slope-normal weight (``c2 h = cos(theta) h_n``).

    Parameters
    ----------
    h : Field
        Flow thickness, vertical (m).
    c2 : Field
        ``cos^2`` of the bed slope.
    c_bed : float
        Cohesion of the bed (Pa).
    mu_bed : float
        ``tan(phi_bed)``, the bed's friction coefficient.
    rho : float
        Flow density (kg/m^3).
    g : float
        Gravitational acceleration (m/s^2).

    Returns
    -------
    Field
        Shear strength of the bed (Pa).

    Examples
    --------
    >>> import numpy as np
    >>> from maplang import Field, Grid
    >>> g = Grid.from_origin(0.0, 10.0, 10.0, (1, 3))
    >>> f = lambda *v: Field.from_numpy(np.array([v]), like=g)  # one row of 3 cells
    >>> bed_strength(f(0.0, 1.0, 2.0), 1.0, 500.0, 0.5, 2000.0, 9.81).values.round(1).tolist()
    [[500.0, 10310.0, 20120.0]]
    """
    return c_bed + rho * g * c2 * h * mu_bed


def rankine_relax(ue, uw, vs, vn, k, k_a, k_p, relax):
    """Earth-pressure coefficient after one sub-step, relaxed towards Rankine's value.

    ``k`` moves ``relax`` of the way to ``k_a`` where the flow diverges
    (``ue - uw + vs - vn > 0``), to ``k_p`` where it converges, and to 1 where the difference
    is within 1e-9 of the speeds (round-off must not pick a branch).

    Parameters
    ----------
    ue, uw : Field
        x velocity of the east and west neighbours (m/s).
    vs, vn : Field
        y velocity of the south and north neighbours (m/s).
    k : Field
        Earth-pressure coefficient before the sub-step.
    k_a, k_p : float
        Active and passive coefficients, ``(1 - sin phi) / (1 + sin phi)`` and its inverse.
    relax : float
        Fraction of the way to the target per sub-step, (0, 1].

    Returns
    -------
    Field
        The relaxed coefficient.

    Examples
    --------
    >>> import numpy as np
    >>> from maplang import Field, Grid
    >>> g = Grid.from_origin(0.0, 10.0, 10.0, (1, 3))
    >>> f = lambda *v: Field.from_numpy(np.array([v]), like=g)  # one row of 3 cells
    >>> ue = f(1.0, 0.0, 0.0)  # diverging, converging, still
    >>> vn = f(0.0, 1.0, 0.0)
    >>> rankine_relax(ue, 0.0, 0.0, vn, f(1.0, 1.0, 1.0), 0.5, 2.0, 0.5).values.tolist()
    [[0.75, 1.5, 1.0]]
    """
    div = ue - uw + vs - vn
    band = 1e-9 * (ml.abs(ue) + ml.abs(uw) + ml.abs(vs) + ml.abs(vn)) + 1e-12
    step = ml.ifthenelse(div > band, k_a - k, ml.ifthenelse(div < -band, k_p - k, 1.0 - k))
    return k + relax * step


def _nb(law):
    return njit(cache=True, error_model="numpy")(law)


_bed_gradient = _nb(bed_gradient)  # the slope kernels' compiled twin


# ---------------------------------------------------------------------------------------------
# bed slope, speed and volume of a state (the solver's bookkeeping and results)
# ---------------------------------------------------------------------------------------------
@njit(cache=True, error_model="numpy")
def _row_slope(i, z, dom, dx, zx, zy, c2, cs, j0, j1):
    ny, nx = z.shape
    for j in range(j0, j1 + 1):
        if dom[i, j] == 0:
            zx[i, j] = 0.0
            zy[i, j] = 0.0
            c2[i, j] = 1.0
            cs[i, j] = 1.0
            continue
        jp, jm, ip, im = min(j + 1, nx - 1), max(j - 1, 0), min(i + 1, ny - 1), max(i - 1, 0)
        e_in = j + 1 < nx and dom[i, jp] != 0
        w_in = j > 0 and dom[i, jm] != 0
        s_in = i + 1 < ny and dom[ip, j] != 0
        n_in = i > 0 and dom[im, j] != 0
        zc = z[i, j]
        a = _bed_gradient(zc, z[i, jp], z[i, jm], e_in, w_in, dx)
        b = _bed_gradient(zc, z[ip, j], z[im, j], s_in, n_in, dx)
        zx[i, j] = a
        zy[i, j] = b
        q = 1.0 / (1.0 + a * a + b * b)
        c2[i, j] = q
        cs[i, j] = math.sqrt(q)
    return 0


@njit(cache=True, error_model="numpy", parallel=True)
def _k_slope_rows(z, dom, dx, zx, zy, c2, cs, rows, lo, hi, full):
    """:func:`_k_slope` (0 and cos = 1 off the domain) plus cos(theta), over the whole grid
    when ``full``, else over the active region grown by one cell (a cell wetted and eroded in
    the sub-step that made it wet sits on the rim; its outer neighbours' slopes change too)."""
    ny, nx = z.shape
    if full:
        for i in prange(rows[0], rows[1] + 1):
            _row_slope(i, z, dom, dx, zx, zy, c2, cs, 0, nx - 1)
        return 0
    if rows[1] < rows[0]:
        return 0
    for i in prange(max(rows[0] - 1, 0), min(rows[1] + 1, ny - 1) + 1):
        ja, jb = nx, -1
        for ii in range(max(i - 1, rows[0]), min(i + 1, rows[1]) + 1):
            if lo[ii] <= hi[ii]:
                ja = min(ja, lo[ii])
                jb = max(jb, hi[ii])
        if jb >= 0:
            _row_slope(i, z, dom, dx, zx, zy, c2, cs, max(ja - 1, 0), min(jb + 1, nx - 1))
    return 0


@njit(cache=True, error_model="numpy")
def _k_speed(h, mx, my, zxa, zya, dom, hmin, out):
    """Along-slope speed |v| (m/s) per cell (0 where thinner than hmin or off-domain); returns
    its maximum and sum(h |v|^2 / 2)."""
    ny, nx = h.shape
    vmax = 0.0
    ke = 0.0
    for i in range(ny):
        for j in range(nx):
            hh = h[i, j]
            if dom[i, j] == 0 or hh < hmin:
                out[i, j] = 0.0
                continue
            inv = 1.0 / hh
            uu, vv = mx[i, j] * inv, my[i, j] * inv
            proj = zxa[i, j] * uu + zya[i, j] * vv
            sp2 = uu * uu + vv * vv + proj * proj
            sp = math.sqrt(sp2)
            out[i, j] = sp
            ke += 0.5 * hh * sp2
            if sp > vmax:
                vmax = sp
    return vmax, ke


@njit(cache=True)
def _k_sum(a, dom):
    s = 0.0
    ny, nx = a.shape
    for i in range(ny):
        for j in range(nx):
            if dom[i, j] != 0:
                s += a[i, j]
    return s


# ---------------------------------------------------------------------------------------------
# Field-level DSL operators
# ---------------------------------------------------------------------------------------------
def _arr(f, name):
    if isinstance(f, Field):
        if f.scale is not ValueScale.SCALAR:
            raise TypeError(f"{name} must be a scalar Field, got {f.scale}")
        return f._data
    raise TypeError(f"{name} must be a Field, got {type(f).__name__}")


def _dom(dom, like):
    if dom is None:
        return np.ones(like.shape, dtype=np.uint8)
    if isinstance(dom, Field):
        return np.where(dom.mask, 0, dom._data != 0).astype(np.uint8)
    return np.ascontiguousarray(dom, dtype=np.uint8)


def _wrap(a, like):
    return Field(a, like.grid, ValueScale.SCALAR)


def bed_slope(z, domain=None):
    """Bed gradient (z_x, z_y) as Fields (rise/run, x east, y south), as the kernels use it.

    Parameters
    ----------
    z : Field
        Bed elevation (m).
    domain : Field or array_like, optional
        Flow domain, nonzero inside (default the whole grid); 0 outside.

    Returns
    -------
    zx, zy : Field
        Scalar gradients dz/dx and dz/dy (m/m).

    Examples
    --------
    >>> import numpy as np
    >>> from maplang import Field, Grid
    >>> g = Grid.from_origin(0.0, 30.0, 10.0, (3, 3))
    >>> z = Field.from_numpy(np.array([[3.0, 2.0, 1.0]] * 3), like=g)  # falls 0.1 m/m east
    >>> h = Field.from_numpy(np.array([[0.0, 1.0, 0.0], [0.0, 2.0, 0.0], [0.0, 0.0, 0.0]]),
    ...                      like=g)
    >>> zx, zy = bed_slope(z)
    >>> zx.values.tolist()[0], zy.values.tolist()[0]
    ([-0.1, -0.1, -0.1], [0.0, 0.0, 0.0])
    """
    zx, zy = _slope_arrays(_arr(z, "z"), _dom(domain, z), z.grid.cellsize)[:2]
    return _wrap(zx, z), _wrap(zy, z)


def _slope_arrays(z, dom, dx):
    """(zx, zy, c2, cs) of the whole grid (0, 0, 1, 1 off the domain)."""
    zx, zy, c2, cs = (np.empty(z.shape) for _ in range(4))
    ny, nx = z.shape
    _k_slope_rows(
        z,
        dom,
        dx,
        zx,
        zy,
        c2,
        cs,
        np.array([0, ny - 1], dtype=np.int64),
        np.zeros(ny, np.int64),
        np.full(ny, nx - 1, np.int64),
        True,
    )
    return zx, zy, c2, cs


def flow_speed(h, mx, my, z, params: FlowParams, domain=None):
    """Along-slope flow speed ``|v|`` (m/s) as a Field, and its maximum.

    Parameters
    ----------
    h : Field
        Flow thickness (m, vertical), scalar.
    mx, my : Field
        Depth-integrated momentum per unit mass ``h u``, ``h v`` (m^2/s), x east, y south.
    z : Field
        Bed elevation (m).
    params : FlowParams
        The run's constants (``h_min``: thinner cells count as dry).
    domain : Field or array_like, optional
        Flow domain, nonzero inside (default the whole grid; MV counts as outside).

    Returns
    -------
    speed : Field
        Along-slope speed (m/s); 0 where thinner than ``h_min`` or off the domain.
    max_speed : float
        Its maximum (m/s).

    Examples
    --------
    >>> import numpy as np
    >>> from maplang import Field, Grid
    >>> g = Grid.from_origin(0.0, 30.0, 10.0, (3, 3))
    >>> z = Field.from_numpy(np.array([[3.0, 2.0, 1.0]] * 3), like=g)  # falls 0.1 m/m east
    >>> h = Field.from_numpy(np.array([[0.0, 1.0, 0.0], [0.0, 2.0, 0.0], [0.0, 0.0, 0.0]]),
    ...                      like=g)
    >>> mx = Field.from_numpy(np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]]),
    ...                       like=g)  # u = 1 m/s east in the upper cell
    >>> m = Field.full(0.0, g)
    >>> speed, vmax = flow_speed(h, mx, m, z, FlowParams())
    >>> round(vmax, 6)  # sqrt(u^2 + (z_x u)^2), along the 0.1 m/m slope
    1.004988
    >>> np.round(speed.values, 6).tolist()[0]
    [0.0, 1.004988, 0.0]
    """
    out = np.empty(h.shape)
    vm, _ = _speed_energy(h, mx, my, z, params, domain, out)
    return _wrap(out, h), vm


def kinetic_energy(h, mx, my, z, params: FlowParams, domain=None) -> float:
    """Kinetic energy of the flow (J): ``rho dx^2 sum(h |v|^2 / 2)`` with ``|v|`` the
    along-slope speed of cells at least ``h_min`` thick (``rho h dx^2`` is the cell's mass).

    Parameters
    ----------
    h : Field
        Flow thickness (m, vertical), scalar.
    mx, my : Field
        Depth-integrated momentum per unit mass ``h u``, ``h v`` (m^2/s), x east, y south.
    z : Field
        Bed elevation (m).
    params : FlowParams
        The run's constants (``h_min``: thinner cells count as dry).
    domain : Field or array_like, optional
        Flow domain, nonzero inside (default the whole grid; MV counts as outside).

    Returns
    -------
    float
        Kinetic energy (J).

    Examples
    --------
    >>> import numpy as np
    >>> from maplang import Field, Grid
    >>> g = Grid.from_origin(0.0, 30.0, 10.0, (3, 3))
    >>> z = Field.from_numpy(np.array([[3.0, 2.0, 1.0]] * 3), like=g)  # falls 0.1 m/m east
    >>> h = Field.from_numpy(np.array([[0.0, 1.0, 0.0], [0.0, 2.0, 0.0], [0.0, 0.0, 0.0]]),
    ...                      like=g)
    >>> mx = Field.from_numpy(np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]]),
    ...                       like=g)  # u = 1 m/s east in the upper cell
    >>> m = Field.full(0.0, g)
    >>> kinetic_energy(h, mx, m, z, FlowParams())  # 2000 kg/m^3 * 100 m^2 * 1 m * 1.01 / 2
    101000.0
    """
    out = np.empty(h.shape)
    _, ke = _speed_energy(h, mx, my, z, params, domain, out)
    return ke * params.rho * h.grid.cellarea


def speed_and_energy(h, mx, my, z, params: FlowParams, domain=None):
    """``(speed Field, max speed, kinetic energy J)`` in one pass (see :func:`flow_speed` and
    :func:`kinetic_energy`).

    Parameters
    ----------
    h : Field
        Flow thickness (m, vertical), scalar.
    mx, my : Field
        Depth-integrated momentum per unit mass ``h u``, ``h v`` (m^2/s), x east, y south.
    z : Field
        Bed elevation (m).
    params : FlowParams
        The run's constants (``h_min``: thinner cells count as dry).
    domain : Field or array_like, optional
        Flow domain, nonzero inside (default the whole grid; MV counts as outside).

    Returns
    -------
    speed : Field
        Along-slope speed (m/s).
    max_speed : float
        Its maximum (m/s).
    energy : float
        Kinetic energy (J).

    Examples
    --------
    >>> import numpy as np
    >>> from maplang import Field, Grid
    >>> g = Grid.from_origin(0.0, 30.0, 10.0, (3, 3))
    >>> z = Field.from_numpy(np.array([[3.0, 2.0, 1.0]] * 3), like=g)  # falls 0.1 m/m east
    >>> h = Field.from_numpy(np.array([[0.0, 1.0, 0.0], [0.0, 2.0, 0.0], [0.0, 0.0, 0.0]]),
    ...                      like=g)
    >>> mx = Field.from_numpy(np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]]),
    ...                       like=g)  # u = 1 m/s east in the upper cell
    >>> m = Field.full(0.0, g)
    >>> _, vmax, energy = speed_and_energy(h, mx, m, z, FlowParams())
    >>> round(vmax, 6), energy
    (1.004988, 101000.0)
    """
    out = np.empty(h.shape)
    vm, ke = _speed_energy(h, mx, my, z, params, domain, out)
    return _wrap(out, h), vm, ke * params.rho * h.grid.cellarea


def _speed_energy(h, mx, my, z, params, domain, out):
    dom = _dom(domain, h)
    zx, zy = _slope_arrays(_arr(z, "z"), dom, h.grid.cellsize)[:2]
    return _k_speed(_arr(h, "h"), _arr(mx, "mx"), _arr(my, "my"), zx, zy, dom, params.h_min, out)


def flow_volume(h, domain=None) -> float:
    """Volume of flow (m^3): sum of thickness times cell area over the flow domain.

    Parameters
    ----------
    h : Field
        Flow thickness (m).
    domain : Field or array_like, optional
        Flow domain, nonzero inside (default the whole grid).

    Returns
    -------
    float
        ``sum(h) * cell area`` (m^3).

    Examples
    --------
    >>> import numpy as np
    >>> from maplang import Field, Grid
    >>> g = Grid.from_origin(0.0, 30.0, 10.0, (3, 3))
    >>> z = Field.from_numpy(np.array([[3.0, 2.0, 1.0]] * 3), like=g)  # falls 0.1 m/m east
    >>> h = Field.from_numpy(np.array([[0.0, 1.0, 0.0], [0.0, 2.0, 0.0], [0.0, 0.0, 0.0]]),
    ...                      like=g)
    >>> flow_volume(h)  # 3 m of thickness on 100 m^2 cells
    300.0
    """
    return _k_sum(_arr(h, "h"), _dom(domain, h)) * h.grid.cellarea
