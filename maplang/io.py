"""Raster I/O through rasterio/GDAL: ``readmap`` and ``report`` as in PCRaster.

``readmap`` reads any single-band raster GDAL opens: GeoTIFF, ESRI ASCII grid (.asc, with or
without a NODATA_value line) and PCRaster .map (GDAL's PCRaster driver; its value scale is
taken from the file). The value scale comes from, in order: the ``scale=`` argument, the
``MAPLANG_VALUESCALE`` tag this module writes, a PCRaster file's own scale, the dtype
(float -> scalar, integer -> nominal). The file's nodata value and NaN become MV.

``report`` writes a tiled, DEFLATE-compressed GeoTIFF with nodata, CRS and provenance tags
(``MAPLANG_VERSION``, ``MAPLANG_VALUESCALE`` and any ``tags=`` given, e.g. model, parameters,
sample, step). The file goes through :func:`maplang.atomic.atomic_path` (temp file, checked,
fsynced, renamed), so a crash or a full disk never leaves a half-written raster under the
final name.

Checks at the door (each raises an :class:`~maplang.errors.InputError` naming the file):

* the file exists, GDAL opens and reads it (GDAL's own message is passed on), it has one band;
* its size is at least what the header implies (a truncated PCRaster ``.map`` is otherwise
  read without complaint: the CSF driver fills the missing rows with stale memory);
* the cells are north-up with a finite cell size > 0 (an ASCII grid with ``cellsize -10``
  would otherwise be read mirrored);
* no cell is +-inf and no finite value has ``|v| >= 1e30`` (an undeclared nodata value such as
  -3.4e38, or a corrupt file): :class:`~maplang.errors.RasterValueError`.

A raster without CRS is read with ``crs=`` when given, else with a warning naming the file
(map units are then assumed to be metres). :func:`check_elevation` is the extra check of a
DEM (plausible range, projected CRS in metres) that the model framework applies to inputs
that are elevations.
"""

from __future__ import annotations

import contextlib
import contextvars
import math
import os
import warnings
from pathlib import Path

import numpy as np
import rasterio
from rasterio.errors import NotGeoreferencedWarning, RasterioIOError

from .atomic import atomic_path
from .errors import (
    GeoreferenceError,
    OutputWriteError,
    RasterReadError,
    RasterValueError,
    gdal_message,
)
from .field import Field, ValueScale, as_scale, encode
from .grid import Grid

_PCR_SCALES = {
    "VS_BOOLEAN": ValueScale.BOOLEAN,
    "VS_NOMINAL": ValueScale.NOMINAL,
    "VS_ORDINAL": ValueScale.ORDINAL,
    "VS_SCALAR": ValueScale.SCALAR,
    "VS_DIRECTION": ValueScale.DIRECTIONAL,
    "VS_LDD": ValueScale.LDD,
}


def _version() -> str:
    from . import __version__

    return __version__


def _scale_from_file(src, dtype) -> ValueScale:
    tags = src.tags()
    if "MAPLANG_VALUESCALE" in tags:
        return as_scale(tags["MAPLANG_VALUESCALE"])
    if src.driver == "PCRaster":
        vs = src.tags(1).get("PCRASTER_VALUESCALE") or tags.get("PCRASTER_VALUESCALE")
        if vs in _PCR_SCALES:
            return _PCR_SCALES[vs]
    return ValueScale.SCALAR if np.issubdtype(dtype, np.floating) else ValueScale.NOMINAL


#: finite values at least this large are never data (undeclared nodata, corrupt file)
HUGE_VALUE = 1e30
#: plausible elevations (m) of a DEM, lowest (Dead Sea shore -430 m) to highest (8849 m)
ELEVATION_RANGE = (-500.0, 9000.0)
_PCR_HEADER = 256  # bytes before the cells of a CSF (PCRaster) file


def _check_size(path: Path, src) -> None:
    """A PCRaster file shorter than header + cells is truncated (GDAL does not notice)."""
    if src.driver != "PCRaster":
        return
    need = _PCR_HEADER + src.width * src.height * np.dtype(src.dtypes[0]).itemsize
    have = os.path.getsize(path)
    if have < need:
        raise RasterReadError(
            f"readmap: {path} is truncated: {have} bytes, the header ({src.height} x "
            f"{src.width} {src.dtypes[0]} cells) implies {need}; re-export or copy it again"
        )


