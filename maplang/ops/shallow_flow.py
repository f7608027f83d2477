"""Operators of the ``fv`` runout scheme (eqs 4.2-4.6): HLL transport, resistance, entrainment.

The runout model ``models/runout.py`` writes its default ``massmov2d`` scheme in map algebra;
its ``fv`` scheme (the one meeting the tighter analytic tolerances) calls these operators
through :mod:`maplang.runout.fv`. Each is a coarse Numba kernel (one or two passes over the
active region) so a sub-step costs a handful of memory sweeps, not fifty. All work on the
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

Cell laws shared with ``massmov2d``: the bed gradient (:func:`bed_gradient`), the resistance
(:func:`voellmy_speed`, :func:`coulomb_speed`, :func:`bingham_speed`), the bed shear and
strength of the entrainment law (:func:`voellmy_shear`, :func:`coulomb_shear`,
:func:`bingham_shear`, :func:`bed_strength`) and the Rankine relaxation
(:func:`rankine_relax`) are written once, in map algebra; ``models/runout.py`` applies them to
Fields and the kernels here call their compiled twins on numbers.

Cost (fv): each sub-step touches only the *active region* -- per row, the columns of the wet
cells (h > 0) of the 3 nearest rows grown by 1 cell -- so the cost scales with the flow, not
the grid; the region follows the flow each sub-step. The kernels ``prange`` over rows
(``NUMBA_THREADING_LAYER=omp``; threads from ``NUMBA_NUM_THREADS`` / ``numba.set_num_threads``);
every cell and face is written by one row and sums are added per row in row order, so results
are bit-identical for any thread count. The bed slope is cached in :class:`FlowWork` and
recomputed only where erosion moved the bed.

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
    "flow_step",
    "basal_resistance",
    "bed_slope",
    "flow_speed",
    "flow_volume",
    "kinetic_energy",
    "speed_and_energy",
    "FlowWork",
    "step_arrays",
    "bed_gradient",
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
_RHEO_CODE = {"voellmy": 0, "coulomb": 1, "bingham": 2}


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

    def rheo_array(self) -> np.ndarray:
        """The constants packed into one float64 array for the kernels, built once.

        The order is fixed by the module's ``_P_*`` indices: the rheology code (0 Voellmy,
        1 Coulomb, 2 Bingham), ``g``, ``tan(delta)``, ``xi``, ``rho``, ``rho_bed``, ``tau_y``,
        ``eta``, ``r_u``, ``tan(phi_bed)``, ``c_bed``, ``v_min``, ``h_min``, ``k_active``,
        ``k_passive``, ``k_relax``, ``smoothing``, ``alpha``.

        Returns
        -------
        numpy.ndarray
            18 float64 values; the same array on every call.

        Examples
        --------
        >>> p = FlowParams(rheology="coulomb", delta=45.0)
        >>> a = p.rheo_array()
        >>> a.round(9).tolist()[:3], len(a), p.rheo_array() is a
        ([1.0, 9.81, 1.0], 18, True)
        """
        cached = self.__dict__.get("_packed")
        if cached is not None:
            return cached
        self._packed = np.array(
            [
                _RHEO_CODE[self.rheology],
                self.g,
                math.tan(math.radians(self.delta)),
                self.xi,
                self.rho,
                self.rho_bed,
                self.tau_y,
                self.eta,
                self.r_u,
                math.tan(math.radians(self.phi_bed)),
                self.c_bed,
                self.v_min,
                self.h_min,
                self.k_active,
                self.k_passive,
                self.k_relax,
                self.smoothing,
                self.alpha,
            ],
            dtype=np.float64,
        )
        return self._packed


(
    _P_RHEO,
    _P_G,
    _P_MU,
    _P_XI,
    _P_RHO,
    _P_RHOB,
    _P_TAUY,
    _P_ETA,
    _P_RU,
    _P_MUBED,
    _P_CBED,
    _P_VMIN,
    _P_HMIN,
    _P_KA,
    _P_KP,
    _P_KRELAX,
    _P_SMOOTH,
    _P_ALPHA,
) = range(18)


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


_bed_gradient, _voellmy_speed, _coulomb_speed, _bingham_speed = map(
    _nb, (bed_gradient, voellmy_speed, coulomb_speed, bingham_speed)
)
_voellmy_shear, _coulomb_shear, _bingham_shear, _bed_strength, _rankine_relax = map(
    _nb, (voellmy_shear, coulomb_shear, bingham_shear, bed_strength, rankine_relax)
)


# ---------------------------------------------------------------------------------------------
# small inlined helpers
# ---------------------------------------------------------------------------------------------
@njit(cache=True, error_model="numpy")
def _mu_static(code, mu, ru, tauy, rho, g, h, c2):
    """Static friction slope a locked face can hold (see module doc)."""
    if code == 2:
        if h <= 0.0:
            return 1e300
        return 1.5 * tauy / (rho * g * c2 * h)
    return (1.0 - ru) * mu


@njit(cache=True, error_model="numpy")
def _vel(h, m, hmin):
    return m / h if h >= hmin else 0.0


# ---------------------------------------------------------------------------------------------
# FV (HLL) transport step on the active region
#
# The active region is stored per row: rows ``rows[0]..rows[1]``, and in row i the columns
# ``lo[i]..hi[i]`` (empty when lo > hi). It covers every cell with h > 0 grown by ``_MARGIN``
# (1) cell in both directions (a 3 x 3 dilation), so the outermost cells of the region and
# their outer neighbours are dry at the start of a sub-step and the faces on its rim carry no
# flux; mass crosses one face per sub-step, so the cells it can reach are inside the region.
# It is recomputed by every ``_k_prim`` from the cells it scans (the previous region), so it
# follows the flow and shrinks again if the flow drains.
# Row loops are ``prange``d (OpenMP via NUMBA_THREADING_LAYER=omp); every cell and face is
# written by exactly one row and sums are reduced per row, then added in row order, so the
# result is bit-identical for any number of threads.
# ---------------------------------------------------------------------------------------------
_MARGIN = 1  # cells added around the wet cells to form the active region


@njit(cache=True, error_model="numpy")
def _row_prim(i, h, mx, my, k, c2a, dom, g, hmin, u, v, a, lo, hi, ext):
    """u, v, a of the cells of row i in the active region; wet extent into ext[i]; returns
    the row's CFL speed max(|u| + |v| + 2 sqrt(k g h))."""
    amax = 0.0
    c0, c1 = h.shape[1], -1
    for j in range(lo[i], hi[i] + 1):
        hh = h[i, j]
        if dom[i, j] == 0 or hh <= 0.0:
            u[i, j] = 0.0
            v[i, j] = 0.0
            a[i, j] = 0.0
            continue
        if j < c0:
            c0 = j
        c1 = j
        sq = math.sqrt(k[i, j] * g * hh)
        a[i, j] = c2a[i, j] * sq
        s = 2.0 * sq
        if hh >= hmin:
            inv = 1.0 / hh
            uu = mx[i, j] * inv
            vv = my[i, j] * inv
            u[i, j] = uu
            v[i, j] = vv
            s += abs(uu) + abs(vv)
        else:
            u[i, j] = 0.0
            v[i, j] = 0.0
        if s > amax:
            amax = s
    ext[i, 0] = c0
    ext[i, 1] = c1
    return amax


