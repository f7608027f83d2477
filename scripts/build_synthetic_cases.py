"""Build the SYNTHETIC thesis runout cases ``peringalam`` and ``kaipalli`` (data/<case>/).

The DEMs of the thesis's two Kerala debris flows (Peringalam 2004, Kaipalli 2009; thesis 4.5,
Table 4.2) are not public. These cases are **synthetic** terrains of the same kind, whose
terrain and erodible-layer parameters were back-analysed (``scripts/backanalysis.py``, tables in
``data/<case>/backanalysis.md``) so that one run with the thesis's mean parameters reproduces
the thesis's observations. Nothing in them is surveyed. Each terrain drains east and has:

* a **convergent source hollow** (zone 1) on a 35-50 deg slope: a wide, rounded bowl whose side
  slopes converge on the channel head; it holds the release, a cosine dome of exactly the
  thesis's initial volume (437 m^3 / 2276.25 m^3);
* a **sinuous, incised scour channel** (zone 2): the centreline meanders as
  ``y_c(s) = A sin(2 pi (s - s_1) / lambda) w(s)`` (``w`` a sine-squared window that is 0 at
  both ends), a Gaussian-shaped incision ``D_inc (1 - exp(-(d / (w_ch / 2))^2))`` inside a
  V-shaped valley, with erodible colluvium of depth ``erodible_depth`` on its floor (a cosine
  taper over ``erodible_width``);
* a **slope break** onto a gentler **valley floor / fan** (zone 3) of width ``floor_width``
  between walls of ``side_floor`` degrees, closed downstream by a gentle counter-slope, where the
  deposit spreads and thickens; the domain is large enough that no run reaches its edge;
* optional (``stream_depth > 0``): an **incised stream** crossing the valley floor at the
  channel's mouth (``stream``), or with ``pool_length > 0`` a closed scour pool there; and
  (``floor_erodible_depth > 0``) an erodible valley-floor fill over the first
  ``floor_erodible_length`` m past the break. The back-analysis explored both
  (``data/peringalam/backanalysis_explore.md``); the committed cases use neither;
* **multi-scale roughness**: a seeded Gaussian random surface with power spectrum
  ``P(k) ~ k^-beta`` for wavelengths between ``2 * cellsize`` and ``rough_lmax`` (FFT synthesis),
  scaled to ``rough_rms`` m RMS (halved on the channel floor);
* points **R** (transition: the channel's end at the slope break, on the centreline) and **D**
  (in the deposition zone, ``d_offset`` m past the break, on the axis).

Long profile: the slope angle theta(s) changes smoothly (smoothstep over ``blend`` m) from
``slope_top`` at the crest to ``slope_hollow``, ``slope_channel``, ``slope_channel_end`` and
``slope_floor``; ``z_long(s) = z_0 - int_0^s tan(theta) ds`` (trapezoidal on 0.05 m steps).
Cross profile (``d`` = distance from the centreline)::

    z = z_long(s) + tan(side(s)) (sqrt(d^2 + b(s)^2) - b(s)) + incision(s, d)      (hollow, channel)
    z = z_long(s) + tan(side_floor) * softplus(|d| - floor_width / 2) + tan(fan_cross) |d|  (floor)

blended across the break (smoothstep over ``blend_break`` m), plus ``stream(s, y)`` where a
stream is asked for. The CRS is UTM zone 43N (EPSG:32643, metres), the zone of Kerala; the
origin is a nominal one and does **not** locate the real sites.

Files written to ``data/<case>/`` (GeoTIFF, float64 unless told): ``dem.tif`` (bed surface
under the release, m), ``release.tif`` (release thickness, m, vertical), ``erodible.tif``
(erodible-layer depth, m), ``zones.tif`` (nominal: 1 initiation, 2 scour, 3 deposition, 0
elsewhere; the deposition zone is a *mapped deposit*, as the thesis's are: the valley-floor
cells where the back-analysed run leaves at least 0.1 m, :func:`mapped_deposit`), and
``case.json`` (geometry, volumes, points D and R in map coordinates, the thesis's reference
values). Run::

    .venv/bin/python scripts/build_synthetic_cases.py [--case peringalam kaipalli] [--out data]

It is deterministic (the roughness comes from ``numpy.random.default_rng(rough_seed)``), so
re-running reproduces the committed files bit for bit.
"""

