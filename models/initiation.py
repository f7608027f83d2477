"""Rainfall-induced shallow landslide initiation: infiltration + infinite-slope stability, PoF.

Methods (``--set method=...``), all on an infinite slope, per cell (thesis 4.1-4.3; SCIENCE.md 3):

* ``iverson`` — TRIGRS's saturated Iverson (2000) solution (finite depth with an impermeable
  base at the soil depth, or ``finite=false`` for infinite depth); rain above K_s is routed to
  the downslope cell along an ldd (``runon=true``, TRIGRS's TopoIndex step done with maplang's
  ``lddcreate``; see :mod:`maplang.ops.infiltration`). FS by the TRIGRS formula.
* ``greenampt`` — Green–Ampt wetting front on the slope (Chen & Young 2006); the wetted zone
  loses its suction (psi = 0), the soil below keeps the initial suction, whose strength counts
  by Fredlund et al. (1978) ``phi_b`` or Vanapalli et al. (1996) with the Fredlund–Xing SWCC.
* ``shalstab`` — Montgomery & Dietrich (1994) critical steady recharge and classes.
* ``sinmap`` — Pack et al. (1998) stability index.

Inputs: ``dem`` (slope from it by ``slope()``, Horn) or a ``slope`` raster in degrees, ``depth``
(raster or number, m, vertical), ``zones`` raster (nominal) with per-zone soil parameters in
the ``zone_table`` TOML (``[zones.<id>]`` tables; keys listed in ``ZONE_KEYS``), rainfall as a
constant ``rain`` or a ``rain_series`` CSV (``start_h,end_h,intensity`` rows, contiguous) in
``rain_unit`` mm/h or fraction of K_s, initial water-table depth ``depthwt`` (iverson) or
initial suction ``suction0`` kPa (greenampt).

Outputs (GeoTIFF under the output folder): per step ``fs`` (minimum FS over depth), ``zfs``
(its depth, m), ``psi`` (pressure head there, m), ``unstable`` (FS < 1); at the end ``ttf``
(time to failure, h; MV where it never fails). SHALSTAB writes ``qcrit`` (mm/day) and
``shalstab_class``; SINMAP writes ``si``.

Probability of failure (a maplang Monte Carlo; thesis 4.3): ``--samples N`` with uncertain
parameters in the case file's ``[uncertain]`` table, Latin-hypercube sampled by the framework::

    python -m maplang models/initiation.py --config CASE.toml --samples 1000 --out OUT

    [uncertain]   # in CASE.toml
    suction0 = { dist = "truncnormal", mean = 60.0, sd = 18.0, min = 0.5, max = 300.0 }
    cohesion_factor = { dist = "normal", mean = 1.0, sd = 0.2 }

The sampled quantities are scalar Parameters: ``suction0`` (kPa), ``cohesion_factor`` and
``ks_factor`` and ``depth_factor`` (multipliers of every zone's c', K_s and of the soil depth),
``phi_shift`` (degrees added to every zone's phi'). Each sample runs the whole model (a sampled
suction also changes theta_i and the Green–Ampt front speed) and collects the final step's FS
(``fs`` with threshold 1) and unstable mask; the framework writes ``unstable_prob.tif``
(P(FS < 1)), ``fs_mean``, ``fs_std``, ``fs_p_gt_1``, ... and ``samples.csv``; ``postmcloop``
writes ``pof.tif`` (= P(FS < 1)) and, for iverson/greenampt, the FOSM cross-check
``pof_fosm.tif`` = Phi((1 - FS(mu))/sigma_FS) and ``fs_fosm_sd.tif``, with sigma_FS from
central differences (+-1 sd) of the final FS in each sampled parameter, whose means and sds are
taken from the drawn design (``samples.csv``). Without ``--samples`` the model runs
deterministically at the parameters' values. Per-sample rasters are written only with
``sample_maps=true``.
"""

from __future__ import annotations

import csv
import math
import tomllib
from pathlib import Path

import numpy as np
from scipy import stats

from maplang import Field, ValueScale, accuflux, lddcreate, slope
from maplang.framework import DynamicModel, MonteCarloModel, Parameter
from maplang.framework.base import context
from maplang.ops.infiltration import routeexcess
from maplang.ops.stability import (
    GAMMA_W,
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
    "greenampt": ("theta_s", "theta_i"),  # or swcc_a/n/m for theta_i from the SWCC
    "shalstab": (),
    "sinmap": (),
}
OPTIONAL_KEYS = ("phi_b", "sf", "swcc_a", "swcc_n", "swcc_m", "swcc_psi_r", "theta_r", "iz")
KNOWN_KEYS = set(OPTIONAL_KEYS).union(*ZONE_KEYS.values())