@njit(cache=True, error_model="numpy", parallel=True)
def _k_prim(h, mx, my, k, c2a, dom, p, u, v, a, rows, lo, hi, ext, part):
    """Primitive variables u, v and wave speed a = c2 sqrt(k g h) of the active region;
    returns the CFL speed max(|u| + |v| + 2 sqrt(k g h)) and replaces the region (rows, lo,
    hi) by the wet cells (h > 0) grown by ``_MARGIN`` cells."""
    ny, nx = h.shape
    g, hmin = p[_P_G], p[_P_HMIN]
    i0, i1 = rows[0], rows[1]
    for i in prange(i0, i1 + 1):
        part[i, 0] = _row_prim(i, h, mx, my, k, c2a, dom, g, hmin, u, v, a, lo, hi, ext)
    amax = 0.0
    r0, r1 = ny, -1
    for i in range(i0, i1 + 1):
        if part[i, 0] > amax:
            amax = part[i, 0]
        if ext[i, 1] >= 0:
            if i < r0:
                r0 = i
            r1 = i
    for i in range(i0, i1 + 1):
        lo[i] = nx
        hi[i] = -1
    if r1 < 0:
        rows[0], rows[1] = 0, -1
        return amax
    m = _MARGIN
    n0, n1 = max(r0 - m, 0), min(r1 + m, ny - 1)
    for i in range(n0, n1 + 1):
        c0, c1 = nx, -1
        for ii in range(max(i - m, r0), min(i + m, r1) + 1):
            if ii >= i0 and ii <= i1 and ext[ii, 1] >= 0:
                c0 = min(c0, ext[ii, 0])
                c1 = max(c1, ext[ii, 1])
        if c1 >= 0:
            lo[i] = max(c0 - m, 0)
            hi[i] = min(c1 + m, nx - 1)
        else:
            lo[i] = nx
            hi[i] = -1
    rows[0], rows[1] = n0, n1
    return amax


@njit(cache=True, error_model="numpy")
def _face_lock(hl, hr, zl, zr, c2l, c2r, ml1, ml2, mr1, mr2, dx, code, mu, ru, tauy, rho, g, hmin):
    """True when both cells are at rest and static friction holds the surface step, or both
    are thinner than ``hmin`` (films that carry no momentum exchange no mass either)."""
    if ml1 != 0.0 or ml2 != 0.0 or mr1 != 0.0 or mr2 != 0.0 or (hl <= 0.0 and hr <= 0.0):
        return False
    if hl < hmin and hr < hmin:
        return True
    c2f = 0.5 * (c2l + c2r)
    step = abs(c2f * (hr - hl) + zr - zl) / dx
    return step <= _mu_static(code, mu, ru, tauy, rho, g, max(hl, hr), c2f)


