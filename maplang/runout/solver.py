"""State, time stepping and function entry point of one runout simulation.

:class:`RunoutSolver` holds the state as Fields (``h`` vertical thickness m, ``mx, my``
horizontal momentum per unit density m^2/s, bed ``z`` m, erodible depth ``e`` m, earth-pressure
coefficient ``k``, running maxima, erosion) and does the bookkeeping a scheme does not: the
master steps of ``dt_report`` s split into CFL sub-steps, the mass balance
(:mod:`~maplang.runout.balance`), the stopping rules (:mod:`~maplang.runout.stopping`) and the
results. The physics of a sub-step is a *scheme*: a function ``substep(solver, dt_limit) ->
(dt, outflow_m3, correction_m3, entrained_bed_m3)`` updating the state in place. Both schemes,
``massmov2d`` and ``fv``, are map algebra in the model script ``models/runout.py``, which
passes its sub-steps in ``schemes``.

:func:`simulate` runs one simulation without file I/O (the Monte Carlo entry point).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..field import Field, ValueScale
from ..grid import Grid
from ..ops.shallow_flow import FlowParams, flow_speed, flow_volume, speed_and_energy
from .balance import MassBalance
from .inputs import RunoutInputError, prepare_inputs
from .region import wet_spans
from .stopping import StopRule

__all__ = ["RunoutResult", "RunoutSolver", "simulate"]

SCHEMES = ("massmov2d", "fv")


@dataclass
class RunoutResult:
    """Outputs of :func:`simulate` (arrays on the DEM grid, NaN off the flow domain):
    ``h_max``, ``v_max`` (max along-slope speed), ``h_final``, ``deposit`` (final thickness
    where at rest, ``|v| < max(stop_speed, 1e-9)``), ``erosion`` (bed lowering, m),
    ``dem_final`` (eroded bed + final thickness), ``dod`` (``dem_final - dem``).

    Parameters
    ----------
    grid : Grid
        The DEM's grid.
    h_max, v_max, h_final, deposit, erosion, dem_final, dod : numpy.ndarray
        Output maps (m, m/s), as above.
    t : float
        Simulated time at the end (s).
    n_substeps : int
        Sub-steps taken.
    mass_balance : list of dict
        One :meth:`RunoutSolver.record` per master step.
    points : dict
        ``{name: [(t, h, |v|), ...]}`` time series at the requested points.
    stop_reason : str
        ``"speed"``, ``"energy"``, ``"t_end"`` or ``"callback"``.

    Examples
    --------
    >>> import numpy as np
    >>> from maplang.grid import Grid
    >>> a = np.zeros((2, 2))
    >>> r = RunoutResult(Grid.from_origin(0.0, 20.0, 10.0, (2, 2)), *[a] * 7, t=5.0,
    ...                  n_substeps=12, mass_balance=[{"rel_error": -1e-9}])
    >>> r.max_rel_mass_error, r.map("h_max").to_numpy().shape
    (1e-09, (2, 2))
    """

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
        the flow domain.

        Parameters
        ----------
        name : str
            One of the output array names above.

        Returns
        -------
        Field
            Scalar Field on :attr:`grid`.

        Examples
        --------
        >>> import numpy as np
        >>> from maplang.grid import Grid
        >>> a = np.array([[1.0, np.nan]])
        >>> r = RunoutResult(Grid.from_origin(0.0, 10.0, 10.0, (1, 2)), *[a] * 7, t=0.0,
        ...                  n_substeps=0)
        >>> r.map("deposit").to_numpy()
        array([[ 1., nan]])
        """
        return Field.from_numpy(getattr(self, name), like=self.grid)

    @property
    def max_rel_mass_error(self) -> float:
        """Largest ``|rel_error|`` of the mass balance over the master steps (0 if none).

        Returns
        -------
        float

        Examples
        --------
        >>> import numpy as np
        >>> from maplang.grid import Grid
        >>> a = np.zeros((1, 1))
        >>> r = RunoutResult(Grid.from_origin(0.0, 10.0, 10.0, (1, 1)), *[a] * 7, t=0.0,
        ...                  n_substeps=0, mass_balance=[{"rel_error": 2e-6}, {"rel_error": -3e-6}])
        >>> r.max_rel_mass_error
        3e-06
        """
        return max((abs(r["rel_error"]) for r in self.mass_balance), default=0.0)


def _check_number(name, v, ok, what):
    if not (isinstance(v, int | float) and math.isfinite(v) and ok):
        raise RunoutInputError(f"parameter {name} must be {what}, got {v!r}")


