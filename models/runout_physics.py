"""Runout with dynamic entrainment (thesis 4.4): the solver, its inputs, and ``simulate``.

The equations, every modelling choice the thesis leaves open (frame, k switching, tau_b and
tau_res, the V -> 0 guard, rest state, boundaries) and both numerical schemes are documented in
:mod:`maplang.ops.shallow_flow`, whose operators this solver is written in. The framework model
``models/runout.py`` wraps this solver for ``python -m maplang``; the Monte Carlo (issue 5)
calls :func:`simulate` directly (no file I/O, kernels compiled once and cached on disk).

One master step (``dt_report`` seconds, one ``dynamic()`` call of the model) is split into
CFL-limited sub-steps; each sub-step is::

    dt = courant_timestep(h, mx, my, k)                         # |u| + |v| + 2 sqrt(k g h cos)
    h, mx, my, k = flow_step(h, mx, my, z, k, dt)               # eqs 4.4-4.6 transport
    entrained = basal_resistance(h, mx, my, z, e, ...)          # Table 2.1 + eqs 4.2-4.3

Mass balance (in m^3 of flow, i.e. mass / rho): ``initial + entrained * rho_bed/rho - outflow +
correction = current``; ``correction`` is the volume of round-off negatives set to zero (logged,
never a rescale). It is recorded every master step with its relative error.

Stopping: after a master step the run stops when the first of these holds (the rule that
fired is ``RunoutResult.stop_reason``):

* ``"speed"``: the largest along-slope speed is below ``stop_speed`` (m/s; 0 disables);
* ``"energy"``: the kinetic energy ``rho dx^2 sum(h |v|^2 / 2)`` has fallen below
  ``stop_energy`` (default 0.01; 0 disables) times its peak so far -- the criterion of
  AvaFrame's com1DFA (``stopCrit = 0.01`` of the peak kinetic energy);
* ``"t_end"``: the simulated time reached ``t_end``.

Why the energy rule: the speed rule alone rarely fires on real terrain. A film left on a
slope steeper than ``delta`` has no static equilibrium; under Voellmy its speed tends to the
terminal speed ``sqrt(xi h (sin - mu cos))`` of its thickness, so a draining tail keeps
moving at ~1-10 m/s however thin it gets (measured: the avaKot tail on 35-70 deg cliffs at
6-10 m/s with 1/2000 of the peak energy; an incline-to-flat Voellmy case at 1.6 m/s with 0.5 %
of the peak energy after 300 s). On slopes below ``delta`` the face lock of
:mod:`maplang.ops.shallow_flow` holds a film exactly still, as it holds a pile.

Outputs of a run (:class:`RunoutResult`, arrays on the DEM grid, NaN off the flow domain):
``h_max``, ``v_max`` (max along-slope speed), ``h_final``, ``deposit`` (final thickness where
the flow has come to rest, ``|v| < max(stop_speed, 1e-9)``, else 0), ``erosion`` (bed lowering,
m), ``dem_final`` (eroded bed + final thickness), ``dod`` (``dem_final - dem``).
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass, field

import numpy as np
from scipy import ndimage

from maplang import Field, Grid
from maplang.errors import InputError
from maplang.field import ValueScale
from maplang.ops.shallow_flow import (
    SCHEMES,
    FlowParams,
    FlowWork,
    basal_resistance,
    flow_speed,
    flow_step,
    flow_volume,
    speed_and_energy,
)

__all__ = ["RunoutInputError", "RunoutResult", "RunoutSolver", "prepare_inputs",
           "rasterize_polygons", "simulate"]


class RunoutInputError(InputError):
    """Bad input for a runout simulation (message names the parameter/file)."""


# ---------------------------------------------------------------------------------------------
# inputs
# ---------------------------------------------------------------------------------------------
def _as_field(x, like: Field, name: str) -> Field:
    if isinstance(x, Field):
        like.grid.check_same(x.grid, f"dem and {name}")
        if x.scale is not ValueScale.SCALAR:
            return Field.from_numpy(x.to_numpy(mv=np.nan).astype(float), like=like)
        return x
    if isinstance(x, int | float):
        return Field.full(float(x), like)
    arr = np.asarray(x, dtype=float)
    if arr.shape != like.shape:
        raise RunoutInputError(f"{name}: array shape {arr.shape} differs from the DEM {like.shape}")
    return Field.from_numpy(arr, like=like)


def check_dem(dem: Field, name="dem") -> np.ndarray:
    """Validate the DEM; return the flow-domain mask (uint8, 1 = flow cell).

    Nodata connected to the raster edge is outside the domain (a closed wall); nodata holes
    enclosed by valid cells raise, as do geographic CRSs and non-square cells.
    """
    g = dem.grid
    if g.is_geographic:
        raise RunoutInputError(
            f"{name}: geographic CRS ({g.crs.name}); the runout model needs a projected CRS in "
            "metres (reproject the DEM, e.g. to UTM)")
    if not g.is_square:
        raise RunoutInputError(
            f"{name}: non-square or rotated cells ({g.cellsize_x} x {g.cellsize_y}); resample the "
            "DEM to square cells")
    missing = dem.mask
    if missing.all():
        raise RunoutInputError(f"{name}: every cell is nodata")
    lab, n = ndimage.label(missing)
    if n:
        edge = np.unique(np.concatenate([lab[0], lab[-1], lab[:, 0], lab[:, -1]]))
        holes = np.setdiff1d(np.arange(1, n + 1), edge)
        if holes.size:
            where = np.argwhere(np.isin(lab, holes))
            r, c = where[0]
            x, y = g.transform @ (c + 0.5, r + 0.5)
            raise RunoutInputError(
                f"{name}: {where.shape[0]} nodata cell(s) in {holes.size} hole(s) inside the flow "
                f"domain, first at row {r}, col {c} (x={x:.1f}, y={y:.1f}); fill the holes "
                "(e.g. interpolate) before running")
    return (~missing).astype(np.uint8)


def prepare_inputs(dem: Field, release, erodible=0.0, outlet=None):
    """Check and align the inputs; returns ``(z, h0, e0, domain, outlet)`` as arrays.

    release: thickness Field/array (m, vertical); erodible: depth Field/array/number (m);
    outlet: boolean Field/array (True = open boundary faces) or None (all closed).
    """
    if not isinstance(dem, Field):
        raise RunoutInputError(f"dem must be a Field (readmap), got {type(dem).__name__}")
    dom = check_dem(dem)
    rel = _as_field(release, dem, "release")
    r = rel.to_numpy(mv=0.0)
    if (r < 0).any():
        i, j = np.argwhere(r < 0)[0]
        raise RunoutInputError(
            f"release: negative thickness {r[i, j]:g} m at row {i}, col {j}; thickness must be "
            ">= 0")
    if not (r > 0).any():
        raise RunoutInputError("release: no cell with positive thickness (release outside the "
                               "DEM or empty)")
    on_nodata = (r > 0) & (dom == 0)
    if on_nodata.any():
        i, j = np.argwhere(on_nodata)[0]
        raise RunoutInputError(
            f"release: {int(on_nodata.sum())} released cell(s) lie on DEM nodata, first at row "
            f"{i}, col {j}")
    ero = _as_field(erodible, dem, "erodible").to_numpy(mv=0.0)
    if (ero < 0).any():
        raise RunoutInputError("erodible: negative erodible depth; depths must be >= 0")
    if outlet is None:
        outl = np.zeros(dem.shape, np.uint8)
    elif isinstance(outlet, Field):
        dem.grid.check_same(outlet.grid, "dem and outlet")
        outl = (outlet.to_numpy(mv=0) != 0).astype(np.uint8)
    else:
        outl = (np.asarray(outlet) != 0).astype(np.uint8)
        if outl.shape != dem.shape:
            raise RunoutInputError(f"outlet: shape {outl.shape} differs from the DEM {dem.shape}")
    z = dem.to_numpy(mv=0.0)
    r = np.where(dom != 0, r, 0.0)
    ero = np.where(dom != 0, ero, 0.0)
    return z, r, ero, dom, outl & dom


def _wkb_polygons(buf: bytes):
    """GeoJSON-like polygons from a WKB (Multi)Polygon, with Z/M dimensions dropped."""
    out = []

    def read(pos):
        order = "<" if buf[pos] == 1 else ">"
        (gtype,) = struct.unpack_from(order + "I", buf, pos + 1)
        pos += 5
        iso = (gtype & 0x0FFFFFFF) // 1000  # ISO WKB: 1 = Z, 2 = M, 3 = ZM
        has_z = bool(gtype & 0x80000000) or iso in (1, 3)
        has_m = bool(gtype & 0x40000000) or iso in (2, 3)
        if gtype & 0x20000000:
            pos += 4  # EWKB SRID
        base = (gtype & 0x0FFFFFFF) % 1000
        ndim = 2 + int(has_z) + int(has_m)
        if base == 3:
            (nring,) = struct.unpack_from(order + "I", buf, pos)
            pos += 4
            rings = []
            for _ in range(nring):
                (npt,) = struct.unpack_from(order + "I", buf, pos)
                pos += 4
                pts = np.frombuffer(buf, dtype=order + "f8", count=npt * ndim, offset=pos)
                pos += 8 * npt * ndim
                rings.append(pts.reshape(npt, ndim)[:, :2].tolist())
            out.append({"type": "Polygon", "coordinates": rings})
            return pos
        if base == 6 or base == 7:
            (ngeom,) = struct.unpack_from(order + "I", buf, pos)
            pos += 4
            for _ in range(ngeom):
                pos = read(pos)
            return pos
        raise RunoutInputError(f"release polygons: geometry type {base} is not a polygon")

    read(0)
    return out


def rasterize_polygons(path, like: Field, value: float, name="release") -> Field:
    """Rasterize a polygon file (shapefile, GeoPackage, GeoJSON) to ``value`` inside (else 0).

    Needs ``pyogrio`` (optional dependency ``maplang[vector]``). The layer's CRS must equal the
    DEM's. Raises RunoutInputError naming the file when it cannot be read.
    """
    try:
        import pyogrio.raw
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise RunoutInputError(f"{name}: reading polygon files needs pyogrio "
                               "(pip install maplang[vector])") from exc
    from rasterio.features import rasterize

    try:
        meta, _, geoms, _ = pyogrio.raw.read(str(path))
    except Exception as exc:
        raise RunoutInputError(f"{name}: cannot read polygon file {path}: {exc}") from exc
    crs = meta.get("crs")
    if crs and like.grid.crs is not None:
        from pyproj import CRS

        if CRS.from_user_input(crs) != like.grid.crs:
            raise RunoutInputError(
                f"{name}: {path} is in {crs}, the DEM in {like.grid.crs.name}; reproject the "
                "polygons to the DEM's CRS")
    shapes = []
    for wkb in geoms:
        if wkb is not None:
            shapes.extend(_wkb_polygons(bytes(wkb)))
    if not shapes:
        raise RunoutInputError(f"{name}: {path} holds no polygon")
    arr = rasterize([(s, 1) for s in shapes], out_shape=like.shape, transform=like.grid.transform,
                    fill=0, dtype="uint8")
    if not arr.any():
        raise RunoutInputError(f"{name}: the polygons of {path} do not overlap the DEM")
    return Field.from_numpy(arr * float(value), like=like)


# ---------------------------------------------------------------------------------------------
# solver
# ---------------------------------------------------------------------------------------------
@dataclass
class RunoutResult:
    """Outputs of :func:`simulate` (arrays on the DEM grid, NaN off the flow domain)."""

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
    stop_reason: str = ""  # "speed", "energy", "t_end" or "callback" (see the module doc)

    @property
    def max_rel_mass_error(self) -> float:
        return max((abs(r["rel_error"]) for r in self.mass_balance), default=0.0)


class RunoutSolver:
    """State and time stepping of one runout simulation, written in the shallow-flow DSL.

    ``release_in_dem``: the DEM is a pre-event surface that already holds the release mass
    (a landslide scar), so the bed under the release is ``dem - release``; the DoD is always
    taken against the DEM as given.
    """

    def __init__(self, dem: Field, release, erodible=0.0, outlet=None, scheme="massmov2d",
                 t_end=300.0, stop_speed=0.01, dt_report=1.0, dt_max=None,
                 release_in_dem=False, stop_energy=0.01, **params):
        if scheme not in SCHEMES:
            raise RunoutInputError(f"scheme must be one of {SCHEMES}, got {scheme!r}")
        for name, v, ok in (("t_end", t_end, t_end > 0), ("stop_speed", stop_speed,
                                                            stop_speed >= 0),
                            ("dt_report", dt_report, dt_report > 0)):
            if not (isinstance(v, int | float) and math.isfinite(v) and ok):
                raise RunoutInputError(f"parameter {name} must be "
                                       f"{'>= 0' if name == 'stop_speed' else '> 0'}, got {v!r}")
        if not (isinstance(stop_energy, int | float) and 0 <= stop_energy < 1):
            raise RunoutInputError(f"parameter stop_energy must be in [0, 1), got "
                                   f"{stop_energy!r}")
        self.stop_energy = float(stop_energy)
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
        f = lambda a: Field(np.ascontiguousarray(a, dtype=np.float64), self.grid,
                            ValueScale.SCALAR)
        self.z0 = z.copy()  # the surface the DoD is taken against
        if release_in_dem:  # the DEM's surface is the top of the release mass: bed below it
            z = z - h0
        self.z, self.h, self.e = f(z), f(h0), f(e0)
        self.mx, self.my = f(np.zeros_like(h0)), f(np.zeros_like(h0))
        self.k = f(np.ones_like(h0))
        self.erosion, self.hmax, self.vmax = (f(np.zeros_like(h0)) for _ in range(3))
        self.hmax = f(h0.copy())
        self.work = FlowWork(h0.shape)
        self.t, self.n_sub, self.n_limited = 0.0, 0, 0
        self.v_initial = flow_volume(self.h, dom)
        self.entrained = self.outflow = self.correction = 0.0
        self.records: list[dict] = []
        self.stopped = False
        self.stop_reason = ""
        self.vmax_now = 0.0
        self.ke_peak = 0.0

    # one CFL sub-step: eqs 4.4-4.6, then resistance and entrainment (4.2-4.3)
    def substep(self, dt_limit: float) -> float:
        """One CFL sub-step of at most ``dt_limit`` s; returns the step (0: nothing flows)."""
        dt, out, corr = flow_step(self.h, self.mx, self.my, self.z, self.k,
                                  min(dt_limit, self.dt_max), self.p, self.scheme, self.dom,
                                  self.outlet, self.work)
        if dt == 0.0:
            return 0.0
        ent = basal_resistance(self.h, self.mx, self.my, self.z, self.e, self.erosion,
                               self.hmax, self.vmax, dt, self.p, self.dom,
                               friction=self.scheme == "fv", work=self.work)
        self.outflow += out
        self.correction += corr
        self.entrained += ent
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
        cur = self.volume()
        ent_flow = self.entrained * self.p.rho_bed / self.p.rho
        expected = self.v_initial + ent_flow - self.outflow + self.correction
        _, vmax, ke = speed_and_energy(self.h, self.mx, self.my, self.z, self.p, self.dom,
                                       work=self.work)
        self.vmax_now = vmax
        self.ke_peak = max(self.ke_peak, ke)
        rec = dict(t=self.t, substeps=self.n_sub, volume_initial=self.v_initial,
                   entrained_bed=self.entrained, entrained_flow=ent_flow, outflow=self.outflow,
                   correction=self.correction, volume_current=cur,
                   rel_error=(cur - expected) / max(expected, 1e-300), max_speed=vmax,
                   mass_kg=cur * self.p.rho, kinetic_energy=ke,
                   kinetic_energy_peak=self.ke_peak)
        self.records.append(rec)
        return rec

    def master_step(self) -> dict:
        """Advance one report interval (or to t_end); record the balance; apply stopping."""
        self.advance(min(self.t + self.dt_report, self.t_end))
        rec = self.record()
        if self.stop_speed > 0 and rec["max_speed"] < self.stop_speed:
            self.stop_reason = "speed"
        elif self.stop_energy > 0 and rec["kinetic_energy"] < self.stop_energy * self.ke_peak:
            self.stop_reason = "energy"
        elif self.t >= self.t_end - 1e-9:
            self.stop_reason = "t_end"
        self.stopped = bool(self.stop_reason)
        return rec

    def speed(self) -> Field:
        return flow_speed(self.h, self.mx, self.my, self.z, self.p, self.dom, work=self.work)[0]

    def result(self, points=None) -> RunoutResult:
        off = self.dom == 0
        nan = lambda a: np.where(off, np.nan, a)
        h = self.h.to_numpy()
        sp = self.speed().to_numpy()
        rest = sp < max(self.stop_speed, 1e-9)
        z = self.z.to_numpy()
        return RunoutResult(
            grid=self.grid, h_max=nan(self.hmax.to_numpy()), v_max=nan(self.vmax.to_numpy()),
            h_final=nan(h), deposit=nan(np.where(rest, h, 0.0)),
            erosion=nan(self.erosion.to_numpy()), dem_final=nan(z + h),
            dod=nan(z + h - self.z0), t=self.t, n_substeps=self.n_sub,
            mass_balance=list(self.records), points=points or {},
            stop_reason=self.stop_reason)


def simulate(dem, release, erodible=0.0, params=None, outlet=None, points=None,
             callback=None) -> RunoutResult:
    """Run one runout simulation without file I/O; the Monte Carlo entry point.

    dem: Field (or 2-D array with ``params['cellsize']``); release: thickness Field/array (m);
    erodible: depth Field/array/number (m); params: dict of ``RunoutSolver`` keywords
    (``scheme``, ``t_end``, ``stop_speed``, ``stop_energy``, ``dt_report``, and the
    :class:`FlowParams` names
    ``rheology``, ``xi``, ``delta``, ``phi_int``, ``rho``, ``rho_bed``, ``tau_y``, ``eta``,
    ``r_u``, ``phi_bed``, ``c_bed``, ...). points: ``{name: (row, col)}`` for time series of
    h and |v| at every master step. callback(solver, record) is called after each master step;
    it may end the run by setting ``solver.stopped = True`` (``stop_reason`` "callback").
    """
    params = dict(params or {})
    if not isinstance(dem, Field):
        cs = params.pop("cellsize", None)
        if cs is None:
            raise RunoutInputError("dem given as an array needs params['cellsize'] (m)")
        dem = Field.from_numpy(np.asarray(dem, float),
                               like=Grid.from_origin(0.0, 0.0, cs, np.shape(dem), crs=None))
    solver = RunoutSolver(dem, release, erodible, outlet, **params)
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