@njit(cache=True, error_model="numpy")
def _row_faces(
    i,
    h,
    u,
    v,
    a,
    k,
    kvar,
    mx,
    my,
    z,
    c2a,
    dom,
    outl,
    dx,
    fx,
    fy,
    lx,
    ly,
    lo,
    hi,
    code,
    mu,
    ru,
    tauy,
    rho,
    g,
    hmin,
):
    """HLL fluxes of the west faces of row i's active cells (+ the east rim face) and of the
    north faces of row i over the active columns of rows i-1 and i."""
    ny, nx = h.shape
    heps = 1e-12
    if i < ny and lo[i] <= hi[i]:
        for j in range(lo[i], hi[i] + 2):
            lin = j > 0 and dom[i, j - 1] != 0
            rin = j < nx and dom[i, j] != 0
            f0 = f1 = f2 = d3 = d4 = 0.0
            lx[i, j] = 1
            if lin and rin:
                hl, hr = h[i, j - 1], h[i, j]
                if _face_lock(
                    hl,
                    hr,
                    z[i, j - 1],
                    z[i, j],
                    c2a[i, j - 1],
                    c2a[i, j],
                    mx[i, j - 1],
                    my[i, j - 1],
                    mx[i, j],
                    my[i, j],
                    dx,
                    code,
                    mu,
                    ru,
                    tauy,
                    rho,
                    g,
                    hmin,
                ):
                    al, ar = a[i, j - 1], a[i, j]
                    fx[i, j, 0] = 0.0
                    fx[i, j, 1] = 0.25 * (al * al * hl + ar * ar * hr)
                    fx[i, j, 2] = 0.0
                    if kvar:
                        fx[i, j, 3], fx[i, j, 4] = _k_parts(
                            0.5, 0.5, hl, al, k[i, j - 1], hr, ar, k[i, j]
                        )
                    continue
                lx[i, j] = 0
                al, ar = a[i, j - 1], a[i, j]
                f0, f1, f2, wl, wr = _face(
                    hl, u[i, j - 1], v[i, j - 1], al, hr, u[i, j], v[i, j], ar, heps
                )
                if kvar:
                    d3, d4 = _k_parts(wl, wr, hl, al, k[i, j - 1], hr, ar, k[i, j])
            elif lin:  # east edge of the domain
                hl, ul, vl, al = h[i, j - 1], u[i, j - 1], v[i, j - 1], a[i, j - 1]
                if outl[i, j - 1] != 0 and ul > 0.0:
                    lx[i, j] = 0
                    f0, f1, f2 = _face(hl, ul, vl, al, hl, ul, vl, al, heps)[:3]
                else:
                    f0, f1, f2 = _face(hl, ul, vl, al, hl, -ul, vl, al, heps)[:3]
                    f0 = 0.0
            elif rin:  # west edge
                hr, ur, vr, ar = h[i, j], u[i, j], v[i, j], a[i, j]
                if outl[i, j] != 0 and ur < 0.0:
                    lx[i, j] = 0
                    f0, f1, f2 = _face(hr, ur, vr, ar, hr, ur, vr, ar, heps)[:3]
                else:
                    f0, f1, f2 = _face(hr, -ur, vr, ar, hr, ur, vr, ar, heps)[:3]
                    f0 = 0.0
            fx[i, j, 0] = f0
            fx[i, j, 1] = f1
            fx[i, j, 2] = f2
            if kvar:
                fx[i, j, 3] = d3
                fx[i, j, 4] = d4
    ja, jb = nx, -1
    if i < ny:
        ja, jb = lo[i], hi[i]
    if i > 0 and lo[i - 1] <= hi[i - 1]:
        ja = min(ja, lo[i - 1])
        jb = max(jb, hi[i - 1])
    for j in range(ja, jb + 1):
        lin = i > 0 and dom[i - 1, j] != 0
        rin = i < ny and dom[i, j] != 0
        f0 = f1 = f2 = d3 = d4 = 0.0
        ly[i, j] = 1
        if lin and rin:
            hl, hr = h[i - 1, j], h[i, j]
            if _face_lock(
                hl,
                hr,
                z[i - 1, j],
                z[i, j],
                c2a[i - 1, j],
                c2a[i, j],
                mx[i - 1, j],
                my[i - 1, j],
                mx[i, j],
                my[i, j],
                dx,
                code,
                mu,
                ru,
                tauy,
                rho,
                g,
                hmin,
            ):
                al, ar = a[i - 1, j], a[i, j]
                fy[i, j, 0] = 0.0
                fy[i, j, 1] = 0.25 * (al * al * hl + ar * ar * hr)
                fy[i, j, 2] = 0.0
                if kvar:
                    fy[i, j, 3], fy[i, j, 4] = _k_parts(
                        0.5, 0.5, hl, al, k[i - 1, j], hr, ar, k[i, j]
                    )
                continue
            ly[i, j] = 0
            al, ar = a[i - 1, j], a[i, j]
            f0, f1, f2, wl, wr = _face(
                hl, v[i - 1, j], u[i - 1, j], al, hr, v[i, j], u[i, j], ar, heps
            )
            if kvar:
                d3, d4 = _k_parts(wl, wr, hl, al, k[i - 1, j], hr, ar, k[i, j])
        elif lin:  # south edge
            hl, ul, vl, al = h[i - 1, j], v[i - 1, j], u[i - 1, j], a[i - 1, j]
            if outl[i - 1, j] != 0 and ul > 0.0:
                ly[i, j] = 0
                f0, f1, f2 = _face(hl, ul, vl, al, hl, ul, vl, al, heps)[:3]
            else:
                f0, f1, f2 = _face(hl, ul, vl, al, hl, -ul, vl, al, heps)[:3]
                f0 = 0.0
        elif rin:  # north edge
            hr, ur, vr, ar = h[i, j], v[i, j], u[i, j], a[i, j]
            if outl[i, j] != 0 and ur < 0.0:
                ly[i, j] = 0
                f0, f1, f2 = _face(hr, ur, vr, ar, hr, ur, vr, ar, heps)[:3]
            else:
                f0, f1, f2 = _face(hr, -ur, vr, ar, hr, ur, vr, ar, heps)[:3]
                f0 = 0.0
        fy[i, j, 0] = f0
        fy[i, j, 1] = f1
        fy[i, j, 2] = f2
        if kvar:
            fy[i, j, 3] = d3
            fy[i, j, 4] = d4
    return 0


@njit(cache=True, error_model="numpy", parallel=True)
def _k_fv_faces(h, u, v, a, k, mx, my, z, c2a, dom, outl, p, dx, fx, fy, lx, ly, rows, lo, hi):
    """HLL fluxes on the faces of the active region: fx[i, j] is the face west of cell
    (i, j) (ny x nx+1 x 5: mass, x momentum, y momentum, then the k-gradient parts of the x
    momentum flux of the west and the east cell, :func:`_k_parts`), fy[i, j] the face north
    of it (ny+1 x nx x 5: mass, y momentum, x momentum, the parts of the north and south
    cell). Walls reflect; outlets are transmissive for outflow; locked faces (module doc)
    carry pressure only."""
    g, hmin = p[_P_G], p[_P_HMIN]
    kvar = p[_P_KA] != 1.0
    code, mu, ru, tauy, rho = int(p[_P_RHEO]), p[_P_MU], p[_P_RU], p[_P_TAUY], p[_P_RHO]
    for i in prange(rows[0], rows[1] + 2):
        _row_faces(
            i,
            h,
            u,
            v,
            a,
            k,
            kvar,
            mx,
            my,
            z,
            c2a,
            dom,
            outl,
            dx,
            fx,
            fy,
            lx,
            ly,
            lo,
            hi,
            code,
            mu,
            ru,
            tauy,
            rho,
            g,
            hmin,
        )
    return 0


@njit(cache=True, error_model="numpy")
def _row_limit(i, h, dom, fx, fy, r, lam, lo, hi):
    """lam = h / (outgoing mass over dt) where a cell of row i would go below zero, else 1."""
    n = 0
    for j in range(lo[i], hi[i] + 1):
        lam[i, j] = 1.0
        if dom[i, j] == 0:
            continue
        out = (
            max(fx[i, j + 1, 0], 0.0)
            + max(-fx[i, j, 0], 0.0)
            + max(fy[i + 1, j, 0], 0.0)
            + max(-fy[i, j, 0], 0.0)
        ) * r
        if out > h[i, j]:
            lam[i, j] = h[i, j] / out if out > 0.0 else 0.0
            n += 1
    return n