from maplang.errors import InputError  # noqa: E402  (bad model input: names the file/parameter)

# ----------------------------------------------------------------------------- inputs


def read_zone_table(path, method: str) -> dict[int, dict[str, float]]:
    """Per-zone soil parameters from a TOML file with ``[zones.<id>]`` tables."""
    path = Path(path)
    try:
        doc = tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise InputError(f"zone_table: no such file: {path}") from None
    except tomllib.TOMLDecodeError as e:
        raise InputError(f"zone_table: {path} is not valid TOML: {e}") from None
    zones = doc.get("zones")
    if not isinstance(zones, dict) or not zones:
        raise InputError(f"zone_table: {path} has no [zones.<id>] tables")
    need = ZONE_KEYS["common"] + ZONE_KEYS[method]
    if method == "greenampt":
        need = ZONE_KEYS["common"] + ("theta_s",)
    out = {}
    for zid, table in zones.items():
        try:
            key = int(zid)
        except ValueError:
            raise InputError(f"zone_table: {path}: zone id {zid!r} is not an integer") from None
        missing = [k for k in need if k not in table]
        if missing:
            raise InputError(f"zone_table: {path}: zone {key} lacks {', '.join(missing)}")
        vals = {}
        for k, v in table.items():
            if k not in KNOWN_KEYS:
                raise InputError(f"zone_table: {path}: zone {key}: unknown key {k!r}")
            if not isinstance(v, (int, float)) or not math.isfinite(v):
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
    """One scalar Field per parameter key, looked up from the zone map (MV zone -> MV)."""
    z = zones.values
    valid = ~zones.mask
    present = np.unique(z[valid])
    absent = [int(v) for v in present if int(v) not in table]
    if absent:
        raise InputError(
            f"{source}: zones {absent} occur in the zone map but have no parameters "
            f"(tables present: {sorted(table)})"
        )
    out = {}
    for k in keys:
        a = np.full(z.shape, np.nan)
        for zid in present:
            zid = int(zid)
            if k not in table[zid]:
                raise InputError(f"{source}: zone {zid} lacks {k}")
            a[valid & (z == zid)] = table[zid][k]
        out[k] = Field.from_numpy(a, like=zones)
    return out


def read_rain_series(path) -> tuple[np.ndarray, np.ndarray]:
    """Rain periods from a CSV with header ``start_h,end_h,intensity``; returns (bounds_s, rates).

    Periods must be contiguous (each starts where the previous ended, the first at 0), with
    end > start and finite, non-negative intensity: a gap, overlap or blank value is an error.
    """
    path = Path(path)
    if not path.exists():
        raise InputError(f"rain_series: no such file: {path}")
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
    return np.asarray(bounds) * 3600.0, np.asarray(rates)


def slope_degrees(dem: Field | None, slope_map: Field | None) -> Field:
    """Slope angle (deg) from a slope raster or from the DEM (Horn); checks 0 <= slope < 90."""
    if slope_map is not None:
        s = slope_map
        what = "slope raster"
    else:
        s = Field.from_numpy(np.degrees(np.arctan(slope(dem).values)), like=dem)
        what = "slope from the DEM"
    v = s.values[~s.mask]
    if v.size and (v.min() < 0 or v.max() >= 90):
        raise InputError(
            f"{what}: angles must be in [0, 90) degrees, found {v.min():.3g}..{v.max():.3g} "
            "(a slope raster in percent or radians, or a DEM in the wrong units?)"
        )
    return s


def catani_depth(slope_deg: Field, h_min=0.2, h_max=4.5) -> Field:
    """Catani et al. (2010) soil depth from slope (as the ``shalstab`` package uses)."""
    t = np.tan(np.radians(slope_deg.values))
    tmin, tmax = np.nanmin(t), np.nanmax(t)
    h = h_max * (1 - (t - tmin) / (tmax - tmin) * (1 - h_min / h_max))
    return Field.from_numpy(h, like=slope_deg)


# ----------------------------------------------------------------------------- physics drivers


