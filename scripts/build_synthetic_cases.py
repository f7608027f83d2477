"""Build the SYNTHETIC thesis-scale runout cases ``peringalam`` and ``kaipalli`` (data/<case>/).

The DEMs of the thesis's two Kerala debris flows (Peringalam 2004, Kaipalli 2009; thesis 4.5,
Table 4.2) are not public. These cases are **synthetic** terrains of the same scale and kind,
built so the runout Monte Carlo (``models/runout_mc.py``) has something thesis-like to run
on; nothing in them is surveyed. Each case is a straight hillslope valley draining east:

* **initiation** zone: a steep source slope (``slope_source`` degrees) holding the release, a
  smooth dome whose volume is exactly the thesis's initial volume (437 m^3 / 2276.25 m^3);
* **scour** channel: a confined channel of slope ``slope_scour`` with an erodible layer of
  uniform depth (volume ``erodible_volume``) on its floor, ``channel_width`` wide;
* **deposition** zone: a gentler trough (``slope_deposit``) closed downstream by a counter-slope
  (the opposite valley side), where the flow comes to rest;
* points **R** (transition: the channel end, where scour gives way to deposition) and **D**
  (inside the deposition zone, on the valley axis, ``d_offset`` m past the slope break).

Cross-section: ``z = z_long(s) + tan(side(s)) * (sqrt(y**2 + b(s)**2) - b(s))``, a V-shaped valley
with sides of ``side_*`` degrees and a floor rounded over ``b = floor_*`` m, so the flow is
confined laterally. The CRS is UTM zone 43N (EPSG:32643, metres), the zone of
Kerala; the origin is a nominal one and does **not** locate the real sites.

Files written to ``data/<case>/`` (GeoTIFF, float64 unless told): ``dem.tif`` (bed surface
under the release, m), ``release.tif`` (release thickness, m, vertical), ``erodible.tif``
(erodible-layer depth, m), ``zones.tif`` (nominal: 1 initiation, 2 scour, 3 deposition, 0
elsewhere), and ``case.json`` (geometry, volumes, points D and R in map coordinates, the
thesis's reference values). Run::

    .venv/bin/python scripts/build_synthetic_cases.py [--case peringalam kaipalli] [--out data]

It is deterministic (no randomness), so re-running reproduces the committed files.
"""

from __future__ import annotations

import argparse
import json
import math
from dataclasses import asdict, dataclass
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
    cellsize: float
    release_volume: float
    erodible_volume: float  # spread uniformly over the scour channel's floor
    len_source: float = 60.0
    len_scour: float = 150.0
    len_deposit: float = 20.0
    len_counter: float = 24.0
    slope_source: float = 50.0
    slope_scour: float = 40.0
    slope_deposit: float = 2.0
    slope_counter: float = 45.0
    half_width: float = 30.0  # half width of the raster across the valley
    side_channel: float = 40.0  # valley side slope along the source and scour reaches
    side_deposit: float = 60.0  # ... in the deposition pocket
    floor_channel: float = 2.0  # rounding width of the valley floor (m)
    floor_deposit: float = 4.0
    channel_width: float = 8.0  # width of the erodible floor of the scour channel
    release_length: float = 30.0  # along-slope extent of the release dome
    release_width: float = 18.0
    release_top: float = 6.0  # distance of the release's upslope edge from the crest
    d_offset: float = 10.0  # point D: metres past the scour/deposition break
    west: float = 700000.0
    north: float = 1070000.0

    @property
    def shape(self) -> tuple[int, int]:
        length = self.len_source + self.len_scour + self.len_deposit + self.len_counter
        return (int(round(2 * self.half_width / self.cellsize)),
                int(round(length / self.cellsize)))

    @property
    def s_scour(self) -> float:
        return self.len_source

    @property
    def s_deposit(self) -> float:
        return self.len_source + self.len_scour

    @property
    def s_counter(self) -> float:
        return self.s_deposit + self.len_deposit