@njit(cache=True, error_model="numpy")
def _row_scale(i, dom, fx, fy, lam, lo, hi):
    """Scale the mass flux of row i's faces by lam of their upwind cell; returns the row's
    outflow through open domain faces (mass flux, m^2/s)."""
    ny, nx = dom.shape
    out = 0.0
    if i < ny and lo[i] <= hi[i]:
        for j in range(lo[i], hi[i] + 2):
            lin = j > 0 and dom[i, j - 1] != 0
            rin = j < nx and dom[i, j] != 0
            f = fx[i, j, 0]
            if f > 0.0 and lin:
                f *= lam[i, j - 1]
            elif f < 0.0 and rin:
                f *= lam[i, j]
            fx[i, j, 0] = f
            if lin and not rin:
                out += f
            elif rin and not lin:
                out -= f
    ja, jb = nx, -1
    if i < ny:
        ja, jb = lo[i], hi[i]
    if i > 0 and lo[i - 1] <= hi[i - 1]:
        ja = min(ja, lo[i - 1])
        jb = max(jb, hi[i - 1])
    for j in range(ja, jb + 1):
        lin = i > 0 and dom[i - 1, j] != 0
        rin = i < ny and dom[i, j] != 0
        f = fy[i, j, 0]
        if f > 0.0 and lin:
            f *= lam[i - 1, j]
        elif f < 0.0 and rin:
            f *= lam[i, j]
        fy[i, j, 0] = f
        if lin and not rin:
            out += f
        elif rin and not lin:
            out -= f
    return out


@njit(cache=True, error_model="numpy", parallel=True)
def _k_fv_limit(h, dom, fx, fy, dt, dx, lam, rows, lo, hi, part, has_outlet):
    """Positivity limiter (conservative: each face is scaled once, by its upwind cell's
    factor, so both neighbours see the same flux) and the outflow through open faces
    (``has_outlet``: any open face in the domain; else there is none to add up).
    Returns ``(n_limited_cells, outflow_m3)``."""
    r = dt / dx
    i0, i1 = rows[0], rows[1]
    for i in prange(i0, i1 + 1):
        part[i, 1] = _row_limit(i, h, dom, fx, fy, r, lam, lo, hi)
    n = 0
    for i in range(i0, i1 + 1):
        n += int(part[i, 1])
    if n == 0 and not has_outlet:
        return 0, 0.0
    for i in prange(i0, i1 + 2):
        part[i, 2] = _row_scale(i, dom, fx, fy, lam, lo, hi)
    out = 0.0
    for i in range(i0, i1 + 2):
        out += part[i, 2]
    return n, out * dt * dx


@njit(cache=True, error_model="numpy")
def _row_update(
    i,
    h,
    mx,
    my,
    u,
    v,
    zxa,
    zya,
    c2a,
    k,
    dom,
    g,
    hmin,
    ka,
    kp,
    krelax,
    r,
    dt,
    fx,
    fy,
    lx,
    ly,
    lo,
    hi,
):
    ny, nx = h.shape
    corr = 0.0
    for j in range(lo[i], hi[i] + 1):
        if dom[i, j] == 0:
            continue
        if (
            mx[i, j] == 0.0
            and my[i, j] == 0.0
            and lx[i, j]
            and lx[i, j + 1]
            and ly[i, j]
            and ly[i + 1, j]
        ):
            continue  # at rest with every face locked: static equilibrium holds
        hh = h[i, j]
        hn = hh - r * (fx[i, j + 1, 0] - fx[i, j, 0] + fy[i + 1, j, 0] - fy[i, j, 0])
        ax = mx[i, j] - r * (fx[i, j + 1, 1] - fx[i, j, 1] + fy[i + 1, j, 2] - fy[i, j, 2])
        ay = my[i, j] - r * (fx[i, j + 1, 2] - fx[i, j, 2] + fy[i + 1, j, 1] - fy[i, j, 1])
        if hh >= hmin:
            gc = dt * g * c2a[i, j] * hh
            ax -= gc * zxa[i, j]
            ay -= gc * zya[i, j]
        if ka != 1.0:
            # the fluxes carry the pressure that cancels the k gradient (module doc): add it
            ax += r * (fx[i, j + 1, 3] - fx[i, j, 4])
            ay += r * (fy[i + 1, j, 3] - fy[i, j, 4])
            # sign of div(u) from the neighbours' velocities (walls mirror the cell)
            uc, vc = u[i, j], v[i, j]
            ue = u[i, j + 1] if (j + 1 < nx and dom[i, j + 1] != 0) else uc
            uw = u[i, j - 1] if (j > 0 and dom[i, j - 1] != 0) else uc
            vs_ = v[i + 1, j] if (i + 1 < ny and dom[i + 1, j] != 0) else vc
            vn = v[i - 1, j] if (i > 0 and dom[i - 1, j] != 0) else vc
            k[i, j] = _rankine_relax(ue, uw, vs_, vn, k[i, j], ka, kp, krelax)
        if hn < 0.0:
            corr -= hn
            hn = 0.0
        h[i, j] = hn
        mx[i, j] = ax
        my[i, j] = ay
    return corr


@njit(cache=True, error_model="numpy", parallel=True)
def _k_fv_update(
    h, mx, my, u, v, zxa, zya, c2a, k, dom, p, dx, dt, fx, fy, lx, ly, rows, lo, hi, part
):
    """In-place conservative update from the face fluxes + slope gravity (eqs 4.4-4.6);
    k relaxed to its Rankine target. Returns the volume of round-off negatives zeroed."""
    g, hmin = p[_P_G], p[_P_HMIN]
    ka, kp, krelax = p[_P_KA], p[_P_KP], p[_P_KRELAX]
    r = dt / dx
    i0, i1 = rows[0], rows[1]
    for i in prange(i0, i1 + 1):
        part[i, 3] = _row_update(
            i,
            h,
            mx,
            my,
            u,
            v,
            zxa,
            zya,
            c2a,
            k,
            dom,
            g,
            hmin,
            ka,
            kp,
            krelax,
            r,
            dt,
            fx,
            fy,
            lx,
            ly,
            lo,
            hi,
        )
    corr = 0.0
    for i in range(i0, i1 + 1):
        corr += part[i, 3]
    return corr * dx * dx