def rain_rates(bounds_s, rates, unit: str, ks: Field) -> list[Field]:
    """Rain per period as Fields in m/s (``unit`` "mm/h" or "ksat": fraction of K_s)."""
    if unit == "mm/h":
        return [Field.full(r / 1000.0 / 3600.0, ks) for r in rates]
    if unit == "ksat":
        return [Field.from_numpy(ks.values * r, like=ks) for r in rates]
    raise InputError(f"rain_unit: expected 'mm/h' or 'ksat', got {unit!r}")


def route_infiltration(ldd, rain: Field, ks: Field, depthwt: Field, iz: Field) -> Field:
    """TRIGRS's infiltration with run-on: min(rain + run-on, K_s), 0 where the table is at
    the surface (which also exfiltrates a negative background flux)."""
    d = depthwt.values
    cap = np.where(d > 0, ks.values, 0.0)
    supply = rain.values + np.where((d <= 0) & (iz.values < 0), -iz.values, 0.0)
    like = ks
    if ldd is None:
        return Field.from_numpy(np.minimum(supply, cap), like=like)
    return routeexcess(ldd, Field.from_numpy(supply, like=like), Field.from_numpy(cap, like=like))[
        0
    ]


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
    tr = p["theta_r"].values if "theta_r" in p else 0.0
    se = (theta.values - tr) / (p["theta_s"].values - tr)
    return Field.from_numpy(np.clip(se, 0.0, 1.0), like=theta)


def fosm_pof(fs_fn, means: dict, sds: dict) -> tuple[Field, Field]:
    """FOSM: FS mean at the means, variance from central differences (+-1 sd) per variable.

    Returns (P(FS < 1) = Phi((1 - mu)/sigma), sigma_FS). Variables independent.
    """
    f0 = fs_fn(**means).values
    var = np.zeros_like(f0)
    for k, sd in sds.items():
        up = dict(means)
        dn = dict(means)
        up[k] = means[k] + sd
        dn[k] = means[k] - sd
        g = (fs_fn(**up).values - fs_fn(**dn).values) / 2.0
        var += g * g
    sig = np.sqrt(var)
    with np.errstate(divide="ignore", invalid="ignore"):
        p = np.where(sig > 0, stats.norm.cdf((1.0 - f0) / np.where(sig > 0, sig, 1)), f0 < 1)
    p = np.where(np.isnan(f0), np.nan, p)
    like = fs_fn(**means)
    return Field.from_numpy(p.astype(float), like=like), Field.from_numpy(sig, like=like)


# ----------------------------------------------------------------------------- the model


