"""Raster I/O through rasterio/GDAL: ``readmap`` and ``report`` as in PCRaster.

``readmap`` reads any single-band raster GDAL opens: GeoTIFF, ESRI ASCII grid (.asc, with or
without a NODATA_value line) and PCRaster .map (GDAL's PCRaster driver; its value scale is
taken from the file). The value scale comes from, in order: the ``scale=`` argument, the
``MAPLANG_VALUESCALE`` tag this module writes, a PCRaster file's own scale, the dtype
(float -> scalar, integer -> nominal). The file's nodata value and NaN become MV.

``report`` writes a tiled, DEFLATE-compressed GeoTIFF with nodata, CRS and provenance tags
(``MAPLANG_VERSION``, ``MAPLANG_VALUESCALE`` and any ``tags=`` given, e.g. model, parameters,
sample, step). The file is written to a temporary name in the same folder and renamed into
place, so a crash never leaves a half-written raster and an existing file is replaced whole.
"""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import rasterio
from rasterio.errors import NotGeoreferencedWarning, RasterioIOError

from .atomic import atomic_path
from .errors import RasterReadError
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


def readmap(path, scale=None) -> Field:
    """Read a single-band raster into a Field (see module doc for formats and scales).

    Raises FileNotFoundError for a missing file and RasterReadError (naming the file) for
    one GDAL cannot read or one with more than one band.
    """
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"readmap: no such file: {path}")
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", NotGeoreferencedWarning)
            with rasterio.open(path) as src:
                if src.count != 1:
                    raise RasterReadError(
                        f"readmap: {path} has {src.count} bands; expected a single-band raster"
                    )
                data = src.read(1)
                nodata = src.nodata
                vs = as_scale(scale) if scale is not None else _scale_from_file(src, data.dtype)
                grid = Grid(data.shape, src.transform, src.crs.to_wkt() if src.crs else None)
    except RasterioIOError as exc:
        raise RasterReadError(f"readmap: {path} is not a raster GDAL can read ({exc})") from exc
    if vs.is_float and nodata is not None and np.issubdtype(data.dtype, np.floating):
        # ASCII grids store nodata in text: compare with the value as stored in the array
        nodata = data.dtype.type(nodata)
    try:
        encoded = encode(data, vs, nodata=nodata, name=str(path))
    except ValueError as exc:
        raise RasterReadError(f"readmap: {exc}") from exc
    return Field(encoded, grid, vs)


_NODATA = {np.dtype(np.float64): -9999.0, np.dtype(np.int32): -2147483648, np.dtype(np.uint8): 255}


def report(field: Field, path, tags: dict | None = None, overwrite: bool = True) -> Path:
    """Write ``field`` to ``path`` as GeoTIFF, atomically (temp file + rename).

    A path without suffix gets ``.tif``. Float MV is written as nodata -9999 (values keep
    full float64 precision); integer scales use their sentinel as nodata. Returns the path.
    """
    if not isinstance(field, Field):
        raise TypeError(f"report: expected a Field for {path}, got {type(field).__name__}")
    path = Path(path)
    if path.suffix == "":
        path = path.with_suffix(".tif")
    if path.exists() and not overwrite:
        raise FileExistsError(f"report: {path} exists and overwrite=False")
    path.parent.mkdir(parents=True, exist_ok=True)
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
    with atomic_path(path) as tmp, warnings.catch_warnings():
        warnings.simplefilter("ignore", NotGeoreferencedWarning)
        with rasterio.open(tmp, "w", **profile) as dst:
            dst.write(data, 1)
            dst.update_tags(**all_tags)
    return path
