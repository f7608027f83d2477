"""Rainfall-induced shallow landslide initiation: infiltration + infinite-slope stability, PoF.

Methods (``--set method=...``), all on an infinite slope, cell by cell:

* ``iverson`` — TRIGRS's saturated Iverson (2000) solution (finite depth with an impermeable
  base at the soil depth, or ``finite=false`` for infinite depth); rain above K_s is routed to
  the downslope cell along an ldd (``runon=true``, TRIGRS's TopoIndex step done with
  ``lddcreate`` and :func:`~maplang.ops.infiltration.routeexcess`). FS by the TRIGRS formula.
* ``greenampt`` — Green–Ampt wetting front on the slope (Chen & Young 2006); the wetted zone
  loses its suction (psi = 0), the soil below keeps the initial suction, whose strength counts
  by Fredlund et al. (1978) ``phi_b`` or Vanapalli et al. (1996) with the Fredlund–Xing SWCC.
* ``shalstab`` — Montgomery & Dietrich (1994) critical steady recharge and classes.
* ``sinmap`` — Pack et al. (1998) stability index.

Inputs: ``dem`` (slope from it by ``slope()``, Horn) or a ``slope_map`` in degrees, ``depth``
(raster or number, m, vertical, or ``catani``: Catani et al. 2010 from the slope), ``zones``
raster (nominal) with per-zone soil parameters in the ``zone_table`` TOML (``[zones.<id>]``
tables, keys in ``ZONE_KEYS``/``OPTIONAL_KEYS``, read by ``lookupscalar``), rainfall as a
constant ``rain`` or a ``rain_series`` CSV (``start_h,end_h,intensity`` rows, contiguous) in
``rain_unit`` mm/h or fraction of K_s, initial water-table depth ``depthwt`` (iverson) or
initial suction ``suction0`` kPa (greenampt).

Outputs (GeoTIFF under the output folder): per step ``fs`` (minimum FS over depth), ``zfs``
(its depth, m), ``psi`` (pressure head there, m), ``unstable`` (FS < 1); at the end ``ttf``
(time to failure, h; MV where it never fails); with ``gauges`` the time series
``fs_gauges.csv`` and ``psi_gauges.csv``. SHALSTAB writes ``qcrit`` (mm/day) and
``shalstab_class``; SINMAP writes ``si``.

Probability of failure (a Monte Carlo): ``--samples N`` with uncertain parameters in the case
file's ``[uncertain]`` table, Latin-hypercube sampled by the framework::

    python -m maplang models/initiation.py --config CASE.toml --samples 1000 --out OUT

    [uncertain]   # in CASE.toml
    suction0 = { dist = "truncnormal", mean = 60.0, sd = 18.0, min = 0.5, max = 300.0 }
    cohesion_factor = { dist = "normal", mean = 1.0, sd = 0.2 }

The sampled quantities are scalar Parameters: ``suction0`` (kPa), ``cohesion_factor``,
``ks_factor`` and ``depth_factor`` (multipliers of every zone's c', K_s and of the soil depth),
``phi_shift`` (degrees added to every zone's phi'). Each sample runs the whole model and
collects the final step's ``fs`` and ``unstable``; the framework writes ``unstable_prob.tif``
(P(FS < 1)), ``fs_mean``, ``fs_std``, ``fs_p_gt_1``, ... and ``samples.csv``; ``postmcloop``
writes ``pof.tif`` (= P(FS < 1)) and, for iverson/greenampt, the FOSM cross-check
``pof_fosm.tif`` = Phi((1 - FS(mu))/sigma_FS) and ``fs_fosm_sd.tif``
(:func:`maplang.framework.fosm.fosm`: central differences at +-1 sd of the design). Without
``--samples`` the model runs once at the parameters' values. Per-sample rasters are written
only with ``sample_maps=true``.
"""

from __future__ import annotations

import bisect
import csv
import math
from pathlib import Path as FilePath

from maplang import (
    Field,
    List,
    MapOrNumber,
    Parameter,
    Points,
    TimeoutputTimeseries,
    ValueScale,
    abs,
    accuflux,
    atan,
    cos,
    cover,
    directional,
    ifthen,
    ifthenelse,
    lddcreate,
    mapaverage,
    mapmaximum,
    mapminimum,
    max,
    min,
    nominal,
    roundoff,
    scalar,
    slope,
    tan,
)
from maplang.compile import fused
from maplang.errors import InputError
from maplang.framework import DynamicModel, MonteCarloModel, Path
from maplang.framework.fosm import design_moments, fosm
from maplang.ops.infiltration import routeexcess
from maplang.ops.lookup import LookupError_, lookupscalar, read_table
from maplang.ops.stability import (
    GAMMA_W,
    GRAVITY,
    fredlund_xing,
    greenampt_front,
    greenampt_fs,
    iverson_fs,
    shalstab_class,
    shalstab_qcrit,
    sinmap_si,
)