from __future__ import annotations

import argparse
import json
import math
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np

from maplang import Field, Grid, report
from maplang.field import ValueScale

ROOT = Path(__file__).resolve().parents[1]
CRS = "EPSG:32643"  # WGS 84 / UTM zone 43N (metres): the zone of Kerala; origin nominal

ZONE_CODES = {"outside": 0, "initiation": 1, "scour": 2, "deposition": 3}


@dataclass(frozen=True)
class CaseGeometry:
    """Geometry of one synthetic case (lengths m, angles degrees, volumes m^3)."""

    name: str
    release_volume: float
    cellsize: float = 2.0
    # long profile: reach lengths and slope angles
    len_hollow: float = 70.0
    len_channel: float = 190.0
    len_floor: float = 20.0
    len_tail: float = 40.0  # counter-slope closing the valley floor downstream
    slope_top: float = 50.0
    slope_hollow: float = 47.0
    slope_channel: float = 46.0
    slope_channel_end: float = 44.0  # over the channel's last len_lower metres
    len_lower: float = 24.0
    slope_fan_top: float = 30.0  # slope just below the break (the fan's apex) ...
    fan_concavity: float = 50.0  # ... easing to slope_floor over this length (concave fan)
    slope_floor: float = 0.0
    slope_tail: float = -25.0  # negative: rising downstream
    blend: float = 16.0  # length of each slope transition
    blend_break: float = 16.0  # length of the transition at the slope break
    # cross profile
    half_width: float = 60.0  # half width of the raster across the valley
    side_hollow: float = 30.0
    floor_hollow: float = 8.0  # rounding width of the hollow (wide: a spoon-shaped bowl)
    side_valley: float = 30.0
    floor_valley: float = 3.0
    incision_depth: float = 5.0
    channel_width: float = 6.0
    sinuosity_amplitude: float = 10.0
    sinuosity_wavelength: float = 110.0
    floor_width: float = 8.0  # width of the deposition valley floor
    side_floor: float = 30.0  # its walls
    fan_cross: float = 2.0  # cross slope of the floor towards the axis
    # incised stream on the valley floor, running across the valley (north to south) at the
    # channel's mouth: the debris flow enters it over its west bank (0 depth: no stream)
    stream_depth: float = 0.0  # bank height (m)
    stream_width: float = 10.0  # width of its bed (m)
    bank_slope: float = 40.0  # steepest slope of the banks (smoothstep-shaped; mean 2/3 of it)
    stream_slope: float = 2.0  # gradient of its bed, falling southwards
    pool_length: float = 0.0  # > 0: a closed scour pool of this bed length (m, north-south)
    # erodible colluvium on the channel floor
    erodible_depth: float = 1.0
    erodible_width: float = 8.0
    # erodible valley-floor fill at the channel's mouth (the first floor_erodible_length m past
    # the break, floor_erodible_width wide): the flow scours it before it deposits
    floor_erodible_depth: float = 0.0
    floor_erodible_length: float = 20.0
    floor_erodible_width: float = 12.0
    # roughness
    rough_rms: float = 0.25
    rough_beta: float = 3.0
    rough_lmax: float = 80.0
    rough_seed: int = 2004
    # release dome, points
    release_length: float = 32.0
    release_width: float = 18.0
    release_top: float = 10.0  # distance of the release's upslope edge from the crest
    d_offset: float = 14.0  # point D: metres past the slope break
    west: float = 700000.0
    north: float = 1070000.0

    @property
    def length(self) -> float:
        return self.len_hollow + self.len_channel + self.len_floor + self.len_tail

    @property
    def shape(self) -> tuple[int, int]:
        return (
            int(round(2 * self.half_width / self.cellsize)),
            int(round(self.length / self.cellsize)),
        )

    @property
    def s_channel(self) -> float:
        """Along-valley distance of the hollow/channel transition (m)."""
        return self.len_hollow

    @property
    def s_break(self) -> float:
        """Along-valley distance of the slope break onto the valley floor (m)."""
        return self.len_hollow + self.len_channel

    @property
    def stream_bank_run(self) -> float:
        """Horizontal run (m) of a stream bank: a smoothstep is steepest (1.5 x its mean
        gradient) at its middle, so the run is 1.5 D / tan(bank_slope)."""
        return 1.5 * self.stream_depth / math.tan(math.radians(self.bank_slope))

    @property
    def s_tail(self) -> float:
        return self.s_break + self.len_floor


