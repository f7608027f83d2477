"""The error classes a user of maplang sees.

Every error caused by a bad input or a bad environment (a file, a parameter, a grid, a
disk) derives from :class:`InputError`. The CLI turns any ``InputError`` into a one- or
two-line message naming the input and exit status 2, without a traceback (``--debug``
shows it). Errors that are also ``OSError`` (a raster GDAL cannot read, an output that
cannot be written) derive from both, so ``except OSError`` keeps working.

Hierarchy (ParameterError, ConfigError and DumpFormatError live in the modules named beside
them; the others are defined here and re-exported where noted)::

    InputError (ValueError)
    +-- RasterReadError (+ OSError)     maplang.io: a raster cannot be read as a map
    +-- RasterValueError                maplang.io: implausible or non-finite values
    +-- GeoreferenceError               maplang.io/grid: CRS missing or unusable, bad cells
    +-- GridMismatchError               maplang.grid: two maps on different grids
    +-- OutputWriteError (+ OSError)    maplang.atomic: an output file cannot be written
    +-- FrameworkError                  maplang.framework: a model or framework used wrongly
    |   +-- ResumeError                 maplang.framework: run state damaged or of another run
    +-- ParameterError                  maplang.framework.parameters
    +-- ConfigError                     maplang.framework.runner: case file, options
    +-- DumpFormatError                 maplang.analysis.dump
"""

from __future__ import annotations

__all__ = [
    "InputError",
    "RasterReadError",
    "RasterValueError",
    "GeoreferenceError",
    "GridMismatchError",
    "OutputWriteError",
    "FrameworkError",
    "ResumeError",
    "gdal_message",
]


class InputError(ValueError):
    """A bad input (file, parameter, grid, CRS, polygon, ...) or environment (disk, path).

    The message names the input and says what was expected.

    Parameters
    ----------
    message : str
        What went wrong, naming the input.

    Examples
    --------
    >>> isinstance(InputError("dem: no such file"), ValueError)
    True
    """


class RasterReadError(InputError, OSError):
    """A raster file could not be read as a single-band map (corrupt, truncated, bands).

    Parameters
    ----------
    message : str
        What went wrong, naming the input.

    Examples
    --------
    >>> isinstance(RasterReadError("dem.tif: not a raster"), OSError)
    True
    """


class RasterValueError(InputError):
    """A raster holds values that cannot be right (non-finite, outside a plausible range).

    Parameters
    ----------
    message : str
        What went wrong, naming the input.

    Examples
    --------
    >>> isinstance(RasterValueError("dem.tif: NaN values"), InputError)
    True
    """


class GeoreferenceError(InputError):
    """A grid's georeference is unusable: cell size <= 0, rotation, CRS missing or geographic.

    Parameters
    ----------
    message : str
        What went wrong, naming the input.

    Examples
    --------
    >>> isinstance(GeoreferenceError("dem.tif: no CRS"), InputError)
    True
    """


class GridMismatchError(InputError):
    """Two Fields on different grids were combined.

    Parameters
    ----------
    message : str
        What went wrong, naming the input.

    Examples
    --------
    >>> isinstance(GridMismatchError("dem and release: grids differ"), InputError)
    True
    """


class OutputWriteError(InputError, OSError):
    """An output file could not be written (disk full, permission, a write GDAL failed).

    The message names the target file, never the temporary file it was written through.

    Parameters
    ----------
    message : str
        What went wrong, naming the input.

    Examples
    --------
    >>> isinstance(OutputWriteError("out/h.tif: disk full"), OSError)
    True
    """


class FrameworkError(InputError):
    """A model or framework is used wrongly (missing method, report outside a run, ...).

    Parameters
    ----------
    message : str
        What went wrong, naming the input.

    Examples
    --------
    >>> raise FrameworkError("report() outside a run")
    Traceback (most recent call last):
    ...
    maplang.errors.FrameworkError: report() outside a run
    """


class ResumeError(FrameworkError):
    """The Monte Carlo run state in ``OUT/.maplang`` is corrupt or belongs to another run.

    Parameters
    ----------
    message : str
        What went wrong, naming the input.

    Examples
    --------
    >>> isinstance(ResumeError("OUT/.maplang: another run"), FrameworkError)
    True
    """


def gdal_message(exc: BaseException) -> str:
    """The innermost GDAL error (``CPLE_*``) of a rasterio exception chain, which says what
    failed, instead of rasterio's "Read failed. See previous exception for details.".

    Parameters
    ----------
    exc : BaseException
        The exception caught.

    Returns
    -------
    str
        The message of the innermost ``CPLE_*`` exception in the cause/context chain, else
        ``str(exc)``.

    Examples
    --------
    >>> gdal_message(OSError("Read failed."))
    'Read failed.'
    """
    msg, seen = str(exc), set()
    c = exc
    while c is not None and id(c) not in seen:
        seen.add(id(c))
        if type(c).__name__.startswith("CPLE_") and str(c):
            msg = str(c)
        c = c.__cause__ or c.__context__
    return msg