ZONE_KEYS = {
    "common": ("cohesion", "phi", "gamma_s", "ks"),  # Pa, deg, N/m3, m/s
    "iverson": ("d0",),  # m2/s
    "greenampt": ("theta_s",),  # and theta_i, or swcc_a/n/m for theta_i from the SWCC
    "shalstab": (),
    "sinmap": (),
}
OPTIONAL_KEYS = (
    "phi_b",
    "sf",
    "swcc_a",
    "swcc_n",
    "swcc_m",
    "swcc_psi_r",
    "theta_r",
    "iz",
    "theta_i",
)
KNOWN_KEYS = set(OPTIONAL_KEYS).union(*ZONE_KEYS.values())
MM_DAY = 86.4e6  # (mm/day) / (m/s)


# ----------------------------------------------------------------------------- inputs


def read_zone_table(path, method: str) -> dict[int, dict[str, float]]:
    """Per-zone soil parameters from a TOML file with ``[zones.<id>]`` tables, checked.

    Parameters
    ----------
    path : str or Path
        The TOML file.
    method : str
        The model's method; fixes the required keys (``ZONE_KEYS``).

    Returns
    -------
    dict
        zone id -> {key: float}. Raises InputError naming the file, zone and key.
    """
    try:
        zones = read_table(path, "zones")
    except LookupError_ as exc:
        raise InputError(f"zone_table: {exc}") from None
    need = ZONE_KEYS["common"] + ZONE_KEYS[method]
    out = {}
    for key, table in zones.items():
        missing = [k for k in need if k not in table]
        if missing:
            raise InputError(f"zone_table: {path}: zone {key} lacks {', '.join(missing)}")
        vals = {}
        for k, v in table.items():
            if k not in KNOWN_KEYS:
                raise InputError(f"zone_table: {path}: zone {key}: unknown key {k!r}")
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
                raise InputError(f"zone_table: {path}: zone {key}: {k} must be a number")
            vals[k] = float(v)
        for k in ("ks", "gamma_s", "d0", "theta_s"):
            if k in vals and vals[k] <= 0:
                raise InputError(f"zone_table: {path}: zone {key}: {k} must be > 0")
        if vals["cohesion"] < 0 or not 0 < vals["phi"] < 90:
            raise InputError(
                f"zone_table: {path}: zone {key}: need cohesion >= 0 and 0 < phi < 90 deg"
            )
        out[key] = vals
    return out


def zone_fields(zones: Field, table: dict, keys, source="zone_table") -> dict[str, Field]:
    """One scalar Field per parameter key, looked up from the zone map (MV zone -> MV).

    Raises InputError when a zone of the map has no row, or lacks a key another zone has.
    """
    try:
        return {k: lookupscalar(table, k, zones, missing="error", label="zones") for k in keys}
    except LookupError_ as exc:
        raise InputError(f"{source}: {exc}") from None


def read_rain_series(path) -> tuple[list[float], list[float]]:
    """Rain periods from a CSV with header ``start_h,end_h,intensity``.

    Periods must be contiguous (each starts where the previous ended, the first at 0), with
    end > start and finite, non-negative intensity: a gap, overlap or blank value is an error.

    Returns
    -------
    (bounds, rates)
        Period boundaries in seconds (one more than the rates) and the intensities.
    """
    path = FilePath(path)
    with path.open(newline="") as fh:
        rows = list(csv.DictReader(fh))
    if not rows or set(rows[0]) != {"start_h", "end_h", "intensity"}:
        raise InputError(f"rain_series: {path}: expected columns start_h,end_h,intensity")
    bounds = []
    rates = []
    for n, r in enumerate(rows, start=2):
        try:
            a, b, i = float(r["start_h"]), float(r["end_h"]), float(r["intensity"])
        except (TypeError, ValueError):
            raise InputError(f"rain_series: {path} line {n}: blank or non-numeric value") from None
        if not (math.isfinite(a) and math.isfinite(b) and math.isfinite(i)) or i < 0:
            raise InputError(f"rain_series: {path} line {n}: need finite times, intensity >= 0")
        if b <= a:
            raise InputError(f"rain_series: {path} line {n}: end_h must be > start_h")
        expect = bounds[-1] if bounds else 0.0
        if abs(a - expect) > 1e-9:
            kind = "gap" if a > expect else "overlap"
            raise InputError(
                f"rain_series: {path} line {n}: {kind} — period starts at {a} h but the "
                f"previous one ends at {expect} h (periods must be contiguous from 0)"
            )
        if not bounds:
            bounds.append(a)
        bounds.append(b)
        rates.append(i)
    return [b * 3600.0 for b in bounds], rates