@njit(cache=True, error_model="numpy")
def _face(hl, ul, vl, al, hr, ur, vr, ar, heps):
    """HLL flux normal to a face from precomputed wave speeds a (pressure = a^2 h / 2), and the
    weights ``(wl, wr)`` of the two cells' pressures in its normal momentum flux."""
    if hl <= heps and hr <= heps:
        return 0.0, 0.0, 0.0, 0.0, 0.0
    if hl <= heps:
        sl = ur - 2.0 * ar
        sr = ur + ar
    elif hr <= heps:
        sl = ul - al
        sr = ul + 2.0 * al
    else:
        sl = min(ul - al, ur - ar)
        sr = max(ul + al, ur + ar)
    ml, mr = hl * ul, hr * ur
    fl1 = ml * ul + 0.5 * al * al * hl
    fr1 = mr * ur + 0.5 * ar * ar * hr
    if sl >= 0.0:
        return ml, fl1, ml * vl, 1.0, 0.0
    if sr <= 0.0:
        return mr, fr1, mr * vr, 0.0, 1.0
    inv = 1.0 / (sr - sl)
    f0 = (sr * ml - sl * mr + sl * sr * (hr - hl)) * inv
    f1 = (sr * fl1 - sl * fr1 + sl * sr * (mr - ml)) * inv
    f2 = (sr * ml * vl - sl * mr * vr + sl * sr * (hr * vr - hl * vl)) * inv
    return f0, f1, f2, sr * inv, -sl * inv


@njit(cache=True, error_model="numpy")
def _k_parts(wl, wr, hl, al, kl, hr, ar, kr):
    """What each side of a face takes off its normal momentum flux ``wl P_l + wr P_r``
    (``P = a^2 h / 2`` with each cell's own k) so that it sees its own k times the pressures
    of k = 1: ``(wr (P_r - k_l P_r / k_r), wl (P_l - k_r P_l / k_l))`` (module doc)."""
    pl, pr = 0.5 * al * al * hl, 0.5 * ar * ar * hr
    dl = wr * (pr - kl * (pr / kr)) if pr > 0.0 else 0.0
    dr = wl * (pl - kr * (pl / kl)) if pl > 0.0 else 0.0
    return dl, dr


# ---------------------------------------------------------------------------------------------
# resistance + entrainment (cellwise), maxima
# ---------------------------------------------------------------------------------------------
@njit(cache=True, error_model="numpy")
def _resist_fac_sp(code, g, mu, xi, ru, tauy, eta, rho, h, sp, vs2, c2, dt):
    """Factor in [0, 1] scaling the velocity for the semi-implicit basal resistance (the
    laws :func:`voellmy_speed`, :func:`coulomb_speed`, :func:`bingham_speed`) from the
    horizontal speed ``sp`` and the along-slope speed squared ``vs2``."""
    if sp <= 0.0:
        return 0.0
    if code == 0:
        snew = _voellmy_speed(sp, vs2, c2, h, dt, mu, xi, g)
    elif code == 1:
        snew = _coulomb_speed(sp, c2, dt, mu, ru, g)
    else:
        snew = _bingham_speed(sp, vs2, c2, h, dt, tauy, eta, rho)
    return snew / sp


@njit(cache=True, error_model="numpy")
def _row_resist(i, h, mx, my, z, zxa, zya, c2a, csa, e, dom, p, dt, fric, hmax, vmax, ero, lo, hi):
    g, hmin, vmin = p[_P_G], p[_P_HMIN], p[_P_VMIN]
    rho, rhob = p[_P_RHO], p[_P_RHOB]
    code, mu, xi, ru = int(p[_P_RHEO]), p[_P_MU], p[_P_XI], p[_P_RU]
    tauy, eta, cbed, mubed = p[_P_TAUY], p[_P_ETA], p[_P_CBED], p[_P_MUBED]
    inv_rhob, rbr = 1.0 / rhob, rhob / rho
    ent = 0.0
    for j in range(lo[i], hi[i] + 1):
        if dom[i, j] == 0:
            continue
        hh = h[i, j]
        if hh < hmin:
            mx[i, j] = 0.0
            my[i, j] = 0.0
            if hh > hmax[i, j]:
                hmax[i, j] = hh
            continue
        inv = 1.0 / hh
        uu, vv = mx[i, j] * inv, my[i, j] * inv
        zx, zy, c2, cs = zxa[i, j], zya[i, j], c2a[i, j], csa[i, j]
        proj = zx * uu + zy * vv
        sp2 = uu * uu + vv * vv
        vs2 = sp2 + proj * proj
        vs = math.sqrt(vs2)
        # entrainment from the stresses of the state entering the step (explicit)
        if e[i, j] > 0.0 and vs > vmin:
            if code == 0:
                taub = _voellmy_shear(hh, vs, c2, mu, xi, rho, g)
            elif code == 1:
                taub = _coulomb_shear(hh, c2, mu, ru, rho, g)
            else:
                taub = _bingham_shear(hh, vs, cs, tauy, eta)
            taures = _bed_strength(hh, c2, cbed, mubed, rho, g)
            if taub > taures:
                rate = (taub - taures) / (vs * cs)  # kg m^-2 s^-1 per horizontal area
                dz = dt * rate * inv_rhob
                if dz > e[i, j]:
                    dz = e[i, j]
                e[i, j] -= dz
                z[i, j] -= dz
                ero[i, j] += dz
                hnew = hh + dz * rbr
                f = hh / hnew  # entrained mass enters at rest: velocity scales by h/h_new
                hh = hnew
                h[i, j] = hh
                ent += dz
                uu *= f
                vv *= f
                sp2 *= f * f
                vs2 *= f * f
                vs *= f
        fac = 1.0
        if fric:
            sp = math.sqrt(sp2)
            fac = _resist_fac_sp(code, g, mu, xi, ru, tauy, eta, rho, hh, sp, vs2, c2, dt)
            mx[i, j] = uu * fac * hh
            my[i, j] = vv * fac * hh
        if hh > hmax[i, j]:
            hmax[i, j] = hh
        vsn = vs * fac
        if vsn > vmax[i, j]:
            vmax[i, j] = vsn
    return ent


