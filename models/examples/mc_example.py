"""Probability of shallow failure of an infinite slope: Monte Carlo over soil strength."""
# ruff: noqa: F403, F405 (the DSL is used through a star import)

from maplang import *
from maplang.framework import Path  # a file parameter (left out of the star import)


class SlopeFailure(StaticModel, MonteCarloModel):
    """Infinite-slope factor of safety with uncertain friction angle and cohesion (dry)."""

    default_samples = 200
    dem = Path("models/examples/data/hillside.tif", help="DEM, metres")
    depth = Parameter(1.5, unit="m", range=(0.1, 10.0), help="soil depth (vertical)")
    gamma = Parameter(19.0, unit="kN/m3", range=(10.0, 25.0), help="soil unit weight")
    phi = Parameter(
        32.0,
        unit="deg",
        range=(15, 45),
        help="friction angle",
        dist=TruncNormal(mean=32, sd=3, min=22, max=42),
    )
    c = Parameter(3.0, unit="kPa", range=(0, 20), help="cohesion", dist=Uniform(min=0.5, max=6))

    def premcloop(self):
        self.beta = atan(slope(self.readDeterministic(self.dem)))  # slope angle, degrees

    def initial(self):
        w = self.gamma * self.depth * cos(self.beta)  # weight per unit slope area, kPa
        fs = (self.c + w * cos(self.beta) * tan(self.phi)) / (w * sin(self.beta))
        self.collect(fs, "fs", thresholds=[1.0, 1.5], percentiles=[5, 50, 95], range=(0, 5))
        failed = fs < 1.0
        self.collect(failed, "failure")  # P(FS < 1) per cell
        self.record(fs_mean=mapaverage(fs), failed_m2=maptotal(scalar(failed)) * fs.grid.cellarea)