def slope_degrees(dem: Field | None, slope_map: Field | None) -> Field:
    """Slope angle (deg) from a slope raster or from the DEM (Horn); checks 0 <= slope < 90."""
    if slope_map is not None:
        s, what = slope_map, "slope raster"
    else:
        s, what = scalar(atan(slope(dem))), "slope from the DEM"
    lo, hi = mapminimum(s), mapmaximum(s)
    if lo < 0 or hi >= 90:
        raise InputError(
            f"{what}: angles must be in [0, 90) degrees, found {lo:.3g}..{hi:.3g} "
            "(a slope raster in percent or radians, or a DEM in the wrong units?)"
        )
    return s


def catani_depth(slope_deg: Field, h_min=0.2, h_max=4.5) -> Field:
    """Catani et al. (2010) soil depth (m) from slope, as the ``shalstab`` package uses.

    h = h_max (1 - (tan b - tan b_min)/(tan b_max - tan b_min) (1 - h_min/h_max)).
    """
    t = tan(directional(slope_deg))
    tmin, tmax = mapminimum(t), mapmaximum(t)
    return h_max * (1 - (t - tmin) / (tmax - tmin) * (1 - h_min / h_max))


# ----------------------------------------------------------------------------- physics drivers


def rain_rates(rates, unit: str, ks: Field) -> list[Field]:
    """Rain per period as Fields in m/s (``unit`` "mm/h" or "ksat": fraction of K_s)."""
    if unit == "mm/h":
        return [Field.full(r / 1000.0 / 3600.0, ks) for r in rates]
    return [ks * r for r in rates]


def route_infiltration(ldd, rain: Field, ks: Field, depthwt: Field, iz: Field) -> Field:
    """TRIGRS's infiltration with run-on: min(rain + run-on, K_s), 0 where the table is at
    the surface (which also exfiltrates a negative background flux)."""
    cap = ifthenelse(depthwt > 0, ks, 0.0)
    supply = rain + ifthenelse((depthwt <= 0) & (iz < 0), -iz, 0.0)
    if ldd is None:
        return min(supply, cap)
    return routeexcess(ldd, supply, cap)[0]


def initial_theta(p: dict[str, Field], suction_kpa: Field) -> Field:
    """theta_i: the zone table's value, else the Fredlund–Xing SWCC at the initial suction."""
    if "theta_i" in p:
        return p["theta_i"]
    for k in ("swcc_a", "swcc_n", "swcc_m"):
        if k not in p:
            raise InputError("zone_table: greenampt needs theta_i or swcc_a, swcc_n, swcc_m")
    psi_r = p.get("swcc_psi_r", 1500.0)
    return fredlund_xing(suction_kpa, p["theta_s"], p["swcc_a"], p["swcc_n"], p["swcc_m"], psi_r)


def effective_saturation(theta: Field, p: dict[str, Field]) -> Field:
    """Se = (theta - theta_r)/(theta_s - theta_r), clipped to [0, 1] (theta_r default 0)."""
    tr = p.get("theta_r", 0.0)
    return min(max((theta - tr) / (p["theta_s"] - tr), 0.0), 1.0)


@fused
def failure_step(fs, ttf, t_h):
    """(FS < 1, time to failure): ``ttf`` (h, MV until failure) takes ``t_h`` where a cell is
    unstable for the first time."""
    unstable = fs < 1.0
    return unstable, cover(ttf, ifthen(unstable, t_h))


@fused
def front_depth(cumulative, dtheta, slope_deg):
    """Vertical depth (m) of a Green–Ampt front: Z_w = F / (dtheta cos(slope))."""
    return cumulative / (dtheta * cos(directional(slope_deg)))


