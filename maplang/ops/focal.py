"""Focal (neighbourhood) operators with PCRaster names and semantics.

Every operator is a Numba kernel with explicit loops over rows and columns (faster than
``numba.stencil`` for these kernels, as measured); the heavy neighbourhood kernels run rows in
parallel with ``prange``. Window operators with one window length for the whole map sum
separably (rows, then columns: O(window) work per cell); a per-cell ``windowlength`` Field
uses the direct O(window**2) loop. Wrappers check value scales, grids and parameters and
raise :class:`~maplang.field.ValueScaleError` / ``ValueError`` naming operator and argument.

Conventions (row 0 is the northern edge, as in PCRaster and GDAL):

* x points east (column + 1), y points **north** (row - 1) on the north-up grids maplang
  uses; ``gradx`` is dz/dx and ``grady`` is dz/dy in that frame, so a surface rising to the
  north has ``grady > 0``.
* Cell size ``h`` is the grid's square cell side in map units; derivative operators need a
  north-up, square, unrotated grid in a projected CRS (a geographic CRS raises, because
  degrees of longitude/latitude are not a length). Window lengths are in map units.
* Missing values (MV) and cells off the map follow PCRaster per operator; each docstring
  states its rule. Where maplang deliberately differs from PCRaster the docstring says so.

The rules are those of PCRaster's operator manual and its C sources
(``calc/delta.c``, ``calc/slope.c``, ``calc/orient.c``, ``calc/window.c``, ``calc/vf.c``);
``hillshade`` follows GDAL's ``gdaldem hillshade`` (Horn) formula.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from ..compile.node import Node, eager_node, focal_node, runconst, shift_node
from ..field import Field, ValueScale, ValueScaleError
from ._checks import field_arg
from ._kernel import is_mv, mv_of

__all__ = [
    "slope",
    "aspect",
    "gradx",
    "grady",
    "laplacian",
    "hillshade",
    "windowaverage",
    "windowtotal",
    "windowmaximum",
    "windowminimum",
    "shift",
    "shift0",
]

S, D, O = ValueScale.SCALAR, ValueScale.DIRECTIONAL, ValueScale.ORDINAL

# A window half-width (in cells) this close to a whole number is taken as whole, so a window
# length that is "3 cells" up to float rounding (e.g. 0.3 m on 0.1 m cells) does not grow a
# ring of near-zero-weight cells (which would matter for windowmaximum/windowminimum).
_SNAP = 1e-9


# ---------------------------------------------------------------------------------------------
# argument checks
# ---------------------------------------------------------------------------------------------
_field = field_arg


def _cellsize(grid, op: str) -> float:
    """Square cell side; raises ValueError naming ``op`` on non-square or rotated cells."""
    try:
        return grid.cellsize
    except ValueError as exc:
        raise ValueError(f"{op}: {exc}") from None


def _derivative_cellsize(grid, op: str) -> float:
    """Cell side for derivative operators: square, north-up, unrotated, projected CRS."""
    h = _cellsize(grid, op)
    t = grid.transform
    if not (t.a > 0 and t.e < 0):
        raise ValueError(
            f"{op}: grid {grid} is not north-up (row 0 north, columns eastward); "
            "warp it to a north-up grid first"
        )
    if grid.is_geographic:
        raise ValueError(
            f"{op}: grid {grid} has a geographic CRS (cells in degrees); "
            "reproject the DEM to a projected CRS in metres"
        )
    return h


def _number(x, op: str, name: str) -> float:
    if isinstance(x, Field):
        raise TypeError(f"{op}: {name} must be a number (non-spatial), got a Field")
    if isinstance(x, bool | np.bool_) or not isinstance(x, int | float | np.integer | np.floating):
        raise TypeError(f"{op}: {name} must be a number, got {type(x).__name__}")
    v = float(x)
    if not math.isfinite(v):
        raise ValueError(f"{op}: {name} must be finite, got {x!r}")
    return v


def _windowlength(expr: Field, windowlength, op: str):
    """Window length in map units: a float64 array (spatial) or a positive float."""
    if isinstance(windowlength, Field):
        _field(windowlength, op, "windowlength", (S,))
        expr.grid.check_same(windowlength.grid, f"{op}: expression and windowlength")
        return windowlength._data
    wl = _number(windowlength, op, "windowlength")
    if not wl > 0:
        raise ValueError(f"{op}: windowlength must be > 0 map units, got {windowlength!r}")
    return wl


# ---------------------------------------------------------------------------------------------
# Horn 3x3 derivatives with PCRaster's neighbourhood interpolator
# ---------------------------------------------------------------------------------------------
@njit(cache=True)
def _filled(z, r, c, nr, nc):
    """z[r, c], or for an MV/off-map cell the mean of the defined in-map cells among its 8
    neighbours (PCRaster's interpolator; the centre of the window is one of them, so the
    mean exists whenever the window's centre is defined)."""
    if 0 <= r < nr and 0 <= c < nc:
        v = z[r, c]
        if v == v:
            return v
    s = 0.0
    n = 0
    for rr in range(r - 1, r + 2):
        if rr < 0 or rr >= nr:
            continue
        for cc in range(c - 1, c + 2):
            if cc < 0 or cc >= nc or (rr == r and cc == c):
                continue
            v = z[rr, cc]
            if v == v:
                s += v
                n += 1
    if n == 0:
        return np.nan
    return s / n


@njit(cache=True)
def _horn_filled(z, r, c, nr, nc):
    """PCRaster's Horn sums at a defined cell whose window has MV or off-map cells:
    (west - east, south - north), the 1-2-1 weighted column/row totals, with each missing
    cell interpolated by :func:`_filled`. Divide by 8 h for the derivatives."""
    nw = _filled(z, r - 1, c - 1, nr, nc)
    n_ = _filled(z, r - 1, c, nr, nc)
    ne = _filled(z, r - 1, c + 1, nr, nc)
    w_ = _filled(z, r, c - 1, nr, nc)
    e_ = _filled(z, r, c + 1, nr, nc)
    sw = _filled(z, r + 1, c - 1, nr, nc)
    s_ = _filled(z, r + 1, c, nr, nc)
    se = _filled(z, r + 1, c + 1, nr, nc)
    we = (nw + 2.0 * w_ + sw) - (ne + 2.0 * e_ + se)
    sn = (sw + 2.0 * s_ + se) - (nw + 2.0 * n_ + ne)
    return we, sn


@njit(inline="always")
def horn_sums(z, r, c, nr, nc):
    """Horn sums (west - east, south - north) at a defined cell (r, c).

    The 1-2-1 weighted column and row totals of the 3x3 window,
    ``we = (z_nw + 2 z_w + z_sw) - (z_ne + 2 z_e + z_se)`` and likewise ``sn``, with
    PCRaster's interpolation of MV and off-map neighbours (:func:`_horn_filled`) where the
    window has any. Divided by ``8 h`` they are ``-dz/dx`` and ``-dz/dy`` (y north).

    Parameters
    ----------
    z : numpy.ndarray
        2-D float array (MV as NaN).
    r, c : int
        The cell's row and column.
    nr, nc : int
        The array's shape.

    Returns
    -------
    we, sn : float
        The two sums (map units of z).

    Examples
    --------
    >>> import numpy as np
    >>> z = np.array([[3.0, 2.0, 1.0]] * 3)  # falls 1 m per 10 m cell eastwards
    >>> horn_sums(z, 1, 1, 3, 3)
    (8.0, 0.0)
    """
    we = sn = np.nan
    if 0 < r < nr - 1 and 0 < c < nc - 1:
        we = (z[r - 1, c - 1] + 2.0 * z[r, c - 1] + z[r + 1, c - 1]) - (
            z[r - 1, c + 1] + 2.0 * z[r, c + 1] + z[r + 1, c + 1]
        )
        sn = (z[r + 1, c - 1] + 2.0 * z[r + 1, c] + z[r + 1, c + 1]) - (
            z[r - 1, c - 1] + 2.0 * z[r - 1, c] + z[r - 1, c + 1]
        )
    if not (we == we and sn == sn):
        we, sn = _horn_filled(z, r, c, nr, nc)
    return we, sn


@njit(inline="always")
def cell_slope(z, r, c, nr, nc, d):
    """Slope (rise over run) at (r, c): ``sqrt(gx**2 + gy**2)`` with ``g = horn_sums / d``.

    The one law of :func:`slope`, called by its eager kernel and by fused kernels.

    Parameters
    ----------
    z : numpy.ndarray
        2-D float array (MV as NaN).
    r, c : int
        The cell's row and column.
    nr, nc : int
        The array's shape.
    d : float
        ``8 h``, ``h`` the cell size (map units).

    Returns
    -------
    float
        The slope (m/m); NaN where ``z[r, c]`` is MV.

    Examples
    --------
    >>> import numpy as np
    >>> z = np.array([[3.0, 2.0, 1.0]] * 3)  # falls 1 m per 10 m cell eastwards
    >>> cell_slope(z, 1, 1, 3, 3, 80.0)
    0.1
    """
    if z[r, c] != z[r, c]:
        return np.nan
    we, sn = horn_sums(z, r, c, nr, nc)
    gx = we / d
    gy = sn / d
    return math.sqrt(gx * gx + gy * gy)


@njit(inline="always")
def cell_aspect(z, r, c, nr, nc):
    """Aspect at (r, c) in degrees clockwise from north, [0, 360): ``atan2(we, sn)``.

    The one law of :func:`aspect` (eager and fused kernels).

    Parameters
    ----------
    z : numpy.ndarray
        2-D float array (MV as NaN).
    r, c : int
        The cell's row and column.
    nr, nc : int
        The array's shape.

    Returns
    -------
    float
        The direction the surface faces (degrees); -1 on flat cells (both Horn sums 0), NaN
        where ``z[r, c]`` is MV.

    Examples
    --------
    >>> import numpy as np
    >>> z = np.array([[3.0, 2.0, 1.0]] * 3)  # falls 1 m per 10 m cell eastwards
    >>> cell_aspect(z, 1, 1, 3, 3)  # faces east
    90.0
    """
    if z[r, c] != z[r, c]:
        return np.nan
    we, sn = horn_sums(z, r, c, nr, nc)
    if we == 0.0 and sn == 0.0:
        return -1.0
    a = math.atan2(we, sn)
    if a < 0.0:
        a += 2.0 * math.pi
    deg = a * (180.0 / math.pi)
    if deg >= 360.0:
        deg -= 360.0
    return deg


@njit(cache=True, parallel=True, error_model="numpy")
def _k_slope(z, d, out):
    nr, nc = z.shape
    for r in prange(nr):
        for c in range(nc):
            out[r, c] = cell_slope(z, r, c, nr, nc, d)


@njit(cache=True, parallel=True, error_model="numpy")
def _k_aspect(z, out):
    nr, nc = z.shape
    for r in prange(nr):
        for c in range(nc):
            out[r, c] = cell_aspect(z, r, c, nr, nc)


@njit(cache=True, parallel=True, error_model="numpy")
def _k_hillshade(z, d, sin_alt, kx, ky, zf2, out):
    nr, nc = z.shape
    for r in prange(nr):
        for c in range(nc):
            if z[r, c] != z[r, c]:
                out[r, c] = np.nan
                continue
            we, sn = horn_sums(z, r, c, nr, nc)
            gx = we / d  # = -dz/dx (x east)
            gy = sn / d  # = -dz/dy (y north)
            cang = (sin_alt + kx * gx + ky * gy) / math.sqrt(1.0 + zf2 * (gx * gx + gy * gy))
            out[r, c] = 1.0 + 254.0 * cang if cang > 0.0 else 1.0


# ---------------------------------------------------------------------------------------------
# gradx, grady, laplacian (PCRaster's vector-field operators)
# ---------------------------------------------------------------------------------------------
@njit(inline="always")
def cell_grad(z, r, c, nr, nc, h, pr, pc):
    """Central difference of ``z`` at (r, c) toward the neighbour at offset (pr, pc).

    ``(plus - minus) / 2h``, one-sided where only one of the two neighbours is defined, 0
    where neither is. The one law of :func:`gradx` (offset (0, 1)) and :func:`grady`
    (offset (-1, 0), y north), eager and fused.

    Parameters
    ----------
    z : numpy.ndarray
        2-D float array (MV as NaN).
    r, c : int
        The cell's row and column.
    nr, nc : int
        The array's shape.
    h : float
        Cell size (map units).
    pr, pc : int
        Offset of the "plus" neighbour.

    Returns
    -------
    float
        The derivative (units of z per map unit); NaN where ``z[r, c]`` is MV.

    Examples
    --------
    >>> import numpy as np
    >>> z = np.array([[3.0, 2.0, 1.0]] * 3)  # falls 1 m per 10 m cell eastwards
    >>> cell_grad(z, 1, 1, 3, 3, 10.0, 0, 1), cell_grad(z, 1, 0, 3, 3, 10.0, 0, 1)
    (-0.1, -0.1)
    """
    v = z[r, c]
    if v != v:
        return np.nan
    rp, cp, rm, cm = r + int(pr), c + int(pc), r - int(pr), c - int(pc)
    plus = z[rp, cp] if 0 <= rp < nr and 0 <= cp < nc else np.nan
    minus = z[rm, cm] if 0 <= rm < nr and 0 <= cm < nc else np.nan
    if plus == plus and minus == minus:
        return (plus - minus) / (2.0 * h)
    if plus == plus:
        return (plus - v) / h
    if minus == minus:
        return (v - minus) / h
    return 0.0


@njit(inline="always")
def cell_laplacian(z, r, c, nr, nc, h2):
    """PCRaster's weighted second difference at (r, c), divided by ``h2``.

    ``sum(w (z_nb - z)) / h2`` over the 8 neighbours, ``w`` 3 for the direct and 2 for the
    diagonal ones; an MV or off-map neighbour counts as the centre value. The one law of
    :func:`laplacian` (eager and fused).

    Parameters
    ----------
    z : numpy.ndarray
        2-D float array (MV as NaN).
    r, c : int
        The cell's row and column.
    nr, nc : int
        The array's shape.
    h2 : float
        ``h**2``, the cell area (map units squared).

    Returns
    -------
    float
        The Laplacian; NaN where ``z[r, c]`` is MV.

    Examples
    --------
    >>> import numpy as np
    >>> z = np.zeros((3, 3)); z[1, 1] = 1.0  # a peak
    >>> cell_laplacian(z, 1, 1, 3, 3, 100.0), cell_laplacian(z, 0, 0, 3, 3, 100.0)
    (-0.2, 0.02)
    """
    v = z[r, c]
    if v != v:
        return np.nan
    acc = 0.0
    for dr in range(-1, 2):
        rr = r + dr
        for dc in range(-1, 2):
            if dr == 0 and dc == 0:
                continue
            cc = c + dc
            w = 2.0 if dr != 0 and dc != 0 else 3.0
            nb = v
            if 0 <= rr < nr and 0 <= cc < nc and z[rr, cc] == z[rr, cc]:
                nb = z[rr, cc]
            acc += w * (nb - v)
    return acc / h2


@njit(cache=True, parallel=True, error_model="numpy")
def _k_grad(z, h, pr, pc, out):
    nr, nc = z.shape
    for r in prange(nr):
        for c in range(nc):
            out[r, c] = cell_grad(z, r, c, nr, nc, h, pr, pc)


@njit(cache=True, parallel=True, error_model="numpy")
def _k_laplacian(z, h2, out):
    nr, nc = z.shape
    for r in prange(nr):
        for c in range(nc):
            out[r, c] = cell_laplacian(z, r, c, nr, nc, h2)


# ---------------------------------------------------------------------------------------------
# window operators
# ---------------------------------------------------------------------------------------------
@njit(cache=True)
def _window_extent(cells):
    """(pw, bw) for a window ``cells`` cell lengths wide: the window reaches ``pw`` cells
    from the centre and the outermost ring (|drow| or |dcol| == pw) is covered for the
    fraction ``bw`` of its width (bw == 0: fully covered). A window narrower than one cell
    covers the centre cell only, for the fraction ``cells`` of its width."""
    if cells <= 1.0:
        return 0, cells
    half = 0.5 * cells - 0.5
    whole = math.floor(half + 0.5)
    if abs(half - whole) <= _SNAP * max(1.0, half):
        return int(whole), 0.0
    return int(math.ceil(half)), half - math.floor(half)


@njit(cache=True, parallel=True, error_model="numpy")
def _k_window_sum_spatial(a, wl, inv_cs, average, out):
    """Window total/average with a per-cell window length (map units) in ``wl``."""
    nr, nc = a.shape
    for r in prange(nr):
        for c in range(nc):
            w = wl[r, c]
            if not (w > 0.0):  # MV (NaN) or <= 0 window length
                out[r, c] = np.nan
                continue
            pw, bw = _window_extent(w * inv_cs)
            total = 0.0
            weight = 0.0
            for rr in range(max(0, r - pw), min(nr, r + pw + 1)):
                wr = bw if (bw > 0.0 and abs(rr - r) == pw) else 1.0
                for cc in range(max(0, c - pw), min(nc, c + pw + 1)):
                    v = a[rr, cc]
                    if v != v:
                        continue
                    wc = bw if (bw > 0.0 and abs(cc - c) == pw) else 1.0
                    total += wr * wc * v
                    weight += wr * wc
            if weight > 0.0:  # every weight is > 0: some defined cell was in the window
                out[r, c] = total / weight if average else total
            else:
                out[r, c] = np.nan


@njit(cache=True)
def _ring_weights(pw, bw):
    k = np.ones(2 * pw + 1)
    if bw > 0.0:
        k[0] = bw
        k[2 * pw] = bw
    return k


@njit(cache=True, parallel=True, error_model="numpy")
def _k_window_sum_const(a, pw, bw, average, out):
    """Window total/average for one window size: the weights are separable (row weight x
    column weight), so sum along rows, then along columns: O(pw) per cell, not O(pw**2)."""
    nr, nc = a.shape
    k = _ring_weights(pw, bw)
    rows_t = np.empty((nr, nc))
    rows_w = np.empty((nr, nc))
    for r in prange(nr):
        for c in range(nc):
            t = 0.0
            w = 0.0
            for cc in range(max(0, c - pw), min(nc, c + pw + 1)):
                kk = k[cc - c + pw]
                v = a[r, cc]
                ok = v == v
                t += kk * v if ok else 0.0
                w += kk if ok else 0.0
            rows_t[r, c] = t
            rows_w[r, c] = w
    for r in prange(nr):
        t = np.zeros(nc)
        w = np.zeros(nc)
        for rr in range(max(0, r - pw), min(nr, r + pw + 1)):  # whole rows: contiguous
            kk = k[rr - r + pw]
            for c in range(nc):
                t[c] += kk * rows_t[rr, c]
                w[c] += kk * rows_w[rr, c]
        for c in range(nc):
            if w[c] > 0.0:
                out[r, c] = t[c] / w[c] if average else t[c]
            else:
                out[r, c] = np.nan


@njit(cache=True, parallel=True)
def _k_window_extreme_spatial(a, wl, inv_cs, want_max, out):
    """Window maximum/minimum with a per-cell window length (map units) in ``wl``."""
    nr, nc = a.shape
    for r in prange(nr):
        for c in range(nc):
            w = wl[r, c]
            if not (w > 0.0):
                out[r, c] = mv_of(a[r, c])
                continue
            pw, _ = _window_extent(w * inv_cs)
            best = mv_of(a[r, c])
            found = False
            for rr in range(max(0, r - pw), min(nr, r + pw + 1)):
                for cc in range(max(0, c - pw), min(nc, c + pw + 1)):
                    v = a[rr, cc]
                    if is_mv(v):
                        continue
                    if not found or (v > best if want_max else v < best):
                        best = v
                        found = True
            out[r, c] = best


@njit(cache=True, parallel=True)
def _k_window_extreme_const(a, pw, want_max, out):
    """Window maximum/minimum for one window size, separably (rows, then columns)."""
    nr, nc = a.shape
    rows = np.empty_like(a)
    for r in prange(nr):
        for c in range(nc):
            best = mv_of(a[r, c])
            found = False
            for cc in range(max(0, c - pw), min(nc, c + pw + 1)):
                v = a[r, cc]
                if is_mv(v):
                    continue
                if not found or (v > best if want_max else v < best):
                    best = v
                    found = True
            rows[r, c] = best
    for r in prange(nr):
        for c in range(nc):
            out[r, c] = rows[r, c]
        for rr in range(max(0, r - pw), min(nr, r + pw + 1)):  # whole rows: contiguous
            if rr == r:
                continue
            for c in range(nc):
                v = rows[rr, c]
                if is_mv(v):
                    continue
                b = out[r, c]
                if is_mv(b) or (v > b if want_max else v < b):
                    out[r, c] = v


# ---------------------------------------------------------------------------------------------
# shift
# ---------------------------------------------------------------------------------------------
@njit(cache=True)
def _k_shift(a, dr, dc, fill, mv_to_fill, out):
    nr, nc = a.shape
    for r in range(nr):
        rs = r + dr
        for c in range(nc):
            cs = c + dc
            if 0 <= rs < nr and 0 <= cs < nc:
                v = a[rs, cs]
                out[r, c] = fill if (mv_to_fill and is_mv(v)) else v
            else:
                out[r, c] = fill


# ---------------------------------------------------------------------------------------------
# public operators
# ---------------------------------------------------------------------------------------------
def slope(dem: Field) -> Field:
    """Slope of a DEM as rise/run (dimensionless dZ/dX; 0.12 is "12 %"), PCRaster's ``slope``.

    dem: scalar Field, elevations in the map units of the grid (metres on a metric grid).
    Result: scalar Field, ``sqrt(Gx**2 + Gy**2)`` with Horn's (1981) third-order finite
    differences on the 3x3 window ``a b c / d e f / g h i`` (row 0 north), ``h`` = cell side::

        Gx = ((a + 2d + g) - (c + 2f + i)) / (8 h)      Gy = ((g + 2h + i) - (a + 2b + c)) / (8 h)

    Not degrees: ``atan(slope(dem))`` gives the angle (directional, degrees).

    MV and map edge (PCRaster's rule): an MV on ``dem`` gives MV. A neighbour that is MV or
    lies off the map is replaced by the mean of the defined, on-map cells of the 3x3 window
    centred on that neighbour (the centre cell is always one of them), so every defined cell,
    edges included, gets a slope. On the edge ring this flattens the gradient across the edge
    (for a plane, to half its value; the along-edge component is kept). This differs from
    ``gdaldem slope``, which leaves the edge ring and cells next to nodata as nodata (or,
    with ``-compute_edges``, extrapolates linearly off the map).
    Needs square cells on a north-up grid in a projected CRS.

    Parameters
    ----------
    dem : Field
        Scalar elevations (map units).

    Returns
    -------
    Field
        Scalar rise/run (dimensionless).

    Examples
    --------
    >>> import numpy as np
    >>> from maplang import Field, Grid
    >>> g = Grid.from_origin(0.0, 30.0, 10.0, (3, 3))  # 10 m cells
    >>> dem = Field.from_numpy(np.array([[3.0, 2, 1], [3, 2, 1], [3, 2, 1]]), like=g)
    >>> slope(dem).values[1, 1]  # 1 m drop per 10 m eastwards
    np.float64(0.1)
    """
    _field(dem, "slope", "dem", (S,))
    h = _derivative_cellsize(dem.grid, "slope")
    if isinstance(dem._data, Node):  # tracing @fused
        return Field(focal_node("slope", dem._data, (runconst(8.0 * h),)), dem.grid, S)
    out = np.empty(dem.shape, dtype=np.float64)
    _k_slope(dem._data, 8.0 * h, out)
    return Field(out, dem.grid, S)


def aspect(dem: Field) -> Field:
    """Aspect (downslope direction) of a DEM, PCRaster's ``aspect``.

    Result: directional Field, degrees clockwise from north (the top of the map) in [0, 360),
    ``-1`` ("no direction", see ``nodirection``) where the surface is exactly flat. Computed
    from the same Horn sums and MV/edge interpolation as :func:`slope`::

        aspect = atan2((a + 2d + g) - (c + 2f + i), (g + 2h + i) - (a + 2b + c))

    so a surface falling towards the east has aspect 90, towards the south 180. MV on
    ``dem`` gives MV. Needs square cells on a north-up grid in a projected CRS.

    Parameters
    ----------
    dem : Field
        Scalar elevations (map units).

    Returns
    -------
    Field
        Directional, degrees clockwise from north; -1 on flats.

    Examples
    --------
    >>> import numpy as np
    >>> from maplang import Field, Grid
    >>> g = Grid.from_origin(0.0, 30.0, 10.0, (3, 3))  # 10 m cells
    >>> dem = Field.from_numpy(np.array([[3.0, 2, 1], [3, 2, 1], [3, 2, 1]]), like=g)
    >>> float(aspect(dem).values[1, 1])  # the surface falls towards the east
    90.0
    """
    _field(dem, "aspect", "dem", (S,))
    _derivative_cellsize(dem.grid, "aspect")
    if isinstance(dem._data, Node):
        return Field(focal_node("aspect", dem._data), dem.grid, D)
    out = np.empty(dem.shape, dtype=np.float64)
    _k_aspect(dem._data, out)
    return Field(out, dem.grid, D)


def gradx(expression: Field) -> Field:
    """Gradient in the x (east) direction, d(expression)/dx, PCRaster's ``gradx``.

    Central difference ``(z[c+1] - z[c-1]) / (2 h)`` where both neighbours in the row are
    defined; a one-sided difference ``(z[c+1] - z) / h`` or ``(z - z[c-1]) / h`` where only
    one is (MV or off the map); 0 where neither is. MV on ``expression`` gives MV.
    Units: expression units per map unit. Needs square cells on a north-up projected grid.

    Parameters
    ----------
    expression : Field
        Scalar.

    Returns
    -------
    Field
        Scalar, expression units per map unit.

    Examples
    --------
    >>> import numpy as np
    >>> from maplang import Field, Grid
    >>> g = Grid.from_origin(0.0, 30.0, 10.0, (3, 3))  # 10 m cells
    >>> dem = Field.from_numpy(np.array([[3.0, 2, 1], [3, 2, 1], [3, 2, 1]]), like=g)
    >>> gradx(dem).values[0]
    array([-0.1, -0.1, -0.1])
    """
    _field(expression, "gradx", "expression", (S,))
    h = _derivative_cellsize(expression.grid, "gradx")
    if isinstance(expression._data, Node):
        return Field(focal_node("grad", expression._data, (runconst(h), 0, 1)), expression.grid, S)
    out = np.empty(expression.shape, dtype=np.float64)
    _k_grad(expression._data, h, 0, 1, out)  # east minus west
    return Field(out, expression.grid, S)


def grady(expression: Field) -> Field:
    """Gradient in the y direction, d(expression)/dy with **y pointing north**, PCRaster's
    ``grady``.

    ``(z[north] - z[south]) / (2 h)`` (north = row - 1) where both neighbours in the column
    are defined; one-sided ``(z[north] - z) / h`` or ``(z - z[south]) / h`` where only one
    is; 0 where neither is. MV gives MV. A surface rising northward has ``grady > 0``.
    Needs square cells on a north-up projected grid.

    Parameters
    ----------
    expression : Field
        Scalar.

    Returns
    -------
    Field
        Scalar, expression units per map unit (positive rising northwards).

    Examples
    --------
    >>> import numpy as np
    >>> from maplang import Field, Grid
    >>> g = Grid.from_origin(0.0, 30.0, 10.0, (3, 3))  # 10 m cells
    >>> dem = Field.from_numpy(np.array([[3.0, 2, 1], [3, 2, 1], [3, 2, 1]]), like=g)
    >>> grady(dem).values[0]
    array([0., 0., 0.])
    """
    _field(expression, "grady", "expression", (S,))
    h = _derivative_cellsize(expression.grid, "grady")
    if isinstance(expression._data, Node):
        return Field(focal_node("grad", expression._data, (runconst(h), -1, 0)), expression.grid, S)
    out = np.empty(expression.shape, dtype=np.float64)
    _k_grad(expression._data, h, -1, 0, out)  # north minus south (y points north)
    return Field(out, expression.grid, S)


def laplacian(expression: Field) -> Field:
    """PCRaster's ``laplacian``: weighted 3x3 second difference.

    ``(sum_i w_i z_i - 20 z) / h**2`` over the 8 neighbours with weight 3 for the four
    edge-sharing and 2 for the four corner neighbours (weights sum to 20). A neighbour that
    is MV or off the map takes the centre value (contributes 0). MV gives MV.

    Scale: for a smooth field this is ``7 * (d2z/dx2 + d2z/dy2)`` (the weights are not
    normalised in PCRaster); divide by 7 for the Laplacian proper. We keep PCRaster's value.
    Needs square cells on a north-up projected grid.

    Parameters
    ----------
    expression : Field
        Scalar.

    Returns
    -------
    Field
        Scalar, expression units per map unit squared (PCRaster's weights).

    Examples
    --------
    >>> import numpy as np
    >>> from maplang import Field, Grid
    >>> g = Grid.from_origin(0.0, 30.0, 10.0, (3, 3))  # 10 m cells
    >>> dem = Field.from_numpy(np.array([[3.0, 2, 1], [3, 2, 1], [3, 2, 1]]), like=g)
    >>> laplacian(dem).values[1, 1]  # a plane has none
    np.float64(0.0)
    """
    _field(expression, "laplacian", "expression", (S,))
    h = _derivative_cellsize(expression.grid, "laplacian")
    if isinstance(expression._data, Node):
        node = focal_node("laplacian", expression._data, (runconst(h * h),))
        return Field(node, expression.grid, S)
    out = np.empty(expression.shape, dtype=np.float64)
    _k_laplacian(expression._data, h * h, out)
    return Field(out, expression.grid, S)


def hillshade(dem: Field, azimuth=315.0, altitude=45.0, zfactor=1.0) -> Field:
    """Shaded relief with the formula of GDAL's ``gdaldem hillshade`` (Horn gradient).

    azimuth: direction the light comes from, degrees clockwise from north (default 315, NW);
    altitude: light elevation above the horizon, degrees (default 45); zfactor: vertical
    exaggeration (multiplies elevations). With ``p = dz/dx``, ``q = dz/dy`` (y north, Horn
    differences as in :func:`slope`)::

        k = zfactor cos(alt)
        cang = (sin(alt) - k (p sin(az) + q cos(az))) / sqrt(1 + zfactor**2 (p**2 + q**2))
        hillshade = 1 + 254 cang  where cang > 0, else 1

    Result: scalar Field in [1, 255] on gdaldem's byte scale (255 = facing the light, 1 =
    in shadow; gdaldem reserves 0 for nodata). Not rounded: ``roundoff`` gives gdaldem's byte
    values (gdaldem works in float32, so a value may differ from ours by one).

    MV and edges: MV on ``dem`` gives MV; MV and off-map neighbours use PCRaster's
    interpolator as in :func:`slope`. gdaldem differs there: without ``-compute_edges`` it
    writes nodata on the outer ring and next to nodata; with it, it extrapolates linearly
    off the map and replaces nodata neighbours by the centre value.

    Parameters
    ----------
    dem : Field
        Scalar elevations.
    azimuth, altitude : float
        Light direction and elevation, degrees.
    zfactor : float
        Vertical exaggeration.

    Returns
    -------
    Field
        Scalar brightness 1..255.

    Examples
    --------
    >>> import numpy as np
    >>> from maplang import Field, Grid
    >>> g = Grid.from_origin(0.0, 30.0, 10.0, (3, 3))  # 10 m cells
    >>> dem = Field.from_numpy(np.array([[3.0, 2, 1], [3, 2, 1], [3, 2, 1]]), like=g)
    >>> bool(1 <= hillshade(dem).values.min() and hillshade(dem).values.max() <= 255)
    True
    """
    _field(dem, "hillshade", "dem", (S,))
    h = _derivative_cellsize(dem.grid, "hillshade")
    az = math.radians(_number(azimuth, "hillshade", "azimuth"))
    alt_deg = _number(altitude, "hillshade", "altitude")
    if not 0.0 <= alt_deg <= 90.0:
        raise ValueError(f"hillshade: altitude must be in [0, 90] degrees, got {altitude!r}")
    alt = math.radians(alt_deg)
    zf = _number(zfactor, "hillshade", "zfactor")
    if not zf > 0:
        raise ValueError(f"hillshade: zfactor must be > 0, got {zfactor!r}")
    if isinstance(dem._data, Node):  # no fused form: runs as today between kernels
        args = (dem, azimuth, altitude, zfactor)
        return Field(eager_node(hillshade, args, np.float64), dem.grid, S)
    kx = zf * math.cos(alt) * math.sin(az)
    ky = zf * math.cos(alt) * math.cos(az)
    out = np.empty(dem.shape, dtype=np.float64)
    _k_hillshade(dem._data, 8.0 * h, math.sin(alt), kx, ky, zf * zf, out)
    return Field(out, dem.grid, S)


_WINDOW_RULES = """
    Window: a square of side ``windowlength`` (map units) centred on the cell. A cell only
    partly inside gets the weight ``fraction(i)`` = area inside / cell area (the outer ring of
    a window that is not a whole odd number of cells wide is partly covered; a window under
    one cell wide covers the fraction ``(windowlength / h)**2`` of the centre cell only).
    windowlength: positive number, or a scalar Field (per-cell length; MV or <= 0 there gives
    MV, as in PCRaster; a non-positive *number* raises ValueError instead).
    MV cells and cells off the map are left out of the window. A result is MV only when no
    defined cell lies in the window; an MV centre cell still gets a value from its window.
    """


def _traced_window(expression, windowlength, wl, h, op, flag, eager, scale):
    """Tracing @fused: a 3x3 window (one number, exactly 3 cells) fuses; others run eagerly."""
    if isinstance(expression._data, Node) and not isinstance(wl, Node | np.ndarray):
        if _window_extent(wl / h) == (1, 0.0):
            kind = "wsum" if eager is _window_sum else "wext"
            node = focal_node(kind, expression._data, (flag,), scale.dtype)
            return Field(node, expression.grid, scale)
    node = eager_node(lambda e, w: eager(e, w, op, flag), (expression, windowlength), scale.dtype)
    return Field(node, expression.grid, scale)


def _window_sum(expression, windowlength, op, average):
    _field(expression, op, "expression", (S,))
    h = _cellsize(expression.grid, op)
    wl = _windowlength(expression, windowlength, op)
    if isinstance(expression._data, Node) or isinstance(wl, Node):
        return _traced_window(expression, windowlength, wl, h, op, average, _window_sum, S)
    out = np.empty(expression.shape, dtype=np.float64)
    if isinstance(wl, np.ndarray):
        _k_window_sum_spatial(expression._data, wl, 1.0 / h, average, out)
    else:
        pw, bw = _window_extent(wl / h)
        _k_window_sum_const(expression._data, pw, bw, average, out)
    return Field(out, expression.grid, S)


def _window_extreme(expression, windowlength, op, want_max):
    _field(expression, op, "expression", (O, S))
    h = _cellsize(expression.grid, op)
    wl = _windowlength(expression, windowlength, op)
    if isinstance(expression._data, Node) or isinstance(wl, Node):
        return _traced_window(
            expression, windowlength, wl, h, op, want_max, _window_extreme, expression.scale
        )
    out = np.empty(expression.shape, dtype=expression.dtype)
    if isinstance(wl, np.ndarray):
        _k_window_extreme_spatial(expression._data, wl, 1.0 / h, want_max, out)
    else:
        pw, _ = _window_extent(wl / h)
        _k_window_extreme_const(expression._data, pw, want_max, out)
    return Field(out, expression.grid, expression.scale)


def windowaverage(expression: Field, windowlength) -> Field:
    """Fraction-weighted average in a square window, PCRaster's ``windowaverage``.

    ``sum(fraction(i) * x(i)) / sum(fraction(i))`` over the defined cells in the window, so
    at the map edge and around MV the average is renormalised over the cells present.

    Parameters
    ----------
    expression : Field
        Scalar.
    windowlength : float
        Side of the square window in map units (e.g. 30.0 for 3x3 cells of 10 m).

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
    >>> windowaverage(x, 30.0).values[1, 1]  # the 8 defined neighbours
    np.float64(5.0)
    """
    return _window_sum(expression, windowlength, "windowaverage", True)


def windowtotal(expression: Field, windowlength) -> Field:
    """Fraction-weighted sum in a square window, PCRaster's ``windowtotal``.

    ``sum(fraction(i) * x(i))`` over the defined cells in the window; cells off the map and
    MV cells add nothing (no renormalisation: ``windowtotal`` of ones is the in-map,
    defined window area in cells).

    Parameters
    ----------
    expression : Field
        Scalar.
    windowlength : float
        Side of the square window in map units.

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
    >>> windowtotal(x, 30.0).values[0, 0]  # 1 + 2 + 4 (the centre is MV)
    np.float64(7.0)
    """
    return _window_sum(expression, windowlength, "windowtotal", False)


def windowmaximum(expression: Field, windowlength) -> Field:
    """Maximum of the defined cells in a square window, PCRaster's ``windowmaximum``.

    expression: ordinal or scalar; the result has its scale. Every cell entirely or partly
    inside the window counts (no weights).

    Parameters
    ----------
    expression : Field
        Ordinal or scalar.
    windowlength : float
        Side of the square window in map units.

    Returns
    -------
    Field
        The scale of ``expression``.

    Examples
    --------
    >>> import numpy as np
    >>> from maplang import Field, Grid
    >>> g = Grid.from_origin(0.0, 30.0, 10.0, (3, 3))  # 10 m cells
    >>> x = Field.from_numpy(np.array([[1.0, 2, 3], [4, np.nan, 6], [7, 8, 9]]), like=g)
    >>> windowmaximum(x, 30.0).values[0]
    array([4., 6., 6.])
    """
    return _window_extreme(expression, windowlength, "windowmaximum", True)


def windowminimum(expression: Field, windowlength) -> Field:
    """Minimum of the defined cells in a square window, PCRaster's ``windowminimum``.

    expression: ordinal or scalar; the result has its scale. Every cell entirely or partly
    inside the window counts (no weights).

    Parameters
    ----------
    expression : Field
        Ordinal or scalar.
    windowlength : float
        Side of the square window in map units.

    Returns
    -------
    Field
        The scale of ``expression``.

    Examples
    --------
    >>> import numpy as np
    >>> from maplang import Field, Grid
    >>> g = Grid.from_origin(0.0, 30.0, 10.0, (3, 3))  # 10 m cells
    >>> x = Field.from_numpy(np.array([[1.0, 2, 3], [4, np.nan, 6], [7, 8, 9]]), like=g)
    >>> windowminimum(x, 30.0).values[2]
    array([4., 4., 6.])
    """
    return _window_extreme(expression, windowlength, "windowminimum", False)


for _f in (windowaverage, windowtotal, windowmaximum, windowminimum):
    _f.__doc__ += _WINDOW_RULES
del _f


def _shift(expression, northing, westing, op, zero):
    if not isinstance(expression, Field):
        raise TypeError(f"{op}: expression must be a Field, got {type(expression).__name__}")
    nr, nc = expression.shape
    # rounded down (PCRaster); clamped, since a shift past the map width only fills
    dr = min(max(math.floor(_number(northing, op, "northing")), -nr), nr)
    dc = min(max(math.floor(_number(westing, op, "westing")), -nc), nc)
    if zero and expression.scale is ValueScale.LDD:
        raise ValueScaleError(
            f"{op}: 0 is not a legal ldd code; use shift (fills with MV) on an ldd Field"
        )
    fill = expression.dtype.type(0) if zero else expression.scale.mv
    if isinstance(expression._data, Node):  # tracing @fused
        node = shift_node(expression._data, dr, dc, fill, zero)
        return Field(node, expression.grid, expression.scale)
    out = np.empty(expression.shape, dtype=expression.dtype)
    _k_shift(expression._data, dr, dc, fill, zero, out)
    return Field(out, expression.grid, expression.scale)


def shift(expression: Field, northing, westing) -> Field:
    """Shift every cell ``northing`` cells to the north and ``westing`` cells to the west,
    PCRaster's ``shift``.

    ``result[row, col] = expression[row + northing, col + westing]``: positive northing moves
    values up (rows are lost on the north side and created on the south side), positive
    westing moves them left; negative values move south/east. northing and westing are
    numbers rounded down to whole cells (PCRaster). Cells shifted in from off the map are
    MV. Any value scale; the result keeps it.

    Parameters
    ----------
    expression : Field
        Any value scale.
    northing, westing : int or float
        Cells to move north and west (rounded down).

    Returns
    -------
    Field
        The scale of ``expression``.

    Examples
    --------
    >>> import numpy as np
    >>> from maplang import Field, Grid
    >>> g = Grid.from_origin(0.0, 30.0, 10.0, (3, 3))  # 10 m cells
    >>> x = Field.from_numpy(np.array([[1.0, 2, 3], [4, np.nan, 6], [7, 8, 9]]), like=g)
    >>> shift(x, 1, 0).values  # one row north: the south row is new (MV)
    array([[ 4., nan,  6.],
           [ 7.,  8.,  9.],
           [nan, nan, nan]])
    """
    return _shift(expression, northing, westing, "shift", False)


def shift0(expression: Field, northing, westing) -> Field:
    """As :func:`shift`, but cells shifted in from off the map are 0, and MV cells of
    ``expression`` become 0 too (PCRaster's ``shift0``).

    Deliberate difference: an ldd Field raises ValueScaleError (0 is not an ldd code).

    Parameters
    ----------
    expression : Field
        Any value scale but ldd.
    northing, westing : int or float
        Cells to move north and west (rounded down).

    Returns
    -------
    Field
        The scale of ``expression``; 0 where a cell comes from off the map or from MV.

    Examples
    --------
    >>> import numpy as np
    >>> from maplang import Field, Grid
    >>> g = Grid.from_origin(0.0, 30.0, 10.0, (3, 3))  # 10 m cells
    >>> x = Field.from_numpy(np.array([[1.0, 2, 3], [4, np.nan, 6], [7, 8, 9]]), like=g)
    >>> shift0(x, 0, 1).values[1]  # one column west
    array([0., 6., 0.])
    """
    return _shift(expression, northing, westing, "shift0", True)