@njit(cache=True, error_model="numpy", parallel=True)
def _k_resist_entrain(
    h, mx, my, z, zxa, zya, c2a, csa, e, dom, p, dx, dt, fric, hmax, vmax, ero, rows, lo, hi, part
):
    """In place over the active region: entrainment on (h, z, e, ero), basal resistance on
    (mx, my) if ``fric``, running maxima of h and of the along-slope speed. Returns the
    entrained bed volume (m^3)."""
    i0, i1 = rows[0], rows[1]
    for i in prange(i0, i1 + 1):
        part[i, 0] = _row_resist(
            i, h, mx, my, z, zxa, zya, c2a, csa, e, dom, p, dt, fric, hmax, vmax, ero, lo, hi
        )
    ent = 0.0
    for i in range(i0, i1 + 1):
        ent += part[i, 0]
    return ent * dx * dx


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
# array-level driver pieces (used by the Field operators and by models.runout.simulate)
# ---------------------------------------------------------------------------------------------
class FlowWork:
    """Reusable work buffers for one grid shape (face fluxes, slopes, primitives, active region).

    It also caches the bed slope of ``z`` (``zx, zy, c2 = cos^2, cs = cos``): computed over the
    whole grid at the first sub-step and recomputed over the active region after a sub-step
    whose :func:`basal_resistance` (given this ``work``) lowered the bed. A caller that changes
    ``z`` in any other way must call :meth:`invalidate_slope` (or use a new ``FlowWork``).

    The active region is kept per row: rows ``rows[0]..rows[1]``, and in row ``i`` the
    columns ``lo[i]..hi[i]``; it starts as the whole grid and each :func:`step_arrays` sets
    it to the wet cells grown by one cell. ``track = False`` makes every sub-step sweep the
    whole grid (for checks).

    Parameters
    ----------
    shape : tuple of int
        ``(rows, columns)`` of the grid.

    Examples
    --------
    >>> w = FlowWork((4, 5))
    >>> w.active_cells(), w.fx.shape, w.slope_ok
    (20, (4, 6, 5), False)
    """

    def __init__(self, shape):
        ny, nx = shape
        self.shape = (ny, nx)
        self.fx = np.zeros((ny, nx + 1, 5))
        self.fy = np.zeros((ny + 1, nx, 5))
        self.lx = np.ones((ny, nx + 1), np.uint8)  # 1 = face locked / wall (no transport)
        self.ly = np.ones((ny + 1, nx), np.uint8)
        self.zx, self.zy, self.c2 = np.zeros(shape), np.zeros(shape), np.ones(shape)
        self.cs = np.ones(shape)
        self.u, self.v, self.wave = np.zeros(shape), np.zeros(shape), np.zeros(shape)
        self.lam = np.ones(shape)
        # active region (rows[0]..rows[1]; row i: columns lo[i]..hi[i]); starts as everything
        self.rows = np.array([0, ny - 1], dtype=np.int64)
        self.lo = np.zeros(ny, dtype=np.int64)
        self.hi = np.full(ny, nx - 1, dtype=np.int64)
        self.ext = np.zeros((ny, 2), dtype=np.int64)
        self.part = np.zeros((ny + 1, 4))  # per-row partial sums (deterministic reductions)
        self.slope_ok = False
        self.track = True  # False: every fv sub-step sweeps the whole grid (for checks)

    def invalidate_slope(self):
        """Mark the cached bed slope stale (recomputed over the whole grid next sub-step).

        Examples
        --------
        >>> w = FlowWork((2, 2))
        >>> w.slope_ok = True
        >>> w.invalidate_slope()
        >>> w.slope_ok
        False
        """
        self.slope_ok = False

    def set_full(self):
        """Make the active region the whole grid.

        Examples
        --------
        >>> w = FlowWork((3, 4))
        >>> w.lo[:] = 2
        >>> w.active_cells()
        6
        >>> w.set_full()
        >>> w.active_cells()
        12
        """
        ny, nx = self.shape
        self.rows[:] = (0, ny - 1)
        self.lo[:] = 0
        self.hi[:] = nx - 1

    def active_cells(self) -> int:
        """Number of cells in the active region (what one sub-step updates).

        Returns
        -------
        int
            Cells in rows ``rows[0]..rows[1]``, columns ``lo[i]..hi[i]``; 0 when empty.

        Examples
        --------
        >>> w = FlowWork((3, 4))
        >>> w.active_cells()
        12
        >>> w.rows[:] = (1, 0)  # no rows
        >>> w.active_cells()
        0
        """
        i0, i1 = int(self.rows[0]), int(self.rows[1])
        if i1 < i0:
            return 0
        return int(np.maximum(self.hi[i0 : i1 + 1] - self.lo[i0 : i1 + 1] + 1, 0).sum())


def _slope(z, dom, dx, work):
    if not work.slope_ok:
        ny = z.shape[0]
        _k_slope_rows(
            z,
            dom,
            dx,
            work.zx,
            work.zy,
            work.c2,
            work.cs,
            np.array([0, ny - 1], dtype=np.int64),
            work.lo,
            work.hi,
            True,
        )
        work.slope_ok = True