class Initiation(DynamicModel, MonteCarloModel):
    """Rainfall infiltration + infinite-slope stability (iverson/greenampt/shalstab/sinmap)."""

    default_steps = 24
    samples_optional = True  # without --samples: a deterministic run
    method = Parameter(
        "iverson", choices=("iverson", "greenampt", "shalstab", "sinmap"), help="method"
    )
    dem = Parameter("dem.tif", help="DEM raster (m); slope and flow directions from it")
    slope_map = Parameter("", help="slope raster in degrees (overrides the DEM's slope)")
    depth = Parameter("2.0", help="soil depth: raster path or number (m, vertical); 'catani'")
    zones = Parameter("", help="zone raster (nominal); empty: one zone with id 1")
    zone_table = Parameter("zones.toml", help="TOML with [zones.<id>] soil parameters")
    rain = Parameter(10.0, unit="rain_unit", range=(0.0, None), help="constant rain intensity")
    rain_series = Parameter("", help="CSV start_h,end_h,intensity (overrides rain)")
    rain_unit = Parameter("mm/h", choices=("mm/h", "ksat"), help="unit of rain intensities")
    dt = Parameter(3600.0, unit="s", range=(1e-6, None), help="time step length")
    depthwt = Parameter("", help="initial water-table depth (m): raster or number; default depth")
    iz_map = Parameter("", help="iverson: raster of steady background infiltration I_ZLT (m/s)")
    suction0 = Parameter(60.0, unit="kPa", range=(0.0, None), help="initial matric suction")
    strength = Parameter("phib", choices=("ignore", "phib", "vanapalli"), help="suction strength")
    finite = Parameter(True, help="iverson: impermeable base at the soil depth (finite depth)")
    runon = Parameter(True, help="iverson: route rain in excess of K_s downslope (ldd)")
    nz = Parameter(10, range=(1, 1000), help="depth increments for the FS profile")
    gamma_w = Parameter(GAMMA_W, unit="N/m3", range=(9000.0, 11000.0), help="water unit weight")
    cohesion_factor = Parameter(1.0, range=(0.0, None), help="multiplier of every zone's c'")
    phi_shift = Parameter(0.0, unit="deg", range=(-45.0, 45.0),
                          help="added to every zone's phi' (result clipped to 0.1..89)")
    ks_factor = Parameter(1.0, range=(1e-6, None), help="multiplier of every zone's K_s")
    depth_factor = Parameter(1.0, range=(1e-6, None), help="multiplier of the soil depth")
    sample_maps = Parameter(False, help="Monte Carlo: also write every sample's rasters")
    qcrit_bounds = Parameter("50,100,200,400", help="SHALSTAB class bounds (mm/day)")
    recharge = Parameter(50.0, unit="mm/day", range=(0.0, None), help="SINMAP/SHALSTAB recharge")

    # -------------------------------------------------------------- setup
    def _raster_or_number(self, value, name, like):
        try:
            return Field.full(float(value), like)
        except ValueError:
            f = self.readmap(value)
            like.grid.check_same(f.grid, f"{name} ({value}) vs the DEM")
            return f

    def _in_sample(self) -> bool:
        ctx = context(self)
        return ctx.in_mc and ctx.sample is not None

    def _report(self, field, name):
        """report(), except inside Monte Carlo samples unless ``sample_maps``."""
        if self.sample_maps or not self._in_sample():
            self.report(field, name)

    def initial(self):
        self._setup()
        if self.method == "iverson":
            self._report(self.infil[0], "infil")
        elif self.method in ("shalstab", "sinmap"):
            self._steady()

    def _setup(self):
        """Read and check the inputs, apply the sampled factors, set the t = 0 state."""
        self.z = self.readmap(self.dem)
        if self.z.scale is not ValueScale.SCALAR:  # e.g. an integer ASCII grid
            self.z = Field.from_numpy(
                self.z.to_numpy(mv=0).astype(np.float64), like=self.z, scale="scalar",
                mask=self.z.mask,
            )
        if self.z.grid.is_geographic:
            raise InputError(f"dem: {self.dem} has a geographic CRS; the model needs metres")
        smap = None
        if self.slope_map:
            smap = self.readmap(self.slope_map)
            self.z.grid.check_same(smap.grid, f"slope_map ({self.slope_map}) vs dem")
        self.slope_deg = slope_degrees(self.z, smap)
        if self.depth == "catani":
            self.soil = catani_depth(self.slope_deg)
        else:
            self.soil = self._raster_or_number(self.depth, "depth", self.slope_deg)
        v = self.soil.values[~self.soil.mask]
        if v.size and v.min() <= 0:
            raise InputError(f"depth: soil depth must be > 0 m, found minimum {v.min():.3g}")
        if self.depth_factor != 1.0:
            self.soil = Field.from_numpy(self.soil.values * self.depth_factor, like=self.soil)
        if self.zones:
            zmap = self.readmap(self.zones)
            self.z.grid.check_same(zmap.grid, f"zones ({self.zones}) vs dem")
            if zmap.scale not in (ValueScale.NOMINAL, ValueScale.ORDINAL):
                v = zmap.values
                if np.any(v[~zmap.mask] != np.round(v[~zmap.mask])):
                    raise InputError(f"zones: {self.zones} must hold integer zone ids")
                zmap = Field.from_numpy(
                    np.where(zmap.mask, 0, v).astype(np.int32),
                    like=zmap,
                    scale="nominal",
                    mask=zmap.mask,
                )
        else:
            zmap = Field.full(1, self.z, ValueScale.NOMINAL)
        table = read_zone_table(self.zone_table, self.method)
        keys = set().union(*[set(t) for t in table.values()])
        self.p = zone_fields(zmap, table, sorted(keys), source=f"zone_table {self.zone_table}")
        for key, fn in (
            ("cohesion", lambda a: a * self.cohesion_factor),
            ("phi", lambda a: np.clip(a + self.phi_shift, 0.1, 89.0)),
            ("ks", lambda a: a * self.ks_factor),
        ):
            if (key != "phi" and fn(1.0) != 1.0) or (key == "phi" and self.phi_shift != 0.0):
                self.p[key] = Field.from_numpy(fn(self.p[key].values), like=self.p[key])
        self.t = 0.0
        self.ttf = np.full(self.z.shape, np.nan)
        if self.rain_series:
            self.bounds, self.rates = read_rain_series(self.rain_series)
        else:
            horizon = self.dt * max(self.nrTimeSteps(), 1)
            self.bounds, self.rates = np.array([0.0, horizon]), np.array([self.rain])
        self.rain_fields = rain_rates(self.bounds, self.rates, self.rain_unit, self.p["ks"])
        getattr(self, f"_init_{self.method}")()

    def _init_iverson(self):
        self.dwt = (
            self._raster_or_number(self.depthwt, "depthwt", self.soil)
            if self.depthwt
            else self.soil
        )
        v = self.dwt.values[~self.dwt.mask]
        if v.size and v.min() < 0:
            raise InputError("depthwt: water-table depth must be >= 0 m")
        if self.iz_map:
            self.iz = self.readmap(self.iz_map)
            self.z.grid.check_same(self.iz.grid, f"iz_map ({self.iz_map}) vs dem")
        else:
            self.iz = self.p.get("iz", Field.full(0.0, self.soil))
        ldd = lddcreate(self.z) if self.runon else None
        self.infil = [
            route_infiltration(ldd, r, self.p["ks"], self.dwt, self.iz) for r in self.rain_fields
        ]

    def _init_greenampt(self):
        self.psi0 = Field.full(-self.suction0 * 1000.0 / self.gamma_w, self.soil)
        suction = Field.full(self.suction0, self.soil)
        self.theta_i = initial_theta(self.p, suction)
        self.dtheta = Field.from_numpy(
            self.p["theta_s"].values - self.theta_i.values, like=self.soil
        )
        if np.any(self.dtheta.values[~self.dtheta.mask] <= 0):
            raise InputError("zone_table: theta_s must exceed the initial water content")
        self.se0 = effective_saturation(self.theta_i, self.p)
        self.sf = self.p.get("sf", Field.full(self.suction0 * 1000.0 / self.gamma_w, self.soil))
        self.F = Field.full(0.0, self.soil)

    def _init_shalstab(self):
        pass

    def _init_sinmap(self):
        pass

    # -------------------------------------------------------------- steady-state methods
    def _area(self):
        ldd = lddcreate(self.z)
        return accuflux(ldd, Field.full(self.z.grid.cellarea, self.z))

    def _steady(self):
        area = self._area()
        p = self.p
        rho_s = Field.from_numpy(p["gamma_s"].values / 9.81, like=self.soil)
        t = Field.from_numpy(
            p["ks"].values * self.soil.values * np.cos(np.radians(self.slope_deg.values)),
            like=self.soil,
        )
        if self.method == "shalstab":
            q, unc = shalstab_qcrit(
                self.slope_deg,
                area,
                self.z.grid.cellsize,
                self.soil,
                p["cohesion"],
                p["phi"],
                rho_s,
                t,
            )
            bounds = tuple(float(b) for b in self.qcrit_bounds.split(","))
            self._report(Field.from_numpy(q.values * 86.4e6, like=q), "qcrit")
            self._report(shalstab_class(q, unc, bounds), "shalstab_class")
            unstable = Field.from_numpy(
                ((q.values * 86.4e6 < self.recharge) | (unc.values == 1)).astype(np.uint8),
                like=q,
                scale="boolean",
                mask=q.mask,
            )
            self._report(unstable, "unstable")
            self.collect(unstable, "unstable")
        else:
            c_dim = p["cohesion"].values / (self.soil.values * p["gamma_s"].values)
            x = self.recharge / 1000.0 / 86400.0 / t.values
            si = sinmap_si(
                self.slope_deg,
                Field.from_numpy(area.values / self.z.grid.cellsize, like=area),
                (
                    Field.from_numpy(0.8 * c_dim, like=area),
                    Field.from_numpy(1.2 * c_dim, like=area),
                ),
                (
                    Field.from_numpy(p["phi"].values - 2, like=area),
                    Field.from_numpy(p["phi"].values + 2, like=area),
                ),
                (Field.from_numpy(0.5 * x, like=area), Field.from_numpy(1.5 * x, like=area)),
                r=1000.0 * 9.81 / float(np.nanmean(p["gamma_s"].values)),
            )
            self._report(si, "si")
            self.collect(si, "si", thresholds=[1.0])
        self.stop()

    # -------------------------------------------------------------- transient methods
    def _fs_now(self):
        p = self.p
        c = p["cohesion"]
        ph = p["phi"]
        if self.method == "iverson":
            return iverson_fs(
                self.slope_deg,
                self.soil,
                self.dwt,
                p["ks"],
                p["d0"],
                c,
                ph,
                p["gamma_s"],
                self.infil,
                self.bounds,
                self.t,
                iz=self.iz,
                nz=self.nz,
                gamma_w=self.gamma_w,
                finite=self.finite,
            )
        psi0 = self.psi0
        zw = Field.from_numpy(
            self.F.values / (self.dtheta.values * np.cos(np.radians(self.slope_deg.values))),
            like=self.F,
        )
        return greenampt_fs(
            self.slope_deg,
            self.soil,
            zw,
            psi0,
            c,
            ph,
            p["gamma_s"],
            gamma_w=self.gamma_w,
            strength=self.strength,
            phi_b=p.get("phi_b"),
            se0=self.se0,
            nz=self.nz,
        )

    def _advance_front(self, t0, t1):
        k = np.searchsorted(self.bounds, t0, side="right") - 1
        t = t0
        while t < t1 - 1e-9:
            hi = min(t1, self.bounds[k + 1]) if k + 1 < len(self.bounds) else t1
            rain = (
                self.rain_fields[k] if 0 <= k < len(self.rain_fields) else Field.full(0.0, self.F)
            )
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
        fs, zfs, psi = self._advance(t1)
        unstable = fs.values < 1.0
        self.ttf[unstable & np.isnan(self.ttf)] = self.t / 3600.0
        self._report(fs, "fs")
        self._report(zfs, "zfs")
        self._report(psi, "psi")
        unstable = Field.from_numpy(
            unstable.astype(np.uint8), like=fs, scale="boolean", mask=fs.mask
        )
        self._report(unstable, "unstable")
        # Monte Carlo: the last call of a sample counts, i.e. the final step
        self.collect(fs, "fs", thresholds=[1.0], percentiles=[5, 50, 95], range=(0.0, 10.0))
        self.collect(unstable, "unstable")
        if self.currentTimeStep() == self.nrTimeSteps():
            self._report(Field.from_numpy(self.ttf, like=fs), "ttf")

    def _advance(self, t1):
        """Advance the state to time t1 (s); returns (fs, zfs, psi) there."""
        if self.method == "greenampt":
            self._advance_front(self.t, t1)
        self.t = t1
        return self._fs_now()

    # -------------------------------------------------------------- probability of failure
    def postmcloop(self):
        p = self.stats("unstable").probability()
        self.report(p, "pof")
        if self.method not in ("iverson", "greenampt"):
            return
        moments = self._design_moments()
        if not moments:
            return
        means = {k: m for k, (m, _) in moments.items()}
        sds = {k: sd for k, (_, sd) in moments.items() if sd > 0}
        t_end = self.nrTimeSteps() * self.dt
        pof, sig = fosm_pof(lambda **kw: self._final_fs(kw, t_end), means, sds)
        self.report(pof, "pof_fosm")
        self.report(sig, "fs_fosm_sd")

    def _design_moments(self) -> dict[str, tuple[float, float]]:
        """Mean and sd of every sampled parameter over the drawn design (OUT/samples.csv)."""
        with open(self.out_dir / "samples.csv", newline="") as fh:
            rows = list(csv.DictReader(fh))
        names = [k for k in (rows[0] if rows else {}) if k in type(self).__dict__
                 and isinstance(type(self).__dict__[k], Parameter)]
        out = {}
        for k in names:
            v = np.array([float(r[k]) for r in rows if r[k] not in ("", None)])
            out[k] = (float(v.mean()), float(v.std(ddof=1)) if v.size > 1 else 0.0)
        return out

    def _final_fs(self, values: dict, t_end: float) -> Field:
        """Final-step FS with the given parameter values (deterministic re-run of the state)."""
        saved = {k: self.__dict__.get(k) for k in values}
        try:
            for k, v in values.items():
                self.__dict__[k] = type(getattr(self, k))(v)
            self._setup()
            return self._advance(t_end)[0]
        finally:
            for k, v in saved.items():
                if v is None:
                    self.__dict__.pop(k, None)
                else:
                    self.__dict__[k] = v


MODEL = Initiation
