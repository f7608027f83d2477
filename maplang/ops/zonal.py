"""Global (whole-map) and zonal (area) operators with PCRaster names and semantics.

Global operators reduce a Field to one Python number, PCRaster's *non-spatial*, which
broadcasts against Fields in every operator (``h / maptotal(h)``):

* ``maptotal(x)``, ``mapaverage(x)``: scalar, over the non-MV cells;
* ``mapmaximum(x)``, ``mapminimum(x)``: ordinal or scalar (an ``int`` for ordinal);
* ``maparea(x)``: total area of the non-MV cells in map units squared (PCRaster's --unittrue);
  ``mapnrcells(x)``: their number (a maplang helper, not a PCRaster name);
* ``cellvalue(x, row, col)`` / ``cellvalue(x, index)``: ``(value, valid)`` of one cell with
  PCRaster's 1-based row/column (or linear) index.

When every cell is MV the statistics are ``nan`` (PCRaster's non-spatial MV), also for
ordinal maximum/minimum.

Zonal operators ``areatotal``, ``areaaverage``, ``areamaximum``, ``areaminimum`` take an
expression and a *zones* Field (PCRaster's ``areaclass``: boolean, nominal or ordinal); every
distinct zone value, 0 and negative ids included, is one class. A cell whose expression is MV
is left out of its class's statistic; a cell whose zone is MV gets MV, and so does every cell of
a class without a single non-MV expression value. ``areatotal``/``areaaverage`` take scalar and
return scalar; ``areamaximum``/``areaminimum`` take ordinal or scalar and return that scale.

Implementation: zone ids are mapped to bins in one pass (``id - min(id)`` when the ids span at
most the number of cells (plus 65536), otherwise a sorted compaction of the ids present), then
one Numba pass accumulates the per-bin statistic and one pass writes it back: no Python loop
over cells or classes. Sums are plain double-precision sums in raster order; a total that
overflows to ±inf becomes MV, as PCRaster treats non-finite results.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ..compile.node import Node, eager_node, reduce_node, symcall
from ..field import Field, ValueScale, ValueScaleError
from ._kernel import I4_MV, is_mv, mv_of

__all__ = [
    "maptotal",
    "mapaverage",
    "mapmaximum",
    "mapminimum",
    "maparea",
    "mapnrcells",
    "cellvalue",
    "areatotal",
    "areaaverage",
    "areamaximum",
    "areaminimum",
]

B, N, O, S = ValueScale.BOOLEAN, ValueScale.NOMINAL, ValueScale.ORDINAL, ValueScale.SCALAR
_ZONE_SCALES = (B, N, O)

# Dense bins (id - min id) are used while the id span is at most this many times the number of
# cells (plus a small floor); wider spans are compacted by sorting the ids present.
_DENSE_FACTOR = 1
_DENSE_FLOOR = 1 << 16


# ---------------------------------------------------------------------------------------------
# argument checks
# ---------------------------------------------------------------------------------------------
def _field(x, op: str, name: str, scales) -> Field:
    if not isinstance(x, Field):
        raise TypeError(
            f"{op}: {name} must be a Field, got {type(x).__name__} "
            f"(use Field.full(value, like=...) for a constant map)"
        )
    if x.scale not in scales:
        legal = ", ".join(str(s) for s in scales)
        raise ValueScaleError(f"{op}: {name} has value scale {x.scale}; {op} needs {legal}")
    return x


# ---------------------------------------------------------------------------------------------
# global kernels
# ---------------------------------------------------------------------------------------------
@njit(cache=True)
def _k_map_sum(a):
    """Sum and count of the non-MV cells of a 2-D array."""
    total = 0.0
    n = 0
    nr, nc = a.shape
    for r in range(nr):
        for c in range(nc):
            v = a[r, c]
            if not is_mv(v):
                total += v
                n += 1
    return total, n


@njit(cache=True)
def _k_map_extreme(a, want_max):
    """Maximum (or minimum) and count of the non-MV cells of a 2-D array."""
    nr, nc = a.shape
    best = a[0, 0]
    n = 0
    for r in range(nr):
        for c in range(nc):
            v = a[r, c]
            if is_mv(v):
                continue
            if n == 0 or (v > best if want_max else v < best):
                best = v
            n += 1
    return best, n


@njit(cache=True)
def _k_map_count(a):
    n = 0
    nr, nc = a.shape
    for r in range(nr):
        for c in range(nc):
            if not is_mv(a[r, c]):
                n += 1
    return n


def _finite_or_nan(x: float) -> float:
    return x if math.isfinite(x) else math.nan


# results of the fused per-row reductions ((value, count) pairs), as the eager operators give
def _total_of(r) -> float:
    return _finite_or_nan(float(r[0])) if r[1] else math.nan


def _average_of(r) -> float:
    return _finite_or_nan(float(r[0]) / r[1]) if r[1] else math.nan


def _extreme_of(r, is_scalar):
    if not r[1]:
        return math.nan
    return float(r[0]) if is_scalar else int(r[0])


def _count_of(r) -> int:
    return int(r[1])


def maptotal(expr) -> float:
    """Sum of the non-MV cells of a scalar Field (PCRaster ``maptotal``); ``nan`` if all MV.

    Result: a Python float (PCRaster's non-spatial), e.g. total volume = ``maptotal(h) *
    cellarea``. A sum that overflows to ±inf is returned as ``nan`` (MV).

    Parameters
    ----------
    expr : Field
        Scalar.

    Returns
    -------
    float
        ``nan`` when every cell is MV.

    Examples
    --------
    >>> import numpy as np
    >>> from maplang import Field, Grid
    >>> g = Grid.from_origin(0.0, 30.0, 10.0, (3, 3))  # 10 m cells
    >>> x = Field.from_numpy(np.array([[1.0, 2, 3], [4, np.nan, 6], [7, 8, 9]]), like=g)
    >>> maptotal(x)
    40.0
    """
    f = _field(expr, "maptotal", "expression", (S,))
    if isinstance(f._data, Node):  # tracing @fused: per-row partial sums in the kernel
        return symcall(_total_of, reduce_node("sum", f._data), pytype=float)
    total, n = _k_map_sum(f._data)
    return _finite_or_nan(float(total)) if n else math.nan


def mapaverage(expr) -> float:
    """Mean of the non-MV cells of a scalar Field (PCRaster ``mapaverage``); ``nan`` if all MV.

    Equation: sum(x) / count(x) over the non-MV cells.

    Parameters
    ----------
    expr : Field
        Scalar.

    Returns
    -------
    float

    Examples
    --------
    >>> import numpy as np
    >>> from maplang import Field, Grid
    >>> g = Grid.from_origin(0.0, 30.0, 10.0, (3, 3))  # 10 m cells
    >>> x = Field.from_numpy(np.array([[1.0, 2, 3], [4, np.nan, 6], [7, 8, 9]]), like=g)
    >>> mapaverage(x)
    5.0
    """
    f = _field(expr, "mapaverage", "expression", (S,))
    if isinstance(f._data, Node):
        return symcall(_average_of, reduce_node("sum", f._data), pytype=float)
    total, n = _k_map_sum(f._data)
    return _finite_or_nan(float(total) / n) if n else math.nan


def _extreme(expr, op, want_max):
    f = _field(expr, op, "expression", (O, S))
    if isinstance(f._data, Node):
        red = reduce_node("max" if want_max else "min", f._data)
        return symcall(_extreme_of, red, f.scale is S, pytype=float if f.scale is S else int)
    best, n = _k_map_extreme(f._data, want_max)
    if not n:
        return math.nan
    return float(best) if f.scale is S else int(best)


def mapmaximum(expr):
    """Largest non-MV value of an ordinal or scalar Field (PCRaster ``mapmaximum``).

    Returns a float for scalar, an int for ordinal, ``nan`` when every cell is MV.

    Parameters
    ----------
    expr : Field
        Ordinal or scalar.

    Returns
    -------
    float or int

    Examples
    --------
    >>> import numpy as np
    >>> from maplang import Field, Grid
    >>> g = Grid.from_origin(0.0, 30.0, 10.0, (3, 3))  # 10 m cells
    >>> x = Field.from_numpy(np.array([[1.0, 2, 3], [4, np.nan, 6], [7, 8, 9]]), like=g)
    >>> mapmaximum(x)
    9.0
    """
    return _extreme(expr, "mapmaximum", True)


def mapminimum(expr):
    """Smallest non-MV value of an ordinal or scalar Field (PCRaster ``mapminimum``).

    Returns a float for scalar, an int for ordinal, ``nan`` when every cell is MV.

    Parameters
    ----------
    expr : Field
        Ordinal or scalar.

    Returns
    -------
    float or int

    Examples
    --------
    >>> import numpy as np
    >>> from maplang import Field, Grid
    >>> g = Grid.from_origin(0.0, 30.0, 10.0, (3, 3))  # 10 m cells
    >>> x = Field.from_numpy(np.array([[1.0, 2, 3], [4, np.nan, 6], [7, 8, 9]]), like=g)
    >>> mapminimum(x)
    1.0
    """
    return _extreme(expr, "mapminimum", False)


def mapnrcells(expr) -> int:
    """Number of non-MV cells of a Field of any scale (maplang helper; PCRaster has none).

    Parameters
    ----------
    expr : Field
        Any value scale.

    Returns
    -------
    int

    Examples
    --------
    >>> import numpy as np
    >>> from maplang import Field, Grid
    >>> g = Grid.from_origin(0.0, 30.0, 10.0, (3, 3))  # 10 m cells
    >>> x = Field.from_numpy(np.array([[1.0, 2, 3], [4, np.nan, 6], [7, 8, 9]]), like=g)
    >>> mapnrcells(x)
    8
    """
    f = _field(expr, "mapnrcells", "expression", tuple(ValueScale))
    if isinstance(f._data, Node):
        return symcall(_count_of, reduce_node("count", f._data), pytype=int)
    return int(_k_map_count(f._data))


def maparea(expr) -> float:
    """Total area of the non-MV cells, in map units squared (PCRaster ``maparea``, --unittrue).

    Equation: count(non-MV cells) * cell width * cell height.

    Parameters
    ----------
    expr : Field
        Any value scale.

    Returns
    -------
    float
        Map units squared.

    Examples
    --------
    >>> import numpy as np
    >>> from maplang import Field, Grid
    >>> g = Grid.from_origin(0.0, 30.0, 10.0, (3, 3))  # 10 m cells
    >>> x = Field.from_numpy(np.array([[1.0, 2, 3], [4, np.nan, 6], [7, 8, 9]]), like=g)
    >>> maparea(x)  # 8 cells of 100 m2
    800.0
    """
    f = _field(expr, "maparea", "expression", tuple(ValueScale))
    if isinstance(f._data, Node):
        count = symcall(_count_of, reduce_node("count", f._data), pytype=int)
        return symcall(float, count) * f.grid.cellarea
    return float(_k_map_count(f._data)) * f.grid.cellarea


def cellvalue(expr, row, col=None):
    """``(value, valid)`` of one cell, as PCRaster's ``cellvalue``.

    ``cellvalue(x, row, col)`` takes PCRaster's **1-based** row (1..nrows, 1 = north edge) and
    column (1..ncols); ``cellvalue(x, index)`` a 1-based linear index in row-major order. (A
    0-based ``(r, c)`` from ``grid.index(x, y)`` is ``cellvalue(field, r + 1, c + 1)``.)
    ``value`` is a float (scalar, directional), int (nominal, ordinal, ldd) or bool (boolean);
    for an MV cell the result is ``(None, False)``.

    Parameters
    ----------
    expr : Field
        Any value scale.
    row, col : int
        1-based row and column, or ``row`` alone as a 1-based linear index.

    Returns
    -------
    (value, valid)
        ``(None, False)`` for an MV cell.

    Examples
    --------
    >>> import numpy as np
    >>> from maplang import Field, Grid
    >>> g = Grid.from_origin(0.0, 30.0, 10.0, (3, 3))  # 10 m cells
    >>> x = Field.from_numpy(np.array([[1.0, 2, 3], [4, np.nan, 6], [7, 8, 9]]), like=g)
    >>> cellvalue(x, 1, 2)
    (2.0, True)
    >>> cellvalue(x, 5)
    (None, False)
    """
    if not isinstance(expr, Field):
        raise TypeError(f"cellvalue: expression must be a Field, got {type(expr).__name__}")
    nr, nc = expr.shape
    for name, v in (("row", row), ("col", col)):
        if v is not None and (isinstance(v, bool) or not isinstance(v, int | np.integer)):
            raise TypeError(f"cellvalue: {name} must be an integer, got {v!r}")
    if col is None:
        if not 1 <= row <= nr * nc:
            raise IndexError(f"cellvalue: linear index {row} outside 1..{nr * nc}")
        r, c = divmod(int(row) - 1, nc)
    else:
        if not 1 <= row <= nr:
            raise IndexError(f"cellvalue: row {row} outside 1..{nr} (PCRaster rows are 1-based)")
        if not 1 <= col <= nc:
            raise IndexError(f"cellvalue: col {col} outside 1..{nc} (PCRaster cols are 1-based)")
        r, c = int(row) - 1, int(col) - 1
    v = expr._data[r, c]
    if expr.scale.is_float:
        return (None, False) if v != v else (float(v), True)
    if v == expr.scale.mv:
        return None, False
    if expr.scale is B:
        return bool(v), True
    return int(v), True


# ---------------------------------------------------------------------------------------------
# zonal kernels
# ---------------------------------------------------------------------------------------------
@njit(cache=True)
def _k_zone_range(z):
    """(min id, max id, number of non-MV cells) of a zone array."""
    nr, nc = z.shape
    lo = np.int64(0)
    hi = np.int64(0)
    n = 0
    for r in range(nr):
        for c in range(nc):
            v = z[r, c]
            if is_mv(v):
                continue
            iv = np.int64(v)
            if n == 0:
                lo = iv
                hi = iv
            elif iv < lo:
                lo = iv
            elif iv > hi:
                hi = iv
            n += 1
    return lo, hi, n


@njit(cache=True)
def _k_zone_sum(x, z, zmin, nbins):
    """Per-bin sum and count of the cells where both x and z are non-MV."""
    sums = np.zeros(nbins, np.float64)
    counts = np.zeros(nbins, np.int64)
    nr, nc = z.shape
    for r in range(nr):
        for c in range(nc):
            k = z[r, c]
            v = x[r, c]
            if is_mv(k) or is_mv(v):
                continue
            b = np.int64(k) - zmin
            sums[b] += v
            counts[b] += 1
    return sums, counts


@njit(cache=True)
def _k_zone_extreme(x, z, zmin, nbins, want_max):
    """Per-bin maximum (or minimum) and count of the cells where x and z are non-MV."""
    ext = np.empty(nbins, x.dtype)
    counts = np.zeros(nbins, np.int64)
    nr, nc = z.shape
    for r in range(nr):
        for c in range(nc):
            k = z[r, c]
            v = x[r, c]
            if is_mv(k) or is_mv(v):
                continue
            b = np.int64(k) - zmin
            if counts[b] == 0 or (v > ext[b] if want_max else v < ext[b]):
                ext[b] = v
            counts[b] += 1
    return ext, counts


@njit(cache=True)
def _k_zone_scatter(stat, counts, z, zmin, out):
    """out = stat[bin of z] where the bin has values and the statistic is finite, else MV."""
    nr, nc = z.shape
    mv = mv_of(out[0, 0])
    for r in range(nr):
        for c in range(nc):
            k = z[r, c]
            if is_mv(k):
                out[r, c] = mv
                continue
            b = np.int64(k) - zmin
            v = stat[b]
            # v - v == 0 is False for NaN and ±inf and always True for integers
            if counts[b] > 0 and v - v == 0:
                out[r, c] = v
            else:
                out[r, c] = mv


def _zone_bins(zones: Field):
    """(zone storage or compact labels, offset, number of bins) for the zonal kernels."""
    z = zones._data
    lo, hi, n = _k_zone_range(z)
    if n == 0:
        return z, 0, 0
    span = int(hi) - int(lo) + 1
    if span <= _DENSE_FACTOR * z.size + _DENSE_FLOOR:
        return z, int(lo), span
    # sparse ids (e.g. a few classes with ids near ±2**31): compact them by sorting
    valid = ~zones.mask
    ids, inverse = np.unique(z[valid], return_inverse=True)
    labels = np.full(z.shape, I4_MV, dtype=np.int32)
    labels[valid] = inverse.astype(np.int32)
    return labels, 0, int(ids.size)


def _zonal_args(expr, zones, op, expr_scales):
    f = _field(expr, op, "expression", expr_scales)
    zf = _field(zones, op, "zones", _ZONE_SCALES)
    f.grid.check_same(zf.grid, f"{op} expression and zones")
    return f, zf


def _zonal_fill(stat, counts, labels, zmin, grid, scale) -> Field:
    out = np.empty(grid.shape, dtype=scale.dtype)
    if stat.size == 0:  # every zone cell is MV
        out[...] = scale.mv
    else:
        _k_zone_scatter(stat, counts, labels, np.int64(zmin), out)
    return Field(out, grid, scale)


def _zonal_sum(expr, zones, op, average):
    f, zf = _zonal_args(expr, zones, op, (S,))
    if isinstance(f._data, Node) or isinstance(zf._data, Node):  # no fused form: run as today
        node = eager_node(lambda e, z: _zonal_sum(e, z, op, average), (f, zf), np.float64)
        return Field(node, f.grid, S)
    labels, zmin, nbins = _zone_bins(zf)
    sums, counts = _k_zone_sum(f._data, labels, np.int64(zmin), nbins)
    if average:
        with np.errstate(invalid="ignore", divide="ignore"):
            sums = sums / counts
    return _zonal_fill(sums, counts, labels, zmin, f.grid, S)


def _zonal_extreme(expr, zones, op, want_max):
    f, zf = _zonal_args(expr, zones, op, (O, S))
    if isinstance(f._data, Node) or isinstance(zf._data, Node):
        node = eager_node(lambda e, z: _zonal_extreme(e, z, op, want_max), (f, zf), f.dtype)
        return Field(node, f.grid, f.scale)
    labels, zmin, nbins = _zone_bins(zf)
    ext, counts = _k_zone_extreme(f._data, labels, np.int64(zmin), nbins, want_max)
    return _zonal_fill(ext, counts, labels, zmin, f.grid, f.scale)


def areatotal(expr, zones) -> Field:
    """Sum of ``expr`` over each zone, assigned to every cell of the zone (PCRaster ``areatotal``).

    expr: scalar Field; zones: boolean, nominal or ordinal Field on the same grid. Result:
    scalar; MV where the zone is MV or the zone has no non-MV expr cell.

    Parameters
    ----------
    expr : Field
        Scalar.
    zones : Field
        Boolean, nominal or ordinal classes on the same grid.

    Returns
    -------
    Field
        Scalar.

    Examples
    --------
    >>> import numpy as np
    >>> from maplang import Field, Grid
    >>> g = Grid.from_origin(0.0, 30.0, 10.0, (3, 3))  # 10 m cells
    >>> x = Field.from_numpy(np.array([[1.0, 2, 3], [4, np.nan, 6], [7, 8, 9]]), like=g)
    >>> zones = Field.from_numpy(np.array([[1, 1, 2], [1, 2, 2], [3, 3, 3]]), like=g)
    >>> areatotal(x, zones).values[0]  # zone 1: 1 + 2 + 4; zone 2: 3 + 6
    array([7., 7., 9.])
    """
    return _zonal_sum(expr, zones, "areatotal", average=False)


def areaaverage(expr, zones) -> Field:
    """Mean of ``expr`` over each zone (PCRaster ``areaaverage``): sum / count of non-MV cells.

    expr: scalar Field; zones: boolean, nominal or ordinal Field. Result: scalar, MV where the
    zone is MV or has no non-MV expr cell.

    Parameters
    ----------
    expr : Field
        Scalar.
    zones : Field
        Boolean, nominal or ordinal classes on the same grid.

    Returns
    -------
    Field
        Scalar.

    Examples
    --------
    >>> import numpy as np
    >>> from maplang import Field, Grid
    >>> g = Grid.from_origin(0.0, 30.0, 10.0, (3, 3))  # 10 m cells
    >>> x = Field.from_numpy(np.array([[1.0, 2, 3], [4, np.nan, 6], [7, 8, 9]]), like=g)
    >>> zones = Field.from_numpy(np.array([[1, 1, 2], [1, 2, 2], [3, 3, 3]]), like=g)
    >>> areaaverage(x, zones).values[2]
    array([8., 8., 8.])
    """
    return _zonal_sum(expr, zones, "areaaverage", average=True)


def areamaximum(expr, zones) -> Field:
    """Largest non-MV ``expr`` value of each zone (PCRaster ``areamaximum``).

    expr: ordinal or scalar Field; zones: boolean, nominal or ordinal Field. Result: the scale
    of expr; MV where the zone is MV or has no non-MV expr cell.

    Parameters
    ----------
    expr : Field
        Ordinal or scalar.
    zones : Field
        Boolean, nominal or ordinal classes on the same grid.

    Returns
    -------
    Field
        The scale of ``expr``.

    Examples
    --------
    >>> import numpy as np
    >>> from maplang import Field, Grid
    >>> g = Grid.from_origin(0.0, 30.0, 10.0, (3, 3))  # 10 m cells
    >>> x = Field.from_numpy(np.array([[1.0, 2, 3], [4, np.nan, 6], [7, 8, 9]]), like=g)
    >>> zones = Field.from_numpy(np.array([[1, 1, 2], [1, 2, 2], [3, 3, 3]]), like=g)
    >>> areamaximum(x, zones).values[0]
    array([4., 4., 6.])
    """
    return _zonal_extreme(expr, zones, "areamaximum", want_max=True)


def areaminimum(expr, zones) -> Field:
    """Smallest non-MV ``expr`` value of each zone (PCRaster ``areaminimum``).

    expr: ordinal or scalar Field; zones: boolean, nominal or ordinal Field. Result: the scale
    of expr; MV where the zone is MV or has no non-MV expr cell.

    Parameters
    ----------
    expr : Field
        Ordinal or scalar.
    zones : Field
        Boolean, nominal or ordinal classes on the same grid.

    Returns
    -------
    Field
        The scale of ``expr``.

    Examples
    --------
    >>> import numpy as np
    >>> from maplang import Field, Grid
    >>> g = Grid.from_origin(0.0, 30.0, 10.0, (3, 3))  # 10 m cells
    >>> x = Field.from_numpy(np.array([[1.0, 2, 3], [4, np.nan, 6], [7, 8, 9]]), like=g)
    >>> zones = Field.from_numpy(np.array([[1, 1, 2], [1, 2, 2], [3, 3, 3]]), like=g)
    >>> areaminimum(x, zones).values[0]
    array([1., 1., 3.])
    """
    return _zonal_extreme(expr, zones, "areaminimum", want_max=False)
