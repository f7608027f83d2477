"""Modelling frameworks with PCRaster's names: static, dynamic and Monte Carlo models.

See ``docs/frameworks.md`` for the user's view. Modules, one job each:

* ``parameters``  declared model parameters and their validation
* ``base``        run context, input lookup and output naming shared by all models
* ``static``      StaticModel / StaticFramework
* ``dynamic``     DynamicModel / DynamicFramework
* ``montecarlo``  MonteCarloModel / MonteCarloFramework (samples, folding, failures)
* ``sampling``    Latin-hypercube design through scipy.stats distributions
* ``executors``   serial, local-process and Dask execution of samples
* ``aggregation`` streaming per-cell statistics (FieldStats)
* ``resume``      durable per-sample records and atomic checkpoints
* ``table``       the per-sample CSV table
* ``timeoutput``  time series at points (CSV) and values at coordinates
* ``pcraster_compat`` PCRaster's Monte Carlo aggregation functions over sample files
* ``runner``      model files, case TOML files and the command line's run logic
"""

from .aggregation import FieldStats
from .base import FrameworkError, generateNameS, generateNameST, generateNameT
from .dynamic import DynamicFramework, DynamicModel
from .montecarlo import MonteCarloFramework, MonteCarloModel, SampleError
from .parameters import List, MapOrNumber, NumberOr, Parameter, ParameterError, Points
from .parameters import Path as Path  # not in __all__: would shadow pathlib.Path in star imports
from .pcraster_compat import mcaveragevariance, mcpercentiles
from .sampling import LogNormal, Normal, Triangular, TruncNormal, Uniform
from .static import StaticFramework, StaticModel
from .timeoutput import TimeoutputTimeseries, values_at

__all__ = [
    "DynamicFramework",
    "DynamicModel",
    "FieldStats",
    "FrameworkError",
    "List",
    "LogNormal",
    "MapOrNumber",
    "MonteCarloFramework",
    "MonteCarloModel",
    "Normal",
    "NumberOr",
    "Parameter",
    "ParameterError",
    "Points",
    "SampleError",
    "StaticFramework",
    "StaticModel",
    "TimeoutputTimeseries",
    "Triangular",
    "TruncNormal",
    "Uniform",
    "generateNameS",
    "generateNameST",
    "generateNameT",
    "mcaveragevariance",
    "mcpercentiles",
    "values_at",
]