def _check_transform(path: Path, t) -> None:
    a, b, c, d, e, f = tuple(t)[:6]
    if not all(math.isfinite(v) for v in (a, b, c, d, e, f)):
        raise GeoreferenceError(
            f"readmap: {path}: the cell size or origin is not finite (transform {tuple(t)[:6]}); "
            f"fix the header (cellsize, xllcorner/yllcorner) or the geotransform"
        )
    if b == 0 and d == 0 and (a <= 0 or e >= 0):
        raise GeoreferenceError(
            f"readmap: {path}: cell size must be > 0 and rows must run north to south; got x "
            f"step {a:g}, y step {e:g} (expected > 0 and < 0); fix the header's cellsize"
        )
    if a * e - b * d == 0:
        raise GeoreferenceError(f"readmap: {path}: degenerate geotransform {tuple(t)[:6]}")


def _check_values(path: Path, data: np.ndarray, nodata) -> None:
    if not np.issubdtype(data.dtype, np.floating):
        return
    valid = ~np.isnan(data)
    if nodata is not None:
        valid &= data != nodata
    bad = valid & ~(np.abs(data) < HUGE_VALUE)
    if bad.any():
        r, c = (int(v) for v in np.argwhere(bad)[0])
        v = data[r, c]
        kind = "huge" if np.isfinite(v) else "non-finite"
        raise RasterValueError(
            f"readmap: {path}: {int(bad.sum())} cell(s) hold {kind} values (first {v:g} at row "
            f"{r}, col {c}); declare the file's nodata value or fix those cells"
        )


_DEFAULT_CRS: contextvars.ContextVar = contextvars.ContextVar("maplang_default_crs", default=None)


@contextlib.contextmanager
def default_crs(crs):
    """Within the block, :func:`readmap` gives rasters without CRS this ``crs`` instead of warning.

    The model framework sets it from ``[run] crs`` / ``--set crs=``.

    Parameters
    ----------
    crs : str or None
        A CRS rasterio understands (``"EPSG:32643"``); None: none (warn as outside a block).

    Yields
    ------
    None

    Examples
    --------
    >>> import pathlib, tempfile
    >>> from maplang import Field, Grid
    >>> path = pathlib.Path(tempfile.mkdtemp()) / "nocrs.tif"
    >>> _ = report(Field.full(1.0, Grid.from_origin(0, 10, 10, (1, 1))), path)  # no CRS
    >>> with default_crs("EPSG:32643"):
    ...     f = readmap(path)
    >>> f.grid.crs.to_epsg()
    32643
    """
    token = _DEFAULT_CRS.set(crs)
    try:
        yield
    finally:
        _DEFAULT_CRS.reset(token)


