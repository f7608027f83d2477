"""maplang: PCRaster-style raster map algebra compiled with Numba.

``from maplang import *`` gives PCRaster's names (``readmap``, ``report``, ``ifthenelse``,
``slope``, ``accuflux``, ``max``/``min``/``abs`` that fall back to the builtins for plain numbers,
...) plus :class:`Field` and :class:`Grid`.
"""

__version__ = "0.1.0"

from .compile import FusedTraceError, fused
from .errors import (
    GeoreferenceError,
    InputError,
    OutputWriteError,
    RasterValueError,
    ResumeError,
)
from .field import (
    Field,
    ValueScale,
    ValueScaleError,
    boolean_scale,
    directional_scale,
    ldd_scale,
    nominal_scale,
    ordinal_scale,
    scalar_scale,
)
from .framework import *  # StaticModel, DynamicModel, MonteCarloModel, frameworks, Parameter
from .grid import Grid, GridMismatchError
from .io import RasterReadError, readmap, report
from .ops.flow import *
from .ops.focal import *
from .ops.infiltration import *
from .ops.local import (
    abs,
    acos,
    asin,
    atan,
    boolean,
    cos,
    cover,
    defined,
    directional,
    exp,
    ifthen,
    ifthenelse,
    ldd,
    ln,
    log10,
    max,
    min,
    nominal,
    ordinal,
    pcrabs,
    pcrand,
    pcrnot,
    pcror,
    pcrxor,
    rounddown,
    roundoff,
    roundup,
    scalar,
    sin,
    sqr,
    sqrt,
    tan,
)
from .ops.lookup import lookupnominal, lookupscalar, read_table
from .ops.stability import *
from .ops.zonal import *

spatial = Field.full