# ----------------------------------------------------------------------------- the model


class Initiation(DynamicModel, MonteCarloModel):
    """Rainfall infiltration + infinite-slope stability (iverson/greenampt/shalstab/sinmap)."""

    default_steps = 24
    samples_optional = True  # without --samples: a deterministic run
    method = Parameter(
        "iverson", choices=("iverson", "greenampt", "shalstab", "sinmap"), help="method"
    )
    dem = Path("dem.tif", help="DEM raster (m); slope and flow directions from it")
    slope_map = Path("", help="slope raster in degrees (overrides the DEM's slope)")
    depth = MapOrNumber(
        2.0,
        unit="m",
        range=(0.0, None),
        keywords=("catani",),
        help="soil depth (vertical); 'catani': from the slope",
    )
    zones = Path("", help="zone raster (nominal); empty: one zone with id 1")
    zone_table = Path("zones.toml", help="TOML with [zones.<id>] soil parameters")
    rain = Parameter(10.0, unit="rain_unit", range=(0.0, None), help="constant rain intensity")
    rain_series = Path("", help="CSV start_h,end_h,intensity (overrides rain)")
    rain_unit = Parameter("mm/h", choices=("mm/h", "ksat"), help="unit of rain intensities")
    dt = Parameter(3600.0, unit="s", range=(1e-6, None), help="time step length")
    depthwt = MapOrNumber(
        "",
        unit="m",
        range=(0.0, None),
        help="iverson: initial water-table depth; default the soil depth",
    )
    iz_map = MapOrNumber(
        "",
        unit="m/s",
        help="iverson: steady background infiltration I_ZLT; default the zone table's iz, else 0",
    )
    suction0 = Parameter(60.0, unit="kPa", range=(0.0, None), help="initial matric suction")
    strength = Parameter("phib", choices=("ignore", "phib", "vanapalli"), help="suction strength")
    finite = Parameter(True, help="iverson: impermeable base at the soil depth (finite depth)")
    runon = Parameter(True, help="iverson: route rain in excess of K_s downslope (ldd)")
    nz = Parameter(10, range=(1, 1000), help="depth increments for the FS profile")
    gamma_w = Parameter(GAMMA_W, unit="N/m3", range=(9000.0, 11000.0), help="water unit weight")
    cohesion_factor = Parameter(1.0, range=(0.0, None), help="multiplier of every zone's c'")
    phi_shift = Parameter(
        0.0,
        unit="deg",
        range=(-45.0, 45.0),
        help="added to every zone's phi' (result clipped to 0.1..89)",
    )
    ks_factor = Parameter(1.0, range=(1e-6, None), help="multiplier of every zone's K_s")
    depth_factor = Parameter(1.0, range=(1e-6, None), help="multiplier of the soil depth")
    sample_maps = Parameter(False, help="Monte Carlo: also write every sample's rasters")
    qcrit_bounds = List[float](
        (50.0, 100.0, 200.0, 400.0),
        unit="mm/day",
        range=(0.0, None),
        min_items=1,
        help="SHALSTAB class bounds",
    )
    recharge = Parameter(50.0, unit="mm/day", range=(0.0, None), help="SINMAP/SHALSTAB recharge")
    gauges = Points("", help="points 'name:x:y;...' for the fs/psi time series (CSV)")

    # -------------------------------------------------------------- setup
    def _report(self, field, name):
        """report(), except inside Monte Carlo samples unless ``sample_maps``."""
        if self.sample_maps or self.nrSamples() == 0:
            self.report(field, name)

    def initial(self):
        self._setup()
        if self.method == "iverson":
            self._report(self.infil[0], "infil")
        elif self.method in ("shalstab", "sinmap"):
            self._steady()
        self.series = {}
        if self.gauges and (self.sample_maps or self.nrSamples() == 0):
            points = self.readparameter("gauges", self.z)
            self.series = {
                n: TimeoutputTimeseries(f"{n}_gauges", self, points) for n in ("fs", "psi")
            }

    INPUTS = (
        "method",
        "dem",
        "slope_map",
        "depth",
        "zones",
        "zone_table",
        "rain_series",
        "depthwt",
        "iz_map",
        "runon",
    )  # the parameters the read inputs depend on

    def premcloop(self):
        # read the rasters and tables once: every sample and FOSM pass starts from here
        self.inputs = self._read_inputs()

    def _read_inputs(self) -> dict:
        """The rasters, tables and flow directions, checked (no sampled quantity in them)."""
        key = tuple(getattr(self, k) for k in self.INPUTS)
        cached = getattr(self, "inputs", None)
        if cached is not None and cached["key"] == key:
            return cached
        z = scalar(self.readmap(self.dem))  # an integer ASCII grid is a DEM too
        if z.grid.is_geographic:
            raise InputError(f"dem: {self.dem} has a geographic CRS; the model needs metres")
        smap = None
        if self.slope_map:
            smap = self.readmap(self.slope_map)
            z.grid.check_same(smap.grid, f"slope_map ({self.slope_map}) vs dem")
        slope_deg = slope_degrees(z, smap)
        if self.depth == "catani":
            soil = catani_depth(slope_deg)
        else:
            soil = self.readparameter("depth", slope_deg)
        if mapminimum(soil) <= 0:
            raise InputError(
                f"depth: soil depth must be > 0 m, found minimum {mapminimum(soil):.3g}"
            )
        if self.zones:
            zmap = self.readmap(self.zones)
            z.grid.check_same(zmap.grid, f"zones ({self.zones}) vs dem")
            if zmap.scale not in (ValueScale.NOMINAL, ValueScale.ORDINAL):
                if mapmaximum(abs(zmap - roundoff(zmap))) > 0:
                    raise InputError(f"zones: {self.zones} must hold integer zone ids")
                zmap = nominal(zmap)
        else:
            zmap = Field.full(1, z, ValueScale.NOMINAL)
        table = read_zone_table(self.zone_table, self.method)
        keys = sorted(set().union(*table.values()))
        inputs = {
            "key": key,
            "z": z,
            "slope_deg": slope_deg,
            "soil": soil,
            "p": zone_fields(zmap, table, keys, source=f"zone_table {self.zone_table}"),
            "series": read_rain_series(self.rain_series) if self.rain_series else None,
        }
        if self.method == "iverson":
            inputs["depthwt"] = self.readparameter("depthwt", soil)  # None: the soil depth
            inputs["iz"] = self.readparameter("iz_map", soil)
            inputs["ldd"] = lddcreate(z) if self.runon else None
        return inputs

    def _setup(self):
        """Take the inputs, apply the sampled factors, set the t = 0 state."""
        inputs = self._read_inputs()
        self.z, self.slope_deg = inputs["z"], inputs["slope_deg"]
        self.soil = inputs["soil"] * self.depth_factor
        self.p = dict(inputs["p"])
        self.p["cohesion"] = self.p["cohesion"] * self.cohesion_factor
        if self.phi_shift != 0.0:
            self.p["phi"] = min(max(self.p["phi"] + self.phi_shift, 0.1), 89.0)
        self.p["ks"] = self.p["ks"] * self.ks_factor
        self.t = 0.0
        self.ttf = Field.full(math.nan, self.soil)  # time to failure, h: MV until a cell fails
        if inputs["series"] is not None:
            self.bounds, self.rates = inputs["series"]
        else:
            self.bounds, self.rates = [0.0, self.dt * max(self.nrTimeSteps(), 1)], [self.rain]
        self.rain_fields = rain_rates(self.rates, self.rain_unit, self.p["ks"])
        if self.method == "iverson":
            self._init_iverson(inputs)
        elif self.method == "greenampt":
            self._init_greenampt()

    def _init_iverson(self, inputs):
        dwt = inputs["depthwt"]
        self.dwt = dwt if dwt is not None else self.soil
        iz = inputs["iz"]
        self.iz = iz if iz is not None else self.p.get("iz", Field.full(0.0, self.soil))
        self.infil = [
            route_infiltration(inputs["ldd"], r, self.p["ks"], self.dwt, self.iz)
            for r in self.rain_fields
        ]

    def _init_greenampt(self):
        head0 = self.suction0 * 1000.0 / self.gamma_w  # initial suction head, m
        self.psi0 = Field.full(-head0, self.soil)
        self.theta_i = initial_theta(self.p, Field.full(self.suction0, self.soil))
        self.dtheta = self.p["theta_s"] - self.theta_i
        if mapminimum(self.dtheta) <= 0:
            raise InputError("zone_table: theta_s must exceed the initial water content")
        self.se0 = effective_saturation(self.theta_i, self.p)
        self.sf = self.p.get("sf", Field.full(head0, self.soil))
        self.F = Field.full(0.0, self.soil)

    # -------------------------------------------------------------- steady-state methods
    def _steady(self):
        area = accuflux(lddcreate(self.z), Field.full(self.z.grid.cellarea, self.z))
        p = self.p
        t = p["ks"] * self.soil * cos(directional(self.slope_deg))  # transmissivity, m2/s
        if self.method == "shalstab":
            q, unc = shalstab_qcrit(
                self.slope_deg,
                area,
                self.z.grid.cellsize,
                self.soil,
                p["cohesion"],
                p["phi"],
                p["gamma_s"] / GRAVITY,
                t,
            )
            self._report(q * MM_DAY, "qcrit")
            self._report(shalstab_class(q, unc, self.qcrit_bounds), "shalstab_class")
            unstable = (q * MM_DAY < self.recharge) | (unc == 1)
            self._report(unstable, "unstable")
            self.collect(unstable, "unstable")
        else:
            c_dim = p["cohesion"] / (self.soil * p["gamma_s"])
            x = self.recharge / 1000.0 / 86400.0 / t
            si = sinmap_si(
                self.slope_deg,
                area / self.z.grid.cellsize,
                (0.8 * c_dim, 1.2 * c_dim),
                (p["phi"] - 2, p["phi"] + 2),
                (0.5 * x, 1.5 * x),
                r=GAMMA_W / mapaverage(p["gamma_s"]),
            )
            self._report(si, "si")
            self.collect(si, "si", thresholds=[1.0])
        self.stop()

    # -------------------------------------------------------------- transient methods
    def _fs_now(self):
        p = self.p
        if self.method == "iverson":
            return iverson_fs(
                self.slope_deg,
                self.soil,
                self.dwt,
                p["ks"],
                p["d0"],
                p["cohesion"],
                p["phi"],
                p["gamma_s"],
                self.infil,
                self.bounds,
                self.t,
                iz=self.iz,
                nz=self.nz,
                gamma_w=self.gamma_w,
                finite=self.finite,
            )
        zw = front_depth(self.F, self.dtheta, self.slope_deg)
        return greenampt_fs(
            self.slope_deg,
            self.soil,
            zw,
            self.psi0,
            p["cohesion"],
            p["phi"],
            p["gamma_s"],
            gamma_w=self.gamma_w,
            strength=self.strength,
            phi_b=p.get("phi_b"),
            se0=self.se0,
            nz=self.nz,
        )

    def _advance_front(self, t0, t1):
        """Green–Ampt front from t0 to t1 (s), split at the rain periods' bounds."""
        k = bisect.bisect_right(self.bounds, t0) - 1
        t = t0
        while t < t1 - 1e-9:
            hi = min(t1, self.bounds[k + 1]) if k + 1 < len(self.bounds) else t1
            rain = self.rain_fields[k] if 0 <= k < len(self.rain_fields) else 0.0
            self.F = greenampt_front(
                self.slope_deg, self.F, hi - t, rain, self.p["ks"], self.dtheta, self.sf
            )
            t = hi
            k += 1

    def dynamic(self):
        if self.method in ("shalstab", "sinmap"):  # steady state: written by initial()
            self.stop()
            return
        t1 = self.currentTimeStep() * self.dt
        if self.method == "greenampt":
            self._advance_front(self.t, t1)
        self.t = t1
        fs, zfs, psi = self._fs_now()
        unstable, self.ttf = failure_step(fs, self.ttf, self.t / 3600.0)
        self._report(fs, "fs")
        self._report(zfs, "zfs")
        self._report(psi, "psi")
        self._report(unstable, "unstable")
        for name, series in self.series.items():
            series.sample({"fs": fs, "psi": psi}[name])
        # Monte Carlo: the last call of a sample counts, i.e. the final step
        self.collect(fs, "fs", thresholds=[1.0], percentiles=[5, 50, 95], range=(0.0, 10.0))
        self.collect(unstable, "unstable")
        if self.currentTimeStep() == self.nrTimeSteps():
            self._report(self.ttf, "ttf")

    # -------------------------------------------------------------- probability of failure
    def postmcloop(self):
        self.report(self.stats("unstable").probability(), "pof")
        if self.method not in ("iverson", "greenampt"):
            return
        moments = {k: m for k, m in design_moments(self).items() if m[1] > 0}
        if moments:
            res = fosm(self, "fs", moments)
            self.report(res.probability_below(1.0), "pof_fosm")
            self.report(res.sd, "fs_fosm_sd")


MODEL = Initiation