def readmap(path, scale=None, crs=None) -> Field:
    """Read a single-band raster into a Field (see module doc for formats, scales and checks).

    Raises FileNotFoundError for a missing file, :class:`RasterReadError` for one GDAL cannot
    read, a truncated one or one with several bands, :class:`GeoreferenceError` for a cell
    size <= 0 or not finite, :class:`RasterValueError` for infinite or huge values; every
    message names the file.

    Parameters
    ----------
    path : str or Path
        Raster file (GeoTIFF, PCRaster .map, ASCII grid, anything GDAL reads).
    scale : str or ValueScale, optional
        Value scale to read as (default from the file's data type and PCRaster metadata).
    crs : str, optional
        CRS to use when the file has none (e.g. ``"EPSG:32643"``; ignored when it has one;
        default: the one :func:`default_crs` set, if any; else a warning).

    Returns
    -------
    Field

    Examples
    --------
    >>> import pathlib, tempfile
    >>> import numpy as np
    >>> from maplang import Field, Grid
    >>> g = Grid.from_origin(500000.0, 1100020.0, 10.0, (2, 2), crs="EPSG:32643")
    >>> path = pathlib.Path(tempfile.mkdtemp()) / "dem.tif"
    >>> _ = report(Field.from_numpy(np.array([[1.0, 2.0], [3.0, np.nan]]), like=g), path)
    >>> f = readmap(path)
    >>> f.values, f.mask
    (array([[ 1.,  2.],
           [ 3., nan]]), array([[False, False],
           [False,  True]]))
    >>> readmap(path.with_name("none.tif"))
    Traceback (most recent call last):
    ...
    FileNotFoundError: readmap: no such file: ...none.tif
    """
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"readmap: no such file: {path}")
    if path.is_dir():
        raise RasterReadError(f"readmap: {path} is a folder, not a raster file")
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", NotGeoreferencedWarning)
            with rasterio.open(path) as src:
                if src.count != 1:
                    raise RasterReadError(
                        f"readmap: {path} has {src.count} bands; expected a single-band raster "
                        f"(extract one, e.g. gdal_translate -b 1)"
                    )
                _check_size(path, src)
                _check_transform(path, src.transform)
                data = src.read(1)
                nodata = src.nodata
                vs = as_scale(scale) if scale is not None else _scale_from_file(src, data.dtype)
                file_crs = src.crs.to_wkt() if src.crs else None
    except RasterioIOError as exc:
        raise RasterReadError(
            f"readmap: {path} cannot be read as a raster (corrupt, truncated or not a raster): "
            f"GDAL: {gdal_message(exc)}"
        ) from exc
    if file_crs is None:
        crs = crs if crs is not None else _DEFAULT_CRS.get()
        if crs is None:
            warnings.warn(
                f"{path} has no CRS; its map units are taken to be metres (state the CRS "
                f'with --set crs=EPSG:<code>, e.g. EPSG:32643, or crs = "EPSG:<code>" in [run])',
                UserWarning,
                stacklevel=2,
            )
        file_crs = crs
    grid = Grid(data.shape, src.transform, file_crs)
    if vs.is_float and nodata is not None and np.issubdtype(data.dtype, np.floating):
        # ASCII grids store nodata in text: compare with the value as stored in the array
        nodata = data.dtype.type(nodata)
    _check_values(path, data, nodata)
    try:
        encoded = encode(data, vs, nodata=nodata, name=str(path))
    except ValueError as exc:
        raise RasterReadError(f"readmap: {exc}") from exc
    return Field(encoded, grid, vs)


def check_elevation(field: Field, name: str, path=None, range=ELEVATION_RANGE) -> None:
    """Check that ``field`` can be a DEM in metres; raise an InputError naming ``name``/``path``.

    Slopes and cell areas need metres on a north-up grid, and elevations in a plausible range.

    Parameters
    ----------
    field : Field
        The elevation map.
    name : str
        The parameter (or input) name, for the message.
    path : str or Path, optional
        The file, for the message.
    range : tuple of float
        (lowest, highest) plausible elevation, m.

    Returns
    -------
    None

    Raises
    ------
    GeoreferenceError
        A geographic CRS (degrees) or a rotated grid.
    RasterValueError
        A valid cell outside ``range`` (the message gives its row, column and map
        coordinates).

    Examples
    --------
    >>> from maplang import Field, Grid
    >>> g = Grid.from_origin(500000.0, 1100010.0, 10.0, (1, 1), crs="EPSG:32643")
    >>> check_elevation(Field.full(120.0, g), "dem") is None
    True
    >>> check_elevation(Field.full(12000.0, g), "dem", "dem.tif")  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    maplang.errors.RasterValueError: dem (dem.tif): 1 cell(s) outside the plausible elevation ...
    """
    where = f"{name} ({path})" if path is not None else name
    g = field.grid
    if g.is_geographic:
        raise GeoreferenceError(
            f"{where}: geographic CRS ({g.crs.name}, degrees); a DEM must be in a projected CRS "
            f"in metres (reproject it, e.g. gdalwarp -t_srs EPSG:<UTM zone>)"
        )
    if g.is_rotated:
        try:
            _ = g.cellsize  # raises, saying by how much the grid is rotated
        except GeoreferenceError as exc:
            raise GeoreferenceError(f"{where}: {exc}") from None
    lo, hi = range
    v = field.values
    valid = ~field.mask
    if not valid.any():
        return
    bad = valid & ((v < lo) | (v > hi))
    if bad.any():
        r, c = (int(x) for x in np.argwhere(bad)[0])
        x, y = g.transform @ (c + 0.5, r + 0.5)
        raise RasterValueError(
            f"{where}: {int(bad.sum())} cell(s) outside the plausible elevation range "
            f"{lo:g}..{hi:g} m, first {v[r, c]:g} at row {r}, col {c} (x={x:.2f}, y={y:.2f}); "
            f"fix the DEM or its nodata value (or widen [run] elevation_range)"
        )


