"""Grid: the georeference a Field lives on (shape, affine transform, CRS).

Two Fields can be combined only when their grids are equal: same shape, same transform
(to 1e-9 of a cell) and the same CRS (pyproj equality). A mismatch raises
:class:`GridMismatchError` naming both grids.

Row 0 is the northern edge (GDAL/rasterio convention, as in PCRaster): the transform maps
(col, row) to (x, y) with a negative y step for north-up rasters.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from affine import Affine
from pyproj import CRS

from .errors import GeoreferenceError, GridMismatchError, InputError

__all__ = ["Grid", "GridMismatchError", "GeoreferenceError"]


def _as_crs(crs) -> CRS | None:
    if crs is None or isinstance(crs, CRS):
        return crs
    try:
        return CRS.from_user_input(crs)
    except Exception as exc:  # pyproj raises CRSError; keep the user's input in the message
        raise GeoreferenceError(f"cannot interpret CRS {crs!r}: {exc}") from exc


@dataclass(frozen=True, eq=False)
class Grid:
    """Raster georeference: shape, affine transform and CRS.

    Parameters
    ----------
    shape : (int, int)
        (nrows, ncols).
    transform : affine.Affine
        Pixel -> map coordinates (row 0 is the north edge for a north-up grid).
    crs : pyproj.CRS, str or None
        Coordinate reference system.

    Examples
    --------
    >>> g = Grid.from_origin(0.0, 10.0, 10.0, (1, 3))  # west, north, cell size, shape
    >>> g.bounds, g.cellsize, g.cellarea
    ((0.0, 0.0, 30.0, 10.0), 10.0, 100.0)
    >>> g.index(15.0, 5.0)  # (row, col) of a map point
    (0, 1)
    >>> g.nrows, g.ncols, g.cellsize_x, g.cellsize_y, g.is_square, g.is_rotated
    (1, 3, 10.0, 10.0, True, False)
    >>> g.xcoords(), g.ycoords()  # cell centres
    (array([ 5., 15., 25.]), array([5.]))
    >>> utm = Grid.from_origin(0.0, 10.0, 10.0, (1, 3), crs="EPSG:32643")
    >>> utm.is_geographic, g.same_as(utm), g.same_as(Grid.from_origin(0.0, 10.0, 10.0, (1, 3)))
    (False, False, True)
    >>> g.check_same(utm, "dem and release")  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    maplang.errors.GridMismatchError: dem and release are on different grids: ...
    """

    shape: tuple[int, int]
    transform: Affine
    crs: CRS | None = None
    # same_as of other grid objects, by id (the grid kept, so the id stays its own); a grid
    # is immutable, and comparing CRSs costs pyproj tens of microseconds
    _same: dict = field(default_factory=dict, init=False, repr=False, compare=False)

    def __post_init__(self):
        shape = tuple(int(s) for s in self.shape)
        if len(shape) != 2 or min(shape) < 1:
            raise GeoreferenceError(
                f"grid shape must be two positive integers (rows, cols), got {shape}"
            )
        object.__setattr__(self, "shape", shape)
        if not isinstance(self.transform, Affine):
            object.__setattr__(self, "transform", Affine(*tuple(self.transform)[:6]))
        t = self.transform
        if not all(np.isfinite(v) for v in tuple(t)[:6]) or t.a * t.e - t.b * t.d == 0:
            raise GeoreferenceError(
                f"grid transform {tuple(t)[:6]} is not finite or has a zero cell size"
            )
        object.__setattr__(self, "crs", _as_crs(self.crs))

    @classmethod
    def from_origin(cls, west: float, north: float, cellsize: float, shape, crs=None) -> Grid:
        """North-up grid with square cells of ``cellsize`` map units, top-left at (west, north).

        Parameters
        ----------
        west, north : float
            Map coordinates of the grid's top-left corner.
        cellsize : float
            Cell side, map units (> 0).
        shape : (int, int)
            (nrows, ncols).
        crs : pyproj.CRS, str or None
            Coordinate reference system.

        Returns
        -------
        Grid

        Raises
        ------
        GeoreferenceError
            ``cellsize`` not a finite positive number, or a bad shape or CRS.

        Examples
        --------
        See :class:`Grid`.
        """
        if not (cellsize > 0 and np.isfinite(cellsize)):
            raise GeoreferenceError(f"cellsize must be a finite number > 0, got {cellsize}")
        return cls(tuple(shape), Affine(cellsize, 0.0, west, 0.0, -cellsize, north), crs)

    # -- geometry ---------------------------------------------------------------------------
    @property
    def nrows(self) -> int:
        """Number of rows.

        Returns
        -------
        int

        Examples
        --------
        See :class:`Grid`.
        """
        return self.shape[0]

    @property
    def ncols(self) -> int:
        """Number of columns.

        Returns
        -------
        int

        Examples
        --------
        See :class:`Grid`.
        """
        return self.shape[1]

    @property
    def cellsize_x(self) -> float:
        """Cell width along a row, map units.

        Returns
        -------
        float

        Examples
        --------
        See :class:`Grid`.
        """
        return abs(self.transform.a)

    @property
    def cellsize_y(self) -> float:
        """Cell height along a column, map units.

        Returns
        -------
        float

        Examples
        --------
        See :class:`Grid`.
        """
        return abs(self.transform.e)

    @property
    def is_square(self) -> bool:
        """True for north-up square cells (sides equal to 1e-9).

        Returns
        -------
        bool

        Examples
        --------
        See :class:`Grid`.
        """
        return (
            self.transform.b == 0
            and self.transform.d == 0
            and abs(self.cellsize_x - self.cellsize_y) <= 1e-9 * self.cellsize_x
        )

    @property
    def is_rotated(self) -> bool:
        """True when the transform has rotation or shear terms (not north-up).

        Returns
        -------
        bool

        Examples
        --------
        See :class:`Grid`.
        """
        return self.transform.b != 0 or self.transform.d != 0

    @property
    def cellsize(self) -> float:
        """Cell side length in map units.

        Returns
        -------
        float

        Raises
        ------
        GeoreferenceError
            A rotated grid or non-square cells (the message says which).

        Examples
        --------
        See :class:`Grid`.
        """
        if self.is_rotated:
            t = self.transform
            angle = float(np.degrees(np.arctan2(-t.b, t.a)))
            raise GeoreferenceError(
                f"grid {self} is rotated ({angle:.3g} deg; transform terms b={t.b:g}, "
                f"d={t.d:g}); this operation needs a north-up grid: warp the raster "
                f"(e.g. gdalwarp) to a north-up grid first"
            )
        if not self.is_square:
            raise GeoreferenceError(
                f"grid {self} has non-square cells ({self.cellsize_x:g} x {self.cellsize_y:g} "
                f"map units); this operation needs square cells: resample the raster"
            )
        return self.cellsize_x

    @property
    def cellarea(self) -> float:
        """Cell area, map units squared.

        Returns
        -------
        float

        Examples
        --------
        See :class:`Grid`.
        """
        return self.cellsize_x * self.cellsize_y

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        """The grid's extent in map units.

        Returns
        -------
        tuple of float
            (west, south, east, north).

        Examples
        --------
        See :class:`Grid`.
        """
        t = self.transform
        xs = [t.c, t.c + t.a * self.ncols]
        ys = [t.f, t.f + t.e * self.nrows]
        return min(xs), min(ys), max(xs), max(ys)

    def xcoords(self) -> np.ndarray:
        """x of the cell centres, one per column.

        Returns
        -------
        numpy.ndarray
            Shape (ncols,), map units.

        Examples
        --------
        See :class:`Grid`.
        """
        return self.transform.c + self.transform.a * (np.arange(self.ncols) + 0.5)

    def ycoords(self) -> np.ndarray:
        """y of the cell centres, one per row.

        Returns
        -------
        numpy.ndarray
            Shape (nrows,), map units (north to south for a north-up grid).

        Examples
        --------
        See :class:`Grid`.
        """
        return self.transform.f + self.transform.e * (np.arange(self.nrows) + 0.5)

    def index(self, x: float, y: float) -> tuple[int, int]:
        """(row, col) of the cell holding map point (x, y).

        Parameters
        ----------
        x, y : float
            Map coordinates.

        Returns
        -------
        tuple of int
            (row, col).

        Raises
        ------
        InputError
            The point lies outside the grid.

        Examples
        --------
        See :class:`Grid`.
        """
        col, row = ~self.transform @ (x, y)
        r, c = int(np.floor(row)), int(np.floor(col))
        if not (0 <= r < self.nrows and 0 <= c < self.ncols):
            raise InputError(f"point ({x}, {y}) lies outside grid {self}")
        return r, c

    @property
    def is_geographic(self) -> bool:
        """True when the CRS is geographic (degrees).

        Returns
        -------
        bool

        Examples
        --------
        See :class:`Grid`.
        """
        return self.crs is not None and self.crs.is_geographic

    # -- comparison -------------------------------------------------------------------------
    def same_as(self, other: Grid) -> bool:
        """Whether ``other`` has the same shape, transform (to 1e-9 of a cell) and CRS.

        Parameters
        ----------
        other : Grid
            The grid to compare.

        Returns
        -------
        bool

        Examples
        --------
        See :class:`Grid`.
        """
        if self is other:
            return True
        known = self._same.get(id(other))
        if known is not None and known[0] is other:
            return known[1]
        same = self._compare(other)
        if len(self._same) < 64:
            self._same[id(other)] = (other, same)
        return same

    def _compare(self, other: Grid) -> bool:
        if self.shape != other.shape:
            return False
        tol = 1e-9 * max(self.cellsize_x, self.cellsize_y, 1e-300)
        pairs = zip(self.transform[:6], other.transform[:6], strict=True)
        if not all(abs(a - b) <= tol for a, b in pairs):
            return False
        if (self.crs is None) != (other.crs is None):
            return False
        return self.crs is None or self.crs == other.crs

    def __eq__(self, other) -> bool:
        return isinstance(other, Grid) and self.same_as(other)

    def __hash__(self):
        return hash(self.shape)

    def check_same(self, other: Grid, what: str = "operands") -> None:
        """Raise GridMismatchError naming both grids unless ``other`` equals this grid.

        Parameters
        ----------
        other : Grid
            The grid to compare.
        what : str
            What is compared, for the message (``"dem and release"``).

        Returns
        -------
        None

        Raises
        ------
        GridMismatchError
            The grids differ.

        Examples
        --------
        See :class:`Grid`.
        """
        if not self.same_as(other):
            raise GridMismatchError(f"{what} are on different grids: {self} vs {other}")

    def __repr__(self) -> str:
        crs = "no CRS" if self.crs is None else (self.crs.to_string() or self.crs.name)
        w, s, e, n = self.bounds
        return (
            f"Grid({self.nrows}x{self.ncols}, cell {self.cellsize_x:g}x{self.cellsize_y:g}, "
            f"bounds=({w:g}, {s:g}, {e:g}, {n:g}), {crs})"
        )

    __str__ = __repr__