# Table 4.2 (observations and mean parameters) and Table 4.3 (Monte Carlo) of the thesis
THESIS = {
    "peringalam": {
        "initial_volume_m3": 437.0,
        "deposit_volume_m3": 1533.0,
        "deposit_depth_D_m": 5.2,
        "max_depth_observed_m": 6.4,
        "max_depth_simulated_m": 6.6,
        "rho": 2000.0,
        "rho_bed": 2000.0,
        "phi_int": 35.0,
        "delta": 34.0,
        "xi": 250.0,
        "table_4_3": {
            "h_max_D": {"mean": 5.39, "sd": 0.49},
            "h_max": {"mean": 6.407, "sd": 0.53},
            "v_max_R": {"mean": 13.6, "sd": 0.81},
            "v_max_D": {"mean": 5.24, "sd": 1.3},
            "v_max": {"mean": 26.49, "sd": 2.4},
            "h_max_R": {"mean": 1.37, "sd": None},
            "deposit_volume": {"mean": 1885.0, "sd": 197.68},
            "p_h_D_ge_observed": 0.35,
        },
        # thesis 4.7: shares of the deposition area
        "zone_shares": {"p_reach": 0.42, "p_depth_0_2": 0.28, "p_depth_gt_6_any": 0.01},
    },
    "kaipalli": {
        "initial_volume_m3": 2276.25,
        "deposit_volume_m3": None,
        "deposit_depth_D_m": None,
        "max_depth_observed_m": 6.7,
        "rho": 1650.0,
        "rho_bed": 2000.0,
        "phi_int": 33.0,
        "delta": 29.0,
        "xi": 275.0,
        "table_4_3": {
            "h_max_D": {"mean": 5.5, "sd": 0.75},
            "h_max": {"mean": 6.44, "sd": 0.54},
            "v_max_R": {"mean": 10.23, "sd": 0.44},
            "v_max_D": {"mean": 3.3, "sd": 0.62},
            "v_max": {"mean": 31.26, "sd": 1.46},
        },
        "zone_shares": {"p_reach": 0.90, "p_depth_0_2": 0.49, "p_depth_gt_6_any": 0.012},
    },
}

#: the back-analysed cases (values from data/<case>/backanalysis.md, the best feasible run of the
#: search with the case files' ``fv`` scheme; data/<case>/backanalysis_massmov2d.md has the
#: massmov2d search)
CASES = {
    "peringalam": CaseGeometry(
        name="peringalam",
        release_volume=437.0,
        erodible_depth=1.4,
        floor_width=8.0,
        incision_depth=3.0,
        slope_fan_top=30.0,
        fan_concavity=50.0,
    ),
    "kaipalli": CaseGeometry(
        name="kaipalli",
        release_volume=2276.25,
        len_hollow=90.0,
        len_channel=200.0,
        half_width=70.0,
        slope_hollow=46.0,
        slope_channel=42.0,
        slope_channel_end=40.0,
        side_hollow=26.0,
        side_valley=26.0,
        side_floor=26.0,
        slope_fan_top=20.0,
        fan_concavity=20.0,
        slope_tail=-22.0,
        release_length=44.0,
        release_width=28.0,
        floor_width=6.0,
        erodible_depth=1.0,
        incision_depth=5.0,
        rough_seed=2009,
        d_offset=16.0,
    ),
}


