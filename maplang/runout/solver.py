"""State, time stepping and function entry point of one runout simulation.

:class:`RunoutSolver` holds the state as Fields (``h`` vertical thickness m, ``mx, my``
horizontal momentum per unit density m^2/s, bed ``z`` m, erodible depth ``e`` m, earth-pressure
coefficient ``k``, running maxima, erosion) and does the bookkeeping a scheme does not: the
master steps of ``dt_report`` s split into CFL sub-steps, the mass balance
(:mod:`~maplang.runout.balance`), the stopping rules (:mod:`~maplang.runout.stopping`) and the
results. The physics of a sub-step is a *scheme*: a function ``substep(solver, dt_limit) ->
(dt, outflow_m3, correction_m3, entrained_bed_m3)`` updating the state in place. ``fv`` is
:func:`maplang.runout.fv.fv_substep`; ``massmov2d`` is the map-algebra script
``models/runout.py``, which passes its sub-step in ``schemes``.

:func:`simulate` runs one simulation without file I/O (the Monte Carlo entry point).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..field import Field, ValueScale
from ..grid import Grid
from ..ops.shallow_flow import FlowParams, FlowWork, flow_speed, flow_volume, speed_and_energy
from .balance import MassBalance
from .fv import fv_substep
from .inputs import RunoutInputError, prepare_inputs
from .stopping import StopRule

__all__ = ["RunoutResult", "RunoutSolver", "simulate"]

SCHEMES = ("massmov2d", "fv")


@dataclass
class RunoutResult:
    """Outputs of :func:`simulate` (arrays on the DEM grid, NaN off the flow domain):
    ``h_max``, ``v_max`` (max along-slope speed), ``h_final``, ``deposit`` (final thickness
    where at rest, ``|v| < max(stop_speed, 1e-9)``), ``erosion`` (bed lowering, m),
    ``dem_final`` (eroded bed + final thickness), ``dod`` (``dem_final - dem``)."""

    grid: Grid
    h_max: np.ndarray
    v_max: np.ndarray
    h_final: np.ndarray
    deposit: np.ndarray
    erosion: np.ndarray
    dem_final: np.ndarray
    dod: np.ndarray
    t: float
    n_substeps: int
    mass_balance: list = field(default_factory=list)
    points: dict = field(default_factory=dict)
    stop_reason: str = ""  # "speed", "energy", "t_end" or "callback"

    def map(self, name: str) -> Field:
        """Output ``name`` (``"h_max"``, ``"v_max"``, ``"h_final"``, ``"deposit"``,
        ``"erosion"``, ``"dem_final"``, ``"dod"``) as a scalar Field on :attr:`grid`, MV off
        the flow domain."""
        return Field.from_numpy(getattr(self, name), like=self.grid)

    @property
    def max_rel_mass_error(self) -> float:
        return max((abs(r["rel_error"]) for r in self.mass_balance), default=0.0)


def _check_number(name, v, ok, what):
    if not (isinstance(v, int | float) and math.isfinite(v) and ok):
        raise RunoutInputError(f"parameter {name} must be {what}, got {v!r}")


class RunoutSolver:
    """State and time stepping of one runout simulation.

    ``release_in_dem``: the DEM is a pre-event surface that already holds the release mass
    (a landslide scar), so the bed under the release is ``dem - release``; the DoD is always
    taken against the DEM as given. ``schemes``: ``{name: substep}`` adding schemes to ``fv``.
    """

    def __init__(
        self,
        dem: Field,
        release,
        erodible=0.0,
        outlet=None,
        scheme="massmov2d",
        t_end=300.0,
        stop_speed=0.01,
        dt_report=1.0,
        dt_max=None,
        release_in_dem=False,
        stop_energy=0.01,
        schemes=None,
        **params,
    ):
        available = {"fv": fv_substep, **(schemes or {})}
        if scheme not in SCHEMES:
            raise RunoutInputError(f"scheme must be one of {SCHEMES}, got {scheme!r}")
        if scheme not in available:
            raise RunoutInputError(
                f"scheme {scheme!r} is the map-algebra script "
                "models/runout.py: run it or call its simulate()"
            )
        self.substep_fn = available[scheme]
        _check_number("t_end", t_end, t_end > 0, "> 0")
        _check_number("stop_speed", stop_speed, stop_speed >= 0, ">= 0")
        _check_number("dt_report", dt_report, dt_report > 0, "> 0")
        _check_number("stop_energy", stop_energy, 0 <= stop_energy < 1, "in [0, 1)")
        try:
            self.p = FlowParams(**params)
        except ValueError as exc:
            raise RunoutInputError(str(exc)) from exc
        z, h0, e0, dom, outl = prepare_inputs(dem, release, erodible, outlet)
        self.grid = dem.grid
        self.dx = self.grid.cellsize
        self.scheme, self.t_end, self.stop_speed = scheme, float(t_end), float(stop_speed)
        self.dt_report = float(dt_report)
        self.dt_max = math.inf if dt_max is None else float(dt_max)
        self.dom, self.outlet = dom, outl
        f = lambda a: Field(np.ascontiguousarray(a, dtype=np.float64), self.grid, ValueScale.SCALAR)
        self.z0 = z.copy()  # the surface the DoD is taken against
        if release_in_dem:  # the DEM's surface is the top of the release mass: bed below it
            z = z - h0
        self.z, self.h, self.e = f(z), f(h0), f(e0)
        self.mx, self.my = f(np.zeros_like(h0)), f(np.zeros_like(h0))
        self.k = f(np.ones_like(h0))
        self.erosion, self.vmax = f(np.zeros_like(h0)), f(np.zeros_like(h0))
        self.hmax = f(h0.copy())
        self.work = FlowWork(h0.shape)
        self.track = True  # False: every sub-step sweeps the whole grid (for checks)
        self.active_cells = h0.size  # cells the last sub-step updated
        self.t, self.n_sub = 0.0, 0
        self.balance = MassBalance(flow_volume(self.h, dom), self.p.rho, self.p.rho_bed)
        self.rule = StopRule(self.stop_speed, float(stop_energy), self.t_end)
        self.records: list[dict] = []
        self.stopped = False
        self.stop_reason = ""

    # totals of the balance, for callers and tests
    v_initial = property(lambda self: self.balance.initial)
    entrained = property(lambda self: self.balance.entrained)
    outflow = property(lambda self: self.balance.outflow)
    correction = property(lambda self: self.balance.correction)

    def substep(self, dt_limit: float) -> float:
        """One CFL sub-step of at most ``dt_limit`` s; returns the step (0: nothing flows)."""
        dt, out, corr, ent = self.substep_fn(self, min(dt_limit, self.dt_max))
        if dt == 0.0:
            return 0.0
        self.balance.add(ent, out, corr)
        self.t += dt
        self.n_sub += 1
        return dt

    def advance(self, t_target: float) -> None:
        """Sub-step until ``t_target`` (s); a state where nothing flows jumps to it."""
        while self.t < t_target - 1e-12:
            if self.substep(t_target - self.t) == 0.0:
                self.t = t_target
                break

    def volume(self) -> float:
        return flow_volume(self.h, self.dom)

    def record(self) -> dict:
        """Append and return the mass balance, the largest speed and the kinetic energy."""
        _, vmax, ke = speed_and_energy(self.h, self.mx, self.my, self.z, self.p, self.dom)
        self.rule.observe(ke)
        rec = self.balance.record(self.t, self.n_sub, self.volume())
        rec.update(max_speed=vmax, kinetic_energy=ke, kinetic_energy_peak=self.rule.ke_peak)
        self.records.append(rec)
        return rec

    def master_step(self) -> dict:
        """Advance one report interval (or to t_end); record the balance; apply stopping."""
        self.advance(min(self.t + self.dt_report, self.t_end))
        rec = self.record()
        self.stop_reason = self.rule.check(self.t, rec["max_speed"], rec["kinetic_energy"])
        self.stopped = bool(self.stop_reason)
        return rec

    def speed(self) -> Field:
        """Along-slope speed (m/s) as a Field."""
        return flow_speed(self.h, self.mx, self.my, self.z, self.p, self.dom)[0]

    def result(self, points=None) -> RunoutResult:
        off = self.dom == 0
        nan = lambda a: np.where(off, np.nan, a)
        h = self.h.to_numpy()
        rest = self.speed().to_numpy() < max(self.stop_speed, 1e-9)
        z = self.z.to_numpy()
        return RunoutResult(
            grid=self.grid,
            h_max=nan(self.hmax.to_numpy()),
            v_max=nan(self.vmax.to_numpy()),
            h_final=nan(h),
            deposit=nan(np.where(rest, h, 0.0)),
            erosion=nan(self.erosion.to_numpy()),
            dem_final=nan(z + h),
            dod=nan(z + h - self.z0),
            t=self.t,
            n_substeps=self.n_sub,
            mass_balance=list(self.records),
            points=points or {},
            stop_reason=self.stop_reason,
        )


def simulate(
    dem, release, erodible=0.0, params=None, outlet=None, points=None, callback=None, schemes=None
) -> RunoutResult:
    """Run one runout simulation without file I/O; the Monte Carlo entry point.

    dem: Field (or 2-D array with ``params['cellsize']``); release: thickness Field/array (m);
    erodible: depth Field/array/number (m); params: :class:`RunoutSolver` keywords
    (``scheme``, ``t_end``, ``stop_speed``, ``stop_energy``, ``dt_report``) and the
    :class:`~maplang.ops.shallow_flow.FlowParams` names (``rheology``, ``xi``, ``delta``,
    ``phi_int``, ``rho``, ``rho_bed``, ``tau_y``, ``eta``, ``r_u``, ``phi_bed``, ``c_bed``,
    ...). points: ``{name: (row, col)}`` for time series of h and |v| at every master step.
    callback(solver, record) is called after each master step; it may end the run by setting
    ``solver.stopped = True`` (``stop_reason`` "callback"). schemes: see :class:`RunoutSolver`.
    """
    params = dict(params or {})
    if not isinstance(dem, Field):
        cs = params.pop("cellsize", None)
        if cs is None:
            raise RunoutInputError("dem given as an array needs params['cellsize'] (m)")
        dem = Field.from_numpy(
            np.asarray(dem, float), like=Grid.from_origin(0.0, 0.0, cs, np.shape(dem), crs=None)
        )
    solver = RunoutSolver(dem, release, erodible, outlet, schemes=schemes, **params)
    series = {name: [] for name in (points or {})}
    solver.record()
    while not solver.stopped:
        rec = solver.master_step()
        if points:
            sp = solver.speed().values
            for name, (r, c) in points.items():
                series[name].append((solver.t, float(solver.h.values[r, c]), float(sp[r, c])))
        if callback is not None:
            callback(solver, rec)
    if not solver.stop_reason:  # the callback set solver.stopped
        solver.stop_reason = "callback"
    return solver.result(series)
