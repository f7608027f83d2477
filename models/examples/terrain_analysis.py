"""Terrain analysis example: slope, aspect, hillshade, drainage and a wetness index from a DEM.

Run: python scripts/make_demo_dem.py out/terrain/dem.tif
     python -m maplang models/examples/terrain_analysis.py \
         --set dem=out/terrain/dem.tif --out out/terrain
Writes GeoTIFFs: slope (rise/run), slope_deg, aspect (deg from north), hillshade, ldd,
upstream area (m2), topographic wetness index ln(a / tan(beta)) and a steep-terrain mask.
"""

from maplang import (
    Parameter,
    StaticModel,
    accuflux,
    aspect,
    atan,
    hillshade,
    lddcreate,
    ln,
    max,
    scalar,
    slope,
    spatial,
    windowaverage,
)
from maplang.framework import Path


class TerrainDemo(StaticModel):
    """Slope, aspect, hillshade, ldd, upstream area and wetness index of a DEM."""

    dem = Path("out/terrain/dem.tif", help="elevation raster (GeoTIFF, .asc or .map), metres")
    steep = Parameter(30.0, unit="deg", range=(0.0, 90.0), help="slope angle of the steep mask")
    smooth = Parameter(30.0, unit="m", range=(0.0, None), help="window length for smoothing")

    def initial(self):
        z = self.readmap(self.dem)
        if self.smooth > 0:
            z = windowaverage(z, self.smooth)
        s = slope(z)
        beta = atan(s)  # directional, degrees
        self.report(s, "slope")
        self.report(scalar(beta), "slope_deg")
        self.report(aspect(z), "aspect")
        self.report(hillshade(z), "hillshade")
        drain = lddcreate(z, 1e31, 1e31, 1e31, 1e31)
        self.report(drain, "ldd")
        area = accuflux(drain, spatial(z.grid.cellarea, z))
        self.report(area, "upstream_area")
        self.report(ln(area / max(s, 0.001)), "wetness_index")
        self.report(scalar(beta) > self.steep, "steep")