# Table 4.2 of the thesis (reference values the synthetic geometry aims at)
THESIS = {
    "peringalam": {"initial_volume_m3": 437.0, "deposit_volume_m3": 1533.0,
                   "deposit_depth_D_m": 5.2, "max_depth_observed_m": 6.4,
                   "rho": 2000.0, "rho_bed": 2000.0, "phi_int": 35.0, "delta": 34.0,
                   "xi": 250.0,
                   # Table 4.3 (Monte Carlo, 2000 samples): mean and sd; thesis 4.7.1 text
                   "table_4_3": {"h_max_D": {"mean": 5.39, "sd": 0.49},
                                 "h_max": {"mean": 6.407, "sd": 0.53},
                                 "v_max_R": {"mean": 13.6, "sd": 0.81},
                                 "v_max_D": {"mean": 5.24, "sd": 1.3},
                                 "v_max": {"mean": 26.49, "sd": 2.4},
                                 "h_max_R": {"mean": 1.37, "sd": None},
                                 "deposit_volume": {"mean": 1885.0, "sd": 197.68},
                                 "p_h_D_ge_observed": 0.35}},
    "kaipalli": {"initial_volume_m3": 2276.25, "deposit_volume_m3": None,
                 "deposit_depth_D_m": None, "max_depth_observed_m": 6.7,
                 "rho": 1650.0, "rho_bed": 2000.0, "phi_int": 33.0, "delta": 29.0,
                 "xi": 275.0,
                 "table_4_3": {"h_max_D": {"mean": 5.5, "sd": 0.75},
                               "h_max": {"mean": 6.44, "sd": 0.54},
                               "v_max_R": {"mean": 10.23, "sd": 0.44},
                               "v_max_D": {"mean": 3.3, "sd": 0.62},
                               "v_max": {"mean": 31.26, "sd": 1.46}}},
}

CASES = {
    "peringalam": CaseGeometry(name="peringalam", cellsize=4.0, release_volume=437.0,
                               erodible_volume=1600.0),
    "kaipalli": CaseGeometry(name="kaipalli", cellsize=4.0, release_volume=2276.25,
                             erodible_volume=1500.0, len_source=80.0, len_scour=170.0,
                             len_deposit=28.0, release_length=48.0, release_width=28.0,
                             half_width=34.0, d_offset=12.0),
}


def longitudinal_profile(s: np.ndarray, g: CaseGeometry) -> np.ndarray:
    """Valley-axis elevation (m) at along-valley distance ``s`` (m, 0 = crest, east-positive).

    Piecewise linear: source, scour, deposition slopes, then the counter-slope rising again.
    The last point of the deposition reach is at elevation 100 m.
    """
    t = [math.tan(math.radians(a)) for a in (g.slope_source, g.slope_scour, g.slope_deposit)]
    tc = math.tan(math.radians(g.slope_counter))
    z_c = 100.0  # elevation at the foot of the counter-slope
    z_d = z_c + t[2] * g.len_deposit
    z_s = z_d + t[1] * g.len_scour
    z0 = z_s + t[0] * g.len_source
    return np.select(
        [s < g.s_scour, s < g.s_deposit, s < g.s_counter],
        [z0 - t[0] * s, z_s - t[1] * (s - g.s_scour), z_d - t[2] * (s - g.s_deposit)],
        default=z_c + tc * (s - g.s_counter),
    )