def tiny_geometry(**changes) -> CaseGeometry:
    """A tiny case (8 m cells, about 10 x 30 cells) of the same kind, for CI tests."""
    g = CaseGeometry(
        name="tiny",
        release_volume=300.0,
        cellsize=8.0,
        len_hollow=48.0,
        len_channel=96.0,
        len_floor=64.0,
        len_tail=32.0,
        blend=16.0,
        half_width=40.0,
        floor_hollow=8.0,
        incision_depth=2.0,
        channel_width=16.0,
        sinuosity_amplitude=6.0,
        sinuosity_wavelength=96.0,
        floor_width=24.0,
        erodible_depth=0.3,
        erodible_width=16.0,
        rough_rms=0.1,
        rough_lmax=64.0,
        release_length=32.0,
        release_width=32.0,
        release_top=8.0,
        d_offset=16.0,
    )
    return replace(g, **changes)


def _smoothstep(x: np.ndarray) -> np.ndarray:
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3.0 - 2.0 * x)


def slope_angle(s: np.ndarray, g: CaseGeometry) -> np.ndarray:
    """Long-profile slope angle theta(s) (degrees, positive = falling eastwards)."""
    s = np.asarray(s, dtype=float)
    knots = [  # (transition centre, angle after it, transition length)
        (g.len_hollow * 0.45, g.slope_hollow, g.blend),
        (g.s_channel, g.slope_channel, g.blend),
        (g.s_break - g.len_lower, g.slope_channel_end, g.blend),
        (g.s_break, g.slope_fan_top, g.blend_break),
        (g.s_break + 0.5 * g.fan_concavity, g.slope_floor, g.fan_concavity),
        (g.s_tail, g.slope_tail, g.blend),
    ]
    theta = np.full_like(s, g.slope_top)
    prev = g.slope_top
    for centre, angle, width in knots:
        theta += (angle - prev) * _smoothstep((s - centre) / width + 0.5)
        prev = angle
    return theta


def longitudinal_profile(s: np.ndarray, g: CaseGeometry) -> np.ndarray:
    """Valley-axis elevation (m) at along-valley distance ``s`` (m, 0 = crest).

    ``z(s) = z_0 - int_0^s tan(theta(u)) du``, with z = 100 m at the slope break.
    """
    fine = np.arange(0.0, g.length + 0.05, 0.05)
    drop = np.concatenate(
        [
            [0.0],
            np.cumsum(
                0.5
                * (
                    np.tan(np.radians(slope_angle(fine[1:], g)))
                    + np.tan(np.radians(slope_angle(fine[:-1], g)))
                )
                * 0.05
            ),
        ]
    )
    z = -drop
    z += 100.0 - np.interp(g.s_break, fine, z)
    return np.interp(s, fine, z)


def centreline(s: np.ndarray, g: CaseGeometry) -> np.ndarray:
    """Across-valley offset (m) of the channel centreline: a sine meander, 0 outside the
    channel reach and tapered to 0 at both of its ends (sine-squared window)."""
    u = np.clip((np.asarray(s, float) - g.s_channel) / g.len_channel, 0.0, 1.0)
    window = np.sin(math.pi * u) ** 2
    return (
        g.sinuosity_amplitude
        * np.sin(2 * math.pi * (s - g.s_channel) / g.sinuosity_wavelength)
        * window
    )


def roughness(shape: tuple[int, int], g: CaseGeometry) -> np.ndarray:
    """Seeded Gaussian random surface (m), power spectrum ``k^-beta`` for wavelengths in
    [2 cellsize, rough_lmax], zero mean, RMS ``rough_rms``."""
    if g.rough_rms <= 0:
        return np.zeros(shape)
    rng = np.random.default_rng(g.rough_seed)
    noise = np.fft.rfft2(rng.standard_normal(shape))
    ky = np.fft.fftfreq(shape[0], d=g.cellsize)[:, None]
    kx = np.fft.rfftfreq(shape[1], d=g.cellsize)[None, :]
    k = np.hypot(kx, ky)
    band = (k >= 1.0 / g.rough_lmax) & (k <= 0.5 / g.cellsize)
    amp = np.where(band, np.maximum(k, 1e-12) ** (-g.rough_beta / 2.0), 0.0)
    surf = np.fft.irfft2(noise * amp, s=shape)
    surf -= surf.mean()
    sd = surf.std()
    return surf * (g.rough_rms / sd) if sd > 0 else surf