def step_arrays(h, mx, my, z, k, dom, outl, p, dx, dt_limit, cfl, work):
    """Advance fv transport by one CFL sub-step of at most ``dt_limit``, IN PLACE (arrays).

    The array-level core of :func:`flow_step` (eqs 4.4-4.6: HLL fluxes, slope gravity, earth
    pressure), with ``dt = min(cfl dx / max(|u| + |v| + 2 sqrt(k g h cos)), dt_limit)``. Uses
    the cached bed slope of ``z`` in ``work`` (see :class:`FlowWork`); the resistance step of
    the same sub-step (:func:`basal_resistance`) reuses it on the active region.

    Parameters
    ----------
    h, mx, my : numpy.ndarray
        Flow thickness (m) and momenta ``h u``, ``h v`` (m^2/s), float64, updated in place.
    z : numpy.ndarray
        Bed elevation (m), float64.
    k : numpy.ndarray
        Earth-pressure coefficient per cell, float64, relaxed in place.
    dom, outl : numpy.ndarray
        Flow domain and outlet cells (uint8, 1 inside / open), the grid's shape.
    p : numpy.ndarray
        The packed constants, :meth:`FlowParams.rheo_array`.
    dx : float
        Cell size (m).
    dt_limit : float
        Longest admissible step (s).
    cfl : float
        Courant number, (0, 0.5].
    work : FlowWork
        Buffers for this grid shape, kept between calls.

    Returns
    -------
    dt : float
        The step taken (s); 0 when nothing can flow.
    outflow_m3 : float
        Volume that left through the outlet cells' open faces (m^3).
    correction_m3 : float
        Volume of the round-off negatives set to zero (m^3).
    n_limited : int
        Number of cells whose outgoing fluxes were scaled down to keep ``h >= 0``.

    Examples
    --------
    A 20 m column on a flat bed spreads to its four neighbours, conserving mass:

    >>> import math
    >>> import numpy as np
    >>> h = np.zeros((5, 5))
    >>> h[2, 2] = 20.0
    >>> mx, my, z, k = np.zeros_like(h), np.zeros_like(h), np.zeros_like(h), np.ones_like(h)
    >>> dom, outl = np.ones(h.shape, np.uint8), np.zeros(h.shape, np.uint8)
    >>> p = FlowParams()
    >>> dt, out, corr, nlim = step_arrays(h, mx, my, z, k, dom, outl, p.rheo_array(), 10.0,
    ...                                   1.0, p.cfl, FlowWork(h.shape))
    >>> round(dt, 9) == round(0.45 * 10.0 / (2 * math.sqrt(9.81 * 20.0)), 9)
    True
    >>> float(h.sum()), int((h > 0).sum()), out, corr
    (20.0, 5, 0.0, 0.0)
    """
    fx, fy = work.fx, work.fy
    zx, zy, c2 = work.zx, work.zy, work.c2
    _slope(z, dom, dx, work)
    part = work.part
    amax = _k_prim(
        h,
        mx,
        my,
        k,
        c2,
        dom,
        p,
        work.u,
        work.v,
        work.wave,
        work.rows,
        work.lo,
        work.hi,
        work.ext,
        part,
    )
    if amax <= 0.0 or work.rows[1] < work.rows[0]:
        return 0.0, 0.0, 0.0, 0
    if not work.track:
        work.set_full()
    dt = min(cfl * dx / amax, dt_limit)
    rows, lo, hi = work.rows, work.lo, work.hi
    _k_fv_faces(
        h,
        work.u,
        work.v,
        work.wave,
        k,
        mx,
        my,
        z,
        c2,
        dom,
        outl,
        p,
        dx,
        fx,
        fy,
        work.lx,
        work.ly,
        rows,
        lo,
        hi,
    )
    nlim, outflow = _k_fv_limit(
        h, dom, fx, fy, dt, dx, work.lam, rows, lo, hi, part, bool(outl.any())
    )
    corr = _k_fv_update(
        h,
        mx,
        my,
        work.u,
        work.v,
        zx,
        zy,
        c2,
        k,
        dom,
        p,
        dx,
        dt,
        fx,
        fy,
        work.lx,
        work.ly,
        rows,
        lo,
        hi,
        part,
    )
    return dt, outflow, corr, nlim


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


def _check_grids(*fields):
    g = fields[0][1].grid
    for name, f in fields[1:]:
        g.check_same(f.grid, f"{fields[0][0]} and {name}")


def flow_step(h, mx, my, z, k, dt_limit, params: FlowParams, domain=None, outlet=None, work=None):
    """One CFL-limited fv transport sub-step of eqs 4.4-4.6, IN PLACE on ``h, mx, my, k``.

    HLL mass and momentum fluxes, slope gravity and earth pressure; the resistance and
    entrainment follow in :func:`basal_resistance`. The step is
    ``dt = min(cfl dx / max(|u| + |v| + 2 sqrt(k g h cos)), dt_limit)``. Returns
    ``(dt, outflow_m3, correction_m3)``; ``dt = 0`` when no cell holds flow. In place (unlike
    PCRaster's value semantics) because this is the solver's inner loop; ``work`` is a
    :class:`FlowWork` kept between calls (it tracks the active region and caches the bed
    slope).

    Parameters
    ----------
    h, mx, my : Field
        Flow thickness (m) and momenta ``h u``, ``h v`` (m^2/s), updated in place.
    z : Field
        Bed elevation (m).
    k : Field
        Earth-pressure coefficient per cell, relaxed in place.
    dt_limit : float
        Longest admissible step (s), e.g. the time to the next report.
    params : FlowParams
        The run's constants.
    domain : Field or array_like, optional
        Flow domain, nonzero inside (default the whole grid).
    outlet : Field or array_like, optional
        Cells where flow leaves the map (nonzero), counted in ``outflow_m3``.
    work : FlowWork, optional
        State kept between calls (active region, cached bed slope).

    Returns
    -------
    dt : float
        The step taken (s); 0 when no cell holds flow.
    outflow_m3 : float
        Volume that left through the outlet (m^3).
    correction_m3 : float
        Volume added or removed by the positivity correction (m^3).

    Examples
    --------
    No flow, no step:

    >>> import numpy as np
    >>> from maplang import Field, Grid
    >>> g = Grid.from_origin(0.0, 30.0, 10.0, (3, 3))
    >>> zero = Field.full(0.0, g)
    >>> h, mx, my, k = zero.copy(), zero.copy(), zero.copy(), Field.full(1.0, g)
    >>> flow_step(h, mx, my, zero, k, 1.0, FlowParams())
    (0.0, 0.0, 0.0)
    """
    _check_grids(("h", h), ("mx", mx), ("my", my), ("z", z), ("k", k))
    dom = _dom(domain, h)
    outl = np.zeros_like(dom) if outlet is None else _dom(outlet, h)
    work = work or FlowWork(h.shape)
    dt, out, corr, _ = step_arrays(
        _arr(h, "h"),
        _arr(mx, "mx"),
        _arr(my, "my"),
        _arr(z, "z"),
        _arr(k, "k"),
        dom,
        outl,
        params.rheo_array(),
        h.grid.cellsize,
        float(dt_limit),
        params.cfl,
        work,
    )
    return dt, out, corr


