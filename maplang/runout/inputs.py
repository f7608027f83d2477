"""Inputs of a runout simulation: checks, alignment, release and outlet.

Every bad input raises :class:`RunoutInputError` (an :class:`~maplang.errors.InputError`)
naming the parameter or file: a geographic or non-square DEM, nodata holes inside the flow
domain, negative or empty releases, released cells on nodata, negative erodible depths,
arrays of the wrong shape (points are checked by the
:class:`~maplang.framework.parameters.Points` parameter).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from scipy import ndimage

from ..errors import InputError
from ..field import Field, ValueScale
from ..ops.shallow_flow import _slope_arrays
from ..vector import POLYGON_SUFFIXES, rasterize_polygons

__all__ = ["RunoutInputError", "check_dem", "edge_outlet", "prepare_inputs", "read_release"]


class RunoutInputError(InputError):
    """Bad input for a runout simulation (the message names the parameter or file).

    Parameters
    ----------
    message : str
        What is wrong, naming the parameter or file.

    Examples
    --------
    >>> isinstance(RunoutInputError("t_end must be > 0"), InputError)
    True
    """


def _as_field(x, like: Field, name: str) -> Field:
    if isinstance(x, Field):
        like.grid.check_same(x.grid, f"dem and {name}")
        if x.scale is not ValueScale.SCALAR:
            return Field.from_numpy(x.to_numpy(mv=np.nan).astype(float), like=like)
        return x
    if isinstance(x, int | float):
        return Field.full(float(x), like)
    arr = np.asarray(x, dtype=float)
    if arr.shape != like.shape:
        raise RunoutInputError(f"{name}: array shape {arr.shape} differs from the DEM {like.shape}")
    return Field.from_numpy(arr, like=like)


def check_dem(dem: Field, name="dem") -> np.ndarray:
    """Validate the DEM; return the flow-domain mask (uint8, 1 = flow cell).

    Nodata connected to the raster edge is outside the domain (a closed wall); nodata holes
    enclosed by valid cells raise, as do geographic CRSs and non-square cells.

    Parameters
    ----------
    dem : Field
        The DEM.
    name : str
        Name used in error messages.

    Returns
    -------
    numpy.ndarray
        uint8 mask on the DEM's shape, 1 = flow cell.

    Raises
    ------
    RunoutInputError
        Geographic CRS, non-square cells, all nodata, or enclosed nodata holes.

    Examples
    --------
    >>> import numpy as np
    >>> from maplang.field import Field
    >>> from maplang.grid import Grid
    >>> g = Grid.from_origin(0.0, 20.0, 10.0, (2, 2))
    >>> dem = Field.from_numpy(np.array([[3.0, 2], [1, 0]]), like=g)
    >>> check_dem(dem)
    array([[1, 1],
           [1, 1]], dtype=uint8)
    """
    g = dem.grid
    if g.is_geographic:
        raise RunoutInputError(
            f"{name}: geographic CRS ({g.crs.name}); the runout model needs a projected CRS in "
            "metres (reproject the DEM, e.g. to UTM)"
        )
    if not g.is_square:
        raise RunoutInputError(
            f"{name}: non-square or rotated cells ({g.cellsize_x} x {g.cellsize_y}); resample the "
            "DEM to square cells"
        )
    missing = dem.mask
    if missing.all():
        raise RunoutInputError(f"{name}: every cell is nodata")
    lab, n = ndimage.label(missing)
    if n:
        edge = np.unique(np.concatenate([lab[0], lab[-1], lab[:, 0], lab[:, -1]]))
        holes = np.setdiff1d(np.arange(1, n + 1), edge)
        if holes.size:
            where = np.argwhere(np.isin(lab, holes))
            r, c = where[0]
            x, y = g.transform @ (c + 0.5, r + 0.5)
            raise RunoutInputError(
                f"{name}: {where.shape[0]} nodata cell(s) in {holes.size} hole(s) inside the flow "
                f"domain, first at row {r}, col {c} (x={x:.1f}, y={y:.1f}); fill the holes "
                "(e.g. interpolate) before running"
            )
    return (~missing).astype(np.uint8)


def prepare_inputs(dem: Field, release, erodible=0.0, outlet=None, release_normal=False):
    """Check and align the inputs; returns ``(z, h0, e0, domain, outlet)`` as arrays.

    release: thickness Field/array (m, vertical, or slope-normal with ``release_normal``);
    erodible: depth Field/array/number (m); outlet: boolean Field/array (True = open boundary
    faces) or None (all closed). ``release_normal``: the release thickness ``h_n`` is measured
    normal to the slope (AvaFrame's convention); the model's vertical thickness is
    ``h_n / cos(theta)`` with ``theta`` the DEM's slope (the solver's central differences), so
    the released volume is ``sum(h_n dx^2 / cos(theta))``, a layer ``h_n`` thick over the
    inclined area.

    Parameters
    ----------
    dem : Field
        The DEM (m).
    release : Field or numpy.ndarray
        Release thickness (m), >= 0 with at least one positive cell on the domain.
    erodible : Field, numpy.ndarray or float
        Erodible depth (m), >= 0.
    outlet : Field, numpy.ndarray or None
        Open-boundary mask.
    release_normal : bool, optional
        ``release`` is the slope-normal thickness (default False: vertical).

    Returns
    -------
    tuple of numpy.ndarray
        ``(z, h0, e0, domain, outlet)``: bed, vertical release thickness and erodible depth
        (0 off the domain),
        the :func:`check_dem` mask and the outlet mask restricted to the domain.

    Raises
    ------
    RunoutInputError
        An input that is negative, empty, on nodata, or not on the DEM's grid.

    Examples
    --------
    >>> import numpy as np
    >>> from maplang.field import Field
    >>> from maplang.grid import Grid
    >>> g = Grid.from_origin(0.0, 20.0, 10.0, (2, 2))
    >>> dem = Field.from_numpy(np.array([[3.0, 2], [1, 0]]), like=g)
    >>> z, h0, e0, dom, outl = prepare_inputs(dem, np.array([[1.0, 0], [0, 0]]), 0.5)
    >>> float(h0[0, 0]), float(e0[1, 1]), int(outl.sum())
    (1.0, 0.5, 0)
    >>> h0 = prepare_inputs(dem, np.array([[1.0, 0], [0, 0]]), release_normal=True)[1]
    >>> round(float(h0[0, 0]), 6)  # slopes 0.1 and 0.2: 1 m normal is sqrt(1.05) m vertical
    1.024695
    >>> prepare_inputs(dem, np.zeros((2, 2)))  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    maplang.runout.inputs.RunoutInputError: release: no cell with positive thickness ...
    """
    if not isinstance(dem, Field):
        raise RunoutInputError(f"dem must be a Field (readmap), got {type(dem).__name__}")
    dom = check_dem(dem)
    rel = _as_field(release, dem, "release")
    r = rel.to_numpy(mv=0.0)
    if (r < 0).any():
        i, j = np.argwhere(r < 0)[0]
        raise RunoutInputError(
            f"release: negative thickness {r[i, j]:g} m at row {i}, col {j}; thickness must be >= 0"
        )
    if not (r > 0).any():
        raise RunoutInputError(
            "release: no cell with positive thickness (release outside the DEM or empty)"
        )
    on_nodata = (r > 0) & (dom == 0)
    if on_nodata.any():
        i, j = np.argwhere(on_nodata)[0]
        raise RunoutInputError(
            f"release: {int(on_nodata.sum())} released cell(s) lie on DEM nodata, first at row "
            f"{i}, col {j}"
        )
    ero = _as_field(erodible, dem, "erodible").to_numpy(mv=0.0)
    if (ero < 0).any():
        raise RunoutInputError("erodible: negative erodible depth; depths must be >= 0")
    if outlet is None:
        outl = np.zeros(dem.shape, np.uint8)
    elif isinstance(outlet, Field):
        dem.grid.check_same(outlet.grid, "dem and outlet")
        outl = (outlet.to_numpy(mv=0) != 0).astype(np.uint8)
    else:
        outl = (np.asarray(outlet) != 0).astype(np.uint8)
        if outl.shape != dem.shape:
            raise RunoutInputError(f"outlet: shape {outl.shape} differs from the DEM {dem.shape}")
    z = dem.to_numpy(mv=0.0)
    if release_normal:
        r = r / _slope_arrays(z, dom, dem.grid.cellsize)[3]
    r = np.where(dom != 0, r, 0.0)
    ero = np.where(dom != 0, ero, 0.0)
    return z, r, ero, dom, outl & dom


def read_release(release: str, dem: Field, thickness: float, readmap) -> Field:
    """The release thickness (m) on the DEM's grid: a raster read with ``readmap``, or a polygon
    file (by suffix, see :data:`maplang.vector.POLYGON_SUFFIXES`) filled with ``thickness``.

    Parameters
    ----------
    release : str
        Path of a raster, or of a polygon file (``.shp``, ``.gpkg``, ``.geojson``, ...).
    dem : Field
        The DEM; polygons are rasterized on its grid.
    thickness : float
        Release thickness inside the polygons (m); must be > 0 for a polygon file.
    readmap : callable
        ``readmap(path) -> Field`` used for a raster (the model's ``readmap``).

    Returns
    -------
    Field
        Release thickness (m) on the DEM's grid.

    Raises
    ------
    RunoutInputError
        A polygon file that does not exist, or ``thickness <= 0`` with one.

    Examples
    --------
    >>> import numpy as np
    >>> from maplang.field import Field
    >>> from maplang.grid import Grid
    >>> dem = Field.from_numpy(np.zeros((2, 2)), like=Grid.from_origin(0.0, 20.0, 10.0, (2, 2)))
    >>> read_release("release.tif", dem, 0.0, readmap=lambda path: "read " + path)
    'read release.tif'
    >>> read_release("missing.shp", dem, 1.0, readmap=None)
    Traceback (most recent call last):
    ...
    maplang.runout.inputs.RunoutInputError: release: no such polygon file: missing.shp
    """
    path = Path(release)
    if path.suffix.lower() in POLYGON_SUFFIXES:
        if not path.exists():
            raise RunoutInputError(f"release: no such polygon file: {path}")
        if thickness <= 0:
            raise RunoutInputError(f"release_thickness must be > 0 for a polygon release ({path})")
        return rasterize_polygons(path, dem, thickness, what="release")
    return readmap(release)


def edge_outlet(shape) -> np.ndarray:
    """Outlet mask with every raster-edge cell open (``outlet = "edges"``).

    Parameters
    ----------
    shape : tuple of int
        ``(rows, cols)``.

    Returns
    -------
    numpy.ndarray
        uint8, 1 on the edge cells.

    Examples
    --------
    >>> edge_outlet((3, 4))
    array([[1, 1, 1, 1],
           [1, 0, 0, 1],
           [1, 1, 1, 1]], dtype=uint8)
    """
    a = np.zeros(shape, np.uint8)
    a[0, :] = a[-1, :] = a[:, 0] = a[:, -1] = 1
    return a