def _softplus(x: np.ndarray, width: float) -> np.ndarray:
    return width * np.logaddexp(0.0, x / width)


def stream_centre(g: CaseGeometry) -> float:
    """Along-valley distance (m) of the stream's axis: its west bank starts at the break."""
    return g.s_break + g.stream_bank_run + 0.5 * g.stream_width


def stream(S: np.ndarray, Y: np.ndarray, g: CaseGeometry) -> np.ndarray:
    """Bed lowering (m, <= 0) of the incised stream crossing the valley floor.

    With ``e = |s - s_c|`` the distance from its axis and ``r`` = ``stream_bank_run``::

        dz = -(D - y tan(stream_slope)) (1 - smoothstep((e - w / 2) / r))

    (``D`` stream_depth, ``w`` stream_width, ``y`` northwards): a flat bed ``w`` wide whose
    banks rise ``D`` over ``r`` m (steepest ``bank_slope``), falling southwards. With
    ``pool_length`` L > 0 it is a closed scour pool instead: the same banks close it at
    ``|y| = L / 2``, i.e. ``dz`` is multiplied by ``1 - smoothstep((|y| - L / 2) / r)``.
    """
    if g.stream_depth <= 0:
        return np.zeros_like(S)
    e = np.abs(S - stream_centre(g)) - 0.5 * g.stream_width
    depth = g.stream_depth - Y * math.tan(math.radians(g.stream_slope))
    dz = -depth * (1.0 - _smoothstep(e / g.stream_bank_run))
    if g.pool_length > 0:
        dz = dz * (1.0 - _smoothstep((np.abs(Y) - 0.5 * g.pool_length) / g.stream_bank_run))
    return dz