def basal_resistance(
    h,
    mx,
    my,
    z,
    erodible,
    erosion,
    hmax,
    vmax,
    dt,
    params: FlowParams,
    domain=None,
    friction=True,
    work=None,
) -> float:
    """Basal resistance (Table 2.1) and entrainment (eqs 4.2-4.3) over ``dt``, IN PLACE.

    Updates ``h`` (entrained mass), ``mx, my`` (resistance), ``z`` and ``erodible`` (bed
    lowered), ``erosion`` (cumulative bed lowering), ``hmax``/``vmax`` (running maxima) and
    returns the entrained bed volume (m^3). In place for the same reason as
    :func:`flow_step`. ``friction=False`` skips the resistance (entrainment and maxima
    only). ``work``: the :class:`FlowWork` of the preceding
    :func:`flow_step`, whose bed slope and active region are reused (the bed lowered by
    this sub-step's erosion enters the slope at the next sub-step); without it the slope is
    computed and the whole grid is treated.

    Parameters
    ----------
    h, mx, my : Field
        Flow thickness (m) and momenta (m^2/s), updated in place.
    z, erodible : Field
        Bed elevation (m) and erodible depth left (m), lowered in place.
    erosion : Field
        Cumulative bed lowering (m), updated in place.
    hmax, vmax : Field
        Running maxima of thickness (m) and along-slope speed (m/s), updated in place.
    dt : float
        The sub-step (s), as returned by :func:`flow_step`.
    params : FlowParams
        The run's constants.
    domain : Field or array_like, optional
        Flow domain, nonzero inside (default the whole grid).
    friction : bool, optional
        Apply the resistance (default True); False: entrainment and maxima only.
    work : FlowWork, optional
        State of the preceding :func:`flow_step`.

    Returns
    -------
    float
        Bed volume entrained over ``dt`` (m^3).

    Examples
    --------
    Flow at rest entrains nothing, and the maxima record the thickness:

    >>> import numpy as np
    >>> from maplang import Field, Grid
    >>> g = Grid.from_origin(0.0, 20.0, 10.0, (2, 2))
    >>> h = Field.from_numpy(np.array([[1.0, 0.0], [0.0, 0.0]]), like=g)
    >>> zero = Field.full(0.0, g)
    >>> mx, my, z, erosion = zero.copy(), zero.copy(), zero.copy(), zero.copy()
    >>> hmax, vmax, erodible = zero.copy(), zero.copy(), Field.full(5.0, g)
    >>> basal_resistance(h, mx, my, z, erodible, erosion, hmax, vmax, 0.1, FlowParams())
    0.0
    >>> hmax.values.tolist()
    [[1.0, 0.0], [0.0, 0.0]]
    """
    _check_grids(
        ("h", h),
        ("mx", mx),
        ("my", my),
        ("z", z),
        ("erodible", erodible),
        ("erosion", erosion),
        ("hmax", hmax),
        ("vmax", vmax),
    )
    dom = _dom(domain, h)
    za = _arr(z, "z")
    if work is None:
        work = FlowWork(h.shape)
    _slope(za, dom, h.grid.cellsize, work)
    ent = _k_resist_entrain(
        _arr(h, "h"),
        _arr(mx, "mx"),
        _arr(my, "my"),
        za,
        work.zx,
        work.zy,
        work.c2,
        work.cs,
        _arr(erodible, "erodible"),
        dom,
        params.rheo_array(),
        h.grid.cellsize,
        float(dt),
        bool(friction),
        _arr(hmax, "hmax"),
        _arr(vmax, "vmax"),
        _arr(erosion, "erosion"),
        work.rows,
        work.lo,
        work.hi,
        work.part,
    )
    if ent > 0.0:  # the bed moved: refresh its slope where it can have changed
        _k_slope_rows(
            za,
            dom,
            h.grid.cellsize,
            work.zx,
            work.zy,
            work.c2,
            work.cs,
            work.rows,
            work.lo,
            work.hi,
            False,
        )
    return ent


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


def flow_speed(h, mx, my, z, params: FlowParams, domain=None, work=None):
    """Along-slope flow speed ``|v|`` (m/s) as a Field, and its maximum.

    ``work``: a :class:`FlowWork` whose cached bed slope is reused (else it is computed).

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
    work : FlowWork, optional
        State of the preceding :func:`flow_step`, whose cached bed slope is reused.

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
    vm, _ = _speed_energy(h, mx, my, z, params, domain, work, out)
    return _wrap(out, h), vm


def kinetic_energy(h, mx, my, z, params: FlowParams, domain=None, work=None) -> float:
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
    work : FlowWork, optional
        State of the preceding :func:`flow_step`, whose cached bed slope is reused.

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
    _, ke = _speed_energy(h, mx, my, z, params, domain, work, out)
    return ke * params.rho * h.grid.cellarea


def speed_and_energy(h, mx, my, z, params: FlowParams, domain=None, work=None):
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
    work : FlowWork, optional
        State of the preceding :func:`flow_step`, whose cached bed slope is reused.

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
    vm, ke = _speed_energy(h, mx, my, z, params, domain, work, out)
    return _wrap(out, h), vm, ke * params.rho * h.grid.cellarea


def _speed_energy(h, mx, my, z, params, domain, work, out):
    dom = _dom(domain, h)
    if work is not None and work.slope_ok:
        zx, zy = work.zx, work.zy
    else:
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