def build(g: CaseGeometry):
    """Arrays (dem, release, erodible, zones), the Grid, and the case metadata dict."""
    ny, nx = g.shape
    grid = Grid.from_origin(g.west, g.north, g.cellsize, (ny, nx), crs=CRS)
    s = (np.arange(nx) + 0.5) * g.cellsize  # along valley (east)
    y = (np.arange(ny) + 0.5) * g.cellsize - g.half_width  # across valley, 0 = axis
    S, Y = np.meshgrid(s, y)
    # side slope changes smoothly over 20 m around the scour/deposition break
    w = np.clip((S - (g.s_deposit - 10.0)) / 20.0, 0.0, 1.0)
    side = np.tan(np.radians(g.side_channel + (g.side_deposit - g.side_channel) * w))
    floor_w = g.floor_channel + (g.floor_deposit - g.floor_channel) * w
    dem = longitudinal_profile(S, g) + side * (np.sqrt(Y**2 + floor_w**2) - floor_w)

    # release: a cosine dome on the source slope, scaled to the exact volume
    s0 = g.release_top + g.release_length / 2
    rs = (S - s0) / (g.release_length / 2)
    ry = Y / (g.release_width / 2)
    r2 = rs**2 + ry**2
    dome = np.where(r2 < 1.0, np.cos(0.5 * math.pi * np.sqrt(np.minimum(r2, 1.0))) ** 2, 0.0)
    if dome.sum() == 0:
        raise ValueError(f"{g.name}: the release dome covers no cell (cellsize too coarse)")
    release = dome * g.release_volume / (dome.sum() * g.cellsize**2)

    # erodible layer: the scour channel's floor
    floor = (S >= g.s_scour) & (S < g.s_deposit) & (np.abs(Y) <= g.channel_width / 2)
    if not floor.any():
        raise ValueError(f"{g.name}: the scour channel floor covers no cell")
    erodible = np.where(floor, g.erodible_volume / (floor.sum() * g.cellsize**2), 0.0)

    zones = np.zeros((ny, nx), np.int32)
    zones[(S < g.s_scour) & (np.abs(Y) <= g.half_width * 0.6)] = ZONE_CODES["initiation"]
    zones[(S >= g.s_scour) & (S < g.s_deposit) & (np.abs(Y) <= g.half_width * 0.6)] = 2
    zones[(S >= g.s_deposit) & (S < g.s_counter + 8.0)
          & (np.abs(Y) <= g.half_width * 0.8)] = ZONE_CODES["deposition"]

    def xy(s_m, y_m):
        """Map coordinates (cell centre) of along/across-valley position (s_m, y_m)."""
        j = min(int(s_m // g.cellsize), nx - 1)
        i = min(int((y_m + g.half_width) // g.cellsize), ny - 1)
        x, yy = grid.transform @ (j + 0.5, i + 0.5)
        return float(x), float(yy), i, j

    xd, yd, id_, jd = xy(g.s_deposit + g.d_offset, 0.0)
    xr, yr, ir, jr = xy(g.s_deposit - 0.75 * g.cellsize, 0.0)
    meta = {
        "case": g.name,
        "synthetic": True,
        "note": ("SYNTHETIC thesis-scale terrain: the thesis's DEMs are not public; geometry "
                 "chosen to match the thesis's volumes (Table 4.2), not surveyed"),
        "crs": CRS,
        "cellsize_m": g.cellsize,
        "shape": [ny, nx],
        "geometry": asdict(g),
        "release_volume_m3": float(release.sum() * g.cellsize**2),
        "release_max_thickness_m": float(release.max()),
        "erodible_volume_m3": float(erodible.sum() * g.cellsize**2),
        "zones": ZONE_CODES,
        "zone_cells": {k: int((zones == v).sum()) for k, v in ZONE_CODES.items()},
        "points": {"D": {"x": xd, "y": yd, "row": id_, "col": jd},
                   "R": {"x": xr, "y": yr, "row": ir, "col": jr}},
        "thesis": THESIS.get(g.name, {}),
    }
    return dem, release, erodible, zones, grid, meta


def write_case(g: CaseGeometry, out: Path) -> Path:
    """Write the case's rasters and case.json into ``out/<name>/``; returns that folder."""
    dem, release, erodible, zones, grid, meta = build(g)
    folder = out / g.name
    folder.mkdir(parents=True, exist_ok=True)
    tags = {"case": g.name, "synthetic": "SYNTHETIC terrain, not surveyed",
            "source": "scripts/build_synthetic_cases.py"}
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
        folder = write_case(CASES[name], Path(args.out))
        meta = json.loads((folder / "case.json").read_text())
        print(f"{folder}: SYNTHETIC {name}, grid {meta['shape']} @ {meta['cellsize_m']} m, "
              f"release {meta['release_volume_m3']:.2f} m3, erodible "
              f"{meta['erodible_volume_m3']:.1f} m3")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
