"""The one declaration of the runout model's parameters (thesis 4.4).

:class:`RunoutParameters` is a mixin of :class:`~maplang.Parameter` declarations: the runout
model (``models/runout.py``) and its Monte Carlo (``models/runout_mc.py``) both derive from it,
the latter adding only distributions and Monte Carlo options. ``erodible`` and ``points``
are read with ``self.readparameter(name, dem)``. :data:`SOLVER_KEYS` are the names
:func:`maplang.runout.simulate` takes in ``params``.
"""

from __future__ import annotations

from ..framework import MapOrNumber, Parameter, Points

__all__ = ["RunoutParameters", "SOLVER_KEYS", "solver_params"]


class RunoutParameters:
    """Inputs, rheology, entrainment, numerics and stopping of one runout simulation.

    A mixin: a model class derives from it (and from a framework model class) to get these
    :class:`~maplang.Parameter` declarations; each attribute's ``help`` gives its meaning.

    Parameters
    ----------
    None
        The class has no constructor arguments; values come from the model's parameter file
        and command line.

    Returns
    -------
    None

    Examples
    --------
    >>> RunoutParameters.xi.default, RunoutParameters.delta.default
    (250.0, 34.0)
    >>> RunoutParameters.scheme.default
    'massmov2d'
    """

    dem = Parameter("dem.tif", help="pre-event DEM raster (projected CRS, metres, square cells)")
    release = Parameter(
        "release.tif",
        help="release thickness raster (m), or a polygon file "
        "(.shp/.gpkg/.geojson) filled with release_thickness",
    )
    release_thickness = Parameter(
        0.0, unit="m", range=(0.0, None), help="thickness inside release polygons"
    )
    release_normal = Parameter(
        False,
        help="release thickness is measured normal to the slope (AvaFrame's convention): "
        "the vertical thickness is release / cos(slope)",
    )
    erodible = MapOrNumber(
        0.0, unit="m", range=(0.0, None), help="erodible-layer depth: a raster or one number"
    )
    release_in_dem = Parameter(
        False,
        help="the DEM surface includes the release mass (a "
        "pre-event DEM): the bed under it is dem - release",
    )
    points = Points(
        "",
        help="named points 'name:x:y;...' (map coordinates): the runout model "
        "writes time series of h and v there, the Monte Carlo the per-sample "
        "maxima at D and R",
    )
    outlet = Parameter("", help="raster (non-zero = open boundary) or 'edges'; empty = closed")
    scheme = Parameter(
        "massmov2d",
        choices=("massmov2d", "fv"),
        help="numerical scheme (fv: the one meeting the analytic tolerances)",
    )
    rheology = Parameter(
        "voellmy", choices=("voellmy", "coulomb", "bingham"), help="basal resistance law"
    )
    xi = Parameter(250.0, unit="m/s2", range=(1e-9, None), help="Voellmy turbulence coefficient")
    delta = Parameter(34.0, unit="deg", range=(0.0, 89.999), help="basal friction angle")
    phi_int = Parameter(
        35.0,
        unit="deg",
        range=(0.0, 89.999),
        help="internal friction angle (Rankine k; 0 = hydrostatic k = 1)",
    )
    rho = Parameter(2000.0, unit="kg/m3", range=(1e-9, None), help="flow density")
    rho_bed = Parameter(2000.0, unit="kg/m3", range=(1e-9, None), help="erodible-bed density")
    tau_y = Parameter(1000.0, unit="Pa", range=(0.0, None), help="Bingham yield stress")
    eta = Parameter(100.0, unit="Pa s", range=(1e-12, None), help="Bingham viscosity")
    r_u = Parameter(0.0, range=(0.0, 0.999), help="pore-pressure ratio (Coulomb)")
    phi_bed = Parameter(
        -1.0,
        unit="deg",
        range=(-1.0, 89.999),
        help="bed friction angle for tau_res (negative: same as delta)",
    )
    c_bed = Parameter(0.0, unit="Pa", range=(0.0, None), help="bed cohesion for tau_res")
    v_min = Parameter(0.1, unit="m/s", range=(1e-9, None), help="no entrainment below this speed")
    h_min = Parameter(1e-3, unit="m", range=(1e-12, None), help="thinner cells carry no momentum")
    t_end = Parameter(300.0, unit="s", range=(1e-9, None), help="simulated time limit")
    stop_speed = Parameter(
        0.01, unit="m/s", range=(0.0, None), help="stop when every speed is below this (0 disables)"
    )
    stop_energy = Parameter(
        0.01,
        range=(0.0, 0.999),
        help="stop when the kinetic energy is below this fraction of its "
        "peak (0 disables; AvaFrame com1DFA's stopCrit)",
    )
    dt_report = Parameter(1.0, unit="s", range=(1e-9, None), help="master step (balance log)")
    cfl = Parameter(0.45, range=(1e-3, 0.5), help="Courant number of the sub-steps")
    smoothing = Parameter(
        0.2,
        range=(0.0, 1.0),
        help="massmov2d: weight f of the Lax-type "
        "smoothing per sub-step (docs/runout.md: accuracy)",
    )


#: parameter names passed on to :func:`maplang.runout.simulate`
SOLVER_KEYS = (
    "scheme",
    "rheology",
    "xi",
    "delta",
    "phi_int",
    "rho",
    "rho_bed",
    "tau_y",
    "eta",
    "r_u",
    "phi_bed",
    "c_bed",
    "v_min",
    "h_min",
    "t_end",
    "stop_speed",
    "stop_energy",
    "dt_report",
    "cfl",
    "smoothing",
    "release_in_dem",
    "release_normal",
)


def solver_params(model) -> dict:
    """``params`` of :func:`~maplang.runout.simulate` from a model's current values
    (``phi_bed < 0`` means: the same as ``delta``).

    Parameters
    ----------
    model : object
        Anything with an attribute for each name in :data:`SOLVER_KEYS` (a model deriving from
        :class:`RunoutParameters`).

    Returns
    -------
    dict
        ``{name: value}`` for :data:`SOLVER_KEYS`; a negative ``phi_bed`` becomes ``None``.

    Examples
    --------
    >>> from types import SimpleNamespace
    >>> m = SimpleNamespace(**{k: 1.0 for k in SOLVER_KEYS})
    >>> m.phi_bed = -1.0
    >>> p = solver_params(m)
    >>> p["phi_bed"] is None, p["xi"], len(p) == len(SOLVER_KEYS)
    (True, 1.0, True)
    """
    p = {k: getattr(model, k) for k in SOLVER_KEYS}
    if p["phi_bed"] < 0:
        p["phi_bed"] = None
    return p