def build(g: CaseGeometry):
    """Arrays (dem, release, erodible, zones), the Grid, and the case metadata dict."""
    ny, nx = g.shape
    grid = Grid.from_origin(g.west, g.north, g.cellsize, (ny, nx), crs=CRS)
    s = (np.arange(nx) + 0.5) * g.cellsize  # along valley (east)
    y = g.half_width - (np.arange(ny) + 0.5) * g.cellsize  # across valley (north), 0 = axis
    S, Y = np.meshgrid(s, y)
    d = Y - centreline(S, g)
    ad = np.abs(d)

    # hollow -> channel: the valley's side slope and rounding blend over the transition
    wc = _smoothstep((S - g.s_channel) / g.blend + 0.5)
    side = np.tan(np.radians(g.side_hollow + (g.side_valley - g.side_hollow) * wc))
    b = g.floor_hollow + (g.floor_valley - g.floor_hollow) * wc
    incision = g.incision_depth * wc * (1.0 - _smoothstep((S - g.s_break) / g.blend + 0.5))
    upper = side * (np.sqrt(d**2 + b**2) - b) + incision * (
        1.0 - np.exp(-((d / (0.5 * g.channel_width)) ** 2))
    )
    lower = (
        np.tan(np.radians(g.side_floor)) * _softplus(ad - 0.5 * g.floor_width, 2.0)
        + np.tan(np.radians(g.fan_cross)) * ad
    )
    # the valley floor takes over from the channel over the slope break
    wf = _smoothstep((S - g.s_break) / g.blend_break + 0.5)
    rough = roughness((ny, nx), g)
    floor_mask = (S > g.s_channel) & (S < g.s_break) & (ad < 0.5 * g.channel_width)
    rough = np.where(floor_mask, 0.5 * rough, rough)
    dem = longitudinal_profile(S, g) + (1.0 - wf) * upper + wf * lower + rough + stream(S, Y, g)

    # release: a cosine dome in the hollow on the axis, scaled to the exact volume
    s0 = g.release_top + g.release_length / 2
    r2 = ((S - s0) / (g.release_length / 2)) ** 2 + (Y / (g.release_width / 2)) ** 2
    dome = np.where(r2 < 1.0, np.cos(0.5 * math.pi * np.sqrt(np.minimum(r2, 1.0))) ** 2, 0.0)
    if dome.sum() == 0:
        raise ValueError(f"{g.name}: the release dome covers no cell (cellsize too coarse)")
    release = dome * g.release_volume / (dome.sum() * g.cellsize**2)

    # erodible colluvium: the scour channel's floor, tapered across and at both ends
    along = ((S >= g.s_channel) & (S < g.s_break)).astype(float)
    across = np.where(
        ad < 0.5 * g.erodible_width,
        np.sqrt(np.cos(math.pi * np.minimum(ad / g.erodible_width, 0.5))),
        0.0,
    )
    erodible = g.erodible_depth * along * across
    if g.floor_erodible_depth > 0:
        on_floor = ((S >= g.s_break) & (S < g.s_break + g.floor_erodible_length)).astype(float)
        across_floor = np.where(
            ad < 0.5 * g.floor_erodible_width,
            np.sqrt(np.cos(math.pi * np.minimum(ad / g.floor_erodible_width, 0.5))),
            0.0,
        )
        erodible = erodible + g.floor_erodible_depth * on_floor * across_floor
    if not (erodible > 0).any():
        raise ValueError(f"{g.name}: the erodible channel floor covers no cell")

    zones = np.zeros((ny, nx), np.int32)
    valley = ad <= 0.6 * g.half_width
    zones[(S < g.s_channel) & valley] = ZONE_CODES["initiation"]
    zones[(S >= g.s_channel) & (S < g.s_break) & valley] = ZONE_CODES["scour"]
    # the deposition zone: the valley floor (with a stream, all of it: deposits run along it)
    zones[(S >= g.s_break) & (valley | (g.stream_depth > 0))] = ZONE_CODES["deposition"]

    def xy(s_m, y_m):
        """Map coordinates (cell centre) of along/across-valley position (s_m, y_m)."""
        j = min(int(s_m // g.cellsize), nx - 1)
        i = min(max(int((g.half_width - y_m) // g.cellsize), 0), ny - 1)
        x, yy = grid.transform @ (j + 0.5, i + 0.5)
        return float(x), float(yy), i, j

    xd, yd, id_, jd = xy(g.s_break + g.d_offset, 0.0)
    sr = g.s_break - 0.5 * g.cellsize
    xr, yr, ir, jr = xy(sr, float(centreline(sr, g)))
    cs2 = g.cellsize**2
    meta = {
        "case": g.name,
        "synthetic": True,
        "note": (
            "SYNTHETIC terrain: the thesis's DEMs are not public; terrain and erodible "
            "depth back-analysed (scripts/backanalysis.py) against the thesis's Table 4.2, "
            "not surveyed"
        ),
        "crs": CRS,
        "cellsize_m": g.cellsize,
        "shape": [ny, nx],
        "geometry": asdict(g),
        "release_volume_m3": float(release.sum() * cs2),
        "release_max_thickness_m": float(release.max()),
        "erodible_volume_m3": float(erodible.sum() * cs2),
        "zones": ZONE_CODES,
        "zone_cells": {k: int((zones == v).sum()) for k, v in ZONE_CODES.items()},
        "points": {
            "D": {"x": xd, "y": yd, "row": id_, "col": jd},
            "R": {"x": xr, "y": yr, "row": ir, "col": jr},
        },
        "thesis": THESIS.get(g.name, {}),
    }
    return dem, release, erodible, zones, grid, meta


#: final thickness (m) that counts as deposit when the deposition zone is mapped (the case
#: files' reach threshold ``h_reach``)
MAPPED_DEPTH = 0.1


def mapped_deposit(g: CaseGeometry, zones: np.ndarray) -> np.ndarray:
    """Zones with the deposition zone (3) redrawn as a mapped deposit.

    The thesis's deposition zones are surveyed deposits. The synthetic stand-in of the survey
    is the back-analysed run (``scripts/backanalysis.py``: thesis Table 4.2 mean parameters,
    the case files' scheme and stopping rule): zone 3 keeps the valley-floor cells where that
    run leaves a final thickness of at least :data:`MAPPED_DEPTH`; the other valley-floor cells
    become 0 (outside). Deterministic (the solver is bit-identical on any thread count); a
    change of the solver's numerics changes the zone, and
    ``tests/test_case_builders.py`` then asks for the cases to be rebuilt.

    Parameters
    ----------
    g : CaseGeometry
        A case of :data:`CASES` (its name picks the back-analysis's fixed parameters).
    zones : numpy.ndarray
        The geometric zones of :func:`build` (int32: 1 initiation, 2 scour, 3 valley floor).

    Returns
    -------
    numpy.ndarray
        The zones with zone 3 the deposit footprint.
    """
    import importlib.util
    import sys

    name = "backanalysis"
    if name not in sys.modules:  # the back-analysis script, found beside this one
        spec = importlib.util.spec_from_file_location(name, Path(__file__).with_name(f"{name}.py"))
        module = importlib.util.module_from_spec(spec)
        sys.modules[name] = module
        spec.loader.exec_module(module)
    ba = sys.modules[name]
    hf = ba.run_case(g, ba.SOLVER[g.name], keep_final=True)["h_final"]
    floor = zones == ZONE_CODES["deposition"]
    out = zones.copy()
    out[floor & ~(hf >= MAPPED_DEPTH)] = ZONE_CODES["outside"]
    return out


def write_case(g: CaseGeometry, out: Path, map_deposit: bool = False) -> Path:
    """Write the case's rasters and case.json into ``out/<name>/``; returns that folder.

    With ``map_deposit`` the deposition zone is the back-analysed run's deposit
    (:func:`mapped_deposit`), as for the committed cases; else the geometric valley floor.
    """
    dem, release, erodible, zones, grid, meta = build(g)
    if map_deposit:
        zones = mapped_deposit(g, zones)
        meta["zone_cells"] = {k: int((zones == v).sum()) for k, v in ZONE_CODES.items()}
        meta["deposition_zone"] = (
            f"mapped: valley-floor cells where the back-analysed run leaves >= {MAPPED_DEPTH} m"
        )
    folder = Path(out) / g.name
    folder.mkdir(parents=True, exist_ok=True)
    tags = {
        "case": g.name,
        "synthetic": "SYNTHETIC terrain, not surveyed",
        "source": "scripts/build_synthetic_cases.py",
    }
    report(Field.from_numpy(dem, like=grid), folder / "dem.tif", tags=tags)
    report(Field.from_numpy(release, like=grid), folder / "release.tif", tags=tags)
    report(Field.from_numpy(erodible, like=grid), folder / "erodible.tif", tags=tags)
    report(Field(zones, grid, ValueScale.NOMINAL), folder / "zones.tif", tags=tags)
    tmp = folder / "case.json.tmp"
    tmp.write_text(json.dumps(meta, indent=2) + "\n")
    tmp.replace(folder / "case.json")
    return folder


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--case", nargs="+", choices=sorted(CASES), default=sorted(CASES))
    ap.add_argument("--out", default=str(ROOT / "data"), help="parent folder (default data/)")
    args = ap.parse_args(argv)
    for name in args.case:
        folder = write_case(CASES[name], Path(args.out), map_deposit=True)
        meta = json.loads((folder / "case.json").read_text())
        print(
            f"{folder}: SYNTHETIC {name}, grid {meta['shape']} @ {meta['cellsize_m']} m, "
            f"release {meta['release_volume_m3']:.2f} m3, erodible "
            f"{meta['erodible_volume_m3']:.1f} m3"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