_NODATA = {np.dtype(np.float64): -9999.0, np.dtype(np.int32): -2147483648, np.dtype(np.uint8): 255}


def report(field: Field, path, tags: dict | None = None, overwrite: bool = True) -> Path:
    """Write ``field`` to ``path`` as GeoTIFF, atomically (temp file + rename).

    A path without suffix gets ``.tif``. Float MV is written as nodata -9999 (values keep
    full float64 precision); integer scales use their sentinel as nodata. Returns the path.

    Parameters
    ----------
    field : Field
    path : str or Path
        Output file.
    tags : dict, optional
        GeoTIFF metadata tags.
    overwrite : bool
        Replace an existing file.

    Returns
    -------
    Path
        The path written.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> import numpy as np
    >>> from maplang import Field, Grid, readmap
    >>> g = Grid.from_origin(0, 10, 10, (1, 2), crs="EPSG:32643")
    >>> f = Field.from_numpy(np.array([[1.0, np.nan]]), like=g)
    >>> p = report(f, pathlib.Path(tempfile.mkdtemp()) / "h")
    >>> p.name, readmap(p).values
    ('h.tif', array([[ 1., nan]]))
    """
    if not isinstance(field, Field):
        raise TypeError(f"report: expected a Field for {path}, got {type(field).__name__}")
    path = Path(path)
    if path.suffix == "":
        path = path.with_suffix(".tif")
    if path.exists() and not overwrite:
        raise FileExistsError(f"report: {path} exists and overwrite=False")
    data = field.to_numpy()
    nodata = _NODATA[data.dtype]
    if field.scale.is_float:
        if (data[~np.isnan(data)] == nodata).any():
            raise ValueError(f"report: {path}: a valid cell equals the nodata value {nodata}")
        data[np.isnan(data)] = nodata
    g = field.grid
    tile = 256 if min(g.shape) >= 256 else None
    profile = dict(
        driver="GTiff",
        height=g.nrows,
        width=g.ncols,
        count=1,
        dtype=data.dtype.name,
        crs=g.crs.to_wkt() if g.crs else None,
        transform=g.transform,
        nodata=nodata,
        compress="deflate",
        predictor=3 if field.scale.is_float else 2,
    )
    if tile:
        profile.update(tiled=True, blockxsize=tile, blockysize=tile)
    all_tags = {"MAPLANG_VERSION": _version(), "MAPLANG_VALUESCALE": field.scale.value}
    all_tags.update({str(k): str(v) for k, v in (tags or {}).items()})

    def check(tmp):
        _check_written(tmp, path, data, profile)

    try:
        with atomic_path(path, check=check) as tmp, warnings.catch_warnings():
            warnings.simplefilter("ignore", NotGeoreferencedWarning)
            with rasterio.open(tmp, "w", **profile) as dst:
                dst.write(data, 1)
                dst.update_tags(**all_tags)
    except RasterioIOError as exc:
        raise OutputWriteError(
            f"report: cannot write {path}: GDAL: {gdal_message(exc)} (disk full? check the "
            f"free space of {path.parent})"
        ) from exc
    return path


def _check_written(tmp: Path, path: Path, data: np.ndarray, profile: dict) -> None:
    """Re-open the written GeoTIFF and read it back: GDAL/libtiff may fail (e.g. no space)
    without rasterio raising, leaving a short file."""
    try:
        with rasterio.open(tmp) as src:
            ok = (
                src.count == 1
                and src.shape == data.shape
                and src.dtypes[0] == data.dtype.name
                and src.transform.almost_equals(profile["transform"])
            )
            back = src.read(1) if ok else None
    except RasterioIOError as exc:
        raise OutputWriteError(
            f"report: cannot write {path}: reading it back failed: GDAL: {gdal_message(exc)} "
            f"(disk full? check the free space of {path.parent})"
        ) from exc
    if not ok or not np.array_equal(back, data):
        raise OutputWriteError(
            f"report: cannot write {path}: the file read back differs from what was written "
            f"(disk full or a failing disk? check {path.parent})"
        )