class RunoutSolver:
    """State and time stepping of one runout simulation.

    ``release_in_dem``: the DEM is a pre-event surface that already holds the release mass
    (a landslide scar), so the bed under the release is ``dem - release``; the DoD is always
    taken against the DEM as given. ``schemes``: ``{name: substep}``, the sub-steps of the model
    script (``models/runout.py``'s ``SCHEMES``); a solver without its scheme's sub-step can be
    built and inspected but not stepped.

    Parameters
    ----------
    dem : Field
        DEM (m) on a projected grid with square cells.
    release : Field or numpy.ndarray
        Release thickness (m).
    erodible : Field, numpy.ndarray or float
        Erodible-layer depth (m).
    outlet : Field, numpy.ndarray or None
        Open-boundary mask (non-zero = open); ``None`` = closed.
    scheme : str
        ``"massmov2d"`` or ``"fv"``.
    t_end, dt_report : float
        Simulated time limit and master step (s), > 0.
    stop_speed : float
        Speed stopping threshold (m/s), >= 0 (0 disables).
    dt_max : float or None
        Upper bound on a sub-step (s); ``None`` = no bound.
    release_in_dem : bool
        The DEM surface holds the release mass.
    release_normal : bool
        ``release`` is the slope-normal thickness (AvaFrame's convention), converted to the
        vertical ``release / cos(slope)`` (:func:`~maplang.runout.inputs.prepare_inputs`).
    stop_energy : float
        Energy stopping fraction in [0, 1) (0 disables).
    schemes : dict or None
        ``{name: substep(solver, dt_limit)}`` functions (the model script's).
    **params
        :class:`~maplang.ops.shallow_flow.FlowParams` names (``rheology``, ``xi``, ...).

    Raises
    ------
    RunoutInputError
        An unknown scheme, a parameter out of range, or inputs that do not fit the DEM.

    Examples
    --------
    Construction only; stepping compiles the Numba kernels, too slow for a doctest.

    >>> import numpy as np
    >>> from maplang.field import Field
    >>> from maplang.grid import Grid
    >>> g = Grid.from_origin(0.0, 40.0, 10.0, (4, 4), crs=None)
    >>> dem = Field.from_numpy(np.repeat([[15.0], [10.0], [5.0], [0.0]], 4, axis=1), like=g)
    >>> release = np.zeros((4, 4)); release[1, 1] = 2.0
    >>> s = RunoutSolver(dem, release, scheme="fv", t_end=10.0)
    >>> s.t, s.v_initial, s.stopped
    (0.0, 200.0, False)
    >>> s.master_step()  # doctest: +SKIP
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
        release_normal=False,
        **params,
    ):
        if scheme not in SCHEMES:
            raise RunoutInputError(f"scheme must be one of {SCHEMES}, got {scheme!r}")
        self.substep_fn = (schemes or {}).get(scheme)
        _check_number("t_end", t_end, t_end > 0, "> 0")
        _check_number("stop_speed", stop_speed, stop_speed >= 0, ">= 0")
        _check_number("dt_report", dt_report, dt_report > 0, "> 0")
        _check_number("stop_energy", stop_energy, 0 <= stop_energy < 1, "in [0, 1)")
        try:
            self.p = FlowParams(**params)
        except ValueError as exc:
            raise RunoutInputError(str(exc)) from exc
        z, h0, e0, dom, outl = prepare_inputs(dem, release, erodible, outlet, release_normal)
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
        self.track = True  # False: every sub-step sweeps the whole grid (for checks)
        self.active_cells = h0.size  # cells the last sub-step updated
        self.t, self.n_sub = 0.0, 0
        self.balance = MassBalance(flow_volume(self.h, dom), self.p.rho, self.p.rho_bed)
        self.rule = StopRule(self.stop_speed, float(stop_energy), self.t_end)
        self.records: list[dict] = []
        self.stopped = False
        self.stop_reason = ""

    # totals of the balance, for callers and tests
    @property
    def v_initial(self) -> float:
        """Flow volume on the grid at the start (m^3).

        Returns
        -------
        float
            ``sum(h) * cell area`` of the release as prepared.

        Examples
        --------
        >>> import numpy as np
        >>> from maplang import Field, Grid
        >>> g = Grid.from_origin(0.0, 40.0, 10.0, (4, 4))
        >>> dem = Field.from_numpy(np.repeat([[15.0], [10.0], [5.0], [0.0]], 4, axis=1), like=g)
        >>> release = np.zeros((4, 4)); release[1, 1] = 2.0
        >>> s = RunoutSolver(dem, release, scheme="fv")
        >>> s.v_initial  # 2 m on one 100 m^2 cell
        200.0
        """
        return self.balance.initial

    @property
    def entrained(self) -> float:
        """Bed volume entrained so far (m^3 of bed).

        Returns
        -------
        float
            The total of the sub-steps' entrainment; 0 before the first step.

        Examples
        --------
        >>> import numpy as np
        >>> from maplang import Field, Grid
        >>> g = Grid.from_origin(0.0, 40.0, 10.0, (4, 4))
        >>> dem = Field.from_numpy(np.repeat([[15.0], [10.0], [5.0], [0.0]], 4, axis=1), like=g)
        >>> release = np.zeros((4, 4)); release[1, 1] = 2.0
        >>> s = RunoutSolver(dem, release, scheme="fv")
        >>> s.entrained
        0.0
        """
        return self.balance.entrained

    @property
    def outflow(self) -> float:
        """Flow volume that has left through the outlet so far (m^3).

        Returns
        -------
        float
            0 with closed boundaries.

        Examples
        --------
        >>> import numpy as np
        >>> from maplang import Field, Grid
        >>> g = Grid.from_origin(0.0, 40.0, 10.0, (4, 4))
        >>> dem = Field.from_numpy(np.repeat([[15.0], [10.0], [5.0], [0.0]], 4, axis=1), like=g)
        >>> release = np.zeros((4, 4)); release[1, 1] = 2.0
        >>> s = RunoutSolver(dem, release, scheme="fv")
        >>> s.outflow
        0.0
        """
        return self.balance.outflow

    @property
    def correction(self) -> float:
        """Volume of round-off negatives set to zero so far (m^3).

        Returns
        -------
        float
            Logged in the mass balance, never a rescale.

        Examples
        --------
        >>> import numpy as np
        >>> from maplang import Field, Grid
        >>> g = Grid.from_origin(0.0, 40.0, 10.0, (4, 4))
        >>> dem = Field.from_numpy(np.repeat([[15.0], [10.0], [5.0], [0.0]], 4, axis=1), like=g)
        >>> release = np.zeros((4, 4)); release[1, 1] = 2.0
        >>> s = RunoutSolver(dem, release, scheme="fv")
        >>> s.correction
        0.0
        """
        return self.balance.correction

    def substep(self, dt_limit: float) -> float:
        """One CFL sub-step of at most ``dt_limit`` s; returns the step (0: nothing flows).

        Parameters
        ----------
        dt_limit : float
            Largest step allowed (s), further bounded by ``dt_max``.

        Returns
        -------
        float
            The step taken (s); 0 when nothing flows (state unchanged).

        Examples
        --------
        >>> import numpy as np
        >>> from maplang.field import Field
        >>> from maplang.grid import Grid
        >>> g = Grid.from_origin(0.0, 40.0, 10.0, (4, 4), crs=None)
        >>> dem = Field.from_numpy(np.repeat([[15.0], [10.0], [5.0], [0.0]], 4, axis=1), like=g)
        >>> release = np.zeros((4, 4)); release[1, 1] = 2.0
        >>> s = RunoutSolver(dem, release, scheme="fv", t_end=10.0)
        >>> # skipped: compiles the flow kernels, too slow for a doctest
        >>> dt = s.substep(0.5)  # doctest: +SKIP
        """
        if self.substep_fn is None:
            raise RunoutInputError(
                f"scheme {self.scheme!r}: its sub-step is the map-algebra script "
                "models/runout.py: run it or call its simulate()"
            )
        dt, out, corr, ent = self.substep_fn(self, min(dt_limit, self.dt_max))
        if dt == 0.0:
            return 0.0
        self.account(dt, out, corr, ent)
        return dt

    def account(self, dt: float, outflow: float, correction: float, entrained: float) -> None:
        """Book a sub-step of ``dt`` s taken (by :meth:`substep` or a batch of samples): add
        its volumes (m^3) to the balance, advance the clock and the sub-step count.

        Parameters
        ----------
        dt : float
            The step taken (s), > 0.
        outflow, correction, entrained : float
            The sub-step's outflow, round-off correction and entrained bed volume (m^3).

        Returns
        -------
        None

        Examples
        --------
        >>> import numpy as np
        >>> from maplang import Field, Grid
        >>> g = Grid.from_origin(0.0, 40.0, 10.0, (4, 4))
        >>> dem = Field.from_numpy(np.repeat([[15.0], [10.0], [5.0], [0.0]], 4, axis=1), like=g)
        >>> release = np.zeros((4, 4)); release[1, 1] = 2.0
        >>> s = RunoutSolver(dem, release, scheme="fv", t_end=10.0)
        >>> s.account(0.5, 1.0, 0.0, 2.0)
        >>> s.t, s.n_sub, s.outflow, s.entrained
        (0.5, 1, 1.0, 2.0)
        """
        self.balance.add(entrained, outflow, correction)
        self.t += dt
        self.n_sub += 1

    def advance(self, t_target: float) -> None:
        """Sub-step until ``t_target`` (s); a state where nothing flows jumps to it.

        Parameters
        ----------
        t_target : float
            Simulated time to reach (s).

        Returns
        -------
        None

        Examples
        --------
        >>> import numpy as np
        >>> from maplang.field import Field
        >>> from maplang.grid import Grid
        >>> g = Grid.from_origin(0.0, 40.0, 10.0, (4, 4), crs=None)
        >>> dem = Field.from_numpy(np.repeat([[15.0], [10.0], [5.0], [0.0]], 4, axis=1), like=g)
        >>> release = np.zeros((4, 4)); release[1, 1] = 2.0
        >>> s = RunoutSolver(dem, release, scheme="fv", t_end=10.0)
        >>> # skipped: compiles the flow kernels, too slow for a doctest
        >>> s.advance(2.0)  # doctest: +SKIP
        """
        while self.t < t_target - 1e-12:
            if self.substep(t_target - self.t) == 0.0:
                self.t = t_target
                break

    def volume(self) -> float:
        """Flow volume on the flow domain (m^3).

        Returns
        -------
        float

        Examples
        --------
        >>> import numpy as np
        >>> from maplang.field import Field
        >>> from maplang.grid import Grid
        >>> g = Grid.from_origin(0.0, 40.0, 10.0, (4, 4), crs=None)
        >>> dem = Field.from_numpy(np.repeat([[15.0], [10.0], [5.0], [0.0]], 4, axis=1), like=g)
        >>> release = np.zeros((4, 4)); release[1, 1] = 2.0
        >>> s = RunoutSolver(dem, release, scheme="fv", t_end=10.0)
        >>> s.volume()
        200.0
        """
        return flow_volume(self.h, self.dom)

    def record(self) -> dict:
        """Append and return the mass balance, the largest speed and the kinetic energy.

        Returns
        -------
        dict
            :meth:`MassBalance.record`'s keys plus ``max_speed`` (m/s), ``kinetic_energy`` and
            ``kinetic_energy_peak`` (J).

        Examples
        --------
        >>> import numpy as np
        >>> from maplang.field import Field
        >>> from maplang.grid import Grid
        >>> g = Grid.from_origin(0.0, 40.0, 10.0, (4, 4), crs=None)
        >>> dem = Field.from_numpy(np.repeat([[15.0], [10.0], [5.0], [0.0]], 4, axis=1), like=g)
        >>> release = np.zeros((4, 4)); release[1, 1] = 2.0
        >>> s = RunoutSolver(dem, release, scheme="fv", t_end=10.0)
        >>> # skipped: compiles the speed kernel, too slow for a doctest
        >>> rec = s.record()  # doctest: +SKIP
        """
        _, vmax, ke = speed_and_energy(self.h, self.mx, self.my, self.z, self.p, self.dom)
        self.rule.observe(ke)
        rec = self.balance.record(self.t, self.n_sub, self.volume())
        rec.update(max_speed=vmax, kinetic_energy=ke, kinetic_energy_peak=self.rule.ke_peak)
        self.records.append(rec)
        return rec

    def master_step(self) -> dict:
        """Advance one report interval (or to t_end); record the balance; apply stopping.

        Returns
        -------
        dict
            The record of :meth:`record`; :attr:`stopped` and :attr:`stop_reason` are set.

        Examples
        --------
        >>> import numpy as np
        >>> from maplang.field import Field
        >>> from maplang.grid import Grid
        >>> g = Grid.from_origin(0.0, 40.0, 10.0, (4, 4), crs=None)
        >>> dem = Field.from_numpy(np.repeat([[15.0], [10.0], [5.0], [0.0]], 4, axis=1), like=g)
        >>> release = np.zeros((4, 4)); release[1, 1] = 2.0
        >>> s = RunoutSolver(dem, release, scheme="fv", t_end=10.0)
        >>> # skipped: compiles the flow kernels, too slow for a doctest
        >>> rec = s.master_step()  # doctest: +SKIP
        """
        self.advance(self.next_target())
        return self.end_master_step()

    def next_target(self) -> float:
        """The time the current master step ends at: ``min(t + dt_report, t_end)`` (s).

        Returns
        -------
        float
            The target time (s).

        Examples
        --------
        >>> import numpy as np
        >>> from maplang import Field, Grid
        >>> g = Grid.from_origin(0.0, 40.0, 10.0, (4, 4))
        >>> dem = Field.from_numpy(np.repeat([[15.0], [10.0], [5.0], [0.0]], 4, axis=1), like=g)
        >>> release = np.zeros((4, 4)); release[1, 1] = 2.0
        >>> s = RunoutSolver(dem, release, scheme="fv", t_end=10.0)
        >>> s.next_target()  # dt_report 1 s
        1.0
        >>> s.t = 9.5
        >>> s.next_target()  # t_end
        10.0
        """
        return min(self.t + self.dt_report, self.t_end)

    def end_master_step(self) -> dict:
        """Record the balance and apply the stopping rules at the end of a master step
        (:meth:`master_step` after its sub-steps; a batch of samples per sample).

        Returns
        -------
        dict
            The record of :meth:`record`; :attr:`stopped` and :attr:`stop_reason` are set.

        Examples
        --------
        A release at rest (no step taken) stops on the speed rule:

        >>> import numpy as np
        >>> from maplang import Field, Grid
        >>> g = Grid.from_origin(0.0, 40.0, 10.0, (4, 4))
        >>> dem = Field.from_numpy(np.repeat([[15.0], [10.0], [5.0], [0.0]], 4, axis=1), like=g)
        >>> release = np.zeros((4, 4)); release[1, 1] = 2.0
        >>> s = RunoutSolver(dem, release, scheme="fv", t_end=10.0)
        >>> rec = s.end_master_step()
        >>> rec["max_speed"], rec["volume_current"], s.stopped, s.stop_reason
        (0.0, 200.0, True, 'speed')
        """
        rec = self.record()
        self.stop_reason = self.rule.check(self.t, rec["max_speed"], rec["kinetic_energy"])
        self.stopped = bool(self.stop_reason)
        return rec

    def masks(self) -> tuple:
        """The domain and outlet masks as boolean Fields (made once).

        Returns
        -------
        tuple of Field
            ``(domain, outlet)``: True inside the domain / on open-boundary cells.

        Examples
        --------
        >>> import numpy as np
        >>> from maplang import Field, Grid
        >>> g = Grid.from_origin(0.0, 40.0, 10.0, (4, 4))
        >>> dem = Field.from_numpy(np.repeat([[15.0], [10.0], [5.0], [0.0]], 4, axis=1), like=g)
        >>> release = np.zeros((4, 4)); release[1, 1] = 2.0
        >>> s = RunoutSolver(dem, release, scheme="fv")
        >>> dom, outlet = s.masks()
        >>> int(dom.values.sum()), int(outlet.values.sum()), s.masks()[1] is outlet
        (16, 0, True)
        """
        if not hasattr(self, "_masks"):
            self._masks = (
                Field.from_numpy(self.dom != 0, like=self.grid),
                Field.from_numpy(self.outlet != 0, like=self.grid),
            )
        return self._masks

    def active_region(self, margin: int, dry_k: bool = True):
        """The cells a sub-step sweeps: per-row column spans of the active cells (wet, or dry
        with ``k != 1``) grown by ``margin`` cells (:func:`~maplang.runout.region.wet_spans`;
        the whole grid when ``track`` is off), in the form of the fused kernels' ``region=``.

        Parameters
        ----------
        margin : int
            Cells added around the active cells.
        dry_k : bool, optional
            Count dry cells with ``k != 1`` as active (default True; False: the wet cells
            only, as the ``fv`` scheme sweeps them).

        Returns
        -------
        tuple or None
            ``(r0, r1, jlo, jhi)``: rows ``r0 <= r < r1``, in row ``r`` the columns
            ``jlo[r] <= c < jhi[r]``; None when no cell of the domain holds flow. Right after a
        sub-step (one more in ``n_sub`` than at the last call) only the last region is
        searched: ``margin`` must exceed the scheme's reach and the state must not have been
        changed in between other than by that sub-step.

        Examples
        --------
        >>> import numpy as np
        >>> from maplang import Field, Grid
        >>> g = Grid.from_origin(0.0, 80.0, 10.0, (8, 8))
        >>> dem = Field.from_numpy(np.repeat(np.arange(8.0)[::-1, None], 8, axis=1), like=g)
        >>> release = np.zeros((8, 8)); release[2, 3] = 1.0
        >>> r0, r1, jlo, jhi = RunoutSolver(dem, release, scheme="fv").active_region(1)
        >>> r0, r1, jlo[r0:r1].tolist(), jhi[r0:r1].tolist()
        (1, 4, [2, 2, 2], [5, 5, 5])
        """
        ny, nx = self.grid.shape
        if not self.track:
            return (0, ny, np.zeros(ny, np.int64), np.full(ny, nx, np.int64))
        # a sub-step changes cells within its reach (< margin) of the active ones: after one
        # (n_sub advanced by one), only the last region can hold active cells
        last = getattr(self, "_last_region", None)
        within = last[1] if last is not None and last[0] + 1 == self.n_sub else None
        region = wet_spans(self.h._data, self.k._data, self.dom, margin, within, dry_k)
        self._last_region = (self.n_sub, region) if region is not None else None
        return region

    def speed(self) -> Field:
        """Along-slope speed (m/s) as a Field.

        Returns
        -------
        Field

        Examples
        --------
        >>> import numpy as np
        >>> from maplang.field import Field
        >>> from maplang.grid import Grid
        >>> g = Grid.from_origin(0.0, 40.0, 10.0, (4, 4), crs=None)
        >>> dem = Field.from_numpy(np.repeat([[15.0], [10.0], [5.0], [0.0]], 4, axis=1), like=g)
        >>> release = np.zeros((4, 4)); release[1, 1] = 2.0
        >>> s = RunoutSolver(dem, release, scheme="fv", t_end=10.0)
        >>> # skipped: compiles the speed kernel, too slow for a doctest
        >>> v = s.speed()  # doctest: +SKIP
        """
        return flow_speed(self.h, self.mx, self.my, self.z, self.p, self.dom)[0]

    def result(self, points=None) -> RunoutResult:
        """The outputs of the current state, NaN off the flow domain.

        Parameters
        ----------
        points : dict or None
            Point time series to attach (see :func:`simulate`).

        Returns
        -------
        RunoutResult

        Examples
        --------
        >>> import numpy as np
        >>> from maplang.field import Field
        >>> from maplang.grid import Grid
        >>> g = Grid.from_origin(0.0, 40.0, 10.0, (4, 4), crs=None)
        >>> dem = Field.from_numpy(np.repeat([[15.0], [10.0], [5.0], [0.0]], 4, axis=1), like=g)
        >>> release = np.zeros((4, 4)); release[1, 1] = 2.0
        >>> s = RunoutSolver(dem, release, scheme="fv", t_end=10.0)
        >>> # skipped: compiles the speed kernel, too slow for a doctest
        >>> r = s.result()  # doctest: +SKIP
        """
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
    ...). points: ``{name: (row, col)}`` for time series of h and ``|v|`` at every master step.
    callback(solver, record) is called after each master step; it may end the run by setting
    ``solver.stopped = True`` (``stop_reason`` "callback"). schemes: see :class:`RunoutSolver`.

    Parameters
    ----------
    dem : Field or numpy.ndarray
        DEM (m); an array needs ``params["cellsize"]`` (m).
    release : Field or numpy.ndarray
        Release thickness (m).
    erodible : Field, numpy.ndarray or float
        Erodible-layer depth (m).
    params : dict or None
        Solver and flow parameters, as above.
    outlet : Field, numpy.ndarray or None
        Open-boundary mask; ``None`` = closed.
    points : dict or None
        ``{name: (row, col)}``.
    callback : callable or None
        ``callback(solver, record)`` after each master step.
    schemes : dict or None
        Extra sub-step functions.

    Returns
    -------
    RunoutResult

    Examples
    --------
    A run compiles the Numba kernels (seconds), too slow for a doctest:

    >>> import numpy as np
    >>> dem = np.repeat([[15.0], [10.0], [5.0], [0.0]], 4, axis=1)
    >>> release = np.zeros((4, 4)); release[1, 1] = 2.0
    >>> r = simulate(dem, release, params={"cellsize": 10.0, "scheme": "fv"})  # doctest: +SKIP
    >>> r.stop_reason in ("speed", "energy", "t_end")  # doctest: +SKIP
    True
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
